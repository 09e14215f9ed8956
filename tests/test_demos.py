"""DIAYN skills and the demonstration sets made from them (tiny budgets)."""

import shutil

import numpy as np
import pytest
import torch

from flair_lib.artifact.pipeline import registry
from flair_lib.artifact.profiles import get_profile
from flair_lib.base.resume import CheckpointMismatch
from flair_lib.demos import diayn
from flair_lib.demos.diayn import SkillConfig, SkillTrainer
from flair_lib.rl.policies import GaussianMLPPolicy


def _trainer(skills=2, seed=0):
    return SkillTrainer("inverted_pendulum", SkillConfig(iterations=2, skills=skills, episodes_per_skill=1,
                                                         warm_start=False, value_warmup=1, snapshot_every=1,
                                                         horizon=50), seed)


def test_diversity_reward_is_log_q_minus_log_p():
    t = _trainer(skills=3)
    s = np.random.default_rng(0).normal(size=(3, 5, 4)).astype(np.float32)
    z = np.array([0, 1, 2])
    r = t.diversity_reward(s, z)
    assert r.shape == (3, 5)
    import torch
    logq = torch.log_softmax(t.disc(torch.as_tensor(s.reshape(-1, 4))), -1).detach().numpy().reshape(3, 5, 3)
    np.testing.assert_allclose(r, logq[np.arange(3)[:, None], np.arange(5)[None], z[:, None]] + np.log(3), rtol=1e-5)


def test_skill_training_is_deterministic_and_snapshots():
    a, b = _trainer(), _trainer()
    ha = [a.iteration(i) for i in range(2)]
    hb = [b.iteration(i) for i in range(2)]
    assert ha == hb
    assert len(a.snapshots) == 2 * 2  # every iteration (snapshot_every=1) x 2 skills
    for pa, pb in zip(a.policies, b.policies, strict=True):
        for x, y in zip(pa.parameters(), pb.parameters(), strict=True):
            assert (x == y).all()


def test_warm_start_needs_the_expert():
    with pytest.raises(ValueError, match="warm_start"):
        SkillTrainer("inverted_pendulum", SkillConfig(iterations=1, skills=2), 0, init=None)


def test_scalability_weights_one_hot_then_simplex():
    w = diayn.scalability_weights(5, 95, seed=3)
    assert w.shape == (100, 5)
    np.testing.assert_array_equal(w[:5], np.eye(5))
    assert (w >= 0).all() and np.allclose(w.sum(1), 1)
    np.testing.assert_array_equal(w, diayn.scalability_weights(5, 95, seed=3))


def test_recorded_sets_have_the_contracted_shapes():
    t = _trainer()
    t.iteration(0)
    sk = diayn.Skills("inverted_pendulum", t.policies, t.policies, [], "test")
    ds = diayn.record_demonstrations(sk, trajectories=2, seed=0, name="d", horizon=50)
    assert ds.n_demonstrations == 2 and ds.observations.shape == (4, 50, 4)
    assert np.allclose(ds.returns, ds.rewards.sum(1))
    sc = diayn.record_scalability_set(sk, base=2, mixtures=3, trajectories=1, seed=0, name="s", horizon=50)
    assert sc.n_demonstrations == 5 and np.asarray(sc.mixture_weights).shape == (5, 2)
    te = diayn.record_test_set(sk, trajectories_per_policy=1, seed=0, name="t", horizon=50)
    assert te.n_demonstrations == 2 and te.returns.shape == (2,)
    assert te.strategy_labels == ["skill 0, iteration 1", "skill 1, iteration 1"]


