"""One seed for everything: numpy ``SeedSequence`` streams and torch generators keyed by name.

``rng(seed, "kl", 3)`` always returns the same stream for the same seed and keys, and streams with
different keys are independent, so adding an experiment never shifts the numbers of another.
"""

from __future__ import annotations

import hashlib

import numpy as np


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


def int_seed(seed: int, *keys: object) -> int:
    """A plain ``int`` seed for the named stream, for libraries that take one (cma, pymoo, bayes_opt)."""
    return int(seed_sequence(seed, *keys).generate_state(1)[0])
