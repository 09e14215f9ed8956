"""MSRD (multi-strategy reward distillation) with Between-Class Discrimination (BCD), as FLAIR uses it.

Strategy j's reward is ``r_T(s) + r_S_j(s)``: a task reward r_T shared by all strategies plus a
strategy reward of its own. A strategy joins with what its AIRL trained (``add_strategy``): AIRL
trains r_S_j itself (with the same L2), and r_S_j, the shaping net h_j, the policy's value baseline
and the fusion buffer carry over, as in the authors' code (NOTES.md, Round 2). Each iteration, for
every strategy j:

1. roll out policy j (every strategy in one engine call); 10 discriminator steps on j's *pure*
   demonstration against policy samples (half this iteration's rollouts, half j's fusion buffer), AIRL's logit
   ``r_T(s) + r_S_j(s) + gamma_D h_j(s') - h_j(s) - log pi_j(a|s)`` and loss
   ``BCE + 0.01 sum r_S_j^2 + 1e-4 sum r_T^2`` (summed over the 32 + 32 samples, the authors'
   ``reduce_sum``; ``l2="mean"`` is the weaker variant we ran before); the strategy and shaping nets
   step every discriminator step (Adam 1e-3), the task reward's gradient is summed over all steps
   and strategies and applied once per iteration (Adam 1e-4): this is the distillation;
2. BCD (supplementary Lemma 1): for each other demonstration i with weight w_ij on strategy j,
   ``(exp(mean_t r_S_j(tau_i)) - w_ij * stopgrad(exp(mean_t r_S_j(tau_mj))))^2`` over trajectories
   tau_i of i and tau_mj of j's pure demonstration; 10 Adam steps (1e-4) on r_S_j only;
3. one TRPO step of policy j on ``r_T + r_S_j``.

``bcd=False`` gives the ablation of Table 6.

**The authors' training, as options** (``MSRDConfig.authors()``; each a ``cache.variant``, so ours keeps its
keys): ``bcd_optimiser="shared"``, BCD's steps through the discriminator's own Adam at ``bcd_lr``, as one TF1
``AdamOptimizer`` builds both steps in ``inverse_rl/models/dmsrd.py`` 152–167 (its moments and bias
correction shared, the BCD step scaled by the discriminator's gradients); ``adam_state="per_round"``, every
Adam rebuilt at each round, as their model is rebuilt at every arrival; ``bcd_others="one"``, one random other
demonstration per BCD step (``dmsrd.py`` 286–291) instead of all of them; ``bcd_loss="with_task"``, the Table 6
script's loss with the (stopped) task reward inside both exponentials (``dmsrd_ablation.py`` 139);
``logp="behaviour"``, a buffered sample's log pi from the policy that generated it (``imitation_learning.py``
30–31, 47), not the current one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import torch
from torch import nn

from flair_lib.base.cache import variant
from flair_lib.base.seeding import rng, seed_sequence, torch_generator
from flair_lib.irl.airl import AIRL, FusionBuffer, StateReward, policy_logp
from flair_lib.rl.policies import GaussianMLPPolicy, MixturePolicy
from flair_lib.rl.trpo import TRPO, TRPOConfig
from flair_lib.sim.rollout import rollout

# Bump when the same config, seed and inputs would distil other rewards; part of every lifelong
# run's key (tests/test_fingerprints.py fails until it is bumped).
MSRD_VERSION = 2  # 2: summed L2, strategies carried over from their AIRL, fusion buffers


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
    l2: str = "sum"  # how the L2 terms reduce over the batch: "sum" (the authors') or "mean"
    bcd: bool = True
    bcd_lr: float = 1e-4
    bcd_steps: int = 10
    gamma_d: float = 1.0
    reward_hidden: tuple[int, ...] = (32, 32)
    fusion_size: int = 10000  # trajectories per strategy (a strategy from AIRL brings its own)
    fusion_steps: int = 100
    trpo: TRPOConfig = field(default_factory=TRPOConfig)
    # the authors' choices beside ours (module docstring): each default is ours, the other value theirs
    bcd_optimiser: str = variant("own")  # "own": a separate Adam for BCD; "shared": the discriminator's
    adam_state: str = variant("kept")  # "kept" for the whole run; "per_round": rebuilt at every round
    bcd_others: str = variant("all")  # "all" other demonstrations every BCD step; "one" drawn at random
    bcd_loss: str = variant("strategy")  # "strategy": r_S_j only (the paper's Lemma 1); "with_task": + r_T
    logp: str = variant("current")  # log pi of a buffered sample: "current" policy or "behaviour" (stored)
    # what policy j is trained on: "combined", r_T + r_S_j (the paper's, and the authors'), or "task", r_T alone
    # (neither's: an experiment that keeps BCD's r_S_j out of the policies, Table 6's fall)
    policy_reward: str = variant("combined")
    # a full fusion buffer: "fifo" (ours) or "keep_old" (the authors', ``airl.FusionBuffer``); a strategy from
    # AIRL brings its buffer, which must evict the same way
    fusion_eviction: str = variant("fifo")

    def __post_init__(self):
        for name, allowed in OPTIONS.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name}: expected one of {allowed}, got {getattr(self, name)!r}")

    @classmethod
    def authors(cls, **changes) -> MSRDConfig:
        """MSRD + BCD as the authors' IP model trains (``inverse_rl/models/dmsrd.py``): the shared Adam rebuilt
        every round, one other demonstration per BCD step, behaviour log-probabilities, their fusion buffer's
        eviction, rllab's TRPO; the
        discriminator's 1e-3 and BCD's lr / 10 are already ours. Table 6's loss is ``bcd_loss="with_task"``."""
        return replace(cls().as_authors(), **changes)

    def as_authors(self) -> MSRDConfig:
        """This config with the authors' choices of ``authors`` (its budgets, sizes and ``bcd`` kept)."""
        return replace(self, bcd_optimiser="shared", adam_state="per_round", bcd_others="one", logp="behaviour",
                       fusion_eviction="keep_old", trpo=self.trpo.as_authors())


