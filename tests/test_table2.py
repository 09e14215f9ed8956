"""Table 2's searches: declared as tasks once, cached, and the same whichever order they are built in."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from flair_lib.artifact.pipeline import parallel
from flair_lib.artifact.profiles import get_profile
from flair_lib.artifact.studies import table2_mixture_optimisers as study
from flair_lib.rl.policies import GaussianMLPPolicy


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))


def _inputs():
    """A pool of two untrained IP policies and two tests (one with true weights, one without)."""
    r = np.random.default_rng(0)
    pool = [GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(k)) for k in range(2)]
    return pool, [("mixture 1", r.normal(size=(60, 4)), np.array([0.3, 0.7])),
                  ("skill 2 (outside the pool)", r.normal(size=(60, 4)), None)]


@pytest.fixture
def tiny(monkeypatch):
    fixed = _inputs()
    monkeypatch.setattr(study, "inputs", lambda P: fixed)
    return get_profile("smoke"), fixed


def test_table2_declares_its_searches_once_and_then_loads_them(tiny, monkeypatch):
    P, (pool, tests) = tiny
    declared, run_serially = [], parallel.run_serially

    def serially(fn, tasks, desc="tasks", after=None):
        declared.append(sorted(tasks))
        run_serially(fn, tasks, desc, after)

    monkeypatch.setattr(parallel, "run_tasks", serially)
    monkeypatch.setattr(parallel, "run_serially", serially)
    study.prepare(P)
    expected = len(study.SEARCHED) * P.mixture_optimisers.seeds * len(tests)  # ours and the authors' variants
    named = {"Table 2: gpo seed 0, mixture 1", "Table 2: cmaes_authors seed 0, mixture 1"}
    assert len(declared[0]) == expected and named <= set(declared[0])
    searched, search = [], study.search
    monkeypatch.setattr(study, "search", lambda *a: searched.append(a) or search(*a))
    res = study.compute(P)
    assert declared[1:] == [[]] and searched == []  # nothing left to search: compute loaded every one
    assert len(res.tables["runs"]) == expected


def test_a_cached_search_is_the_search_and_order_does_not_matter(tiny):
    P, (pool, tests) = tiny
    order = [("cmaes", 1), ("random", 0), ("gpo", 1), ("pso", 0), ("pso_authors", 1), ("cmaes_authors", 0)]
    first = {(n, d): study._search(P, n, 0, d) for n, d in order}
    again = {(n, d): study._search(P, n, 0, d) for n, d in reversed(order)}
    for k, out in first.items():
        np.testing.assert_array_equal(again[k].weights, out.weights)
        np.testing.assert_array_equal(again[k].kl, out.kl)
        assert (again[k].episodes, again[k].stopped_early, again[k].reported) == (out.episodes, out.stopped_early,
                                                                                   out.reported)
    assert len({study.search_key(P, n, 0, d) for n, d in order}) == len(order)


def test_a_search_is_keyed_by_its_inputs_keys_without_loading_them(monkeypatch):
    P = get_profile("smoke")
    monkeypatch.setattr(study, "inputs", lambda P: pytest.fail("a key must not load the pool or the tests"))
    keys = [t.artefact.key for t in study.tasks(P)]
    assert len(set(keys)) == len(keys) == len(study.SEARCHED) * len(study.search_tests(P))
    assert [label for label, _, _ in study.search_tests(P)] == ["mixture 1", "skill 2 (outside the pool)"]
    # other skills (their training), another recording of the tests' set, another seed: other keys
    more = replace(P, demos=replace(P.demos, skill_iterations={k: v + 1 for k, v in P.demos.skill_iterations.items()}))
    recorded = replace(P, demos=replace(P.demos, scalability_trajectories=P.demos.scalability_trajectories + 1))
    for other in (more, replace(P, seed=P.seed + 1)):
        assert {study.search_key(other, "random", 0, d) for d in (0, 1)}.isdisjoint(keys)
    # the scalability set holds the mixture tests only: recording it again re-keys those alone
    assert study.search_key(recorded, "random", 0, 0) != study.search_key(P, "random", 0, 0)
    assert study.search_key(recorded, "random", 0, 1) == study.search_key(P, "random", 0, 1)
