"""Heterogeneous demonstrations: DIAYN skills that also solve the task (supplementary §3.2).

K skill policies are trained together. Each step of skill z earns

    r_t = r_env(s_t, a_t) + lambda * (log q(z | s_t+1) - log p(z)),    p(z) = 1 / K,

where q is a skill discriminator (an MLP over states, trained by cross-entropy to tell the skills
apart): the environment term keeps every skill solving the task, the diversity term pays a skill for
visiting states the other skills do not. Every skill rolls out in the same batched engine call (a
``MixturePolicy`` with one-hot weights) and takes its own TRPO step.

Ours, and why: each skill is its *own* Gaussian MLP rather than one network conditioned on z (the
DIAYN paper's choice), so that a skill is directly a ``GaussianMLPPolicy`` that the mixture,
AIRL and KL code take as they are, and skills share no representation that would pull them
together. The optimiser is the project's TRPO (on-policy, batched rollouts), not an off-policy
learner: rollouts are our cheap step, and one optimiser for experts, AIRL and skills keeps one code
path to trust.

The task-reward test set (``record_test_set``) needs policies from failure to success: half are
snapshots of a run learning the task from scratch, half snapshots of the skills during training.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from flair_lib.base import cache
from flair_lib.base.cache import declare_kind
from flair_lib.base.seeding import rng, seed_sequence, torch_generator
from flair_lib.data import DemoSet
from flair_lib.data.domains import get_domain
from flair_lib.rl import training
from flair_lib.rl.policies import GaussianMLPPolicy, MixturePolicy, mlp
from flair_lib.rl.trpo import TRPO, TRPOConfig, fit_value
from flair_lib.sim.rollout import Trajectories, rollout

# Bump when the same config, seed and inputs would make other skills or other recorded arrays;
# tests/test_fingerprints.py fails until the right one is bumped.
SKILLS_VERSION = declare_kind("skills", 1)
# test_set 2: from scratch too; diayn and scalability 2: skills selected over 20 rollouts, most-passing fallback;
# diayn 3: failing trajectories re-rolled
SET_VERSIONS = {w: declare_kind(f"set-{w}", v) for w, v in {"diayn": 3, "test_set": 2, "scalability": 2}.items()}


@dataclass(frozen=True)
class SkillConfig:
    iterations: int
    skills: int = 10
    episodes_per_skill: int = 2  # per iteration, so one TRPO batch per skill
    diversity_weight: float = 1.0  # lambda, per step, in units of the domain's reward
    disc_hidden: tuple[int, ...] = (64, 64)
    disc_lr: float = 1e-3
    disc_updates: int = 20
    disc_batch: int = 512
    policy_hidden: tuple[int, ...] = (32, 32)
    init_log_std: float = -0.5  # as AIRL's policies (flair_lib.irl.airl)
    snapshot_every: int = 10  # iterations between the snapshots the test set is rolled out from
    # skills start from the domain's TRPO expert (trained on the true reward) and their value
    # baselines are fitted for ``value_warmup`` iterations before the first policy step; see the
    # module docstring for why
    warm_start: bool = True
    value_warmup: int = 5
    # ten times smaller than the paper's 0.01: warm-started IP skills fell over at 0.01 (book/settings.md)
    trpo: TRPOConfig = field(default_factory=lambda: TRPOConfig(max_kl=0.001))
    horizon: int | None = None  # None: the domain's fixed horizon (shorter only in tests)


class SkillTrainer:
    """DIAYN + environment reward; ``iteration(i)`` is one rollout of every skill and one update of
    the discriminator and of every skill's policy."""

    def __init__(self, domain: str, cfg: SkillConfig, seed: int, init: GaussianMLPPolicy | None = None):
        s = get_domain(domain)
        self.domain, self.cfg, self.seed = domain, cfg, seed
        self.policies = [GaussianMLPPolicy(s.obs_dim, s.act_dim, cfg.policy_hidden, init_log_std=cfg.init_log_std,
                                           generator=torch_generator(seed, "skill-policy", k))
                         for k in range(cfg.skills)]
        if cfg.warm_start:
            if init is None:
                raise ValueError("SkillConfig.warm_start: expected the expert policy as `init`, got None")
            for p in self.policies:
                p.load_state_dict(init.state_dict())
        self.trpo = [TRPO(p, cfg.trpo, generator=torch_generator(seed, "skill-value", k))
                     for k, p in enumerate(self.policies)]
        self.disc = mlp((s.obs_dim, *cfg.disc_hidden, cfg.skills), "relu", torch_generator(seed, "skill-disc"))
        self.disc_opt = torch.optim.Adam(self.disc.parameters(), lr=cfg.disc_lr)
        self.snapshots: list[dict[str, torch.Tensor]] = []  # one flat state dict per (snapshot, skill)

    def skill_of_episode(self) -> np.ndarray:
        return np.repeat(np.arange(self.cfg.skills), self.cfg.episodes_per_skill)

    @torch.no_grad()
    def diversity_reward(self, next_states: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``log q(z | s') - log p(z)`` for next states (N, H, d) of episodes whose skills are z (N,)."""
        n, h, d = next_states.shape
        logq = torch.log_softmax(self.disc(torch.as_tensor(next_states.reshape(-1, d))), -1).reshape(n, h, -1)
        picked = logq[torch.arange(n)[:, None], torch.arange(h)[None, :], torch.as_tensor(z)[:, None]]
        return picked.numpy() + np.log(self.cfg.skills)

    def _disc_update(self, states: np.ndarray, z: np.ndarray, r: np.random.Generator) -> float:
        n, h, d = states.shape
        flat = torch.as_tensor(states.reshape(-1, d))
        labels = torch.as_tensor(np.repeat(z, h))
        acc = 0.0
        for _ in range(self.cfg.disc_updates):
            i = torch.as_tensor(r.integers(0, len(flat), size=self.cfg.disc_batch))
            logits = self.disc(flat[i])
            loss = nn.functional.cross_entropy(logits, labels[i])
            self.disc_opt.zero_grad()
            loss.backward()
            self.disc_opt.step()
            acc = float((logits.argmax(-1) == labels[i]).float().mean())
        return acc

    def iteration(self, i: int) -> dict[str, float]:
        cfg, e = self.cfg, self.cfg.episodes_per_skill
        z = self.skill_of_episode()
        policy = MixturePolicy.for_candidates(self.policies, np.eye(cfg.skills), repeats=e)
        traj = rollout(self.domain, policy, cfg.skills * e, seed_sequence(self.seed, "skill-roll", i),
                       horizon=cfg.horizon)
        div = self.diversity_reward(traj.next_observations, z)
        reward = traj.rewards + cfg.diversity_weight * div
        acc = self._disc_update(traj.next_observations, z, rng(self.seed, "skill-disc", i))
        for k, opt in enumerate(self.trpo):
            sl = slice(k * e, (k + 1) * e)
            g = torch_generator(self.seed, "skill-v", i, k)
            if i < cfg.value_warmup:
                fit_value(opt, traj.states[sl], reward[sl], g)
            else:
                opt.update(traj.states[sl], traj.actions[sl], reward[sl], generator=g)
        if (i + 1) % cfg.snapshot_every == 0:
            self.snapshots += [{k: v.detach().clone() for k, v in p.state_dict().items()} for p in self.policies]
        per_skill = traj.returns.reshape(cfg.skills, e).mean(1)
        return {"return": float(per_skill.mean()), "worst_skill_return": float(per_skill.min()),
                "diversity": float(div.mean()), "disc_acc": acc}

    def state(self) -> dict:
        return {"trpo": [t.state_dict() for t in self.trpo], "disc": self.disc.state_dict(),
                "disc_opt": self.disc_opt.state_dict(), "snapshots": self.snapshots}

    def load_state(self, st: dict) -> None:
        for t, s in zip(self.trpo, st["trpo"], strict=True):
            t.load_state_dict(s)
        self.disc.load_state_dict(st["disc"])
        self.disc_opt.load_state_dict(st["disc_opt"])
        self.snapshots = list(st["snapshots"])


@dataclass
class Skills:
    """Trained skill policies, the snapshots taken during training and the training history."""

    domain: str
    policies: list[GaussianMLPPolicy]
    snapshots: list[GaussianMLPPolicy]  # in training order, skills within a snapshot in order
    history: list[dict[str, float]]
    key: str  # the cache key: the provenance of everything made from these skills
    snapshot_every: int = 1  # training iterations between snapshots
    # per skill, the index into ``snapshots`` that ``policies`` holds (-1: the final policy); see
    # ``flair_lib.demos.selection.select_successful``
    selected: list[int] | None = None
    # (random, expert) mean returns: the 0 and 1 of the normalised return selection and re-rolls judge by
    reference: tuple[float, float] | None = None


def skills_key(domain: str, cfg: SkillConfig, seed: int, init_key: str | None) -> str:
    """The cache key of ``train_skills``' skills; ``init_key`` names the policy they start from
    (the expert's key, or the sha256 of its weights)."""
    inputs = [init_key] if cfg.warm_start and init_key else []
    return cache.artefact_key("skills", SKILLS_VERSION, {"domain": get_domain(domain), "config": cfg, "seed": seed},
                              inputs)


def train_skills(domain: str, cfg: SkillConfig, seed: int, init: GaussianMLPPolicy | None = None,
                 progress: bool = True, init_key: str | None = None) -> Skills:
    """The domain's skills, trained (resumably) or loaded from the cache; ``init`` is the policy
    they start from when ``cfg.warm_start``, ``init_key`` its artefact key (default: the sha256 of
    its weights)."""
    if init_key is None and init is not None:
        init_key = cache.tensors_sha256(init.state_dict())
    key = skills_key(domain, cfg, seed, init_key)
    entry = cache.Entry("skills", key)

    def build(work):
        t = SkillTrainer(domain, cfg, seed, init=init)
        hist = training.run(t, cfg.iterations, work / "checkpoint.pt", every=5, desc=f"skills {domain}",
                            show=("return", "worst_skill_return", "disc_acc"), progress=progress)
        tensors = {f"skill{k}": p.state_dict() for k, p in enumerate(t.policies)}
        tensors |= {f"snapshot{j}": s for j, s in enumerate(t.snapshots)}
        return tensors, {"history": hist, "config": asdict(cfg), "domain": domain,
                         "snapshots": len(t.snapshots)}

    tensors, meta, _ = cache.load_or_build(entry, build)
    s = get_domain(domain)
    pols = [GaussianMLPPolicy.from_weights(tensors[f"skill{k}"], s.obs_dim, s.act_dim, cfg.policy_hidden)
            for k in range(cfg.skills)]
    snaps = [GaussianMLPPolicy.from_weights(tensors[f"snapshot{j}"], s.obs_dim, s.act_dim, cfg.policy_hidden)
             for j in range(meta["snapshots"])]
    return Skills(domain, pols, snaps, meta["history"], key, cfg.snapshot_every)


def _demoset(name: str, domain: str, traj_list, index, provenance: dict, **extra) -> DemoSet:
    return DemoSet(
        name=name, domain=domain,
        observations=np.concatenate([t.observations for t in traj_list]),
        next_observations=np.concatenate([t.next_observations for t in traj_list]),
        actions=np.concatenate([t.actions for t in traj_list]),
        rewards=np.concatenate([t.rewards for t in traj_list]),
        returns=np.concatenate([t.returns for t in traj_list]),
        demo_index=np.asarray(index), provenance=provenance, **extra)


def record_demonstrations(skills: Skills, trajectories: int, seed: int, name: str,
                          deterministic: bool = False, horizon: int | None = None,
                          succeeded: Callable[[np.ndarray], np.ndarray] | None = None,
                          retry_rounds: int = 0) -> DemoSet:
    """One demonstration per skill, ``trajectories`` fixed-horizon trajectories each.

    Recorded with sampled actions: AIRL trained on a stochastic expert demonstration matched it
    more closely (KL 12.5) than AIRL trained on a mean-action one (33.7), Inverted Pendulum, quick.

    A demonstration is its demonstrator's successful attempts: with ``succeeded`` (per-step rewards
    ``(n, T)`` -> bool ``(n,)``), each failing trajectory is replaced by a fresh episode of the same skill, all
    failures of a round in one engine call, each round from its own stream, for at most
    ``retry_rounds`` rounds; trajectories that still fail stay (provenance counts them). A set with no
    failure is the same arrays as without retries."""
    k = len(skills.policies)
    traj = rollout(skills.domain, MixturePolicy.for_candidates(skills.policies, np.eye(k), repeats=trajectories),
                   k * trajectories, seed_sequence(seed, "demos", name), deterministic=deterministic, horizon=horizon)
    retried, still_failing = 0, 0
    if succeeded is not None:
        fields = [traj.states.copy(), traj.actions.copy(), traj.rewards.copy(), traj.env_terminated.copy()]
        for attempt in range(1, retry_rounds + 1):
            bad = np.flatnonzero(~np.asarray(succeeded(fields[2]), bool))
            if not bad.size:
                break
            owner = bad // trajectories  # the skill of each failing trajectory
            again = rollout(skills.domain, MixturePolicy.for_candidates(skills.policies, np.eye(k)[owner]),
                            bad.size, seed_sequence(seed, "demos", name, "retry", attempt),
                            deterministic=deterministic, horizon=horizon)
            ok = np.asarray(succeeded(again.rewards), bool)
            for f, new in zip(fields, (again.states, again.actions, again.rewards, again.env_terminated), strict=True):
                f[bad[ok]] = new[ok]
            retried += int(ok.sum())
        still_failing = int((~np.asarray(succeeded(fields[2]), bool)).sum())
        traj = Trajectories(traj.domain, *fields)
    provenance = {"source": "flair_lib.demos.diayn.record_demonstrations (DIAYN + environment reward skills)",
                  "skills_cache_key": skills.key, "seed": seed, "deterministic": deterministic}
    if succeeded is not None:
        provenance.update(retry_rounds=retry_rounds, replaced_failures=retried, failing_after_retries=still_failing)
    return _demoset(name, skills.domain, [traj], np.repeat(np.arange(k), trajectories), provenance,
                    strategy_labels=[f"skill {j}" for j in range(k)])


def record_test_set(skills: Skills, trajectories_per_policy: int, seed: int, name: str,
                    scratch: Sequence[GaussianMLPPolicy] = (), scratch_iterations: Sequence[int] = (),
                    horizon: int | None = None) -> DemoSet:
    """Trajectories with their ground-truth returns, from failure to success (the task-reward
    correlation needs the spread): ``scratch``, the policies of a run that learnt the task *from
    scratch* (``flair_lib.rl.experts.expert_snapshots``: the untrained policy first), and as many of
    the skills' training snapshots, evenly spaced over training (all of them when ``scratch`` is
    empty). One 'demonstration' per policy, ``trajectories_per_policy`` trajectories each, labelled
    with where the policy comes from."""
    k, every, n = len(skills.policies), skills.snapshot_every, trajectories_per_policy
    m = len(skills.snapshots)
    picked = (np.unique(np.linspace(0, m - 1, len(scratch)).round().astype(int)) if len(scratch) else np.arange(m))
    pols = [*scratch, *(skills.snapshots[j] for j in picked)]
    labels = [f"from scratch, iteration {i}" for i in scratch_iterations]
    labels += [f"skill {j % k}, iteration {(j // k + 1) * every}" for j in picked]
    if len(labels) != len(pols):
        raise ValueError(f"scratch_iterations: expected {len(scratch)} iterations, got {len(scratch_iterations)}")
    trajs = []
    for lo in range(0, len(pols), k):  # k policies per engine call
        part = pols[lo:lo + k]
        trajs.append(rollout(skills.domain, MixturePolicy.for_candidates(part, np.eye(len(part)), repeats=n),
                             len(part) * n, seed_sequence(seed, "test-set", name, lo), horizon=horizon))
    return _demoset(name, skills.domain, trajs, np.repeat(np.arange(len(pols)), n),
                    {"source": "flair_lib.demos.diayn.record_test_set (policies learning the task from scratch, "
                               "and snapshots of the DIAYN skills during training)",
                     "skills_cache_key": skills.key, "seed": seed, "scratch_policies": len(scratch)},
                    strategy_labels=labels)


def scalability_weights(base: int, mixtures: int, seed: int) -> np.ndarray:
    """The ``base`` one-hot vectors, then ``mixtures`` uniform draws on the simplex (flat Dirichlet):
    ``(base + mixtures, base)``."""
    w = rng(seed, "scalability-weights").dirichlet(np.ones(base), size=mixtures)
    return np.concatenate([np.eye(base), w])


def record_scalability_set(skills: Skills, base: int, mixtures: int, trajectories: int, seed: int,
                           name: str, horizon: int | None = None) -> DemoSet:
    """``base`` strategies (the first skills) and ``mixtures`` random policy mixtures of them, with
    their true mixture weights; sampled actions, as the demonstrations."""
    w = scalability_weights(base, mixtures, seed)
    traj = rollout(skills.domain, MixturePolicy.for_candidates(skills.policies[:base], w, repeats=trajectories),
                   len(w) * trajectories, seed_sequence(seed, "scalability", name), horizon=horizon)
    return _demoset(name, skills.domain, [traj], np.repeat(np.arange(len(w)), trajectories),
                    {"source": "flair_lib.demos.diayn.record_scalability_set (mixtures of DIAYN skills)",
                     "skills_cache_key": skills.key, "seed": seed},
                    mixture_weights=w)
