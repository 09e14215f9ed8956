"""Table 6's trainings: declared as tasks once, and the known-weights check's arms cached and resumable."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import make_demoset

from flair_lib.artifact.pipeline import parallel
from flair_lib.artifact.profiles import get_profile
from flair_lib.artifact.studies import table6_bcd_ablation as study
from flair_lib.base.cache import tensors_sha256
from flair_lib.irl.msrd import MSRD, MSRDConfig
from flair_lib.rl.policies import GaussianMLPPolicy

DOMAIN = "inverted_pendulum"
TINY = MSRDConfig(iterations=4, episodes_per_iteration=1, fusion_size=20, fusion_steps=10)


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))


def _inputs():
    """Two strategies, their pure demonstrations and one mixture of them (weights known)."""
    ds = make_demoset(n_demos=3, per_demo=1, domain=DOMAIN)
    pols = [GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(k)) for k in range(2)]
    return pols, [ds.transitions([i]) for i in range(3)], np.array([[1.0, 0.0], [0.0, 1.0], [0.3, 0.7]])


def test_known_weights_arm_resumes_from_its_checkpoint_with_the_same_numbers(tmp_path, monkeypatch):
    monkeypatch.setattr(study, "CHECK_EVERY", 2)
    pols, demos, w = _inputs()
    whole = study.known_weights_arm(DOMAIN, TINY, pols, demos, w, 4, seed=3)
    ck, calls, iteration = tmp_path / "arm.pt", [], MSRD.iteration

    def stopping(self, i, tag=0):
        calls.append(i)
        if i == 3 and len(calls) == 4:  # the first attempt dies in its second stretch
            raise KeyboardInterrupt
        return iteration(self, i, tag)

    monkeypatch.setattr(MSRD, "iteration", stopping)
    with pytest.raises(KeyboardInterrupt):
        study.known_weights_arm(DOMAIN, TINY, pols, demos, w, 4, seed=3, checkpoint=ck)
    resumed = study.known_weights_arm(DOMAIN, TINY, pols, demos, w, 4, seed=3, checkpoint=ck)
    assert calls == [0, 1, 2, 3, 2, 3]  # the resume ran only the iterations after the checkpoint
    for name in ("r_S", "r_T + r_S"):
        np.testing.assert_array_equal(resumed[name], whole[name])
    fresh = _inputs()[0]
    same = [tensors_sha256(a.state_dict()) == tensors_sha256(b.state_dict()) for a, b in zip(pols, fresh, strict=True)]
    assert all(same)  # the callers' policies are untouched


def test_table6_declares_its_trainings_once(monkeypatch):
    """Both arms of every run and both trained arms of the check are tasks before they are made, none
    after; the check's arms then load from the cache."""
    P, declared, run_serially, finished = get_profile("smoke"), [], parallel.run_serially, set()
    monkeypatch.setattr(study, "check_inputs", lambda P, domain: _inputs())

    def serially(fn, tasks, desc="tasks", after=None):
        declared.append(sorted(tasks))
        run_serially(fn, tasks, desc, after)

    monkeypatch.setattr(parallel, "run_tasks", serially)
    monkeypatch.setattr(parallel, "run_serially", serially)
    monkeypatch.setattr(study.experiments, "lifelong_finished", lambda P, spec: spec in finished)
    monkeypatch.setattr(study.experiments, "lifelong_checkpoint", lambda P, spec: (spec.tag, None))
    monkeypatch.setattr(study.experiments, "lifelong", lambda P, spec, progress: finished.add(spec))
    study.prepare(P, ["ip"])
    study.prepare(P, ["ip"])
    check = "Table 6's known-weights check (IP)"
    assert declared == [[f"{check}, with_bcd", f"{check}, without_bcd", "Table 6: ip, with_bcd",
                         "Table 6: ip, without_bcd"], []]
    built = []
    zeros = {"r_S": np.zeros(2), "r_T + r_S": np.zeros(2), "wall_s": 0.0}
    monkeypatch.setattr(study, "known_weights_arm", lambda *a, **k: built.append(a) or zeros)
    table, info = study.known_weights_check(P)
    assert len(built) == 1  # only the untrained arm is computed; the trained ones load
    assert list(table.index) == ["untrained", "without_bcd", "with_bcd"] and info["strategies"] == 2


def test_the_checks_keys_name_their_inputs_keys_without_loading_them(monkeypatch):
    """Table 6's known-weights arms and the fall probe's arms are keyed by the keys of the skills, their
    selection and the scalability set, and the mixtures used: listing them loads nothing."""
    from dataclasses import replace

    from flair_lib.artifact.studies import table6_bcd_fall as fall

    P = get_profile("smoke")
    for mod in (study, fall):
        monkeypatch.setattr(mod, "check_inputs", lambda P, domain: pytest.fail("a key must not load the inputs"))
    listed = [t.artefact for t in study.tasks(P) + fall.tasks(P) if t.artefact.kind != "lifelong"]
    assert all(a.key and not a.waits for a in listed)
    assert len({a.key for a in listed}) == len(listed) == len(study.ARMS) + len(fall.ARMS) + 1  # + untrained

    def keys(Q):
        return {study.known_weights_key(Q, DOMAIN, True), fall.arm_key(Q, "with_bcd", 3)}

    recorded = replace(P, demos=replace(P.demos, scalability_trajectories=P.demos.scalability_trajectories + 1))
    fewer = replace(P, lifelong=replace(P.lifelong, check_mixtures=P.lifelong.check_mixtures - 1))
    for other in (recorded, fewer, replace(P, seed=P.seed + 1)):
        assert keys(other).isdisjoint(keys(P))
