"""A study's trainings declared once (``pipeline.tasks``): listed as artefacts, and run when not done, each after
those it waits for."""

from __future__ import annotations

import pytest

from flair_lib.artifact.pipeline import parallel
from flair_lib.artifact.pipeline.tasks import Artefact, Task, artefacts, run


def _record(calls: list, name: str) -> None:
    calls.append(name)


def test_tasks_are_listed_whole_and_only_those_not_done_run_in_their_order(monkeypatch):
    monkeypatch.setenv(parallel.VARIABLE, "1")
    calls: list[str] = []
    tasks = [Task(Artefact("airl", "b", "kb"), _record, {"calls": calls, "name": "b"}, after=("a",)),
             Task(Artefact("airl", "a", "ka"), _record, {"calls": calls, "name": "a"}),
             Task(Artefact("airl", "c", "kc"), _record, {"calls": calls, "name": "c"}, done=True),
             Task(Artefact("baseline", "d", waits="c"), _record, {"calls": calls, "name": "d"}, after=("c",))]
    assert [(a.kind, a.name, a.key) for a in artefacts(tasks)] == [
        ("airl", "b", "kb"), ("airl", "a", "ka"), ("airl", "c", "kc"), ("baseline", "d", None)]
    run(tasks, "test", side_by_side=False)
    assert calls == ["a", "b", "d"]  # b waits for a; c is done, so d need not wait


def test_a_task_waiting_for_inputs_no_task_makes_and_a_name_given_twice_are_refused():
    waiting = Task(Artefact("table2_search", "Table 2's searches (IP)", waits="the IP skills (make data)"))
    with pytest.raises(ValueError, match=r"Table 2's searches \(IP\): waits for the IP skills \(make data\)"):
        run([waiting], "test", side_by_side=False)
    twice = [Task(Artefact("airl", "a", "k1"), _record, {"calls": [], "name": "a"})] * 2
    with pytest.raises(ValueError, match="the name 'a' is given twice"):
        run(twice, "test", side_by_side=False)
