"""TRPO, AIRL, the cache, kill-and-resume and same-seed-same-result, on tiny budgets."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from flair_lib.base.cache import Entry
from flair_lib.irl.airl import AIRL, AIRLConfig, FusionBuffer
from flair_lib.irl.train import train_airl
from flair_lib.rl import experts
from flair_lib.rl.experts import ExpertConfig, expert_demonstrations, train_expert
from flair_lib.rl.policies import GaussianMLPPolicy
from flair_lib.rl.trpo import TRPO, gae

TINY = ExpertConfig(iterations=3, episodes_per_iteration=2)
TINY_AIRL = AIRLConfig(iterations=2, episodes_per_iteration=2, fusion_size=20, fusion_steps=10)


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))


def _weights(policy) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for p in policy.parameters()])


def test_gae_matches_the_definition():
    r = np.random.default_rng(0)
    rewards, values = r.normal(size=(2, 5)), r.normal(size=(2, 6))
    adv, targets = gae(rewards, values, 0.9, 0.8)
    for n in range(2):
        for t in range(5):
            deltas = [rewards[n, u] + 0.9 * values[n, u + 1] - values[n, u] for u in range(t, 5)]
            assert adv[n, t] == pytest.approx(sum((0.9 * 0.8) ** j * d for j, d in enumerate(deltas)))
    np.testing.assert_allclose(targets, adv + values[:, :-1])


def test_trpo_step_stays_inside_the_trust_region():
    r = np.random.default_rng(1)
    pol = GaussianMLPPolicy(4, 1)
    opt = TRPO(pol)
    stats = opt.update(r.normal(size=(3, 51, 4)), r.normal(size=(3, 50, 1)), r.normal(size=(3, 50)))
    assert stats["kl"] <= opt.cfg.max_kl + 1e-6


def test_same_seed_same_result_and_another_seed_differs(tmp_path, monkeypatch):
    a, _, built_a = train_expert("inverted_pendulum", TINY, seed=3, progress=False)
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "other"))
    b, _, built_b = train_expert("inverted_pendulum", TINY, seed=3, progress=False)
    c, _, _ = train_expert("inverted_pendulum", TINY, seed=4, progress=False)
    assert built_a and built_b
    assert torch.equal(_weights(a), _weights(b))
    assert not torch.equal(_weights(a), _weights(c))


def test_the_expert_is_its_best_iterate(tmp_path, monkeypatch):
    """TRPO's last iterate can lie in a dip: the expert keeps the iterate whose batch scored best."""
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path))
    cfg = ExpertConfig(iterations=6, episodes_per_iteration=2, snapshots=6)
    policy, hist, _ = train_expert("inverted_pendulum", cfg, seed=3, progress=False)
    snaps, its = experts.expert_snapshots("inverted_pendulum", cfg, seed=3, progress=False)
    assert its == list(range(6))
    best = int(np.argmax([h["return"] for h in hist]))
    for a, b in zip(policy.state_dict().values(), snaps[best].state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_the_lunar_lander_expert_lands(tmp_path, monkeypatch):
    """DAgger from gymnasium's heuristic pilot: at rest on the ground (the environment pays exactly +100
    a step only then) at the end of at least 80% of sampled-action episodes; TRPO from scratch hovered."""
    from flair_lib.sim.rollout import rollout

    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path))
    cfg = ExpertConfig(iterations=4, episodes_per_iteration=4, teacher="heuristic_lander", dagger_iterations=4)
    policy, _, _ = train_expert("lunar_lander", cfg, seed=0, progress=False)
    tr = rollout("lunar_lander", policy, 10, 11)
    assert (tr.rewards[:, -1] == 100).mean() >= 0.8
    with pytest.raises(KeyError, match="teacher"):
        experts.ExpertTrainer("lunar_lander", ExpertConfig(iterations=1, teacher="autopilot"), 0)


def test_cache_is_reused_and_a_corrupt_entry_is_rebuilt():
    a, _, built = train_expert("inverted_pendulum", TINY, seed=5, progress=False)
    assert built
    again, _, built = train_expert("inverted_pendulum", TINY, seed=5, progress=False)
    assert not built and torch.equal(_weights(a), _weights(again))
    (f,) = Path(os.environ["FLAIR_CACHE"]).glob("expert/*/policy.safetensors")
    data = bytearray(f.read_bytes())
    data[-5] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.warns(UserWarning, match="corrupt"):
        rebuilt, _, built = train_expert("inverted_pendulum", TINY, seed=5, progress=False)
    assert built and torch.equal(_weights(a), _weights(rebuilt))


