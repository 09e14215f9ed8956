"""CPU time of a run, its task workers included.

The operating system counts a process's ended children for it, but forkserver and Ray workers are not
its children: what a task took there is returned by the worker and added here. A persistent spawned
pool (the Box2D engine's) is counted only once it ends.
"""

from __future__ import annotations

import resource
from collections.abc import Callable

_TASK_CPU_S = [0.0]  # CPU seconds of tasks run in processes that are not this one's children


def cpu_seconds() -> float:
    """CPU seconds of this process, of its children that have ended, and of the tasks this process
    ran on forkserver or Ray workers (not its children, so the operating system does not count them)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime + _TASK_CPU_S[0]


def add_task_cpu(seconds: float) -> None:
    """Count ``seconds`` of a task that ran in another process tree (``cpu_seconds``)."""
    _TASK_CPU_S[0] += float(seconds)


def timed(fn: Callable[..., None], kwargs: dict) -> float:
    """Run ``fn(**kwargs)``; the CPU seconds it took in this process and its ended children."""
    t0 = cpu_seconds()
    fn(**kwargs)
    return cpu_seconds() - t0
