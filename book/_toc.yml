# The one list of the book's pages. Every notebooks/<name> entry is also what `make book` executes.
format: jb-book
root: intro
parts:
  - caption: The artifact
    chapters:
      - file: reproducing
      - file: claims
  - caption: Data
    chapters:
      - file: notebooks/reference_demonstrations
