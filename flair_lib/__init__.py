"""FLAIR, reproduced: Fast Lifelong Adaptive Inverse Reinforcement Learning from Demonstrations.

Modules: ``data`` (demonstration format), ``profiles`` (run budgets), ``results`` (results files),
``claims`` (the claims ledger), ``seeding`` (one seed for everything).
"""

__version__ = "0.1.0"

from .seeding import pin_torch_threads

# Before any torch work: the thread count is part of what a seed means (see seeding.torch_threads).
pin_torch_threads()
