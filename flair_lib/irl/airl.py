"""AIRL (Fu et al. 2018) with a state-only reward, as FLAIR uses it for every new strategy.

Discriminator:  D(s, a, s') = exp f / (exp f + pi(a|s)),   f(s, s') = r(s) + gamma_D h(s') - h(s),
so its logit is ``f - log pi(a|s)``, with ``log pi`` from the *current* policy for expert and policy
samples alike (``logp="behaviour"``: a buffered sample's from the policy that took it, the authors'
choice). r and h are 2 x 32 ReLU MLPs. The known pitfalls, and what we do:

- **gamma_D = 1**, as the original code (shaping telescopes within an episode);
- **the last next-state**: our episodes are fixed-horizon and the engine records s_H, so f at the
  last step uses the true s_H. The original code zero-padded it (h(0) instead of h(s_H)); we do not;
- **the reward the policy sees** is r(s_t) only: no environment reward (it is tracked for reporting,
  never used), no shaping term, no entropy bonus (entropy weight 0, the paper's setting).

Policy samples for the discriminator come half from the current iteration and half from the
*fusion* buffer of past trajectories (``fusion_size`` trajectories, each subsampled to
``fusion_steps`` steps to keep memory bounded).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import torch
from torch import nn

from flair_lib.base.cache import variant
from flair_lib.base.seeding import rng, seed_sequence, torch_generator
from flair_lib.rl.policies import GaussianMLPPolicy, mlp
from flair_lib.rl.trpo import TRPO, TRPOConfig
from flair_lib.sim.rollout import rollout


@dataclass(frozen=True)
class AIRLConfig:
    iterations: int = 600
    episodes_per_iteration: int = 10  # 10 x horizon steps, the paper's batch of 10,000 for IP
    disc_updates: int = 10
    disc_batch: int = 32  # expert and policy samples each
    # 1e-4, not 1e-3: at 1e-3 the IP discriminator saturates and the policy never learns (book/settings.md)
    disc_lr: float = 1e-4
    gamma_d: float = 1.0
    reward_hidden: tuple[int, ...] = (32, 32)
    fusion_size: int = 10000  # trajectories kept
    fusion_steps: int = 100  # steps kept per trajectory
    policy_hidden: tuple[int, ...] = (32, 32)
    # initial action std 0.61, not 1: at 1 the first IP policies flail and AIRL did not learn (book/settings.md)
    init_log_std: float = -0.5
    # "r": the policy is trained on r(s_t) (NOTES.md: the original code); "r_next": on r(s_t+1), the
    # state its action leads to (as gymnasium pays rewards); "logit": on the discriminator logit
    # f(s_t, s_t+1) - log pi(a_t|s_t) (the AIRL paper's policy objective)
    policy_reward: str = "r"
    # ``reward_l2 * sum(r(s)^2)`` over the discriminator batch's 2 x disc_batch states: 0 for AIRL
    # alone; FLAIR's new strategies train their strategy reward r_S with MSRD's L2 (the authors' code)
    reward_l2: float = 0.0
    trpo: TRPOConfig = field(default_factory=TRPOConfig)
    # log pi(a|s) of a fusion-buffer sample in the logit: "current" (ours, the AIRL paper's D) or "behaviour",
    # the policy's that took it, stored with it (the authors' ``imitation_learning.py`` 30–31, 47)
    logp: str = variant("current")
    # a full fusion buffer: "fifo" drops the oldest (ours) or "keep_old", the authors' (``FusionBuffer``)
    fusion_eviction: str = variant("fifo")

    def __post_init__(self):
        if self.fusion_eviction not in FusionBuffer.EVICTIONS:
            raise ValueError(f"fusion_eviction: expected one of {FusionBuffer.EVICTIONS}, got {self.fusion_eviction!r}")
        if self.policy_reward not in ("r", "r_next", "logit"):
            raise ValueError(f"policy_reward: expected 'r', 'r_next' or 'logit', got {self.policy_reward!r}")
        if self.logp not in ("current", "behaviour"):
            raise ValueError(f"logp: expected 'current' or 'behaviour', got {self.logp!r}")

    @classmethod
    def authors(cls, **changes) -> AIRLConfig:
        """AIRL as the authors' IP code trains a new strategy: the discriminator at 1e-3
        (``inverse_rl/algos/irl_batch_polopt.py`` 54), behaviour log-probabilities, their fusion buffer's eviction
        (``algos/dmsrd_algo.py`` 170), rllab's TRPO."""
        return replace(cls().as_authors(), **changes)

    def as_authors(self) -> AIRLConfig:
        """This config with the authors' choices of ``authors`` (its budgets, sizes and other settings kept)."""
        return replace(self, disc_lr=1e-3, logp="behaviour", fusion_eviction="keep_old", trpo=self.trpo.as_authors())