def test_failing_trajectories_are_re_rolled_from_their_own_skill():
    t = _trainer()
    with torch.no_grad():  # two skills whose actions tell them apart
        t.policies[0].mean_net[4].bias.fill_(-0.6)
        t.policies[1].mean_net[4].bias.fill_(0.6)
    sk = diayn.Skills("inverted_pendulum", t.policies, t.policies, [], "test")
    plain = diayn.record_demonstrations(sk, trajectories=4, seed=0, name="d", horizon=50)
    bar = float(np.median(plain.returns))
    ds = diayn.record_demonstrations(sk, trajectories=4, seed=0, name="d", horizon=50,
                                     succeeded=lambda r: r.sum(axis=1) >= bar, retry_rounds=30)
    kept = plain.returns >= bar
    # passing trajectories stay where they were; failing ones are replaced by passing ones
    np.testing.assert_array_equal(ds.observations[kept], plain.observations[kept])
    replaced = ds.provenance["replaced_failures"]
    assert replaced > 0 and replaced + ds.provenance["failing_after_retries"] == int((~kept).sum())
    assert (ds.returns[~kept] >= bar).sum() == replaced
    np.testing.assert_array_equal(ds.demo_index, plain.demo_index)
    # each replacement comes from the failing trajectory's skill: its actions are that policy's
    obs, act = torch.as_tensor(ds.observations).float(), torch.as_tensor(ds.actions).float()
    with torch.no_grad():
        lp = torch.stack([p.log_prob(obs, act).sum(-1) for p in sk.policies])  # (skills, N)
    swapped = np.flatnonzero(~kept & (ds.returns >= bar))
    assert (lp[:, swapped].argmax(0).numpy() == ds.demo_index[swapped]).all()
    # without a failure the arrays are the plain recording's
    same = diayn.record_demonstrations(sk, trajectories=4, seed=0, name="d", horizon=50,
                                       succeeded=lambda r: np.ones(len(r), bool), retry_rounds=30)
    np.testing.assert_array_equal(same.observations, plain.observations)


def test_a_trajectory_holding_the_fall_reward_fails_whatever_its_return():
    """Bipedal Walker's recording rule: a walker that fell late can still score above the return
    threshold, and fails by its -100 step; domains without a fall judge the return alone."""
    from flair_lib.artifact import demo_sets
    from flair_lib.artifact.profiles import get_profile

    P = get_profile("smoke")
    rewards = np.full((4, 10), 100.0)  # returns against a random -100,000 and an expert 1,000
    rewards[1, 9] = -100.0  # fell at the last step: normalised 0.998
    rewards[2] = -100.0  # fell throughout: 0.980
    rewards[3] = -1000.0  # never the fall reward, too low a return: 0.891
    bw = demo_sets.recording_rule("bipedal_walker", P, rnd=-1e5, exp_ret=1e3)  # threshold 0.99
    ll = demo_sets.recording_rule("lunar_lander", P, rnd=-1e5, exp_ret=1e3)  # 0.9, no fall reward
    assert bw(rewards).tolist() == [True, False, False, False]
    assert ll(rewards).tolist() == [True, True, True, False]
    assert P.demos.fall_reward["lunar_lander"] is None and P.demos.fall_reward["bipedal_walker"] == -100.0


def test_only_a_domain_with_a_fall_records_its_rule_in_its_set_key():
    from dataclasses import replace

    from flair_lib.artifact import demo_sets
    from flair_lib.artifact.profiles import get_profile

    P = get_profile("smoke")
    other = replace(P, demos=replace(P.demos, fall_reward={**P.demos.fall_reward, "bipedal_walker": -50.0}))
    assert demo_sets.set_key("bipedal_walker", "diayn", P) != demo_sets.set_key("bipedal_walker", "diayn", other)
    for domain in ("inverted_pendulum", "lunar_lander"):
        assert demo_sets.set_key(domain, "diayn", P) == demo_sets.set_key(domain, "diayn", other)


def test_the_test_set_starts_from_the_untrained_policy_of_a_run_from_scratch():
    """The test set needs failures (the quick IP set once ran from -1.7 to -1.6 between its 5th and
    95th percentiles): half its policies learn the task from scratch, the untrained one first."""
    from flair_lib.artifact import demo_sets
    from flair_lib.rl.experts import snapshot_iterations

    assert snapshot_iterations(250, 25)[0] == 0 and len(set(snapshot_iterations(250, 25))) <= 25
    assert snapshot_iterations(3, 25) == [0, 1, 2]
    for d in demo_sets.CONTROL_DOMAINS:
        assert demo_sets.scratch_config(d, get_profile("quick")).teacher is None  # learns from scratch, never imitates
    t = _trainer()
    t.iteration(0)
    sk = diayn.Skills("inverted_pendulum", t.policies, t.policies + t.policies, [], "test")
    untrained = GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(0))
    te = diayn.record_test_set(sk, 2, seed=0, name="t", scratch=[untrained, t.policies[0]], scratch_iterations=[0, 9],
                               horizon=50)
    assert te.strategy_labels[:2] == ["from scratch, iteration 0", "from scratch, iteration 9"]
    assert te.n_demonstrations == 4 and len(te.returns) == 8  # as many skill snapshots as scratch policies
    with pytest.raises(ValueError, match="scratch_iterations"):
        diayn.record_test_set(sk, 1, seed=0, name="t", scratch=[untrained], scratch_iterations=[], horizon=50)


