"""Experts to test the learning backbone against: TRPO on the domain's true (modified) reward.

``train_expert``: the expert, cached under a key of its declared version, configuration and seed;
training checkpoints and resumes. ``expert_demonstrations``: its trajectories as a ``DemoSet``
(stochastic and deterministic). ``random_return`` and ``normalised``: the 0 and 1 of returns.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from flair_lib.base import cache
from flair_lib.base.seeding import seed_sequence, torch_generator
from flair_lib.data import DemoSet
from flair_lib.data.domains import get_domain
from flair_lib.rl import training
from flair_lib.rl.policies import GaussianMLPPolicy, UniformRandomPolicy
from flair_lib.rl.trpo import TRPO, TRPOConfig
from flair_lib.sim.envs import make_base
from flair_lib.sim.rollout import rollout

# Bump when the same config and seed would train other weights (TRPO, rollouts, policies, the
# domains' environments included); tests/test_fingerprints.py fails until one of these is bumped.
EXPERT_VERSION = 1
CHECKPOINT_EVERY = 10  # iterations between training checkpoints


@dataclass(frozen=True)
class ExpertConfig:
    iterations: int
    episodes_per_iteration: int = 10
    policy_hidden: tuple[int, ...] = (32, 32)
    trpo: TRPOConfig = field(default_factory=TRPOConfig)


class ExpertTrainer:
    """TRPO on the environment's own reward."""

    def __init__(self, domain: str, cfg: ExpertConfig, seed: int):
        s = get_domain(domain)
        self.domain, self.cfg, self.seed = domain, cfg, seed
        self.policy = GaussianMLPPolicy(s.obs_dim, s.act_dim, cfg.policy_hidden,
                                        generator=torch_generator(seed, "expert-policy"))
        self.trpo = TRPO(self.policy, cfg.trpo, generator=torch_generator(seed, "expert-value"))

    def iteration(self, i: int) -> dict[str, float]:
        traj = rollout(self.domain, self.policy, self.cfg.episodes_per_iteration,
                       seed_sequence(self.seed, "expert-roll", i))
        stats = self.trpo.update(traj.states, traj.actions, traj.rewards,
                                 generator=torch_generator(self.seed, "expert-v", i))
        return {"return": float(traj.returns.mean()), **stats}

    def state(self) -> dict:
        return self.trpo.state_dict()

    def load_state(self, st: dict) -> None:
        self.trpo.load_state_dict(st)


def expert_key(domain: str, cfg: ExpertConfig, seed: int) -> str:
    """The cache key of the expert ``train_expert`` returns (computed without training)."""
    return cache.artefact_key("expert", EXPERT_VERSION, {"domain": get_domain(domain), "config": cfg, "seed": seed})


def train_expert(domain: str, cfg: ExpertConfig, seed: int, progress: bool = True):
    """``(policy, history, built)`` of the domain's expert; cached."""
    entry = cache.Entry("expert", expert_key(domain, cfg, seed))

    def build(work):
        t = ExpertTrainer(domain, cfg, seed)
        hist = training.run(t, cfg.iterations, work / "checkpoint.pt", every=CHECKPOINT_EVERY,
                            desc=f"expert {domain}", show=("return",), progress=progress)
        return {"policy": t.policy.state_dict()}, {"history": hist, "config": asdict(cfg), "domain": domain}

    tensors, meta, built = cache.load_or_build(entry, build)
    s = get_domain(domain)
    policy = GaussianMLPPolicy.from_weights(tensors["policy"], s.obs_dim, s.act_dim, cfg.policy_hidden)
    return policy, meta["history"], built


def random_return(domain: str, episodes: int, seed: int) -> float:
    """Mean return of uniformly random actions: the 0 of normalised returns."""
    space = make_base(domain).action_space
    return float(rollout(domain, UniformRandomPolicy(space.low, space.high), episodes,
                         seed_sequence(seed, "random-return")).returns.mean())


def reference_returns(domain: str, expert: GaussianMLPPolicy, episodes: int, seed: int) -> tuple[float, float]:
    """``(random, expert)``: the mean returns that are 0 and 1 of normalised returns, from
    ``episodes`` rollouts of uniformly random actions and of ``expert`` (each its own stream)."""
    exp = rollout(domain, expert, episodes, seed_sequence(seed, "eval-expert", domain)).returns.mean()
    return random_return(domain, episodes, seed), float(exp)


def normalised(ret: float, random: float, expert: float) -> float:
    return (ret - random) / (expert - random)


def expert_demonstrations(domain: str, policy: GaussianMLPPolicy, n_demos: int, trajectories: int, seed: int,
                          name: str) -> DemoSet:
    """``n_demos`` demonstrations of ``trajectories`` fixed-horizon trajectories each; the first half
    stochastic, the second half deterministic (the policy's mean action)."""
    obs, nxt, act, rew, idx, modes = [], [], [], [], [], []
    for d in range(n_demos):
        det = d >= (n_demos + 1) // 2
        tr = rollout(domain, policy, trajectories, seed_sequence(seed, "demo", d), deterministic=det)
        obs.append(tr.observations)
        nxt.append(tr.next_observations)
        act.append(tr.actions)
        rew.append(tr.rewards)
        idx.append(np.full(trajectories, d))
        modes.append("deterministic" if det else "stochastic")
    return DemoSet(
        name=name, domain=domain, observations=np.concatenate(obs), next_observations=np.concatenate(nxt),
        actions=np.concatenate(act), rewards=np.concatenate(rew), demo_index=np.concatenate(idx),
        returns=np.concatenate(rew).sum(axis=1), strategy_labels=modes,
        provenance={"source": "flair_lib.rl.experts.expert_demonstrations (TRPO expert on the true reward)",
                    "seed": seed},
    )
