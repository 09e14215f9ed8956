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


def test_resume_after_interruption_gives_the_same_record(tmp_path, monkeypatch):
    ds, order = _demos(), [0, 1, 2]
    full = flair.run("inverted_pendulum", ds, order, _cfg(), seed=1, progress=False)
    ck = tmp_path / "flair.pt"
    real, calls = flair.Flair.observe, {"n": 0}

    def dies_on_third(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(flair.Flair, "observe", dies_on_third)
    with pytest.raises(KeyboardInterrupt):
        flair.run("inverted_pendulum", ds, order, _cfg(), seed=1, checkpoint=ck, progress=False)
    monkeypatch.setattr(flair.Flair, "observe", real)
    resumed = flair.run("inverted_pendulum", ds, order, _cfg(), seed=1, checkpoint=ck, progress=False)
    strip = lambda recs: [{k: v for k, v in r.items() if k != "wall_s"} for r in recs]  # noqa: E731
    assert strip(resumed.records) == strip(full.records)
    with pytest.raises(CheckpointMismatch, match=r"another FLAIR lifelong run \(\w+\): field 'meta.order'"):
        flair.run("inverted_pendulum", ds, [2, 1, 0], _cfg(), seed=1, checkpoint=ck, progress=False)


def test_an_arrival_interrupted_in_its_msrd_resumes_after_its_last_chunk(tmp_path, monkeypatch):
    """MSRD inside one arrival checkpoints every ``MSRD_CHECKPOINT_EVERY`` iterations: a run killed in the
    third arrival's second chunk resumes there and ends with the uninterrupted run's record and nets."""
    from flair_lib.flair import lifelong

    monkeypatch.setattr(lifelong, "MSRD_CHECKPOINT_EVERY", 2)
    ds, order = _demos(), [0, 1, 2]
    cfg = replace(_cfg(start_msrd=1), msrd=MSRDConfig(iterations=4, episodes_per_iteration=1))
    full = flair.run("inverted_pendulum", ds, order, cfg, seed=1, progress=False)
    ck, calls, real, died = tmp_path / "flair.pt", [], MSRD.iteration, []

    def dies(self, i, tag=0):
        calls.append((tag, i))
        if tag == 2 and i == 3 and not died:
            died.append(True)
            raise KeyboardInterrupt
        return real(self, i, tag)

    monkeypatch.setattr(MSRD, "iteration", dies)
    with pytest.raises(KeyboardInterrupt):
        flair.run("inverted_pendulum", ds, order, cfg, seed=1, checkpoint=ck, progress=False)
    calls.clear()
    resumed = flair.run("inverted_pendulum", ds, order, cfg, seed=1, checkpoint=ck, progress=False)
    assert calls == [(2, 2), (2, 3)]  # only the iterations after the arrival's last chunk
    strip = lambda recs: [{k: v for k, v in r.items() if k != "wall_s"} for r in recs]  # noqa: E731
    assert strip(resumed.records) == strip(full.records) and resumed.records[2]["wall_s"] > 0
    for a, b in zip(resumed.msrd.strategy, full.msrd.strategy, strict=True):
        for x, y in zip(a.parameters(), b.parameters(), strict=True):
            torch.testing.assert_close(x, y, rtol=0, atol=0)
    assert flair.run("inverted_pendulum", ds, order, cfg, seed=1, checkpoint=ck, progress=False).records[2][
        "wall_s"] == resumed.records[2]["wall_s"]  # finished: loads, trains nothing


def _msrd(pols, demos, weights, pure, cfg):
    m = MSRD("inverted_pendulum", 4, 1, cfg, 0)
    for p in pols:
        m.add_strategy(p)
    m.set_demonstrations(demos, weights, pure)
    return m


def test_msrd_bcd_step_and_weights_shape_are_checked():
    ds = _demos(2)
    pols = [GaussianMLPPolicy(4, 1, init_log_std=-2, generator=torch.Generator().manual_seed(k)) for k in range(2)]
    demos = [ds.transitions(i) for i in range(2)]
    with pytest.raises(ValueError, match="weights"):
        _msrd(pols, demos, np.eye(3), [0, 1], MSRDConfig())
    with pytest.raises(ValueError, match="l2"):
        MSRDConfig(l2="max")
    m = _msrd(pols, demos, np.eye(2), [0, 1], MSRDConfig(iterations=1, episodes_per_iteration=1, fusion_size=4))
    before = [p.clone() for p in m.task.parameters()]
    stats = m.iteration(0)
    assert set(stats) == {"return", "disc_acc", "bcd_loss"}
    assert any((a != b).any() for a, b in zip(before, m.task.parameters(), strict=True))  # distilled once
    assert m.strategy_rewards(demos[0][0]).shape == (2, *demos[0][0].shape[:2])
    assert m.fusion[0].size > 0  # the iteration's rollouts join the strategy's fusion buffer


def test_msrd_l2_is_summed_over_the_batch_as_the_authors_code():
    """The authors' dmsrd.py: ``l2 * reduce_sum(square(r))`` over the 32 + 32 samples, 64x a mean."""
    ds = _demos(2)
    pols = [GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(k)) for k in range(2)]
    demos = [ds.transitions(i) for i in range(2)]
    r = torch.full((64,), 2.0)
    m = _msrd(pols, demos, np.eye(2), [0, 1], MSRDConfig())
    assert float(m._l2(r)) == pytest.approx(64 * 4.0)
    assert float(_msrd(pols, demos, np.eye(2), [0, 1], MSRDConfig(l2="mean"))._l2(r)) == pytest.approx(4.0)


