"""Inverted Pendulum, many copies stepped at once on MuJoCo's own thread pool (``mujoco.batch``).

Why ``mujoco.batch.Batch`` and not ``mujoco.rollout``: a closed-loop rollout needs one call per
control step, and ``rollout`` restarts the constraint solver's warm start at every call, so its
trajectories drift from gymnasium's once the joint limits engage. ``Batch`` keeps each copy's full
integration state (warm start included) and is bit-identical to gymnasium's ``env.step``
(tests/test_rollout.py), at the speed of ``rollout``.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
from gymnasium.utils.seeding import np_random
from mujoco.batch import Batch

from flair_lib.sim.envs import GYM, ip_reward, make_base


class InvertedPendulumBatch:
    """``n`` copies of gymnasium's InvertedPendulum-v5 physics.

    ``reset(seeds) -> obs (n, 4)``; ``step(actions (n, 1)) -> (next_obs (n, 4), reward (n,),
    env_terminated (n,))``. Observations are ``(cart x, pole angle, cart v, pole angular v)``."""

    def __init__(self, n: int, threads: int = 2):
        env = make_base("inverted_pendulum").unwrapped
        self.model = env.model
        self.frame_skip = env.frame_skip
        self.init_qpos, self.init_qvel = env.init_qpos.copy(), env.init_qvel.copy()
        self.noise = GYM["inverted_pendulum"].kwargs["reset_noise_scale"]
        self.n = n
        self.batch = Batch(self.model, n, nthread=max(1, threads))
        self.qpos, self.qvel, self.ctrl = (self.batch.bind(f) for f in ("qpos", "qvel", "ctrl"))

    def close(self) -> None:
        del self.batch

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.qpos, self.qvel], axis=1)

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """The same draws, in the same order, as gymnasium's ``reset(seed=s)`` for each copy."""
        if len(seeds) != self.n:
            raise ValueError(f"expected {self.n} seeds, got {len(seeds)}")
        m, lo, hi = self.model, -self.noise, self.noise
        self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)  # mj_resetData, as gymnasium
        for i, s in enumerate(seeds):
            rng, _ = np_random(int(s))
            self.qpos[i] = self.init_qpos + rng.uniform(size=m.nq, low=lo, high=hi)
            self.qvel[i] = self.init_qvel + rng.uniform(size=m.nv, low=lo, high=hi)
        self.batch.forward()  # mj_forward, as gymnasium's set_state
        return self._obs()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self.ctrl[:] = np.asarray(actions, dtype=np.float64).reshape(self.n, -1)
        self.batch.step(nstep=self.frame_skip)
        obs = self._obs()
        # gymnasium's own termination condition, reported but not acted on
        terminated = ~(np.isfinite(obs).all(axis=1) & (np.abs(obs[:, 1]) <= 0.2))
        return obs, ip_reward(obs), terminated