class StateReward(nn.Module):
    """r(s): ``(N, obs_dim) -> (N,)``."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...], generator: torch.Generator):
        super().__init__()
        self.net = mlp((obs_dim, *hidden, 1), "relu", generator)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        return self.net(s).squeeze(-1)


class AIRLDiscriminator(nn.Module):
    def __init__(self, obs_dim: int, cfg: AIRLConfig, generator: torch.Generator):
        super().__init__()
        self.reward = StateReward(obs_dim, cfg.reward_hidden, generator)
        self.shaping = StateReward(obs_dim, cfg.reward_hidden, generator)
        self.gamma_d = cfg.gamma_d

    def f(self, s: torch.Tensor, s_next: torch.Tensor) -> torch.Tensor:
        return self.reward(s) + self.gamma_d * self.shaping(s_next) - self.shaping(s)

    def logit(self, s, a, s_next, policy: GaussianMLPPolicy) -> torch.Tensor:
        with torch.no_grad():
            logp = policy.log_prob(s, a)
        return self.f(s, s_next) - logp


class FusionBuffer:
    """Past policy transitions: up to ``capacity`` trajectories, ``steps`` random steps of each; with
    ``logp``, also each step's log pi(a|s) under the policy that took it (the authors' behaviour log-probabilities).

    ``eviction`` once full: ``"fifo"`` overwrites the oldest transitions (ours); ``"keep_old"`` is the authors'
    ``RamFusionDistr.add_paths`` (``inverse_rl/models/fusion_manager.py`` 84-96): the new trajectories join the
    end of the list, then while it is over capacity one entry is dropped with probability proportional to its
    position + 1, so the newest are the likeliest to go and old ones stay. A slot holds one trajectory's steps."""

    EVICTIONS = ("fifo", "keep_old")

    def __init__(self, capacity: int, steps: int, obs_dim: int, act_dim: int, logp: bool = False,
                 eviction: str = "fifo"):
        if eviction not in self.EVICTIONS:
            raise ValueError(f"eviction: expected one of {self.EVICTIONS}, got {eviction!r}")
        self.capacity, self.steps, self.eviction = capacity, steps, eviction
        n = capacity * steps
        self.s = np.zeros((n, obs_dim), np.float32)
        self.a = np.zeros((n, act_dim), np.float32)
        self.s2 = np.zeros((n, obs_dim), np.float32)
        self.lp = np.zeros(n, np.float32) if logp else None
        self.size = 0  # transitions stored
        self.cursor = 0
        self.order = np.zeros(0, np.int64)  # keep_old: the slots in insertion order (oldest first)

    def add(self, states: np.ndarray, actions: np.ndarray, r: np.random.Generator,
            policy: GaussianMLPPolicy | None = None) -> None:
        """Keep ``steps`` random steps of each trajectory, states (n, H + 1, d), actions (n, H, a); a buffer with
        ``logp`` needs the ``policy`` that took them."""
        n, h = actions.shape[:2]
        k = min(self.steps, h)
        t = np.stack([r.choice(h, size=k, replace=False) for _ in range(n)])  # (n, k)
        rows = np.arange(n)[:, None]
        block = (states[rows, t].reshape(-1, states.shape[-1]), actions[rows, t].reshape(-1, actions.shape[-1]),
                 states[rows, t + 1].reshape(-1, states.shape[-1]))
        m = block[0].shape[0]
        if self.eviction == "fifo":
            idx = (self.cursor + np.arange(m)) % len(self.s)
        else:
            keep, idx = self._keep_old(n, k, r)
            block = tuple(x.reshape(n, k, -1)[keep].reshape(-1, x.shape[-1]) for x in block)
        self.s[idx], self.a[idx], self.s2[idx] = block
        if self.lp is not None:
            if policy is None:
                raise ValueError("FusionBuffer.add: a buffer that keeps log-probabilities needs the policy that acted")
            with torch.no_grad():
                self.lp[idx] = policy.log_prob(torch.as_tensor(block[0], dtype=torch.float32),
                                               torch.as_tensor(block[1], dtype=torch.float32)).numpy()
        if self.eviction == "fifo":
            self.cursor = int((self.cursor + m) % len(self.s))
            self.size = int(min(self.size + m, len(self.s)))

    def _keep_old(self, n: int, k: int, r: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """The authors' eviction for ``n`` new trajectories of ``k`` steps: which of them stay (bool (n,)) and
        the rows they go to. Written by hand: each drop depends on the list the last one left, so the loop
        (at most ``n`` drops of one draw each) cannot be one vectorised call."""
        slots = len(self.s) // k
        if self.size and self.size != len(self.order) * k:
            raise ValueError(f"FusionBuffer: keep_old slots hold {self.size // max(len(self.order), 1)} steps, "
                             f"these trajectories {k}")
        ids = list(self.order) + [-1 - j for j in range(n)]  # negative: the j-th new trajectory
        while len(ids) > slots:
            p = np.arange(1, len(ids) + 1, dtype=np.float64)
            ids.pop(int(r.choice(len(ids), p=p / p.sum())))
        free = iter(sorted(set(range(len(ids))) - {i for i in ids if i >= 0}))
        placed = {j: next(free) for j in sorted(-1 - i for i in ids if i < 0)}
        self.order = np.array([i if i >= 0 else placed[-1 - i] for i in ids], np.int64)
        self.size = len(ids) * k
        keep = np.zeros(n, bool)
        keep[list(placed)] = True
        idx = (np.array([placed[j] for j in sorted(placed)], np.int64)[:, None] * k + np.arange(k)).reshape(-1)
        return keep, idx

    def sample(self, n: int, r: np.random.Generator):
        """``n`` stored transitions at random: (s, a, s', log pi at the time, or None without ``logp``)."""
        i = r.integers(0, self.size, size=n)
        return self.s[i], self.a[i], self.s2[i], (None if self.lp is None else self.lp[i])

    def state(self) -> dict:
        st = {"s": torch.from_numpy(self.s[: self.size].copy()), "a": torch.from_numpy(self.a[: self.size].copy()),
              "s2": torch.from_numpy(self.s2[: self.size].copy()), "cursor": self.cursor,
              "capacity": self.capacity, "steps": self.steps}
        if self.lp is not None:
            st["lp"] = torch.from_numpy(self.lp[: self.size].copy())
        if self.eviction == "keep_old":
            st["order"] = torch.from_numpy(self.order.copy())
        return st

    def load_state(self, st: dict) -> None:
        """Restore a ``state()``, with its capacity and steps (a strategy's buffer comes from its AIRL,
        whose sizes may differ from MSRD's; states saved before they were recorded keep this buffer's)."""
        if "capacity" in st and (st["capacity"], st["steps"]) != (self.capacity, self.steps):
            self.__init__(int(st["capacity"]), int(st["steps"]), self.s.shape[1], self.a.shape[1],
                          self.lp is not None, self.eviction)
        if self.lp is not None and "lp" not in st:
            raise ValueError("FusionBuffer.load_state: this buffer keeps behaviour log-probabilities (logp="
                             "'behaviour') but the saved one has none; train it again under the same setting")
        n = st["s"].shape[0]
        self.s[:n], self.a[:n], self.s2[:n] = st["s"].numpy(), st["a"].numpy(), st["s2"].numpy()
        if self.lp is not None:
            self.lp[:n] = st["lp"].numpy()
        self.size, self.cursor = n, int(st["cursor"])
        if self.eviction == "keep_old":
            if "order" not in st:
                raise ValueError("FusionBuffer.load_state: this buffer evicts as the authors' (keep_old) but the saved "
                                 "one has no slot order; train it again under the same setting")
            self.order = st["order"].numpy().astype(np.int64)

    def tensors(self) -> tuple[dict[str, torch.Tensor], int]:
        """``({"s", "a", "s2"[, "lp"]}, cursor)``: the stored transitions, for a cache entry."""
        st = self.state()
        return {k: st[k] for k in ("s", "a", "s2", "lp", "order") if k in st}, int(st["cursor"])


def policy_logp(policy: GaussianMLPPolicy, s: torch.Tensor, a: torch.Tensor, n_current: int,
                buffered: np.ndarray | None) -> torch.Tensor:
    """log pi(a|s) of a discriminator batch whose last ``len(buffered)`` rows come from a fusion buffer: the
    current policy's for every row, or, with ``buffered`` (the behaviour log-probabilities), the stored ones for
    those rows (the rows before them, expert and this iteration's samples, are scored by the current policy,
    which is this iteration's behaviour policy)."""
    with torch.no_grad():
        if buffered is None:
            return policy.log_prob(s, a)
        head = policy.log_prob(s[:n_current], a[:n_current])
        return torch.cat([head, torch.as_tensor(buffered, dtype=head.dtype)])


def expert_transitions(states: np.ndarray, actions: np.ndarray):
    """(s, a, s') of demonstration trajectories: states (N, H + 1, d), actions (N, H, a)."""
    d, a = states.shape[-1], actions.shape[-1]
    return (states[:, :-1].reshape(-1, d).astype(np.float32), actions.reshape(-1, a).astype(np.float32),
            states[:, 1:].reshape(-1, d).astype(np.float32))


class AIRL:
    """AIRL on one set of demonstrations (AIRL Single: one demonstration; AIRL Batch: all pooled).

    ``demo_states`` (N, H + 1, obs_dim) and ``demo_actions`` (N, H, act_dim) of the demonstrations."""

    def __init__(self, domain: str, demo_states: np.ndarray, demo_actions: np.ndarray, cfg: AIRLConfig, seed: int):
        self.domain, self.cfg, self.seed = domain, cfg, seed
        obs_dim, act_dim = demo_states.shape[-1], demo_actions.shape[-1]
        self.expert = expert_transitions(demo_states, demo_actions)
        self.policy = GaussianMLPPolicy(obs_dim, act_dim, cfg.policy_hidden, init_log_std=cfg.init_log_std,
                                        generator=torch_generator(seed, "airl-policy"))
        self.trpo = TRPO(self.policy, cfg.trpo, generator=torch_generator(seed, "airl-value"))
        self.disc = AIRLDiscriminator(obs_dim, cfg, torch_generator(seed, "airl-disc"))
        self.disc_opt = torch.optim.Adam(self.disc.parameters(), lr=cfg.disc_lr)
        self.fusion = FusionBuffer(cfg.fusion_size, cfg.fusion_steps, obs_dim, act_dim, cfg.logp == "behaviour",
                                   cfg.fusion_eviction)

    @torch.no_grad()
    def reward(self, states: np.ndarray) -> np.ndarray:
        """The learned reward r(s) of every state, ``(..., obs_dim) -> (...)``."""
        s = torch.as_tensor(states, dtype=torch.float32)
        return self.disc.reward(s.reshape(-1, s.shape[-1])).reshape(s.shape[:-1]).numpy()

    def _disc_step(self, traj, r: np.random.Generator) -> tuple[float, float]:
        b = self.cfg.disc_batch
        ei = r.integers(0, len(self.expert[0]), size=b)
        es, ea, es2 = (x[ei] for x in self.expert)
        n_cur = b if self.fusion.size == 0 else b // 2
        ci, ct = r.integers(0, traj.n, size=n_cur), r.integers(0, traj.actions.shape[1], size=n_cur)
        ps, pa, ps2 = traj.states[ci, ct], traj.actions[ci, ct], traj.states[ci, ct + 1]
        flp = None
        if n_cur < b:
            fs, fa, fs2, flp = self.fusion.sample(b - n_cur, r)
            ps, pa, ps2 = np.concatenate([ps, fs]), np.concatenate([pa, fa]), np.concatenate([ps2, fs2])
        s = torch.as_tensor(np.concatenate([es, ps]))
        a = torch.as_tensor(np.concatenate([ea, pa]))
        s2 = torch.as_tensor(np.concatenate([es2, ps2]))
        labels = torch.cat([torch.ones(b), torch.zeros(b)])
        logp = policy_logp(self.policy, s, a, b + n_cur, flp)
        r_s = self.disc.reward(s)
        logits = r_s + self.disc.gamma_d * self.disc.shaping(s2) - self.disc.shaping(s) - logp
        loss = nn.functional.binary_cross_entropy_with_logits(logits, labels)
        if self.cfg.reward_l2:
            loss = loss + self.cfg.reward_l2 * (r_s ** 2).sum()
        self.disc_opt.zero_grad()
        loss.backward()
        self.disc_opt.step()
        acc = ((logits > 0).float() == labels).float().mean()
        return float(loss.item()), float(acc.item())

    @torch.no_grad()
    def _logit_reward(self, traj) -> np.ndarray:
        n, h, d = traj.observations.shape
        s = torch.as_tensor(traj.observations.reshape(-1, d))
        s2 = torch.as_tensor(traj.next_observations.reshape(-1, d))
        a = torch.as_tensor(traj.actions.reshape(n * h, -1))
        return self.disc.logit(s, a, s2, self.policy).reshape(n, h).numpy()

    def iteration(self, i: int) -> dict[str, float]:
        cfg = self.cfg
        traj = rollout(self.domain, self.policy, cfg.episodes_per_iteration, seed_sequence(self.seed, "airl-roll", i))
        r = rng(self.seed, "airl-disc", i)
        losses, accs = zip(*(self._disc_step(traj, r) for _ in range(cfg.disc_updates)), strict=True)
        self.fusion.add(traj.states, traj.actions, r, self.policy)
        learned = self.reward(traj.observations)  # (N, H): r(s_t)
        policy_reward = {"r": lambda: learned, "r_next": lambda: self.reward(traj.next_observations),
                         "logit": lambda: self._logit_reward(traj)}[cfg.policy_reward]()
        stats = self.trpo.update(traj.states, traj.actions, policy_reward,
                                 generator=torch_generator(self.seed, "airl-v", i))
        true = traj.rewards.reshape(-1)
        corr = float(np.corrcoef(learned.reshape(-1), true)[0, 1]) if true.std() > 0 and learned.std() > 0 else 0.0
        return {"return": float(traj.returns.mean()), "disc_loss": float(np.mean(losses)),
                "disc_acc": float(np.mean(accs)), "reward_corr": corr, "learned_return": float(learned.sum(1).mean()),
                **stats}

    def state(self) -> dict:
        return {"trpo": self.trpo.state_dict(), "disc": self.disc.state_dict(),
                "disc_opt": self.disc_opt.state_dict(), "fusion": self.fusion.state()}

    def load_state(self, st: dict) -> None:
        self.trpo.load_state_dict(st["trpo"])
        self.disc.load_state_dict(st["disc"])
        self.disc_opt.load_state_dict(st["disc_opt"])
        self.fusion.load_state(st["fusion"])
