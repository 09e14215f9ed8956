"""The baselines of the main comparison (supplementary §3.4, Tables 4-5, Figure 7).

- **AIRL**: a policy and reward trained from scratch on each demonstration alone;
- **MSRD** (Chen et al. 2020, as the paper runs it): one static joint model of all demonstrations
  with their ground-truth strategy labels: a strategy per demonstration (one-hot weights), fresh
  policies and nets, a shared task reward, no BCD (BCD is FLAIR's).

"We calculate the number of environment episodes used by FLAIR, and train both AIRL and MSRD to the
same number of samples": ``matched_iterations`` turns FLAIR's count into iterations. Both record
the demonstration log-likelihood after every iteration, from which Figure 7 reads the episodes each
needs to reach FLAIR's. Trained models are cached (kind ``baseline``) and training resumes from its
checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flair_lib.base import cache
from flair_lib.base.cache import declare_kind
from flair_lib.base.seeding import torch_generator
from flair_lib.data.domains import get_domain
from flair_lib.irl.airl import AIRL, AIRLConfig, StateReward
from flair_lib.irl.msrd import MSRD, MSRDConfig
from flair_lib.rl import training
from flair_lib.rl.policies import GaussianMLPPolicy, mixture_log_likelihood

# Bump when the same settings, seed and demonstrations would train other baselines or record another
# history; part of every baseline's key.
BASELINE_VERSION = declare_kind("baseline", 1)
CHECKPOINT_EVERY = 10
ONE = np.ones(1)


def demo_log_likelihood(policy: GaussianMLPPolicy, states: np.ndarray, actions: np.ndarray) -> float:
    """The Table 4 log-likelihood of one demonstration (``states`` (N, H + 1, d), ``actions`` (N, H, a))
    under ``policy`` alone: the mixture metric with weight 1."""
    obs = states[:, :actions.shape[1]].reshape(-1, states.shape[-1])
    return mixture_log_likelihood([policy], ONE, obs, actions.reshape(-1, actions.shape[-1]))


def matched_iterations(flair_episodes: int, demonstrations: int, episodes_per_iteration: int) -> int:
    """Iterations of a baseline that spend FLAIR's ``flair_episodes`` over ``demonstrations``: AIRL
    per demonstration (``flair_episodes / n`` each), MSRD over all n strategies (n episodes batches
    of ``episodes_per_iteration`` an iteration); at least 1."""
    if flair_episodes < 0 or demonstrations < 1 or episodes_per_iteration < 1:
        raise ValueError(f"expected episodes >= 0 and positive counts, got {flair_episodes}, {demonstrations}, "
                         f"{episodes_per_iteration}")
    return max(1, round(flair_episodes / (demonstrations * episodes_per_iteration)))


class _TrackedAIRL:
    """AIRL whose every iteration also records the demonstration's log-likelihood (a ``Trainer``)."""

    def __init__(self, model: AIRL, states: np.ndarray, actions: np.ndarray):
        self.model, self.states, self.actions = model, states, actions

    def iteration(self, i: int) -> dict:
        stats = self.model.iteration(i)
        stats["log_likelihood"] = demo_log_likelihood(self.model.policy, self.states, self.actions)
        return stats

    def state(self) -> dict:
        return self.model.state()

    def load_state(self, st: dict) -> None:
        self.model.load_state(st)


@dataclass
class AIRLBaseline:
    """A trained AIRL baseline: its policy, reward net and per-iteration history."""

    policy: GaussianMLPPolicy
    reward_net: StateReward
    history: list[dict]
    episodes_per_iteration: int

    def strategy_reward(self, states: np.ndarray) -> np.ndarray:
        """Its learned reward r(s), ``(..., d) -> (...)``: AIRL's only reward is its strategy's."""
        import torch

        with torch.no_grad():
            s = torch.as_tensor(states, dtype=torch.float32)
            return self.reward_net(s.reshape(-1, s.shape[-1])).reshape(s.shape[:-1]).numpy()


def airl_baseline_key(domain: str, states: np.ndarray, actions: np.ndarray, cfg: AIRLConfig, seed: int) -> str:
    """The cache key of an AIRL baseline (kind ``baseline``), computed without training it."""
    return cache.artefact_key("baseline", BASELINE_VERSION, {"method": "airl", "domain": get_domain(domain),
                                                             "config": cfg, "seed": seed},
                              [cache.arrays_sha256(states, actions)])


def train_airl_baseline(domain: str, states: np.ndarray, actions: np.ndarray, cfg: AIRLConfig, seed: int,
                        progress: bool = True, label: str = "AIRL baseline") -> AIRLBaseline:
    """AIRL on one demonstration for ``cfg.iterations`` (cached; resumes from its checkpoint)."""
    key = airl_baseline_key(domain, states, actions, cfg, seed)
    model = AIRL(domain, states, actions, cfg, seed)

    def build(work):
        hist = training.run(_TrackedAIRL(model, states, actions), cfg.iterations, work / "checkpoint.pt",
                            every=CHECKPOINT_EVERY, desc=f"{label} {domain}", progress=progress)
        return ({"policy": model.policy.state_dict(), "reward": model.disc.reward.state_dict()}, {"history": hist})

    tensors, meta, _ = cache.load_or_build(cache.Entry("baseline", key), build)
    model.policy.load_state_dict(tensors["policy"])
    model.disc.reward.load_state_dict(tensors["reward"])
    return AIRLBaseline(model.policy, model.disc.reward, meta["history"], cfg.episodes_per_iteration)


