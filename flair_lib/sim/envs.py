"""The paper's three domains with fixed horizons, on gymnasium 1.x's own models and physics.

``make(domain)`` returns a conventional gymnasium environment (``reset``/``step``, spaces, seeding)
modified as the paper did (supplementary §3.1):

- every episode has exactly ``horizon`` steps (1000 / 500 / 1000): ``terminated`` is always False and
  ``truncated`` becomes True at the last step;
- **after a crash, a landing or a fall the simulation simply goes on.** The original code ignored
  ``done``, so we do the same: the physics keeps running (a crashed lander lies on the ground, a
  fallen walker on its hull), and the environment keeps paying its own reward, which for Lunar Lander
  and Bipedal Walker repeats the terminal -100 (or +100 for a lander at rest) at every step the
  condition holds. That is why the paper's returns are in the thousands below zero. The environment's
  own termination flag is still reported, as ``info["env_terminated"]`` (and in ``Trajectories``);
- Inverted Pendulum: reward ``-|pole angle|``, no early termination, reset noise U(-0.01, 0.01) on
  positions and velocities (gymnasium v5's own reset).

The fast batched engines that roll these out live in ``flair_lib.sim.rollout``.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from flair_lib.data.domains import get_domain


@dataclass(frozen=True)
class GymSpec:
    env_id: str
    kwargs: dict


GYM = {
    "inverted_pendulum": GymSpec("InvertedPendulum-v5", {"reset_noise_scale": 0.01}),
    "lunar_lander": GymSpec("LunarLander-v3", {"continuous": True}),
    "bipedal_walker": GymSpec("BipedalWalker-v3", {}),
}


def ip_reward(next_obs: np.ndarray) -> np.ndarray:
    """The paper's Inverted Pendulum reward, ``-|pole angle|`` of the state after the step."""
    return -np.abs(next_obs[..., 1])


class FixedHorizon(gym.Wrapper):
    """Exactly ``horizon`` steps per episode; the wrapped environment's termination is reported in
    ``info["env_terminated"]`` and otherwise ignored. ``reward_fn`` (of the next observation) replaces
    the environment's reward when given."""

    def __init__(self, env: gym.Env, horizon: int, reward_fn=None):
        super().__init__(env)
        self.horizon, self.reward_fn, self._t = horizon, reward_fn, 0

    def reset(self, **kwargs):
        self._t = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        if self._t >= self.horizon:
            raise RuntimeError(f"episode is over after {self.horizon} steps; call reset()")
        obs, reward, terminated, _truncated, info = self.env.step(action)
        self._t += 1
        if self.reward_fn is not None:
            reward = float(self.reward_fn(np.asarray(obs)))
        info = {**info, "env_terminated": bool(terminated)}
        return obs, reward, False, self._t >= self.horizon, info


def make_base(domain: str, **kwargs) -> gym.Env:
    """gymnasium's own environment for ``domain`` (no wrappers of ours), with its time limit set to
    the fixed horizon so that gymnasium never truncates earlier."""
    spec = GYM[domain]
    return gym.make(spec.env_id, max_episode_steps=get_domain(domain).horizon, **{**spec.kwargs, **kwargs})


def make(domain: str, **kwargs) -> gym.Env:
    """The paper's modified environment for ``domain`` (see the module docstring)."""
    if domain not in GYM:
        raise KeyError(f"unknown domain {domain!r}; expected one of {sorted(GYM)}")
    reward_fn = ip_reward if domain == "inverted_pendulum" else None
    return FixedHorizon(make_base(domain, **kwargs), get_domain(domain).horizon, reward_fn)
