"""FLAIR, reproduced: Fast Lifelong Adaptive Inverse Reinforcement Learning from Demonstrations.

Packages, lowest first: ``base`` (paths, seeding, cache), ``data`` (demonstration format), ``sim``
(environments and batched rollouts), ``rl`` (policies, TRPO, experts), ``irl`` (AIRL, MSRD + BCD),
``flair`` (k-NN KL, mixture search, lifelong loop), ``demos`` (DIAYN skills and recorded sets),
``tabletennis`` (the simulated robot and user study) and ``artifact`` (profiles, experiments,
results, claims ledger, notebooks, book, CLI). Each imports only from those below it.
"""

__version__ = "0.1.0"

from flair_lib.base.numerics import pin_environment

# Before numpy, scipy or torch loads: they choose their SIMD kernels then (base.numerics).
pin_environment()

from flair_lib.base.seeding import pin_threads  # noqa: E402  (imports numpy: after the pin)

# Before any torch or BLAS work: the thread count is part of what a seed means (base.seeding.torch_threads).
pin_threads()