class MSRDBaseline:
    """MSRD over ``demos`` (each ``(states (N, H + 1, d), actions (N, H, a))``), strategy j = demonstration
    j, from fresh policies (``policy`` gives their shape and initial std, as AIRL's); a ``Trainer``
    whose history holds every demonstration's log-likelihood under its own strategy."""

    def __init__(self, domain: str, demos: list[tuple[np.ndarray, np.ndarray]], cfg: MSRDConfig,
                 policy: AIRLConfig, seed: int):
        if cfg.bcd:
            raise ValueError("MSRD baseline: bcd must be False (Between-Class Discrimination is FLAIR's)")
        self.domain, self.demos, self.cfg, self.seed = domain, demos, cfg, seed
        d = get_domain(domain)
        self.policies = [GaussianMLPPolicy(d.obs_dim, d.act_dim, policy.policy_hidden, init_log_std=policy.init_log_std,
                                           generator=torch_generator(seed, "msrd-baseline-policy", j))
                         for j in range(len(demos))]
        self.msrd = self._fresh(add=True)

    def _fresh(self, add: bool) -> MSRD:
        d, n = get_domain(self.domain), len(self.demos)
        m = MSRD(self.domain, d.obs_dim, d.act_dim, self.cfg, self.seed)
        if add:
            for p in self.policies:
                m.add_strategy(p)
            m.set_demonstrations(self.demos, np.eye(n), list(range(n)))
        return m

    def iteration(self, i: int) -> dict:
        stats = self.msrd.iteration(i)
        stats["log_likelihoods"] = [demo_log_likelihood(p, s, a) for p, (s, a) in zip(self.policies, self.demos,
                                                                                          strict=True)]
        return stats

    def state(self) -> dict:
        return self.msrd.state()

    def load_state(self, st: dict) -> None:
        self.msrd = self._fresh(add=False)
        self.msrd.load_state(st, self.policies)
        n = len(self.demos)
        self.msrd.set_demonstrations(self.demos, np.eye(n), list(range(n)))


def msrd_baseline_key(domain: str, demos: list[tuple[np.ndarray, np.ndarray]], cfg: MSRDConfig, policy: AIRLConfig,
                      seed: int) -> str:
    """The cache key of an MSRD baseline (kind ``baseline``), computed without training it."""
    return cache.artefact_key("baseline", BASELINE_VERSION,
                              {"method": "msrd", "domain": get_domain(domain), "config": cfg,
                               "policy": {"hidden": policy.policy_hidden, "init_log_std": policy.init_log_std},
                               "seed": seed},
                              [cache.arrays_sha256(*[x for pair in demos for x in pair])])


def train_msrd_baseline(domain: str, demos: list[tuple[np.ndarray, np.ndarray]], cfg: MSRDConfig,
                        policy: AIRLConfig, seed: int, progress: bool = True) -> tuple[MSRD, list[dict]]:
    """``(msrd, history)``: the MSRD baseline trained for ``cfg.iterations`` (cached; resumes)."""
    key = msrd_baseline_key(domain, demos, cfg, policy, seed)
    trainer = MSRDBaseline(domain, demos, cfg, policy, seed)

    def build(work):
        hist = training.run(trainer, cfg.iterations, work / "checkpoint.pt", every=CHECKPOINT_EVERY,
                            desc=f"MSRD baseline {domain}", progress=progress)
        m = trainer.msrd
        tensors = {"task": m.task.state_dict(),
                   **{f"strategy_{j}": net.state_dict() for j, net in enumerate(m.strategy)},
                   **{f"policy_{j}": p.state_dict() for j, p in enumerate(trainer.policies)}}
        return tensors, {"history": hist}

    tensors, meta, _ = cache.load_or_build(cache.Entry("baseline", key), build)
    m = trainer.msrd
    m.task.load_state_dict(tensors["task"])
    for j, p in enumerate(trainer.policies):
        m.strategy[j].load_state_dict(tensors[f"strategy_{j}"])
        p.load_state_dict(tensors[f"policy_{j}"])
    return m, meta["history"]


def episodes_to_reach(log_likelihoods: np.ndarray, target: float, episodes_per_iteration: int) -> float:
    """Figure 7: the episodes after which a baseline's per-iteration log-likelihood
    (``log_likelihoods`` (iterations,), after iteration 1, 2, ...) first reaches ``target``; NaN if it
    never does within its budget."""
    ll = np.asarray(log_likelihoods, dtype=np.float64)
    hit = np.flatnonzero(ll >= target)
    return float((hit[0] + 1) * episodes_per_iteration) if hit.size else float("nan")
