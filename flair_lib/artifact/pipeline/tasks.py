"""A study's trainings, declared once: each ``Task`` is the artefact it makes and the call that makes it.

A study's ``tasks(P, ...)`` lists them; the same list gives ``flair cache keys`` its rows (``artefacts``:
kind, name, key or what it waits for) and ``prepare`` its work (``run``: the tasks not done, side by side,
each after those it names in ``after``). So a training is named, keyed and scheduled in one place.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from flair_lib.artifact.pipeline import parallel


@dataclass(frozen=True)
class Artefact:
    """One cache artefact a study makes at a profile (its module's ``artefacts(profile)`` lists them for
    ``flair cache keys``): its kind, a name for people, and its key, or, while its inputs are still to be
    made, None and what it waits for. ``cost``: the work of making it (``costs.Task``: AIRL iterations and
    mixture candidates by domain; an upper bound where the work depends on what is not made yet), which
    ``flair graph`` prices for what is left; empty where not modelled."""

    kind: str
    name: str
    key: str | None = None
    waits: str = ""
    cost: Counter = field(default_factory=Counter, compare=False, hash=False)


@dataclass(frozen=True)
class Task:
    """One training of a study: the ``artefact`` it makes, and ``fn(**kwargs)``, the call that makes it in a
    task worker (an importable function, picklable arguments; None while the artefact waits for inputs no task
    of the study makes, its ``waits``). ``done``: the artefact is cached, so the task is listed and not run.
    ``after``: the names of the tasks it waits for (a task's name is its artefact's)."""

    artefact: Artefact
    fn: Callable[..., None] | None = None
    kwargs: dict = field(default_factory=dict)
    done: bool = False
    after: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return self.artefact.name


def call(fn: Callable[..., None], kwargs: dict) -> None:
    """``fn(**kwargs)``: one runner call for tasks of several functions."""
    fn(**kwargs)


def artefacts(tasks: Iterable[Task]) -> list[Artefact]:
    """What ``tasks`` make, for ``flair cache keys``."""
    return [t.artefact for t in tasks]


def run(tasks: Iterable[Task], desc: str, side_by_side: bool) -> None:
    """Every task not done, side by side (``side_by_side``, a profile's choice) or in this process, each after
    the tasks it waits for; a name given twice is an error (two trainings would share its progress line)."""
    tasks = list(tasks)
    if len(names := [t.name for t in tasks]) != len(set(names)):
        raise ValueError(f"tasks of {desc}: the name {next(n for n in names if names.count(n) > 1)!r} is given "
                         "twice; expected one name per task")
    if blocked := [t for t in tasks if not t.done and t.fn is None]:
        raise ValueError(f"{blocked[0].name}: waits for {blocked[0].artefact.waits}; make that first")
    todo = {t.name: {"fn": t.fn, "kwargs": t.kwargs} for t in tasks if not t.done}
    after = {t.name: list(t.after) for t in tasks if not t.done and t.after}
    parallel.runner(side_by_side)(call, todo, desc, after=after)
