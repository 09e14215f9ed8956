"""Experts to test the learning backbone against: TRPO on the domain's true (modified) reward.

``train_expert``: the expert, cached under a key of its declared version, configuration and seed;
training checkpoints and resumes. The expert is the *best* iterate of its run (the highest mean
return of a training batch, each batch rolled out by the policy before that iteration's update):
TRPO's last iterate can lie in a dip (Inverted Pendulum, book/settings.md). With a ``teacher``
(Lunar Lander: gymnasium's heuristic pilot), the first ``dagger_iterations`` are DAgger
(``flair_lib.rl.imitation``), the next ``value_warmup`` fit the value baseline alone, and TRPO
goes on from there. ``expert_snapshots``: policies along the run, log-spaced in iteration from the
untrained one, for the task-reward test sets. ``expert_demonstrations``: its trajectories as a ``DemoSet``
(stochastic and deterministic). ``random_return`` and ``normalised``: the 0 and 1 of returns.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from flair_lib.base import cache
from flair_lib.base.cache import declare_kind
from flair_lib.base.seeding import seed_sequence, torch_generator
from flair_lib.data import DemoSet
from flair_lib.data.domains import get_domain
from flair_lib.rl import training
from flair_lib.rl.imitation import DaggerData, fit_mean
from flair_lib.rl.policies import GaussianMLPPolicy, UniformRandomPolicy
from flair_lib.rl.trpo import TRPO, TRPOConfig, fit_value
from flair_lib.sim.controllers import get_teacher
from flair_lib.sim.envs import make_base
from flair_lib.sim.rollout import rollout

# Bump when the same config and seed would train other weights (TRPO, rollouts, policies, the
# domains' environments included); tests/test_fingerprints.py fails until one of these is bumped.
EXPERT_VERSION = declare_kind("expert", 2)  # 2: best iterate, snapshots, DAgger teacher
CHECKPOINT_EVERY = 10  # iterations between training checkpoints


@dataclass(frozen=True)
class ExpertConfig:
    iterations: int  # all of them: DAgger and value warm-up included
    episodes_per_iteration: int = 10
    policy_hidden: tuple[int, ...] = (32, 32)
    trpo: TRPOConfig = field(default_factory=TRPOConfig)
    teacher: str | None = None  # a controller of flair_lib.sim.controllers to start from by DAgger
    dagger_iterations: int = 8
    dagger_epochs: int = 20
    # the student's action std: at exp(-1) the landed lander's side engines keep firing and it never
    # comes to rest (measured: 0 of 10 episodes at rest; 19 of 20 at exp(-2))
    teacher_log_std: float = -2.0
    value_warmup: int = 5  # after DAgger: iterations that fit the value baseline before TRPO steps
    snapshots: int = 25  # policies kept along the run (log-spaced in iteration, the untrained one first)


def snapshot_iterations(iterations: int, n: int) -> list[int]:
    """``n`` iterations (at most, unique) log-spaced over ``0 .. iterations - 1``, 0 first: returns
    change fastest early in training, so the snapshots span failure to success."""
    if iterations < 1 or n < 1:
        return []
    if n >= iterations:
        return list(range(iterations))
    its = np.unique(np.round(np.geomspace(1, iterations, n)).astype(int) - 1)
    return [int(i) for i in its]


class ExpertTrainer:
    """TRPO on the environment's own reward (after DAgger from ``cfg.teacher``, if any)."""

    def __init__(self, domain: str, cfg: ExpertConfig, seed: int):
        s = get_domain(domain)
        self.domain, self.cfg, self.seed = domain, cfg, seed
        self.policy = GaussianMLPPolicy(s.obs_dim, s.act_dim, cfg.policy_hidden,
                                        init_log_std=cfg.teacher_log_std if cfg.teacher else 0.0,
                                        generator=torch_generator(seed, "expert-policy"))
        self.trpo = TRPO(self.policy, cfg.trpo, generator=torch_generator(seed, "expert-value"))
        self.teacher = get_teacher(cfg.teacher) if cfg.teacher else None
        self.dagger = DaggerData(s.obs_dim, s.act_dim)
        self.keep = set(snapshot_iterations(cfg.iterations, cfg.snapshots))
        self.snapshots: dict[int, dict] = {}  # iteration -> the policy before that iteration's update
        self.best: tuple[float, int, dict] | None = None  # (return, iteration, policy before its update)

    def _phase(self, i: int) -> str:
        if self.teacher is None:
            return "trpo"
        if i < self.cfg.dagger_iterations:
            return "dagger"
        return "value" if i < self.cfg.dagger_iterations + self.cfg.value_warmup else "trpo"

    def iteration(self, i: int) -> dict[str, float]:
        cfg = self.cfg
        traj = rollout(self.domain, self.policy, cfg.episodes_per_iteration, seed_sequence(self.seed, "expert-roll", i))
        ret = float(traj.returns.mean())
        before = {k: v.detach().clone() for k, v in self.policy.state_dict().items()}
        if i in self.keep:
            self.snapshots[i] = before
        if self.best is None or ret > self.best[0]:
            self.best = (ret, i, before)
        g, phase = torch_generator(self.seed, "expert-v", i), self._phase(i)
        stats: dict[str, float] = {}
        if phase == "dagger":
            if i == 0:  # the teacher's own states first, then the student's
                self.dagger.add(self.teacher, rollout(self.domain, self.teacher, cfg.episodes_per_iteration,
                                                      seed_sequence(self.seed, "expert-teacher")).observations)
            self.dagger.add(self.teacher, traj.observations)
            stats["imitation_loss"] = fit_mean(self.policy, self.dagger, cfg.dagger_epochs, g)
        elif phase == "value":
            fit_value(self.trpo, traj.states, traj.rewards, g)
        else:
            stats = self.trpo.update(traj.states, traj.actions, traj.rewards, generator=g)
        return {"return": ret, **stats}

    def state(self) -> dict:
        return {"trpo": self.trpo.state_dict(), "dagger": self.dagger.state(),
                "snapshots": {str(k): v for k, v in self.snapshots.items()},
                "best": None if self.best is None else {"return": self.best[0], "iteration": self.best[1],
                                                        "policy": self.best[2]}}

    def load_state(self, st: dict) -> None:
        self.trpo.load_state_dict(st["trpo"])
        self.dagger.load_state(st["dagger"])
        self.snapshots = {int(k): v for k, v in st["snapshots"].items()}
        b = st["best"]
        self.best = None if b is None else (float(b["return"]), int(b["iteration"]), b["policy"])


