"""The batched rollout engine: N fixed-horizon episodes, one batched policy call per step.

    traj = rollout("inverted_pendulum", policy, n_episodes=2000, seed=ss)

``policy`` is anything with ``act(obs (N, obs_dim), generator, deterministic) -> (N, act_dim)`` and
``select(lo, hi)`` (the policy of copies lo..hi-1, for engines that split the copies):
a ``GaussianMLPPolicy``, or a ``MixturePolicy`` whose per-environment weights give every copy its own
mixture. Inverted Pendulum steps ``MjData`` directly on two threads (``envs.mujoco_batch``); the
Box2D domains roll out whole episodes in worker processes (``envs.box2d_batch``). Both reproduce
gymnasium's trajectories exactly for the same seeds and actions (tests/test_rollout.py).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch

from flair_lib.data.domains import get_domain
from flair_lib.sim import box2d_batch
from flair_lib.sim.mujoco_batch import InvertedPendulumBatch

# Cores a rollout uses unless told otherwise; FLAIR_WORKERS=1 when running several jobs side by side.
DEFAULT_WORKERS = int(os.environ.get("FLAIR_WORKERS", "2"))
# "fast": box2d_fast's environments and a strategy's GaussianActor; "reference": gymnasium's own
# environments and the policy's own act. The same trajectories bit for bit (tests/test_box2d_fast.py);
# the reference stays as the tests' yardstick and as make bench's baseline.
ENGINE = "fast"


def _actor(policy):
    """What the engine calls every step: the policy's ``actor()`` where it has one (a strategy's
    ``GaussianActor``), else ``policy`` itself."""
    return policy.actor() if ENGINE == "fast" and hasattr(policy, "actor") else policy


@dataclass
class Trajectories:
    """``N`` episodes of ``H`` steps.

    states          (N, H + 1, obs_dim) s_0 .. s_H
    actions         (N, H, act_dim)     a_t as the policy produced it (environments clip internally)
    rewards         (N, H)              the (modified) environment reward of step t
    env_terminated  (N, H)              the environment's own termination condition after step t
    """

    domain: str
    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    env_terminated: np.ndarray

    @property
    def observations(self) -> np.ndarray:
        """s_t, (N, H, obs_dim) (a view)."""
        return self.states[:, :-1]

    @property
    def next_observations(self) -> np.ndarray:
        """s_{t+1}, (N, H, obs_dim) (a view)."""
        return self.states[:, 1:]

    @property
    def returns(self) -> np.ndarray:
        return self.rewards.sum(axis=1)

    @property
    def n(self) -> int:
        return self.states.shape[0]

    def episodes(self, which: slice) -> Trajectories:
        """The chosen episodes (views), e.g. one strategy's of a rollout of several together."""
        return Trajectories(self.domain, self.states[which], self.actions[which], self.rewards[which],
                            self.env_terminated[which])

    def state_samples(self, episodes: slice | np.ndarray | None = None) -> np.ndarray:
        """Visited states s_0 .. s_{H-1} of the chosen episodes pooled, (n * H, obs_dim): the samples of
        the state marginal that ``kl_knn`` compares."""
        obs = self.observations if episodes is None else self.observations[episodes]
        return obs.reshape(-1, obs.shape[-1])


def episode_seeds(seed: int | np.random.SeedSequence, n: int) -> tuple[np.ndarray, np.random.SeedSequence]:
    """The gymnasium reset seed of each of ``n`` episodes, and the stream the action noise comes from."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
    reset_ss, noise_ss = ss.spawn(2)
    return reset_ss.generate_state(n, dtype=np.uint32), noise_ss


def _rollout_mujoco(policy, n: int, horizon: int, seed, deterministic: bool, threads: int) -> Trajectories:
    reset_seeds, noise_ss = episode_seeds(seed, n)
    g = torch.Generator()
    g.manual_seed(int(noise_ss.generate_state(1, dtype=np.uint64)[0] >> 1))
    env = InvertedPendulumBatch(n, threads=threads)
    try:
        spec = get_domain("inverted_pendulum")
        states = np.zeros((n, horizon + 1, spec.obs_dim), np.float32)
        actions = np.zeros((n, horizon, spec.act_dim), np.float32)
        rewards = np.zeros((n, horizon), np.float32)
        term = np.zeros((n, horizon), bool)
        obs = env.reset(reset_seeds)
        states[:, 0] = obs
        for t in range(horizon):
            # the policy sees float32 observations, as from gymnasium's float64 ones cast by torch
            a = np.asarray(policy.act(obs.astype(np.float32), g, deterministic=deterministic), dtype=np.float32)
            actions[:, t] = a
            obs, rewards[:, t], term[:, t] = env.step(a)
            states[:, t + 1] = obs
    finally:
        env.close()
    return Trajectories("inverted_pendulum", states, actions, rewards, term)


def rollout(domain: str, policy, n_episodes: int, seed: int | np.random.SeedSequence, *,
            horizon: int | None = None, deterministic: bool = False, workers: int | None = None) -> Trajectories:
    """Roll out ``n_episodes`` fixed-horizon episodes of ``policy`` in ``domain`` on ``workers`` cores.

    The same ``seed`` gives the same trajectories whatever ``workers`` is."""
    horizon = horizon or get_domain(domain).horizon
    workers = DEFAULT_WORKERS if workers is None else workers
    if n_episodes < 1:
        raise ValueError("n_episodes must be at least 1")
    if ENGINE not in box2d_batch.ENGINES:
        raise ValueError(f"rollout.ENGINE: expected one of {box2d_batch.ENGINES}, got {ENGINE!r}")
    policy = _actor(policy)
    if domain == "inverted_pendulum":
        return _rollout_mujoco(policy, n_episodes, horizon, seed, deterministic, workers)
    if domain in ("lunar_lander", "bipedal_walker"):
        reset_seeds, noise_ss = episode_seeds(seed, n_episodes)
        noise_seeds = noise_ss.generate_state(box2d_batch.N_GROUPS, dtype=np.uint32)
        out = box2d_batch.rollout(domain, policy, reset_seeds, noise_seeds, horizon, deterministic, workers,
                                  engine=ENGINE)
        return Trajectories(domain, out["states"], out["actions"], out["rewards"], out["env_terminated"])
    raise KeyError(f"no rollout engine for domain {domain!r}")
