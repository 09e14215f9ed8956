"""MSRD (multi-strategy reward distillation) with Between-Class Discrimination (BCD), as FLAIR uses it.

Strategy j's reward is ``r_T(s) + r_S_j(s)``: a task reward r_T shared by all strategies plus a
strategy reward of its own. Each iteration, for every strategy j (NOTES.md):

1. roll out policy j; 10 discriminator steps on j's *pure* demonstration against those rollouts,
   AIRL's logit ``r_T(s) + r_S_j(s) + gamma_D h_j(s') - h_j(s) - log pi_j(a|s)`` and loss
   ``BCE + 0.01 mean r_S_j^2 + 1e-4 mean r_T^2``; the strategy and shaping nets step every
   discriminator step (Adam 1e-3), the task reward's gradient is summed over all steps and
   strategies and applied once per iteration (Adam 1e-4): this is the distillation;
2. BCD (supplementary Lemma 1): for each other demonstration i with weight w_ij on strategy j,
   ``(exp(mean_t r_S_j(tau_i)) - w_ij * stopgrad(exp(mean_t r_S_j(tau_mj))))^2`` over trajectories
   tau_i of i and tau_mj of j's pure demonstration; 10 Adam steps (1e-4) on r_S_j only;
3. one TRPO step of policy j on ``r_T + r_S_j``.

``bcd=False`` gives the ablation of Table 6.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from flair_lib.base.seeding import rng, seed_sequence, torch_generator
from flair_lib.irl.airl import StateReward
from flair_lib.rl.policies import GaussianMLPPolicy
from flair_lib.rl.trpo import TRPO, TRPOConfig
from flair_lib.sim.rollout import rollout

# Bump when the same config, seed and inputs would distil other rewards; part of every lifelong
# run's key (tests/test_fingerprints.py fails until it is bumped).
MSRD_VERSION = 1


@dataclass(frozen=True)
class MSRDConfig:
    iterations: int = 100
    episodes_per_iteration: int = 10
    disc_updates: int = 10
    disc_batch: int = 32
    strategy_lr: float = 1e-3
    task_lr: float = 1e-4
    strategy_l2: float = 0.01
    task_l2: float = 1e-4
    bcd: bool = True
    bcd_lr: float = 1e-4
    bcd_steps: int = 10
    gamma_d: float = 1.0
    reward_hidden: tuple[int, ...] = (32, 32)
    trpo: TRPOConfig = field(default_factory=TRPOConfig)


class MSRD:
    """MSRD + BCD over K strategies.

    ``policies``: the K strategy policies (trained in place); ``demos``: every demonstration so far as
    ``(states (N, H + 1, d), actions (N, H, a))``; ``weights`` (n_demos, K): each demonstration's
    mixture weights (one-hot for a strategy's pure demonstration); ``pure[j]``: the index in ``demos``
    of strategy j's pure demonstration."""

    def __init__(self, domain: str, policies: list[GaussianMLPPolicy], demos: list[tuple[np.ndarray, np.ndarray]],
                 weights: np.ndarray, pure: list[int], cfg: MSRDConfig, seed: int):
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (len(demos), len(policies)):
            raise ValueError(f"weights: expected shape ({len(demos)}, {len(policies)}), got {w.shape}")
        if len(pure) != len(policies):
            raise ValueError(f"pure: expected one demonstration index per strategy ({len(policies)}), got {len(pure)}")
        self.domain, self.policies, self.demos, self.weights, self.pure = domain, policies, demos, w, list(pure)
        self.cfg, self.seed = cfg, seed
        d = demos[0][0].shape[-1]
        self.task = StateReward(d, cfg.reward_hidden, torch_generator(seed, "msrd-task"))
        self.strategy = nn.ModuleList([StateReward(d, cfg.reward_hidden, torch_generator(seed, "msrd-strategy", j))
                                       for j in range(len(policies))])
        self.shaping = nn.ModuleList([StateReward(d, cfg.reward_hidden, torch_generator(seed, "msrd-shaping", j))
                                      for j in range(len(policies))])
        self.task_opt = torch.optim.Adam(self.task.parameters(), lr=cfg.task_lr)
        self.strategy_opt = [torch.optim.Adam([*self.strategy[j].parameters(), *self.shaping[j].parameters()],
                                              lr=cfg.strategy_lr) for j in range(len(policies))]
        self.bcd_opt = [torch.optim.Adam(self.strategy[j].parameters(), lr=cfg.bcd_lr) for j in range(len(policies))]
        self.trpo = [TRPO(p, cfg.trpo, generator=torch_generator(seed, "msrd-value", j))
                     for j, p in enumerate(policies)]

    @torch.no_grad()
    def rewards(self, states: np.ndarray, j: int | None = None) -> np.ndarray:
        """r_T(s) (``j`` None) or r_T(s) + r_S_j(s) of states ``(..., d) -> (...)``."""
        s = torch.as_tensor(states, dtype=torch.float32)
        flat = s.reshape(-1, s.shape[-1])
        r = self.task(flat) + (self.strategy[j](flat) if j is not None else 0.0)
        return r.reshape(s.shape[:-1]).numpy()

    @torch.no_grad()
    def strategy_rewards(self, states: np.ndarray) -> np.ndarray:
        """r_S_j(s) of every strategy, ``(..., d) -> (K, ...)``."""
        s = torch.as_tensor(states, dtype=torch.float32)
        flat = s.reshape(-1, s.shape[-1])
        return torch.stack([net(flat) for net in self.strategy]).reshape(len(self.strategy), *s.shape[:-1]).numpy()

    def _disc_step(self, j: int, traj, r: np.random.Generator) -> float:
        cfg, b = self.cfg, self.cfg.disc_batch
        es, ea = self.demos[self.pure[j]]
        n, h = ea.shape[:2]
        ei, et = r.integers(0, n, size=b), r.integers(0, h, size=b)
        pi, pt = r.integers(0, traj.n, size=b), r.integers(0, traj.actions.shape[1], size=b)
        s = torch.as_tensor(np.concatenate([es[ei, et], traj.states[pi, pt]]), dtype=torch.float32)
        s2 = torch.as_tensor(np.concatenate([es[ei, et + 1], traj.states[pi, pt + 1]]), dtype=torch.float32)
        a = torch.as_tensor(np.concatenate([ea[ei, et], traj.actions[pi, pt]]), dtype=torch.float32)
        with torch.no_grad():
            logp = self.policies[j].log_prob(s, a)
        r_t, r_s = self.task(s), self.strategy[j](s)
        logits = r_t + r_s + cfg.gamma_d * self.shaping[j](s2) - self.shaping[j](s) - logp
        labels = torch.cat([torch.ones(b), torch.zeros(b)])
        loss = (nn.functional.binary_cross_entropy_with_logits(logits, labels)
                + cfg.strategy_l2 * (r_s ** 2).mean() + cfg.task_l2 * (r_t ** 2).mean())
        self.strategy_opt[j].zero_grad()  # the task reward's gradient is *not* zeroed: it accumulates
        loss.backward()
        self.strategy_opt[j].step()
        return float(((logits > 0).float() == labels).float().mean())

    def _bcd(self, j: int, r: np.random.Generator) -> float:
        """Lemma 1 on strategy j's reward against every other demonstration."""
        others = [i for i in range(len(self.demos)) if i != self.pure[j]]
        if not others or self.cfg.bcd_steps < 1:
            return 0.0
        pure_states = self.demos[self.pure[j]][0]
        for _ in range(self.cfg.bcd_steps):
            tau_j = torch.as_tensor(pure_states[r.integers(0, len(pure_states))], dtype=torch.float32)
            with torch.no_grad():
                anchor = torch.exp(self.strategy[j](tau_j).mean())
            loss = torch.tensor(0.0)
            for i in others:
                st = self.demos[i][0]
                tau_i = torch.as_tensor(st[r.integers(0, len(st))], dtype=torch.float32)
                loss = loss + (torch.exp(self.strategy[j](tau_i).mean()) - self.weights[i, j] * anchor) ** 2
            self.bcd_opt[j].zero_grad()
            loss.backward()
            self.bcd_opt[j].step()
        return float(loss.item())

    def iteration(self, i: int) -> dict[str, float]:
        cfg = self.cfg
        self.task_opt.zero_grad()
        accs, bcd, returns = [], [], []
        for j, pol in enumerate(self.policies):
            traj = rollout(self.domain, pol, cfg.episodes_per_iteration, seed_sequence(self.seed, "msrd-roll", i, j))
            r = rng(self.seed, "msrd-disc", i, j)
            accs += [self._disc_step(j, traj, r) for _ in range(cfg.disc_updates)]
            if cfg.bcd:
                bcd.append(self._bcd(j, r))
            self.trpo[j].update(traj.states, traj.actions, self.rewards(traj.observations, j),
                                generator=torch_generator(self.seed, "msrd-v", i, j))
            returns.append(float(traj.returns.mean()))
        self.task_opt.step()  # once per iteration, with the gradient summed over all steps and strategies
        return {"return": float(np.mean(returns)), "disc_acc": float(np.mean(accs)),
                "bcd_loss": float(np.mean(bcd)) if bcd else 0.0}

    def state(self) -> dict:
        return {"task": self.task.state_dict(), "strategy": self.strategy.state_dict(),
                "shaping": self.shaping.state_dict(), "task_opt": self.task_opt.state_dict(),
                "strategy_opt": [o.state_dict() for o in self.strategy_opt],
                "bcd_opt": [o.state_dict() for o in self.bcd_opt], "trpo": [t.state_dict() for t in self.trpo]}

    def load_state(self, st: dict) -> None:
        self.task.load_state_dict(st["task"])
        self.strategy.load_state_dict(st["strategy"])
        self.shaping.load_state_dict(st["shaping"])
        self.task_opt.load_state_dict(st["task_opt"])
        for o, s in zip(self.strategy_opt, st["strategy_opt"], strict=True):
            o.load_state_dict(s)
        for o, s in zip(self.bcd_opt, st["bcd_opt"], strict=True):
            o.load_state_dict(s)
        for t, s in zip(self.trpo, st["trpo"], strict=True):
            t.load_state_dict(s)