_CHILD = """
import sys
from flair_lib.rl.experts import ExpertConfig, train_expert
import flair_lib.rl.experts as e
e.CHECKPOINT_EVERY = 2
train_expert("inverted_pendulum", ExpertConfig(iterations=16, episodes_per_iteration=2), seed=7, progress=False)
"""


def test_killed_run_resumes_from_its_checkpoint_and_matches(tmp_path, monkeypatch):
    cache = Path(os.environ["FLAIR_CACHE"])
    child = subprocess.Popen([sys.executable, "-c", _CHILD], env={**os.environ, "FLAIR_CACHE": str(cache)})
    deadline = time.time() + 120
    while not list(cache.glob("expert/*.work/checkpoint.pt.sha256")) and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    child.send_signal(signal.SIGKILL)
    child.wait()
    (ck,) = cache.glob("expert/*.work/checkpoint.pt")
    done_before = torch.load(ck, weights_only=True)["iteration"]
    assert 0 < done_before < 16, "the child was killed mid-run"
    monkeypatch.setattr(experts, "CHECKPOINT_EVERY", 2)
    resumed, hist, built = train_expert("inverted_pendulum", ExpertConfig(iterations=16, episodes_per_iteration=2),
                                        seed=7, progress=False)
    assert built and len(hist) == 16
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "uninterrupted"))
    straight, hist2, _ = train_expert("inverted_pendulum", ExpertConfig(iterations=16, episodes_per_iteration=2),
                                      seed=7, progress=False)
    assert torch.equal(_weights(resumed), _weights(straight))
    assert [h["return"] for h in hist] == [h["return"] for h in hist2]


def _tiny_demos():
    pol = GaussianMLPPolicy(4, 1)
    ds = expert_demonstrations("inverted_pendulum", pol, 2, 1, seed=0, name="tiny")
    assert ds.strategy_labels == ["stochastic", "deterministic"]
    return ds


def test_airl_single_and_batch_train_and_are_cached():
    ds = _tiny_demos()
    for demos in ([0], [0, 1]):  # Single, Batch
        states, actions = ds.transitions(demos)
        model, hist, built = train_airl("inverted_pendulum", states, actions, TINY_AIRL, seed=1, progress=False)
        assert built and len(hist) == 2
        assert {"return", "disc_acc", "disc_loss", "reward_corr"} <= set(hist[0])
        assert 0.0 <= hist[-1]["disc_acc"] <= 1.0
        _, _, built = train_airl("inverted_pendulum", states, actions, TINY_AIRL, seed=1, progress=False)
        assert not built


def test_the_environment_reward_never_reaches_the_policy(monkeypatch):
    """Poison the environment reward with NaN: if it leaked into the policy update, weights would be NaN."""
    import flair_lib.irl.airl as airl_mod

    real = airl_mod.rollout

    def poisoned(*a, **kw):
        tr = real(*a, **kw)
        tr.rewards[:] = np.nan
        return tr

    monkeypatch.setattr(airl_mod, "rollout", poisoned)
    states, actions = _tiny_demos().transitions([0])
    model = AIRL("inverted_pendulum", states, actions, TINY_AIRL, seed=2)
    before = _weights(model.policy).clone()
    model.iteration(0)
    after = _weights(model.policy)
    assert torch.isfinite(after).all() and not torch.equal(before, after)


def test_fusion_buffer_is_a_bounded_ring():
    buf = FusionBuffer(capacity=3, steps=2, obs_dim=1, act_dim=1)
    r = np.random.default_rng(0)
    for k in range(5):
        states = np.full((2, 11, 1), float(k))
        buf.add(states, np.zeros((2, 10, 1)), r)
    assert buf.size == 6
    assert set(np.unique(buf.s)) <= {3.0, 4.0, 2.0}  # the oldest trajectories were overwritten
    st = buf.state()
    other = FusionBuffer(3, 2, 1, 1)
    other.load_state(st)
    np.testing.assert_array_equal(other.s[: other.size], buf.s[: buf.size])