OPTIONS = {"l2": ("sum", "mean"), "bcd_optimiser": ("own", "shared"), "adam_state": ("kept", "per_round"),
           "bcd_others": ("all", "one"), "bcd_loss": ("strategy", "with_task"), "logp": ("current", "behaviour"),
           "policy_reward": ("combined", "task"), "fusion_eviction": FusionBuffer.EVICTIONS}


class MSRD:
    """MSRD + BCD over the strategies added so far.

    ``add_strategy`` adds a policy (trained in place from then on) with its AIRL's nets;
    ``set_demonstrations`` gives every demonstration so far as ``(states (N, H + 1, d), actions
    (N, H, a))``, ``weights`` (n_demos, K): each demonstration's mixture weights (one-hot for a
    strategy's pure demonstration), and ``pure[j]``: the index in ``demos`` of strategy j's pure
    demonstration; ``train(tag)`` runs ``cfg.iterations`` of MSRD + BCD."""

    def __init__(self, domain: str, obs_dim: int, act_dim: int, cfg: MSRDConfig, seed: int):
        self.domain, self.obs_dim, self.act_dim, self.cfg, self.seed = domain, obs_dim, act_dim, cfg, seed
        self.task = StateReward(obs_dim, cfg.reward_hidden, torch_generator(seed, "msrd-task"))
        self.task_opt = torch.optim.Adam(self.task.parameters(), lr=cfg.task_lr)
        self.policies: list[GaussianMLPPolicy] = []
        self.strategy, self.shaping = nn.ModuleList(), nn.ModuleList()
        self.strategy_opt: list[torch.optim.Adam] = []
        self.bcd_opt: list[torch.optim.Adam] = []
        self.trpo: list[TRPO] = []
        self.fusion: list[FusionBuffer] = []
        self.demos: list[tuple[np.ndarray, np.ndarray]] = []
        self.weights = np.zeros((0, 0))
        self.pure: list[int] = []

    def add_strategy(self, policy: GaussianMLPPolicy, airl: AIRL | None = None) -> None:
        """Strategy K: ``policy`` with its AIRL's reward (as r_S), shaping net, value baseline and
        fusion buffer; fresh nets (from the seed) without ``airl``."""
        j, cfg = len(self.policies), self.cfg
        if airl is not None:
            rs, h, fusion = airl.disc.reward, airl.disc.shaping, airl.fusion
        else:
            rs = StateReward(self.obs_dim, cfg.reward_hidden, torch_generator(self.seed, "msrd-strategy", j))
            h = StateReward(self.obs_dim, cfg.reward_hidden, torch_generator(self.seed, "msrd-shaping", j))
            fusion = FusionBuffer(cfg.fusion_size, cfg.fusion_steps, self.obs_dim, self.act_dim,
                                  cfg.logp == "behaviour", cfg.fusion_eviction)
        if (fusion.lp is not None) != (cfg.logp == "behaviour"):
            raise ValueError(f"MSRDConfig.logp is {cfg.logp!r} but strategy {j}'s fusion buffer (from its AIRL) "
                             f"{'keeps' if fusion.lp is not None else 'has no'} behaviour log-probabilities: "
                             "train the AIRL with the same logp")
        if fusion.eviction != cfg.fusion_eviction:
            raise ValueError(f"MSRDConfig.fusion_eviction is {cfg.fusion_eviction!r} but strategy {j}'s fusion buffer "
                             f"(from its AIRL) evicts {fusion.eviction!r}: train that AIRL with the same setting")
        self.policies.append(policy)
        self.strategy.append(rs)
        self.shaping.append(h)
        self.fusion.append(fusion)
        self.strategy_opt.append(self._adam(j))
        self.bcd_opt.append(torch.optim.Adam(rs.parameters(), lr=cfg.bcd_lr))
        trpo = TRPO(policy, cfg.trpo, generator=torch_generator(self.seed, "msrd-value", j))
        if airl is not None:
            trpo.value.load_state_dict(airl.trpo.value.state_dict())
        self.trpo.append(trpo)

    def _adam(self, j: int) -> torch.optim.Adam:
        """Strategy j's discriminator Adam (r_S_j and h_j); with ``bcd_optimiser="shared"`` BCD steps through it too."""
        nets = [*self.strategy[j].parameters(), *self.shaping[j].parameters()]
        return torch.optim.Adam(nets, lr=self.cfg.strategy_lr)

    def _fresh_optimisers(self) -> None:
        """Every Adam rebuilt with no moments (``adam_state="per_round"``: the authors' model is rebuilt at each
        arrival, its optimiser with it)."""
        self.task_opt = torch.optim.Adam(self.task.parameters(), lr=self.cfg.task_lr)
        self.strategy_opt = [self._adam(j) for j in range(len(self.policies))]
        self.bcd_opt = [torch.optim.Adam(rs.parameters(), lr=self.cfg.bcd_lr) for rs in self.strategy]

    def set_demonstrations(self, demos: list[tuple[np.ndarray, np.ndarray]], weights: np.ndarray,
                           pure: list[int]) -> None:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (len(demos), len(self.policies)):
            raise ValueError(f"weights: expected shape ({len(demos)}, {len(self.policies)}), got {w.shape}")
        if len(pure) != len(self.policies):
            raise ValueError(f"pure: expected one demonstration index per strategy ({len(self.policies)}), "
                             f"got {len(pure)}")
        self.demos, self.weights, self.pure = demos, w, list(pure)

    @torch.no_grad()
    def rewards(self, states: np.ndarray, j: int | None = None) -> np.ndarray:
        """r_T(s) (``j`` None) or r_T(s) + r_S_j(s) of states ``(..., d) -> (...)``."""
        s = torch.as_tensor(states, dtype=torch.float32)
        flat = s.reshape(-1, s.shape[-1])
        r = self.task(flat) + (self.strategy[j](flat) if j is not None else 0.0)
        return r.reshape(s.shape[:-1]).numpy()

    @torch.no_grad()
    def strategy_rewards(self, states: np.ndarray, combined: bool = False) -> np.ndarray:
        """r_S_j(s) of every strategy (``combined``: r_T + r_S_j), ``(..., d) -> (K, ...)``."""
        s = torch.as_tensor(states, dtype=torch.float32)
        flat = s.reshape(-1, s.shape[-1])
        base = self.task(flat) if combined else 0.0
        return torch.stack([net(flat) + base for net in self.strategy]).reshape(len(self.strategy),
                                                                               *s.shape[:-1]).numpy()

    def _l2(self, r: torch.Tensor) -> torch.Tensor:
        return (r ** 2).sum() if self.cfg.l2 == "sum" else (r ** 2).mean()

    def _disc_step(self, j: int, traj, r: np.random.Generator) -> float:
        cfg, b = self.cfg, self.cfg.disc_batch
        es, ea = self.demos[self.pure[j]]
        n, h = ea.shape[:2]
        ei, et = r.integers(0, n, size=b), r.integers(0, h, size=b)
        fusion = self.fusion[j]
        n_cur = b if fusion.size == 0 else b // 2
        pi, pt = r.integers(0, traj.n, size=n_cur), r.integers(0, traj.actions.shape[1], size=n_cur)
        ps, pa, ps2 = traj.states[pi, pt], traj.actions[pi, pt], traj.states[pi, pt + 1]
        flp = None
        if n_cur < b:
            fs, fa, fs2, flp = fusion.sample(b - n_cur, r)
            ps, pa, ps2 = np.concatenate([ps, fs]), np.concatenate([pa, fa]), np.concatenate([ps2, fs2])
        s = torch.as_tensor(np.concatenate([es[ei, et], ps]), dtype=torch.float32)
        s2 = torch.as_tensor(np.concatenate([es[ei, et + 1], ps2]), dtype=torch.float32)
        a = torch.as_tensor(np.concatenate([ea[ei, et], pa]), dtype=torch.float32)
        logp = policy_logp(self.policies[j], s, a, b + n_cur, flp)
        r_t, r_s = self.task(s), self.strategy[j](s)
        logits = r_t + r_s + cfg.gamma_d * self.shaping[j](s2) - self.shaping[j](s) - logp
        labels = torch.cat([torch.ones(b), torch.zeros(b)])
        loss = (nn.functional.binary_cross_entropy_with_logits(logits, labels)
                + cfg.strategy_l2 * self._l2(r_s) + cfg.task_l2 * self._l2(r_t))
        self.strategy_opt[j].zero_grad()  # the task reward's gradient is *not* zeroed: it accumulates
        loss.backward()
        self.strategy_opt[j].step()
        return float(((logits > 0).float() == labels).float().mean())

    def _mean_rewards(self, j: int, tau: torch.Tensor) -> torch.Tensor:
        """mean_t r_S_j(tau), plus the stopped mean_t r_T(tau) under ``bcd_loss="with_task"``."""
        r_s = self.strategy[j](tau).mean()
        if self.cfg.bcd_loss == "with_task":
            r_s = r_s + self.task(tau).mean().detach()
        return r_s

    def _bcd(self, j: int, r: np.random.Generator) -> float:
        """Lemma 1 on strategy j's reward against the other demonstrations (all, or one at random per step)."""
        cfg = self.cfg
        others = [i for i in range(len(self.demos)) if i != self.pure[j]]
        if not others or cfg.bcd_steps < 1:
            return 0.0
        # "shared": the discriminator's Adam at BCD's step size, as the authors' one TF1 optimiser fed lr / 10
        opt = self.strategy_opt[j] if cfg.bcd_optimiser == "shared" else self.bcd_opt[j]
        pure_states = self.demos[self.pure[j]][0]
        for _ in range(cfg.bcd_steps):
            tau_j = torch.as_tensor(pure_states[r.integers(0, len(pure_states))], dtype=torch.float32)
            with torch.no_grad():
                anchor = torch.exp(self._mean_rewards(j, tau_j))
            step = others if cfg.bcd_others == "all" else [others[r.integers(0, len(others))]]
            loss = torch.tensor(0.0)
            for i in step:
                st = self.demos[i][0]
                tau_i = torch.as_tensor(st[r.integers(0, len(st))], dtype=torch.float32)
                loss = loss + (torch.exp(self._mean_rewards(j, tau_i)) - self.weights[i, j] * anchor) ** 2
            opt.zero_grad()
            loss.backward()
            self._step(opt, cfg.bcd_lr)
        return float(loss.item())

    @staticmethod
    def _step(opt: torch.optim.Optimizer, lr: float) -> None:
        """One step of ``opt`` at ``lr``, its own step size restored after."""
        kept = [g["lr"] for g in opt.param_groups]
        for g in opt.param_groups:
            g["lr"] = lr
        opt.step()
        for g, v in zip(opt.param_groups, kept, strict=True):
            g["lr"] = v

    def iteration(self, i: int, tag: int = 0) -> dict[str, float]:
        """One MSRD + BCD iteration over every strategy; ``tag`` names the round (the lifelong loop:
        the demonstration after which it runs) so that every round draws its own streams."""
        cfg, e, k = self.cfg, self.cfg.episodes_per_iteration, len(self.policies)
        self.task_opt.zero_grad()
        accs, bcd, returns = [], [], []
        # every strategy's episodes in one engine call (a policy changes only by its own step below)
        everyone = rollout(self.domain, MixturePolicy.for_candidates(self.policies, np.eye(k), repeats=e), k * e,
                           seed_sequence(self.seed, "msrd-roll", tag, i))
        for j in range(k):
            traj = everyone.episodes(slice(j * e, (j + 1) * e))
            r = rng(self.seed, "msrd-disc", tag, i, j)
            accs += [self._disc_step(j, traj, r) for _ in range(cfg.disc_updates)]
            self.fusion[j].add(traj.states, traj.actions, r, self.policies[j])
            if cfg.bcd:
                bcd.append(self._bcd(j, r))
            paid = self.rewards(traj.observations, None if cfg.policy_reward == "task" else j)
            self.trpo[j].update(traj.states, traj.actions, paid,
                                generator=torch_generator(self.seed, "msrd-v", tag, i, j))
            returns.append(float(traj.returns.mean()))
        self.task_opt.step()  # once per iteration, with the gradient summed over all steps and strategies
        return {"return": float(np.mean(returns)), "disc_acc": float(np.mean(accs)),
                "bcd_loss": float(np.mean(bcd)) if bcd else 0.0}

    def train(self, tag: int = 0, start: int = 0, after: Callable[[int], None] | None = None,
              every: int = 25, desc: str | None = None) -> list[dict[str, float]]:
        """Iterations ``start`` to ``cfg.iterations - 1`` of round ``tag``; ``after(done)`` follows every
        ``every``-th but the last, where a caller checkpoints (``state()``) to resume from ``done``. ``desc``:
        a progress bar of that name over the iterations (none without)."""
        from flair_lib.base.progress import tqdm

        out = []
        if start == 0 and self.cfg.adam_state == "per_round":
            self._fresh_optimisers()
        with tqdm(total=self.cfg.iterations, initial=start, desc=desc, disable=desc is None, mininterval=2.0,
                  leave=False) as bar:
            for i in range(start, self.cfg.iterations):
                out.append(self.iteration(i, tag))
                bar.update()
                if after is not None and (i + 1) % every == 0 and i + 1 < self.cfg.iterations:
                    after(i + 1)
        return out

    # -- checkpoints: tensors and plain containers only (read back with weights_only=True) --
    def state(self) -> dict:
        return {"task": self.task.state_dict(), "task_opt": self.task_opt.state_dict(),
                "strategy": [m.state_dict() for m in self.strategy], "shaping": [m.state_dict() for m in self.shaping],
                "strategy_opt": [o.state_dict() for o in self.strategy_opt],
                "bcd_opt": [o.state_dict() for o in self.bcd_opt], "trpo": [t.state_dict() for t in self.trpo],
                "fusion": [f.state() for f in self.fusion]}

    def load_state(self, st: dict, policies: list[GaussianMLPPolicy]) -> None:
        """Restore a ``state()`` onto fresh strategies for ``policies`` (whose weights it also holds)."""
        for p in policies:
            self.add_strategy(p)
        self.task.load_state_dict(st["task"])
        self.task_opt.load_state_dict(st["task_opt"])
        for j in range(len(policies)):
            self.strategy[j].load_state_dict(st["strategy"][j])
            self.shaping[j].load_state_dict(st["shaping"][j])
            self.strategy_opt[j].load_state_dict(st["strategy_opt"][j])
            self.bcd_opt[j].load_state_dict(st["bcd_opt"][j])
            self.trpo[j].load_state_dict(st["trpo"][j])
            self.fusion[j].load_state(st["fusion"][j])
