"""The machinery below the studies: their configuration read from a profile's budgets (``costs``), the
task runner (``parallel``, ``ray_runner``), the datasets (``registry``) and names typed by a user. The
profiles, the experiments and the demonstration sets sit beside this package in ``flair_lib.artifact``
because the notebooks import them by those paths.
"""
