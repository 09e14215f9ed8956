"""The batched engine reproduces gymnasium exactly; fixed horizons; mixtures; determinism."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from flair_lib.base.seeding import torch_generator
from flair_lib.data.domains import get_domain
from flair_lib.rl.policies import GaussianMLPPolicy, MixturePolicy, mixture_log_likelihood
from flair_lib.sim.envs import make
from flair_lib.sim.rollout import episode_seeds, rollout


def _policy(domain, key=0, hidden=(32, 32)):
    s = get_domain(domain)
    return GaussianMLPPolicy(s.obs_dim, s.act_dim, hidden, generator=torch_generator(7, domain, key))


def _replay_in_gymnasium(domain, traj, seed, i, steps):
    env = make(domain)
    reset_seeds, _ = episode_seeds(seed, traj.n)
    obs, _ = env.reset(seed=int(reset_seeds[i]))
    states, rewards, terms, truncs = [obs], [], [], []
    for t in range(steps):
        obs, r, term, trunc, info = env.step(traj.actions[i, t])
        states.append(obs)
        rewards.append(r)
        terms.append(info["env_terminated"])
        truncs.append((term, trunc))
    return np.asarray(states, np.float32), np.asarray(rewards, np.float32), np.asarray(terms), truncs


def test_inverted_pendulum_engine_is_gymnasium_bit_for_bit():
    seed = 11
    traj = rollout("inverted_pendulum", _policy("inverted_pendulum"), 3, seed)
    for i in range(3):
        states, rewards, terms, truncs = _replay_in_gymnasium("inverted_pendulum", traj, seed, i, 1000)
        np.testing.assert_array_equal(states, traj.states[i])
        np.testing.assert_array_equal(rewards, traj.rewards[i])
        np.testing.assert_array_equal(terms, traj.env_terminated[i])
    # the untrained pole falls past the limit: the test covers the constraint-active regime
    assert np.abs(traj.states[:, :, 1]).max() > 1.5
    assert traj.env_terminated.any()


@pytest.mark.parametrize("domain", ["lunar_lander", "bipedal_walker"])
def test_box2d_engine_is_gymnasium(domain):
    seed, steps = 3, 300
    traj = rollout(domain, _policy(domain), 2, seed, horizon=steps, workers=1)
    for i in range(2):
        states, rewards, terms, _ = _replay_in_gymnasium(domain, traj, seed, i, steps)
        np.testing.assert_array_equal(states, traj.states[i])
        np.testing.assert_allclose(rewards, traj.rewards[i], rtol=1e-6)
        np.testing.assert_array_equal(terms, traj.env_terminated[i])


@pytest.mark.parametrize("domain", ["inverted_pendulum", "lunar_lander", "bipedal_walker"])
def test_fixed_horizon_and_after_termination(domain):
    h = get_domain(domain).horizon
    env = make(domain)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    truncs, terms, first_end = [], [], None
    for t in range(h):
        obs, r, term, trunc, info = env.step(env.action_space.sample() if domain != "lunar_lander" else
                                             rng.uniform(-1, 1, 2).astype(np.float32))
        terms.append(term)
        truncs.append(trunc)
        if info["env_terminated"] and first_end is None:
            first_end = t
        if domain == "inverted_pendulum":
            assert r == pytest.approx(-abs(obs[1]))
    assert not any(terms), "a fixed-horizon episode never terminates early"
    assert truncs == [False] * (h - 1) + [True]
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(env.action_space.sample())


def test_lunar_lander_crash_keeps_paying_its_penalty():
    traj = rollout("lunar_lander", _policy("lunar_lander"), 4, 0, workers=1)
    i = int(np.argmax(traj.env_terminated.any(axis=1)))
    t0 = int(np.argmax(traj.env_terminated[i]))
    assert traj.env_terminated[i].any(), "an untrained lander should crash within 500 steps"
    # the simulation goes on, the environment repeats its terminal reward while the condition holds
    assert traj.states.shape == (4, 501, 8)
    held = traj.env_terminated[i, t0:]
    assert set(np.unique(traj.rewards[i, t0:][held])) <= {-100.0, 100.0}


def test_same_seed_same_trajectories_any_worker_count():
    p = _policy("lunar_lander")
    a = rollout("lunar_lander", p, 5, 9, horizon=100, workers=1)
    b = rollout("lunar_lander", p, 5, 9, horizon=100, workers=2)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.actions, b.actions)
    c = rollout("inverted_pendulum", p := _policy("inverted_pendulum"), 4, 9, horizon=200)
    d = rollout("inverted_pendulum", p, 4, 9, horizon=200, workers=1)
    np.testing.assert_array_equal(c.states, d.states)
    assert not np.array_equal(c.states, rollout("inverted_pendulum", p, 4, 10, horizon=200).states)


def test_mixture_is_weighted_sum_of_independent_samples():
    pols = [_policy("inverted_pendulum", k, (64, 64)) for k in range(3)]
    obs = np.random.default_rng(0).normal(size=(6, 4)).astype(np.float32)
    w = np.array([[1, 0, 0], [0, 0, 1], [0.2, 0.3, 0.5]] * 2)
    mix = MixturePolicy(pols, w)
    det = mix.act(obs, deterministic=True)
    with torch.no_grad():
        mus = np.stack([p(torch.as_tensor(obs)).numpy() for p in pols])  # (K, N, A)
    np.testing.assert_allclose(det, np.einsum("nk,kna->na", w, mus), rtol=1e-5, atol=1e-6)
    # stochastic: the spread is sqrt(sum w_k^2 sigma_k^2)
    many = MixturePolicy(pols, np.tile([0.2, 0.3, 0.5], (20000, 1)))
    acts = many.act(np.repeat(obs[:1], 20000, axis=0), torch_generator(0, "mix"))
    sig = np.array([p.log_std.exp().item() for p in pols])
    assert acts.std() == pytest.approx(np.sqrt(((np.array([0.2, 0.3, 0.5]) * sig) ** 2).sum()), rel=0.03)


@pytest.mark.parametrize("domain,hidden", [("inverted_pendulum", (32, 32)), ("bipedal_walker", (64, 64))])
def test_one_hot_mixtures_act_bit_for_bit_as_the_dense_path(domain, hidden):
    # the one-hot path evaluates each network on its own copies only; cached artefacts were made
    # by the dense path, so its actions must not differ in any bit
    pols = [_policy(domain, k, hidden) for k in range(12)]
    rng = np.random.default_rng(3)
    layouts = [np.repeat(np.eye(12), 20, axis=0), np.eye(12)[rng.integers(0, 12, 150)], np.eye(12)[[0, 5] * 40]]
    for w in layouts:
        mix = MixturePolicy(pols, w)
        assert mix._groups is not None
        obs = rng.normal(size=(len(w), get_domain(domain).obs_dim)).astype(np.float32) * 2
        dense = MixturePolicy(pols, w)
        dense._groups = None
        for det in (True, False):
            a = mix.act(obs, torch_generator(1, "mix"), deterministic=det)
            b = dense.act(obs, torch_generator(1, "mix"), deterministic=det)
            np.testing.assert_array_equal(a, b)
    assert MixturePolicy(pols, np.eye(12)[:10])._groups is None  # too few copies: the dense path
    assert MixturePolicy(pols, np.full((100, 12), 1 / 12))._groups is None


def test_for_candidates_layout():
    pols = [_policy("inverted_pendulum", k) for k in range(2)]
    mix = MixturePolicy.for_candidates(pols, np.array([[1.0, 0.0], [0.0, 1.0]]), repeats=3)
    assert mix.weights.tolist() == [[1, 0]] * 3 + [[0, 1]] * 3


def test_mixture_weights_validation():
    pols = [_policy("inverted_pendulum", k) for k in range(2)]
    with pytest.raises(ValueError, match="expected shape"):
        MixturePolicy(pols, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="non-negative"):
        MixturePolicy(pols, [1.5, -0.5])


def test_mixture_log_likelihood_one_hot_is_gaussian():
    p = _policy("inverted_pendulum")
    obs = np.random.default_rng(0).normal(size=(50, 4)).astype(np.float32)
    with torch.no_grad():
        mu = p(torch.as_tensor(obs)).numpy().astype(np.float64)
    act = mu + 0.1
    sigma = np.exp(-2.767)
    expected = (-0.5 * (0.1 / sigma) ** 2 - 0.5 * np.log(2 * np.pi * sigma**2)) * 50
    assert mixture_log_likelihood([p, _policy("inverted_pendulum", 1)], [1.0, 0.0], obs, act) == pytest.approx(
        expected, rel=1e-4)
