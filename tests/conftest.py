from __future__ import annotations

import numpy as np
import pytest

import flair_lib  # noqa: F401, I001  (first: it pins the numeric kernels before numpy loads, base.numerics)
from flair_lib.base import numerics
from flair_lib.base.paths import repo_root, shared_dir
from flair_lib.data import DemoSet

REFERENCE_PKL = shared_dir() / "reference" / "LunarLander10skills500.pkl"
REFERENCE_DATASET = repo_root() / "data" / "reference" / "lunar_lander_flair_original"


def pytest_configure(config) -> None:
    """A test session whose libraries run other kernels than the environment asks for stops here, in one
    line (for example numpy loaded by a plugin before this file pinned it)."""
    numerics.check()


def make_demoset(n_demos: int = 2, per_demo: int = 2, domain: str = "lunar_lander", seed: int = 0) -> DemoSet:
    """A small valid dataset of ``domain`` with random numbers."""
    from flair_lib.data.domains import get_domain

    spec = get_domain(domain)
    r = np.random.default_rng(seed)
    n = n_demos * per_demo
    return DemoSet(
        name="tiny",
        domain=domain,
        observations=r.normal(size=(n, spec.horizon, spec.obs_dim)).astype(np.float32),
        actions=r.uniform(-1, 1, size=(n, spec.horizon, spec.act_dim)).astype(np.float32),
        demo_index=np.repeat(np.arange(n_demos), per_demo),
        provenance={"source": "tests: random numbers"},
    )


@pytest.fixture
def tiny() -> DemoSet:
    return make_demoset()


@pytest.fixture
def reference_pkl():
    if not REFERENCE_PKL.exists():
        pytest.skip(f"{REFERENCE_PKL} not on this machine")
    return REFERENCE_PKL
