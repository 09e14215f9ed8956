"""The order of a set of tasks: each task may wait for others (``After``), and otherwise goes in the order
given. Both runners (``parallel``, ``ray_runner``) start a task when ``ready`` says so."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

After = Mapping[str, Iterable[str]]  # task name -> the names of the tasks it waits for


def waits(tasks: Mapping[str, dict], after: After | None) -> dict[str, set[str]]:
    """Each task's unfinished prerequisites: ``after`` restricted to ``tasks`` (a name that is not a task is
    done already, a cached run for example). Raises on a waiting name that is not a task, or on a cycle."""
    after = after or {}
    if unknown := sorted(set(after) - set(tasks)):
        raise ValueError(f"after: {unknown[0]!r} is not one of the tasks; expected names of {sorted(tasks)}")
    deps = {name: {d for d in after.get(name, ()) if d in tasks} for name in tasks}
    done: set[str] = set()
    while len(done) < len(deps):  # Kahn's order, only to find a cycle before anything runs
        now = {n for n, d in deps.items() if n not in done and d <= done}
        if not now:
            raise ValueError(f"after: the tasks {sorted(set(deps) - done)} wait for each other; expected no cycle")
        done |= now
    return deps


def ready(deps: Mapping[str, set[str]], done: set[str], started: set[str]) -> list[str]:
    """The tasks not started whose prerequisites are all done, in the order the tasks were given."""
    return [n for n, d in deps.items() if n not in started and d <= done]
