"""One seed for everything: numpy ``SeedSequence`` streams and torch generators keyed by name.

``rng(seed, "kl", 3)`` always returns the same stream for the same seed and keys, and streams with
different keys are independent, so adding an experiment never shifts the numbers of another.
"""

from __future__ import annotations

import hashlib
import os

import numpy as np

THREADS_VARIABLE = "FLAIR_TORCH_THREADS"


def _key_to_int(key: object) -> int:
    if isinstance(key, (int, np.integer)) and key >= 0:
        return int(key)
    digest = hashlib.sha256(str(key).encode()).digest()
    return int.from_bytes(digest[:8], "little")


def seed_sequence(seed: int, *keys: object) -> np.random.SeedSequence:
    """The ``SeedSequence`` of the stream named by ``keys`` under the run's ``seed``."""
    return np.random.SeedSequence(entropy=int(seed), spawn_key=tuple(_key_to_int(k) for k in keys))


def rng(seed: int, *keys: object) -> np.random.Generator:
    """A numpy ``Generator`` for the named stream."""
    return np.random.default_rng(seed_sequence(seed, *keys))


def torch_generator(seed: int, *keys: object):
    """A ``torch.Generator`` (CPU) for the named stream."""
    import torch

    g = torch.Generator()
    g.manual_seed(int(seed_sequence(seed, *keys).generate_state(1, dtype=np.uint64)[0] >> 1))
    return g


def torch_threads() -> int:
    """How many threads torch computes with: ``FLAIR_TORCH_THREADS``, default 1.

    Fixed rather than torch's default (one per core) because the same seed trains other networks at
    another thread count (its sums run in another order, and training amplifies the difference), so
    a machine's core count would otherwise change the numbers. One, because the networks are small
    (2 x 32 and 2 x 64) and a second thread barely speeds them up, while it halves how many jobs fit
    side by side on two cores."""
    return positive_int_from_env(THREADS_VARIABLE, 1)


def positive_int_from_env(name: str, default: int) -> int:
    """The positive integer in environment variable ``name`` (``default`` when unset); anything else
    is an error naming the variable."""
    raw = os.environ.get(name)
    if raw is None:
        return default
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"environment variable {name}: expected a positive integer, got {raw!r}")
    return n


def pin_threads() -> int:
    """Set torch's intra-op thread count, and the BLAS and OpenMP threads numpy, scipy and
    scikit-learn compute with, to ``torch_threads()``; return it (``import flair_lib`` does).

    BLAS too, for the same two reasons: a runtime's default of a thread per core oversubscribes two cores
    shared by two jobs (measured: book/reproducing.md), and a thread count can change the order of its
    sums. The environment variables reach the runtimes that load later (scipy's OpenBLAS, scikit-learn's
    OpenMP) and worker processes; threadpoolctl those already loaded (numpy's)."""
    n = torch_threads()
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(n)
    import torch
    from threadpoolctl import threadpool_limits

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    threadpool_limits(limits=n)
    return n


def int_seed(seed: int, *keys: object) -> int:
    """A plain ``int`` seed for the named stream, for libraries that take one (cma, pymoo, bayes_opt)."""
    return int(seed_sequence(seed, *keys).generate_state(1)[0])
