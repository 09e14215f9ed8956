"""Notebooks in two lanes of processes, one per core (``--jobs 2``; ``make test`` at smoke).

A lane is one ``flair`` command over some notebooks, run in book order; the lanes run at once. The
notebooks that share FLAIR's lifelong runs stay in one lane (``Study.lifelong``): cache entries and
lifelong runs are locked, so two lanes never build one twice, but the second would wait idle while the
first trains it. Every lane process gets one rollout worker and one torch thread, so that two lanes do
not fight over two cores.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable, Sequence


def on_lifelong(name: str) -> bool:
    """Whether notebook ``name``'s study reads FLAIR's lifelong runs (``Study.lifelong``): those share a lane."""
    from flair_lib.artifact.catalogue.studies import STUDIES, declared

    return name in STUDIES and declared(name).lifelong


def split(names: Sequence[str], jobs: int) -> list[list[str]]:
    """``names`` in lanes, each in the given order: one lane for ``jobs`` 1, else the notebooks on FLAIR's
    lifelong runs (``on_lifelong``; the comparison's runs are cached for those after it) and the rest
    (empty lanes dropped)."""
    if jobs < 1:
        raise ValueError(f"jobs: expected a positive number, got {jobs}")
    if jobs == 1:
        return [list(names)]
    lanes = [[n for n in names if on_lifelong(n)], [n for n in names if not on_lifelong(n)]]
    return [lane for lane in lanes if lane]


def run_lanes(argv_of: Callable[[list[str]], list[str]], names: Sequence[str], jobs: int) -> int:
    """Run ``argv_of(lane)`` for every lane of ``split(names, jobs)`` as processes side by side; after all
    have finished, the first non-zero exit status (0 when every lane succeeded)."""
    env = {**os.environ, "FLAIR_WORKERS": "1", "FLAIR_TORCH_THREADS": "1"}
    procs = [subprocess.Popen(argv_of(lane), env=env) for lane in split(names, jobs)]
    codes = [p.wait() for p in procs]
    return next((c for c in codes if c), 0)


def run_notebook_lanes(profile: str, names: Sequence[str], jobs: int, extra: Sequence[str] = ()) -> int:
    """``run_lanes`` of ``flair notebooks run --profile profile --only <lane> *extra``."""
    return run_lanes(lambda lane: [sys.executable, "-m", "flair_lib", "notebooks", "run", "--profile", profile,
                                   "--only", *lane, *extra], names, jobs)
