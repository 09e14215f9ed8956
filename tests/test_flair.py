"""MSRD + BCD and the lifelong loop, on tiny budgets."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from flair_lib import flair
from flair_lib.artifact import experiments
from flair_lib.base.resume import CheckpointMismatch
from flair_lib.data import DemoSet
from flair_lib.flair.metrics import cosine_distance, predicted_weights, strategy_cosine_distances
from flair_lib.flair.mixture import SearchConfig
from flair_lib.irl import train as airl_train
from flair_lib.irl.airl import AIRLConfig
from flair_lib.irl.msrd import MSRD, MSRDConfig
from flair_lib.rl.policies import GaussianMLPPolicy, MixturePolicy
from flair_lib.sim.rollout import rollout


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))


def _demos(n=3, seed=0) -> DemoSet:
    pols = [GaussianMLPPolicy(4, 1, init_log_std=-2, generator=torch.Generator().manual_seed(seed + k))
            for k in range(n)]
    tr = rollout("inverted_pendulum", MixturePolicy.for_candidates(pols, np.eye(n)), n, seed)
    return DemoSet(name="t", domain="inverted_pendulum", observations=tr.observations,
                   next_observations=tr.next_observations, actions=tr.actions, demo_index=np.arange(n),
                   provenance={"source": "tests"})


def _cfg(start_msrd=2, epsilon=-1e9):
    return flair.FlairConfig(airl=AIRLConfig(iterations=1, episodes_per_iteration=1, fusion_size=4),
                             msrd=MSRDConfig(iterations=1, episodes_per_iteration=1),
                             search=SearchConfig(batch=2, cap=4, epsilon=epsilon), start_msrd=start_msrd)


def test_loop_records_every_decision_and_keeps_weights_consistent():
    ds = _demos()
    learner = flair.run("inverted_pendulum", ds, [2, 0, 1], _cfg(), seed=1, progress=False)
    assert [r["demo"] for r in learner.records] == [2, 0, 1]
    assert learner.records[0]["decision"] == "new strategy" and learner.records[0]["reason"] == "first demonstration"
    k = len(learner.strategies)
    assert all(len(w) == k for w in learner.weights) and len(learner.weights) == 3
    assert all(np.isclose(w.sum(), 1) for w in learner.weights)
    for r in learner.records[1:]:
        assert r["decision"] in ("mixture", "new strategy") and len(r["kl"]) == len(r["candidates"]) > 0
        assert r["mixture_episodes"] > 0 and r["wall_s"] > 0
    for j, p in enumerate(learner.pure):  # a strategy's pure demonstration is one-hot on it
        np.testing.assert_array_equal(learner.weights[p], np.eye(k)[j])


def test_large_epsilon_accepts_mixtures_without_new_strategies():
    learner = flair.run("inverted_pendulum", _demos(), [0, 1, 2], _cfg(start_msrd=9, epsilon=1e9), seed=1,
                        progress=False)
    assert len(learner.strategies) == 1
    assert [r["decision"] for r in learner.records[1:]] == ["mixture", "mixture"]


def test_the_progress_line_names_the_arrival_just_finished(monkeypatch):
    from flair_lib.base import progress

    shown = []

    class Recording(progress.tqdm):
        def update(self, n=1):
            out = super().update(n)
            if self.desc.startswith("FLAIR"):  # the loop's own bar, not an arrival's search or MSRD
                shown.append(self.postfix)
            return out

    monkeypatch.setattr(progress, "tqdm", Recording)
    learner = flair.run("inverted_pendulum", _demos(), [0, 1, 2], _cfg(start_msrd=9, epsilon=1e9), seed=1)
    assert shown == [f"K={r['strategies_after']}, last={r['decision']}" for r in learner.records]
    assert shown[0] == "K=1, last=new strategy" and shown[1] == "K=1, last=mixture"


@pytest.mark.parametrize("progress_on", [True, False])
def test_an_arrivals_msrd_shows_a_bar_only_when_the_run_does(monkeypatch, progress_on):
    from flair_lib.base import progress

    bars = []

    class Recording(progress.tqdm):
        def close(self):
            if not self.disable and self.desc.startswith("MSRD"):
                bars.append((self.desc, self.n, self.total))
            return super().close()

    monkeypatch.setattr(progress, "tqdm", Recording)
    learner = flair.run("inverted_pendulum", _demos(), [2, 0, 1], _cfg(start_msrd=1), seed=1, progress=progress_on)
    expected = [(f"MSRD after demo {r['demo']} (K={r['strategies_after']})", 1, 1) for r in learner.records]
    assert bars == (expected if progress_on else [])  # MSRD from the first strategy on, one iteration each
