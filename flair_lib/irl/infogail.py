"""InfoGAIL (Li, Song and Ermon 2017) on the project's TRPO: the baseline of supplementary §3.5.6.

A generator ``pi(a | s, c)`` takes a categorical latent code ``c`` (one value per demonstration by
default, uniform prior, drawn once per episode and appended to the observation as a one-hot
vector). The demonstrations are pooled *without* their labels. Each iteration:

1. roll out the generator, each episode with its own code;
2. GAIL's discriminator ``D(s, a)``, the probability that a pair comes from the policy rather than
   the demonstrations: ``disc_updates`` Adam steps of cross-entropy, demonstrations against this
   iteration's policy pairs;
3. the posterior ``Q(c | s, a)``: ``posterior_updates`` Adam steps of cross-entropy on the policy's
   own ``(s, a, c)``; its log-likelihood is the variational lower bound of the mutual information
   ``I(c; s, a)`` (InfoGAN's trick);
4. one TRPO step of the generator on ``-log D(s, a) + info_weight * log Q(c | s, a)`` (the paper's
   objective; the entropy term is TRPO's ``entropy_weight``, 0 as for every method here).

``info_weight = 0`` is plain GAIL with an ignored code: the test that the mutual-information term
works trains both on two separated modes. A demonstration is scored with the code the posterior
gives it: ``argmax_c sum_t log Q(c | s_t, a_t)`` (``assign``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from flair_lib.base import cache
from flair_lib.base.cache import declare_kind
from flair_lib.base.seeding import rng, seed_sequence, torch_generator
from flair_lib.data.domains import get_domain
from flair_lib.rl import training
from flair_lib.rl.policies import GaussianMLPPolicy, mixture_log_likelihood, mlp
from flair_lib.rl.trpo import TRPO, TRPOConfig
from flair_lib.sim.rollout import rollout

# Bump when the same config, seed and demonstrations would train another model; tests/test_fingerprints.py
# fails until it is bumped.
INFOGAIL_VERSION = declare_kind("infogail", 1)
CHECKPOINT_EVERY = 10


@dataclass(frozen=True)
class InfoGAILConfig:
    codes: int = 10  # values of the latent code (the paper's setting: one per demonstration)
    iterations: int = 600
    episodes_per_iteration: int = 10
    info_weight: float = 1.0  # lambda_1 on log Q(c | s, a)
    disc_updates: int = 10
    disc_batch: int = 64  # demonstration and policy pairs each
    disc_lr: float = 1e-4
    posterior_updates: int = 10
    posterior_batch: int = 64
    posterior_lr: float = 1e-3
    hidden: tuple[int, ...] = (32, 32)  # discriminator and posterior
    policy_hidden: tuple[int, ...] = (32, 32)
    init_log_std: float = -0.5  # as AIRL's
    horizon: int | None = None  # None: the domain's (tests use shorter episodes)
    trpo: TRPOConfig = field(default_factory=TRPOConfig)


def with_code(obs: np.ndarray, codes: np.ndarray, k: int) -> np.ndarray:
    """Observations ``(N, ..., d)`` with the one-hot code of row n appended: ``(N, ..., d + k)``."""
    onehot = np.eye(k, dtype=np.float32)[np.asarray(codes)]
    onehot = onehot.reshape(onehot.shape[:1] + (1,) * (obs.ndim - 2) + onehot.shape[1:])
    return np.concatenate([obs, np.broadcast_to(onehot, obs.shape[:-1] + (k,))], axis=-1).astype(np.float32)


class LatentPolicy:
    """The generator acting with a fixed code per environment copy (the rollout engine's protocol)."""

    def __init__(self, policy: GaussianMLPPolicy, codes: np.ndarray, k: int):
        self.policy, self.codes, self.k = policy, np.asarray(codes), k

    def select(self, lo: int, hi: int) -> LatentPolicy:
        return LatentPolicy(self.policy, self.codes[lo:hi], self.k)

    def act(self, obs: np.ndarray, generator: torch.Generator | None = None, deterministic: bool = False):
        if len(obs) != len(self.codes):
            raise ValueError(f"codes are for {len(self.codes)} environments, got {len(obs)} observations")
        return self.policy.act(with_code(obs, self.codes, self.k), generator, deterministic)


class InfoGAIL:
    """InfoGAIL on ``demos`` (each ``(states (N, H + 1, d), actions (N, H, a))``), pooled unlabelled."""

    def __init__(self, domain: str, demos: list[tuple[np.ndarray, np.ndarray]], cfg: InfoGAILConfig, seed: int):
        self.domain, self.cfg, self.seed = domain, cfg, seed
        d, a = demos[0][0].shape[-1], demos[0][1].shape[-1]
        self.expert = np.concatenate([np.concatenate([s[:, :ac.shape[1]].reshape(-1, d), ac.reshape(-1, a)], 1)
                                      for s, ac in demos]).astype(np.float32)
        self.policy = GaussianMLPPolicy(d + cfg.codes, a, cfg.policy_hidden, init_log_std=cfg.init_log_std,
                                        generator=torch_generator(seed, "infogail-policy"))
        self.trpo = TRPO(self.policy, cfg.trpo, generator=torch_generator(seed, "infogail-value"))
        self.disc = mlp((d + a, *cfg.hidden, 1), "tanh", torch_generator(seed, "infogail-disc"))
        self.posterior = mlp((d + a, *cfg.hidden, cfg.codes), "tanh", torch_generator(seed, "infogail-posterior"))
        self.disc_opt = torch.optim.Adam(self.disc.parameters(), lr=cfg.disc_lr)
        self.posterior_opt = torch.optim.Adam(self.posterior.parameters(), lr=cfg.posterior_lr)

    @torch.no_grad()
    def log_posterior(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``log Q(c | s, a)`` of every code, ``(..., d), (..., a) -> (..., codes)``."""
        x = torch.as_tensor(np.concatenate([states, actions], -1), dtype=torch.float32)
        return torch.log_softmax(self.posterior(x), -1).numpy()

    def assign(self, states: np.ndarray, actions: np.ndarray) -> int:
        """The code the posterior gives a demonstration: ``argmax_c sum_t log Q(c | s_t, a_t)``."""
        lq = self.log_posterior(states[:, :actions.shape[1]], actions)
        return int(lq.reshape(-1, self.cfg.codes).sum(0).argmax())

    def log_likelihood(self, states: np.ndarray, actions: np.ndarray, code: int) -> float:
        """Table 4's log-likelihood of a demonstration (``states`` (N, H + 1, d), ``actions`` (N, H, a))
        under the generator with ``code``, summed over its steps."""
        obs = states[:, :actions.shape[1]]
        coded = with_code(obs, np.full(len(obs), code), self.cfg.codes)
        return mixture_log_likelihood([self.policy], np.ones(1), coded.reshape(-1, coded.shape[-1]),
                                      actions.reshape(-1, actions.shape[-1]))

    def acting(self, code: int, episodes: int) -> LatentPolicy:
        """The generator with ``code`` for ``episodes`` environment copies (for ``rollout``)."""
        return LatentPolicy(self.policy, np.full(episodes, code), self.cfg.codes)

    def _steps(self, pairs: torch.Tensor, labels: torch.Tensor, net: nn.Module, opt, loss_fn, updates: int,
               batch: int, r: np.random.Generator, expert: bool) -> float:
        loss = torch.tensor(0.0)
        for _ in range(updates):
            i = r.integers(0, len(pairs), size=batch)
            x, y = pairs[i], labels[i]
            if expert:  # the discriminator's batch: as many demonstration pairs, label 0
                e = torch.as_tensor(self.expert[r.integers(0, len(self.expert), size=batch)])
                x, y = torch.cat([x, e]), torch.cat([y, torch.zeros(batch)])
            loss = loss_fn(net(x).squeeze(-1) if expert else net(x), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
        return float(loss.item())

    def iteration(self, i: int) -> dict[str, float]:
        cfg, k, n = self.cfg, self.cfg.codes, self.cfg.episodes_per_iteration
        r = rng(self.seed, "infogail", i)
        codes = r.integers(0, k, size=n)
        traj = rollout(self.domain, LatentPolicy(self.policy, codes, k), n,
                       seed_sequence(self.seed, "infogail-roll", i), horizon=cfg.horizon)
        obs, act = traj.observations, traj.actions  # (n, H, d), (n, H, a)
        h = act.shape[1]
        pairs = torch.as_tensor(np.concatenate([obs, act], -1).reshape(n * h, -1), dtype=torch.float32)
        step_codes = torch.as_tensor(np.repeat(codes, h))
        d_loss = self._steps(pairs, torch.ones(n * h), self.disc, self.disc_opt,
                             nn.functional.binary_cross_entropy_with_logits, cfg.disc_updates, cfg.disc_batch, r,
                             expert=True)
        q_loss = self._steps(pairs, step_codes, self.posterior, self.posterior_opt, nn.functional.cross_entropy,
                             cfg.posterior_updates, cfg.posterior_batch, r, expert=False)
        with torch.no_grad():
            log_d = nn.functional.logsigmoid(self.disc(pairs).squeeze(-1))  # log D(s, a): "from the policy"
            logits_q = self.posterior(pairs)
            log_q = torch.log_softmax(logits_q, -1).gather(1, step_codes[:, None]).squeeze(1)
        reward = (-log_d + cfg.info_weight * log_q).reshape(n, h).double().numpy()
        stats = self.trpo.update(with_code(traj.states, codes, k), act, reward,
                                 generator=torch_generator(self.seed, "infogail-v", i))
        return {"return": float(traj.returns.mean()), "disc_loss": d_loss, "posterior_loss": q_loss,
                "posterior_accuracy": float((logits_q.argmax(-1) == step_codes).float().mean()), **stats}

    def train(self, iterations: int | None = None) -> list[dict[str, float]]:
        return [self.iteration(i) for i in range(self.cfg.iterations if iterations is None else iterations)]

    # -- checkpoints: tensors and plain containers only --
    def state(self) -> dict:
        return {"trpo": self.trpo.state_dict(), "disc": self.disc.state_dict(), "disc_opt": self.disc_opt.state_dict(),
                "posterior": self.posterior.state_dict(), "posterior_opt": self.posterior_opt.state_dict()}

    def load_state(self, st: dict) -> None:
        self.trpo.load_state_dict(st["trpo"])
        self.disc.load_state_dict(st["disc"])
        self.disc_opt.load_state_dict(st["disc_opt"])
        self.posterior.load_state_dict(st["posterior"])
        self.posterior_opt.load_state_dict(st["posterior_opt"])


def infogail_key(domain: str, demos: list[tuple[np.ndarray, np.ndarray]], cfg: InfoGAILConfig, seed: int) -> str:
    """The cache key of an InfoGAIL model (kind ``infogail``), computed without training it."""
    return cache.artefact_key("infogail", INFOGAIL_VERSION, {"domain": get_domain(domain), "config": cfg, "seed": seed},
                              [cache.arrays_sha256(*(x for pair in demos for x in pair))])


def train_infogail(domain: str, demos: list[tuple[np.ndarray, np.ndarray]], cfg: InfoGAILConfig, seed: int,
                   progress: bool = True) -> tuple[InfoGAIL, list[dict[str, float]]]:
    """``(model, history)``: InfoGAIL on ``demos`` for ``cfg.iterations`` (cached; resumes from its
    checkpoint). The cached model is what scoring needs: the generator and the posterior."""
    model = InfoGAIL(domain, demos, cfg, seed)

    def build(work: Path):
        hist = training.run(model, cfg.iterations, work / "checkpoint.pt", every=CHECKPOINT_EVERY,
                            desc=f"InfoGAIL {domain}", show=("return", "posterior_accuracy"), progress=progress)
        return {"policy": model.policy.state_dict(), "posterior": model.posterior.state_dict()}, {"history": hist}

    tensors, meta, _ = cache.load_or_build(cache.Entry("infogail", infogail_key(domain, demos, cfg, seed)), build)
    model.policy.load_state_dict(tensors["policy"])
    model.posterior.load_state_dict(tensors["posterior"])
    return model, meta["history"]
