"""From results to readers: executed notebooks and their committed copies, the book and its
ledger pages, the browser check, the study graph and the lab kernel. The results files, the claims
ledger and the display helpers sit beside this package in ``flair_lib.artifact`` because the
notebooks import them by those paths.
"""