def test_entry_paths_are_under_the_configured_cache():
    assert str(Entry("expert", "k").path).startswith(os.environ["FLAIR_CACHE"])


def test_airl_learning_curves_declares_its_trainings_once(monkeypatch):
    """``prepare`` runs every training of the study that is not cached, and then none: what ``compute``
    asks for afterwards loads (the study's Single at the profile's seed here)."""
    from flair_lib.artifact.pipeline import parallel
    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.studies import airl_learning_curves as study

    P, declared, run_serially = get_profile("smoke"), [], parallel.run_serially

    def serially(fn, tasks, desc="tasks", after=None):
        declared.append(sorted(tasks))
        run_serially(fn, tasks, desc, after)

    monkeypatch.setattr(parallel, "run_tasks", serially)
    monkeypatch.setattr(parallel, "run_serially", serially)
    study.prepare(P, ["inverted_pendulum"])
    assert len(declared[0]) == 2 * P.learning.seeds + 1 and "second expert" in declared[0]
    study.prepare(P, ["inverted_pendulum"])
    assert declared[1] == []
    states, actions = study._expert_demos(P, "inverted_pendulum").transitions([0])
    _, _, built = train_airl("inverted_pendulum", states, actions, P.learning.airl_config("inverted_pendulum"),
                             seed=P.seed, progress=False)
    assert not built


def test_figure9_declares_one_training_per_demonstration_once(monkeypatch):
    """Figure 9's per-demonstration AIRL trainings are tasks: all of them before they are cached, none
    after, and ``compute``'s strategies then load from the cache."""
    from flair_lib.artifact.pipeline import parallel
    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.studies import figure9_threshold_roc as study

    P, declared, run_serially = get_profile("smoke"), [], parallel.run_serially

    def serially(fn, tasks, desc="tasks", after=None):
        declared.append(sorted(tasks))
        run_serially(fn, tasks, desc, after)

    from conftest import make_demoset

    ds = make_demoset(n_demos=3, per_demo=1, domain=study.DOMAIN)  # in this test's own empty cache
    monkeypatch.setattr(study.experiments, "load_demos", lambda *a, **k: ds)
    monkeypatch.setattr(parallel, "run_tasks", serially)
    monkeypatch.setattr(parallel, "run_serially", serially)
    study.prepare(P)
    study.prepare(P)
    assert declared == [[f"Figure 9's AIRL strategy (IP demo {i})" for i in range(3)], []]
    cfg = study.experiments.config_from_profile(study.DOMAIN, P.name)
    _, _, built = train_airl(study.DOMAIN, *ds.transitions(2), cfg.airl, seed=P.seed, progress=False)
    assert not built


def test_figure9_cases_are_cached_once_and_come_back_as_they_were_made(monkeypatch):
    from conftest import make_demoset

    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.studies import figure9_threshold_roc as study

    P = get_profile("smoke")
    ds = make_demoset(n_demos=3, per_demo=1, domain=study.DOMAIN)
    monkeypatch.setattr(study.experiments, "load_demos", lambda *a, **k: ds)
    made = [{"demo": 0, "pool": [1, 2], "best mixture KL": 1.25, "new strategy KL": float("inf"),
             "new is better": False, "episodes": 6},
            {"demo": 1, "pool": [0], "best mixture KL": 3.5, "new strategy KL": 0.1, "new is better": True,
             "episodes": 1}]
    calls = []

    forms = []

    def fake_cases(*a, checkpoint=None):
        calls.append(checkpoint)
        forms.append(a[3].kl.form)  # the FlairConfig its searches and new-strategy KLs use
        return made

    monkeypatch.setattr(study, "threshold_cases", fake_cases)
    first = study._cases(P, None, None)
    second = study._cases(P, None, None)
    assert len(calls) == 1 and calls[0].name == "cases.pt"  # the build checkpoints into its work folder
    assert first.to_dict(orient="records") == made == second.to_dict(orient="records")
    theirs = study._cases(P, None, None, kl="authors_ip")  # another estimator: its own entry, built once
    assert forms == ["forward", "authors_ip"] and theirs.to_dict(orient="records") == made
    assert len({study.cases_key(P), study.cases_key(P, "ours"), study.cases_key(P, "authors_ip")}) == 2
