"""flair graph: each study's declared reads and cost, and what its last run was made from, looked up in the cache."""

from __future__ import annotations

import json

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
    assert "table1_user_study  [results missing; cost not modelled]" in text
    json.dumps([row, none])  # --json