def test_committed_quick_results_hold_test_sets_from_failure_to_success_and_landers_that_land():
    """The committed ``demonstrations`` results (quick): every test set at least 0.15 failed and 0.15
    solved; the Lunar Lander expert at rest in at least 80% of its episodes and at least 30 of 45
    pairs above epsilon in one direction (the old expert hovered: 8 of 10 demonstrations never
    touched the ground, and every pair lay below epsilon both ways)."""
    import json

    from flair_lib.base.paths import repo_root

    path = repo_root() / "results" / "quick" / "demonstrations.json"
    if not path.exists():
        pytest.fail(f"{path}: missing; run `flair run demonstrations --profile quick` and commit it")
    v = json.loads(path.read_text())["values"]
    for d in ("inverted_pendulum", "lunar_lander", "bipedal_walker"):
        assert v["test_set"][d]["share_failed"] >= 0.15 and v["test_set"][d]["share_solved"] >= 0.15, d
    assert v["lunar_lander"]["expert_at_rest_share"] >= 0.8
    assert v["lunar_lander"]["pairs_exceeding_epsilon"] >= 30


def test_data_list_names_every_kind_for_every_domain():
    rows = registry.list_datasets("smoke")
    for domain in ("inverted_pendulum", "lunar_lander", "bipedal_walker"):
        kinds = {r["kind"] for r in rows if r["domain"] == domain}
        assert {"demonstrations", "test set", "scalability set"} <= kinds
    fields = {"name", "domain", "kind", "n_demonstrations", "n_trajectories", "path", "present"}
    assert all(set(r) >= fields for r in rows)


def test_failed_trajectories_lists_only_demonstrations_with_a_trajectory_below_threshold():
    from flair_lib.data import DataFormatError, DemoSet
    from flair_lib.demos.selection import failed_trajectories

    obs = np.zeros((5, 3, 4), np.float32)
    returns = np.array([-1.0, -2.0, -1.0, -500.0, -900.0])  # random -1000, expert -1: normalised ~1, 0.5, 0.1
    ds = DemoSet(name="t", domain="inverted_pendulum", observations=obs, actions=np.zeros((5, 3, 1), np.float32),
                 demo_index=np.array([0, 0, 1, 1, 1]), provenance={}, returns=returns)
    rows = failed_trajectories(ds, random=-1000.0, expert=-1.0, threshold=0.99)
    assert [(r["demonstration"], r["trajectories below threshold"], r["of"]) for r in rows] == [(1, 2, 3)]
    assert rows[0]["worst return"] == -900.0
    assert failed_trajectories(ds, random=-1000.0, expert=-1.0, threshold=0.05) == []
    ds.returns = None
    with pytest.raises(DataFormatError, match="returns"):
        failed_trajectories(ds, random=-1000.0, expert=-1.0, threshold=0.99)


def test_selection_keeps_the_last_fully_passing_snapshot_else_the_most_passing_candidate(monkeypatch):
    from types import SimpleNamespace

    from flair_lib.demos import selection

    # 2 skills, 2 snapshots each (snapshot j belongs to skill j % 2), then the 2 final policies; the
    # candidate's passing rollouts out of 4 (normalised 1 passes, 0 fails)
    passes = {0: 4, 1: 2, 2: 4, 3: 3, 4: 1, 5: 1}  # skill 0: snapshots 0, 2 pass; skill 1: none does
    fake = SimpleNamespace(domain="inverted_pendulum", snapshots=["s0", "s1", "s2", "s3"], policies=["f0", "f1"])

    def fake_rollout(domain, policy, n, stream):
        r = np.array([[1.0] * passes[c] + [0.0] * (4 - passes[c]) for c in range(6)])
        return SimpleNamespace(returns=r.ravel())

    monkeypatch.setattr(selection, "rollout", fake_rollout)
    monkeypatch.setattr(selection.MixturePolicy, "for_candidates", staticmethod(lambda *a, **k: None))
    assert selection.select_successful(fake, 0.0, 1.0, 0.9, 4, seed=0) == [2, 3]
    passes.update({4: 4})  # a final policy that passes is kept
    assert selection.select_successful(fake, 0.0, 1.0, 0.9, 4, seed=0) == [-1, 3]
    passes.update({3: 2, 5: 2})  # ties go to the latest candidate: the final policy
    assert selection.select_successful(fake, 0.0, 1.0, 0.9, 4, seed=0) == [-1, -1]