def expert_key(domain: str, cfg: ExpertConfig, seed: int) -> str:
    """The cache key of the expert ``train_expert`` returns (computed without training)."""
    return cache.artefact_key("expert", EXPERT_VERSION, {"domain": get_domain(domain), "config": cfg, "seed": seed})


def _build_or_load(domain: str, cfg: ExpertConfig, seed: int, progress: bool):
    def build(work):
        t = ExpertTrainer(domain, cfg, seed)
        hist = training.run(t, cfg.iterations, work / "checkpoint.pt", every=CHECKPOINT_EVERY,
                            desc=f"expert {domain}", show=("return",), progress=progress)
        its = sorted(t.snapshots)
        tensors = {"policy": t.best[2], "last": t.policy.state_dict()}
        tensors |= {f"snapshot{j}": t.snapshots[i] for j, i in enumerate(its)}
        return tensors, {"history": hist, "config": asdict(cfg), "domain": domain, "best_iteration": t.best[1],
                         "snapshot_iterations": its}

    return cache.load_or_build(cache.Entry("expert", expert_key(domain, cfg, seed)), build)


def train_expert(domain: str, cfg: ExpertConfig, seed: int, progress: bool = True):
    """``(policy, history, built)`` of the domain's expert (its best iterate); cached."""
    tensors, meta, built = _build_or_load(domain, cfg, seed, progress)
    s = get_domain(domain)
    policy = GaussianMLPPolicy.from_weights(tensors["policy"], s.obs_dim, s.act_dim, cfg.policy_hidden)
    return policy, meta["history"], built


def expert_snapshots(domain: str, cfg: ExpertConfig, seed: int,
                     progress: bool = True) -> tuple[list[GaussianMLPPolicy], list[int]]:
    """The policies kept along the expert's run and the iterations they are from (trains if needed)."""
    tensors, meta, _ = _build_or_load(domain, cfg, seed, progress)
    s = get_domain(domain)
    its = list(meta["snapshot_iterations"])
    pols = [GaussianMLPPolicy.from_weights(tensors[f"snapshot{j}"], s.obs_dim, s.act_dim, cfg.policy_hidden)
            for j in range(len(its))]
    return pols, its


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
