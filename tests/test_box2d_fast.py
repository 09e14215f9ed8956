"""The fast engine changes no number: box2d_fast's environments step as gymnasium's, GaussianActor acts
as GaussianMLPPolicy.act, and whole rollouts agree with the reference engine, all to the last bit."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from gymnasium.envs.box2d.bipedal_walker import BipedalWalkerHeuristics
from gymnasium.envs.box2d.lunar_lander import heuristic as lander_heuristic

from flair_lib.base.seeding import torch_generator
from flair_lib.data.domains import get_domain
from flair_lib.rl.policies import GaussianMLPPolicy
from flair_lib.sim import box2d_batch
from flair_lib.sim import rollout as engine


def _same_step(ref, new) -> None:
    """Observation, reward (value and type) and termination of two step() results, bit for bit."""
    assert ref[0].dtype == new[0].dtype == np.float32
    assert ref[0].tobytes() == new[0].tobytes()
    assert np.asarray(ref[1], np.float64).tobytes() == np.asarray(new[1], np.float64).tobytes()
    assert ref[2:4] == new[2:4]


def _pair(domain):
    return box2d_batch.make_env(domain, "reference"), box2d_batch.make_env(domain, "fast")


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_bipedal_walker_walking_far_is_gymnasium(dtype):
    # gymnasium's heuristic walker crosses about 40 terrain edges a 600 steps: the lidar meets many
    ref, new = _pair("bipedal_walker")
    s, _ = ref.reset(seed=0)
    assert new.reset(seed=0)[0].tobytes() == s.tobytes()
    h = BipedalWalkerHeuristics()
    for _ in range(600):
        a = h.step_heuristic(s).astype(dtype)
        r = ref.step(a)
        _same_step(r, new.step(a))
        s = r[0]
    assert ref.hull.position[0] > 20  # it did walk
    assert (s[14:] < 1).any()  # and its lidar saw the ground


def test_bipedal_walker_falling_and_random_actions_are_gymnasium():
    rng = np.random.default_rng(0)
    fell = 0
    for seed in range(3):
        ref, new = _pair("bipedal_walker")
        assert ref.reset(seed=seed)[0].tobytes() == new.reset(seed=seed)[0].tobytes()
        for _ in range(250):  # actions beyond the box too: the step clips them
            a = (rng.normal(size=4) * 1.5).astype(np.float32)
            r = ref.step(a)
            _same_step(r, new.step(a))
        fell += bool(ref.game_over)
    assert fell  # the fall's -100 and termination were compared


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_lunar_lander_landing_crashing_and_resting_are_gymnasium(dtype):
    rng = np.random.default_rng(1)
    ended = []
    for seed, noise in ((0, 0.0), (1, 0.6), (2, 2.0)):  # lands and rests, lands roughly, crashes or flies off
        ref, new = _pair("lunar_lander")
        s, _ = ref.reset(seed=seed)
        assert new.reset(seed=seed)[0].tobytes() == s.tobytes()
        for _ in range(400):
            a = (lander_heuristic(ref, s) + rng.normal(size=2) * noise).astype(dtype)
            r = ref.step(a)
            _same_step(r, new.step(a))
            s = r[0]
        ended.append(r[2])
    assert any(ended)


def test_lidar_kernel_is_the_same_on_a_generic_processor(tmp_path):
    # numba compiles for this machine's processor; the kernel is plain float32 IEEE arithmetic, so a
    # baseline x86-64 build must give the same floats (our machines differ in AVX-512)
    code = ("import numpy as np; from flair_lib.sim import box2d_batch as b\n"
            "e = b.make_env('bipedal_walker'); e.reset(seed=4); out = []\n"
            "for t in range(200): out.append(e.step(np.full(4, 0.4 * np.sin(t / 9), np.float32))[0][14:])\n"
            "print(np.asarray(out).tobytes().hex())")
    runs = {}
    for cpu in ("host", "generic"):
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / cpu)}
        if cpu == "generic":
            env["NUMBA_CPU_NAME"] = "generic"
        runs[cpu] = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                   check=True).stdout.strip()
    assert runs["host"] == runs["generic"] and len(runs["host"]) == 200 * 10 * 8


def _policy(domain, key=0):
    s = get_domain(domain)
    return GaussianMLPPolicy(s.obs_dim, s.act_dim, (32, 32), init_log_std=-0.5,
                             generator=torch_generator(3, domain, key))


@pytest.mark.parametrize("rows", [1, 3, 10])
def test_gaussian_actor_acts_as_the_policy(rows):
    p = _policy("bipedal_walker")
    actor = p.actor()
    big = np.random.default_rng(rows).normal(size=(rows, 2, 24)).astype(np.float32)
    for obs in (big[:, 0], np.ascontiguousarray(big[:, 1]), big[:, 0].astype(np.float64)):  # strided too
        g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
        assert np.array_equal(p.act(obs, g1), actor.act(obs, g2))
        assert np.array_equal(p.act(obs, deterministic=True), actor.act(obs, deterministic=True))
    # a snapshot that shares the weights: a training step is seen by the next rollout's actor anyway
    with torch.no_grad():
        p.mean_net[0].bias.add_(0.1)
    assert np.array_equal(p.act(big[:, 0], deterministic=True), actor.act(big[:, 0], deterministic=True))


@pytest.mark.parametrize("domain,workers", [("inverted_pendulum", 1), ("lunar_lander", 2), ("bipedal_walker", 1)])
def test_fast_engine_rollouts_are_the_reference_engines(domain, workers, monkeypatch):
    p = _policy(domain)
    runs = {}
    for mode in ("reference", "fast"):
        monkeypatch.setattr(engine, "ENGINE", mode)
        runs[mode] = engine.rollout(domain, p, 5, 21, horizon=200, workers=workers)
    a, b = runs["reference"], runs["fast"]
    for k in ("states", "actions", "rewards", "env_terminated"):
        assert getattr(a, k).tobytes() == getattr(b, k).tobytes(), k


def test_an_unknown_engine_is_refused(monkeypatch):
    monkeypatch.setattr(engine, "ENGINE", "turbo")
    with pytest.raises(ValueError, match="expected one of"):
        engine.rollout("lunar_lander", _policy("lunar_lander"), 1, 0, horizon=2, workers=1)