def test_a_new_strategy_carries_its_airl_into_msrd():
    """r_S is the AIRL's reward net (trained with MSRD's L2), with its shaping net, value baseline and
    fusion buffer: MSRD starts from what AIRL learnt, not from initialisation."""
    smoke = experiments.config_from_profile("inverted_pendulum", "smoke")
    assert smoke.airl.reward_l2 == smoke.msrd.strategy_l2 > 0
    ds = _demos(2)
    learner = flair.run("inverted_pendulum", ds, [0, 1], _cfg(start_msrd=9), seed=1, progress=False)  # no MSRD yet
    states, actions = ds.transitions(0)
    model, _, built = airl_train.train_airl("inverted_pendulum", states, actions, learner.cfg.airl, 1, progress=False)
    assert not built  # the learner's own strategy, from the cache
    m = learner.msrd
    for name, got, want in (("r_S", m.strategy[0], model.disc.reward), ("h", m.shaping[0], model.disc.shaping),
                            ("V", m.trpo[0].value, model.trpo.value)):
        for a, b in zip(got.state_dict().values(), want.state_dict().values(), strict=True):
            assert torch.equal(a, b), name
    assert m.fusion[0].size == model.fusion.size > 0
    np.testing.assert_array_equal(m.fusion[0].s[: m.fusion[0].size], model.fusion.s[: model.fusion.size])


def test_airl_reward_l2_is_off_by_default_and_changes_the_reward_when_on():
    assert AIRLConfig().reward_l2 == 0.0
    ds = _demos(1)
    states, actions = ds.transitions(0)
    cfg = AIRLConfig(iterations=1, episodes_per_iteration=1, fusion_size=4)
    plain, _, _ = airl_train.train_airl("inverted_pendulum", states, actions, cfg, 2, progress=False)
    reg, _, _ = airl_train.train_airl("inverted_pendulum", states, actions, replace(cfg, reward_l2=0.01), 2,
                                      progress=False)
    a, b = plain.disc.reward.state_dict(), reg.disc.reward.state_dict()
    assert any(not torch.equal(a[k], b[k]) for k in a)


def test_equation_3_labels_and_cosine_distance():
    r = np.array([[0.0, -np.log(2)], [-np.log(4), 0.0]])  # strategy i's mean reward on demonstration j
    c = predicted_weights(r)  # (demonstrations, strategies)
    np.testing.assert_allclose(c, [[1.0, 0.25], [0.5, 1.0]])
    np.testing.assert_allclose(cosine_distance(np.array([[1.0, 0.0]]), np.array([[2.0, 0.0]])), [0.0], atol=1e-12)
    np.testing.assert_allclose(cosine_distance(np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])), [1.0])


def test_equation_3_is_per_strategy_not_per_demonstration():
    """C_i is strategy i's vector over the demonstrations (the supplementary; the authors' ablation
    script): a strategy whose reward ranks the demonstrations as its weights do scores 0, whatever
    the rows look like."""
    w = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])  # (demonstrations, strategies)
    c = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]]) * np.array([[1.0, 2.0]])  # columns scaled: same direction
    np.testing.assert_allclose(strategy_cosine_distances(w, c), [0.0, 0.0], atol=1e-12)
    assert cosine_distance(w, c)[1] > 0.05  # the per-demonstration rows would call strategy 1's scale an error
    with pytest.raises(ValueError, match="shape"):
        strategy_cosine_distances(w, c[:2])


_CHILD = """
import sys
from flair_lib import flair
from tests.test_flair import _cfg, _demos
flair.run("inverted_pendulum", _demos(), [0, 1, 2], _cfg(), seed=1, checkpoint=sys.argv[1], progress=False)
"""


def test_sigkilled_lifelong_run_resumes_and_matches(tmp_path, monkeypatch):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from flair_lib.base.cache import load_checkpoint

    ck = tmp_path / "flair.pt"
    root = Path(__file__).resolve().parents[1]
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(ck)], cwd=root, env=dict(os.environ))
    deadline = time.time() + 120
    while not Path(f"{ck}.sha256").exists() and time.time() < deadline and child.poll() is None:
        time.sleep(0.02)
    child.send_signal(signal.SIGKILL)
    child.wait()
    done = len(load_checkpoint(ck)["learner"]["records"])
    assert 0 < done < 3, "the child was killed mid-run"
    resumed = flair.run("inverted_pendulum", _demos(), [0, 1, 2], _cfg(), seed=1, checkpoint=ck, progress=False)
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "straight"))
    straight = flair.run("inverted_pendulum", _demos(), [0, 1, 2], _cfg(), seed=1, progress=False)
    strip = lambda recs: [{k: v for k, v in r.items() if k != "wall_s"} for r in recs]  # noqa: E731
    assert strip(resumed.records) == strip(straight.records)


def test_reference_demonstrations_without_last_state_drop_the_last_step():
    ds = experiments.load_demos("lunar_lander", "reference", "smoke")
    states, actions = ds.transitions(0)
    assert states.shape[1] == actions.shape[1] + 1 == ds.horizon
    with pytest.raises(ValueError, match="lunar_lander only"):
        experiments.load_demos("bipedal_walker", "reference", "smoke")
    assert experiments.run_tag("lunar_lander", bcd=False, demos="reference") == "lunar_lander_reference_no_bcd"


def test_the_profiles_discriminator_step_reaches_airl_in_both_uses():
    from flair_lib.artifact.profiles import get_profile

    for profile in ("smoke", "quick", "paper"):
        lr = get_profile(profile).learning.disc_lr
        assert lr["bipedal_walker"] != lr["inverted_pendulum"]  # the per-domain setting is not a no-op
        for domain, value in lr.items():
            assert get_profile(profile).learning.airl_config(domain).disc_lr == value
            assert experiments.config_from_profile(domain, profile).airl.disc_lr == value