def test_an_interrupted_selection_resumes_after_its_last_finished_chunk(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from flair_lib.demos import selection

    monkeypatch.setattr(selection, "SELECTION_CHUNK", 2)
    fake = SimpleNamespace(domain="inverted_pendulum", snapshots=["s0", "s1", "s2", "s3"], policies=["f0", "f1"])
    passes = {"s0": 2, "s1": 1, "s2": 2, "s3": 0, "f0": 0, "f1": 1}
    rolled = []

    def fake_rollout(domain, part, n, stream):
        if len(rolled) == 2 and fail[0]:
            raise KeyboardInterrupt  # the third chunk is interrupted
        rolled.append(part)
        e = n // len(part)
        return SimpleNamespace(returns=np.array([[1.0] * min(passes[c], e) + [0.0] * (e - min(passes[c], e))
                                                 for c in part]).ravel())

    monkeypatch.setattr(selection, "rollout", fake_rollout)
    monkeypatch.setattr(selection.MixturePolicy, "for_candidates", staticmethod(lambda part, *a, **k: part))
    ck = tmp_path / "chunks.pt"
    fail = [True]
    with pytest.raises(KeyboardInterrupt):
        selection.select_successful(fake, 0.0, 1.0, 0.9, 2, seed=0, progress=False, checkpoint=ck)
    fail[0] = False
    assert selection.select_successful(fake, 0.0, 1.0, 0.9, 2, seed=0, progress=False, checkpoint=ck) == [2, -1]
    assert rolled == [["s0", "s1"], ["s2", "s3"], ["f0", "f1"]]  # the first two chunks were not rolled again
    # a checkpoint of another selection (other rollouts per candidate) is refused, and kept
    rolled.clear()
    with pytest.raises(CheckpointMismatch, match=r"another snapshot selection .*field 'meta.episodes': expected 1, "
                                                 r"found 2; delete the file"):
        selection.select_successful(fake, 0.0, 1.0, 0.9, 1, seed=0, progress=False, checkpoint=ck)
    assert not rolled and ck.exists()


def test_the_profiles_selection_is_made_once_and_a_choice_that_does_not_fit_is_refused(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from flair_lib.artifact import demo_sets
    from flair_lib.base.cache import CorruptEntry

    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path))
    fake = SimpleNamespace(domain="inverted_pendulum", snapshots=["s0", "s1"], policies=["f0", "f1"])
    calls = []
    choice = [1, -1]

    def fake_select(sk, rnd, exp_ret, threshold, episodes, seed, progress=True, checkpoint=None):
        calls.append((rnd, exp_ret, threshold, episodes, seed))
        return choice

    monkeypatch.setattr(demo_sets, "select_successful", fake_select)
    assert demo_sets._selected(fake, "inverted_pendulum", get_profile("smoke"), -10.0, -1.0) == [1, -1]
    assert demo_sets._selected(fake, "inverted_pendulum", get_profile("smoke"), -10.0, -1.0) == [1, -1]
    assert len(calls) == 1  # the second call loaded the cached choice
    (entry,) = (tmp_path / "selection").glob("*/meta.json")
    shutil.rmtree(entry.parent)
    choice = [2, -1]  # snapshot 2 of a skill with two snapshots: not a choice these skills allow
    with pytest.raises(CorruptEntry, match="field 'chosen'"):
        demo_sets._selected(fake, "inverted_pendulum", get_profile("smoke"), -10.0, -1.0)
