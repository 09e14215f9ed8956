"""flair graph: each study's declared reads and cost, and what its last run was made from, looked up in the cache."""

from __future__ import annotations

import json

import pytest

from flair_lib.artifact.catalogue.studies import listed_artefacts
from flair_lib.artifact.profiles import get_profile
from flair_lib.artifact.publish import graph
from flair_lib.artifact.results import Run
from flair_lib.base import provenance
from flair_lib.base.cache import Entry


def test_a_study_shows_what_it_reads_costs_and_how_much_of_what_it_was_made_from_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_RESULTS", str(tmp_path / "results"))
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(provenance, "_USED", [])
    throughput = Run("rollout_throughput", get_profile("smoke"))
    for d in ("inverted_pendulum", "lunar_lander", "bipedal_walker"):
        throughput.log(f"units.{d}.airl_iteration_s", 1.0)
        throughput.log(f"units.{d}.candidate_s", 0.01)
    throughput.save()
    provenance.note_use("table2_search", "aaa")
    provenance.note_use("table2_search", "bbb")
    run = Run("table2_mixture_optimisers", get_profile("smoke"))
    run.log("x", 1.0)
    run.save()
    Entry("table2_search", "aaa").save({}, {"note": "made"})
    (row,) = graph.nodes("smoke", ["table2_mixture_optimisers"])
    assert row["reads"] == "learning, demos, mixture_optimisers, lifelong" and row["results"] == "current"
    assert row["artefacts"] == {"table2_search": 2} and (row["cached"], row["missing"]) == (1, 1)
    assert row["cpu_h"] > 0
    (none,) = graph.nodes("smoke", ["table1_user_study"])
    assert none["results"] == "missing" and none["cpu_h"] is None and none["artefacts"] == {}
    text = graph.render([row, none], "smoke")
    assert "table2_search ×2; 1 of 2 cached" in text
    # what is left of the study's listed trainings, priced: here every search to its cap, at 0.01 s a candidate
    T = get_profile("smoke").mixture_optimisers
    searches = len(listed_artefacts("table2_mixture_optimisers", get_profile("smoke")))
    assert row["left_cpu_h"] == pytest.approx(searches * T.cap * 0.01 / 3600) and searches == row["now"]["to make"]
    assert "leaving out GPO's Gaussian process" in text
    assert "; the rest about 0.0 CPU-h and what the estimate leaves out" in text
    done = graph.render([{**row, "now": {"made": searches}, "left_cpu_h": 0.0}], "smoke")
    assert f"its trainings now: {searches} made\n" in done + "\n" and "the rest" not in done  # nothing left to say
    assert "table1_user_study  [results missing; cost not modelled]" in text
    json.dumps([row, none])  # --json
    from flair_lib.artifact.studies import Study

    monkeypatch.setattr(graph, "declared", lambda nb: Study(reads=()))  # a study that reads no section
    assert graph.nodes("smoke", ["table1_user_study"])[0]["reads"] == "none"


def test_a_study_shows_how_many_of_its_trainings_are_made_under_way_to_make_or_waiting(tmp_path, monkeypatch):
    from flair_lib.artifact.experiments import checkpoint_path
    from flair_lib.artifact.studies import Artefact
    from flair_lib.base.cache import save_checkpoint
    from flair_lib.base.resume import META

    monkeypatch.setenv("FLAIR_RESULTS", str(tmp_path / "results"))
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))
    Entry("airl", "made").save({}, {"note": "made"})
    Entry("airl", "going").checkpoint_dir.mkdir(parents=True)
    save_checkpoint(checkpoint_path("run2of3"), {"learner": {"records": [{}, {}]}, META: {"order": [0, 1, 2]}})
    save_checkpoint(checkpoint_path("run3of3"), {"learner": {"records": [{}] * 3}, META: {"order": [0, 1, 2]}})
    listed = [Artefact("airl", "a", "made"), Artefact("airl", "b", "going"), Artefact("airl", "c", "absent"),
              Artefact("baseline", "d", waits="a run"), Artefact("lifelong", "e", "run2of3"),
              Artefact("lifelong", "f", "run3of3"), Artefact("lifelong", "g", "none")]
    assert [graph.state(a) for a in listed] == ["made", "under way", "to make", "waiting", "under way", "made",
                                                "to make"]
    monkeypatch.setattr(graph, "listed_artefacts", lambda nb, P: listed if nb == "figure9_threshold_roc" else None)
    with_list, without = graph.nodes("smoke", ["figure9_threshold_roc", "table1_user_study"])
    assert with_list["now"] == {"made": 2, "under way": 2, "to make": 2, "waiting": 1} and without["now"] is None
    text = graph.render([with_list, without], "smoke")
    assert "  its trainings now: 2 made, 2 under way, 2 to make, 1 waiting" in text and text.count("trainings now") == 1
