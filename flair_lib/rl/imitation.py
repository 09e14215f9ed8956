"""DAgger (Ross et al. 2011): fit a Gaussian policy's mean to a teacher on the states the policy
itself visits. The Lunar Lander expert starts here, from gymnasium's heuristic pilot
(``flair_lib.sim.controllers``), because TRPO on the fixed-horizon reward learns to hover.

Why by hand: the imitation package's DAgger owns its rollout loop and a stable-baselines policy;
ours is one regression on our engine's batched rollouts, a few lines.
"""

from __future__ import annotations

import numpy as np
import torch

from flair_lib.rl.policies import GaussianMLPPolicy


class DaggerData:
    """The aggregated (state, teacher action) pairs: ``states`` (M, d), ``actions`` (M, a)."""

    def __init__(self, obs_dim: int, act_dim: int):
        self.states = np.zeros((0, obs_dim), np.float32)
        self.actions = np.zeros((0, act_dim), np.float32)

    def add(self, teacher, observations: np.ndarray) -> None:
        """Label ``observations`` (N, H, d) with ``teacher``'s actions and keep them."""
        obs = np.asarray(observations, np.float32).reshape(-1, self.states.shape[1])
        self.states = np.concatenate([self.states, obs])
        self.actions = np.concatenate([self.actions, teacher.act(obs, deterministic=True)])

    def state(self) -> dict:
        return {"states": torch.from_numpy(self.states), "actions": torch.from_numpy(self.actions)}

    def load_state(self, st: dict) -> None:
        self.states, self.actions = st["states"].numpy(), st["actions"].numpy()


def fit_mean(policy: GaussianMLPPolicy, data: DaggerData, epochs: int, generator: torch.Generator,
             lr: float = 3e-3, minibatch: int = 1024) -> float:
    """Minibatch Adam on the squared error of the policy's mean action; returns the last batch's loss."""
    opt = torch.optim.Adam(policy.mean_net.parameters(), lr=lr)
    x, y = torch.as_tensor(data.states), torch.as_tensor(data.actions)
    loss = torch.tensor(0.0)
    for _ in range(epochs):
        perm = torch.randperm(len(x), generator=generator)
        for lo in range(0, len(x), minibatch):
            b = perm[lo:lo + minibatch]
            loss = ((policy(x[b]) - y[b]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return float(loss.detach())
