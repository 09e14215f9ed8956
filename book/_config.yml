# Jupyter Book 1.x configuration. `make book` stages this folder with the executed notebooks
# (build/<profile>/book) and builds it; nothing is executed here and nothing is fetched.
title: "FLAIR, reproduced"
author: "The FLAIR reproduction team"
copyright: "2026"
only_build_toc_files: true
exclude_patterns: ["_build", "**.ipynb_checkpoints"]

execute:
  execute_notebooks: "off"

html:
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false
  use_download_button: true
  home_page_in_navbar: true

launch_buttons:
  notebook_interface: "classic"
  binderhub_url: ""
  jupyterhub_url: ""
  thebe: false
  colab_url: ""

parse:
  myst_enable_extensions: ["dollarmath", "amsmath", "colon_fence"]

sphinx:
  config:
    # Jupyter Book's default extensions less sphinx_thebe: the book runs no code, and sphinx_thebe
    # declared its script constant twice on every page (a script error in the browser check) and
    # points at a CDN.
    extensions: ["sphinx_togglebutton", "sphinx_copybutton", "myst_nb", "jupyter_book", "sphinx_comments",
                 "sphinx_external_toc", "sphinx.ext.intersphinx", "sphinx_design", "sphinx_book_theme"]
    # an empty default mode made the theme log an error on a reader's first page
    html_context: {"default_mode": "auto"}
    # MathJax from the build itself, not from a CDN: `make book` copies it to <html>/mathjax/
    # (a relative path here is relative to _static).
    mathjax_path: "../mathjax/es5/tex-mml-chtml.js"
    # Results files and clean notebook sources are served next to the pages that cite them.
    html_extra_path: ["_extra"]
    html_show_sourcelink: false
    # progress bars (tqdm writes to stderr) are noise in a book; the executed notebooks keep them
    nb_output_stderr: "remove"
    suppress_warnings: ["myst.header"]
