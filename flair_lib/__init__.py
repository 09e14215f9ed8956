"""FLAIR, reproduced: Fast Lifelong Adaptive Inverse Reinforcement Learning from Demonstrations.

Modules: ``data`` (demonstration format), ``profiles`` (run budgets), ``results`` (results files),
``claims`` (the claims ledger), ``seeding`` (one seed for everything).
"""

__version__ = "0.1.0"
