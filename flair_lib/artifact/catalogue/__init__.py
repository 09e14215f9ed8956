"""What the studies declare, read by name: the studies (``studies``), every cache artefact a
profile needs and whether it is current (``inventory``), the lanes of ``make book`` and the carry of
expensive artefacts between machines (``carry``). Nothing here imports a particular study.
"""
