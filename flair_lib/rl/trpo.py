"""TRPO (Schulman et al. 2015) on the batched rollout engine, as the paper used it (via garage).

One iteration: roll out ``episodes`` fixed-horizon episodes with the current policy, score them with
a reward function (the environment's, or a learned one), compute GAE advantages with a value
baseline, then take the natural-gradient step that maximises the surrogate objective subject to
``KL(pi_old || pi_new) <= max_kl`` (conjugate gradient on Fisher-vector products, backtracking line
search). Read it top to bottom: ``TRPOConfig`` -> ``gae`` -> ``TRPO.update``.

Why by hand: no maintained PyTorch TRPO takes pre-collected batches from our engine (SB3-contrib's
TRPO owns its rollout loop, one env step at a time, which is the cost we avoid).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import nn

from flair_lib.base.cache import variant
from flair_lib.rl.policies import GaussianMLPPolicy, mlp

BASELINES = ("mlp", "linear")


@dataclass(frozen=True)
class TRPOConfig:
    gamma: float = 0.99
    gae_lambda: float = 0.97
    max_kl: float = 0.01
    cg_iters: int = 10
    cg_damping: float = 0.1
    backtrack_iters: int = 10
    backtrack_ratio: float = 0.8
    entropy_weight: float = 0.0  # the paper's setting
    value_hidden: tuple[int, ...] = (32, 32)
    value_lr: float = 1e-3
    value_epochs: int = 5
    value_minibatch: int = 1000
    normalize_advantages: bool = True
    # "mlp": an MLP V(s) bootstrapped at the horizon (ours); "linear": rllab's LinearFeatureBaseline as the
    # authors' IP code trained with it (``LinearBaseline``: fitted to discounted returns, the horizon as a
    # terminal state, V = 0 there)
    baseline: str = variant("mlp")

    def __post_init__(self):
        if self.baseline not in BASELINES:
            raise ValueError(f"baseline: expected one of {BASELINES}, got {self.baseline!r}")

    @classmethod
    def authors(cls, **changes) -> TRPOConfig:
        """rllab's TRPO as the authors' IP code ran it (``inverse_rl/algos/irl_batch_polopt.py`` 34–38: GAE
        lambda 1, centred advantages; rllab's ``ConjugateGradientOptimizer``: damping (reg_coeff) 1e-5, 15
        backtracks of 0.8; ``LinearFeatureBaseline``, ``algos/dmsrd_algo.py`` 169)."""
        return replace(cls().as_authors(), **changes)

    def as_authors(self) -> TRPOConfig:
        """This config with rllab's choices of ``authors`` (its other settings kept)."""
        return replace(self, gae_lambda=1.0, cg_damping=1e-5, backtrack_iters=15, baseline="linear")


class LinearBaseline(nn.Module):
    """rllab's ``LinearFeatureBaseline``: V(s_t) = phi(s_t, t) . c with phi = [o, o^2, t/100, (t/100)^2,
    (t/100)^3, 1] (o clipped to +-10), c by ridge regression (1e-5, times 10 until finite) on discounted
    returns. rllab is a library the authors imported, not in their repository; written from its
    ``baselines/linear_feature_baseline.py``. ``(N, T, d) -> (N, T)``."""

    def __init__(self, obs_dim: int, reg: float = 1e-5):
        super().__init__()
        self.reg = reg
        self.register_buffer("coeffs", torch.zeros(2 * obs_dim + 4, dtype=torch.float64))

    @staticmethod
    def features(obs: np.ndarray) -> np.ndarray:
        """(N, T, d) -> (N, T, 2 d + 4), time counted from 0 at each episode's first state."""
        o = np.clip(np.asarray(obs, np.float64), -10, 10)
        n, t = o.shape[:2]
        al = np.broadcast_to((np.arange(t) / 100.0)[None, :, None], (n, t, 1))
        return np.concatenate([o, o ** 2, al, al ** 2, al ** 3, np.ones((n, t, 1))], axis=-1)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        return self.features(obs) @ self.coeffs.numpy()  # zeros before the first fit, as rllab's None

    def fit(self, obs: np.ndarray, returns: np.ndarray) -> float:
        f = self.features(obs).reshape(-1, self.coeffs.shape[0])
        y = np.asarray(returns, np.float64).reshape(-1)
        reg = self.reg
        for _ in range(5):
            c = np.linalg.lstsq(f.T @ f + reg * np.eye(f.shape[1]), f.T @ y, rcond=None)[0]
            if not np.isnan(c).any():
                break
            reg *= 10
        self.coeffs.copy_(torch.as_tensor(c))
        return float(np.mean((f @ c - y) ** 2))


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """sum_{k >= t} gamma^(k - t) r_k of each step, (N, H) -> (N, H), the horizon as the end."""
    n, h = rewards.shape
    return gae(rewards, np.zeros((n, h + 1)), gamma, 1.0)[0]  # lambda 1 against V = 0


class ValueFunction(nn.Module):
    """State-value baseline V(s): an MLP ``(N, obs_dim) -> (N,)``."""

    def __init__(self, obs_dim: int, hidden=(32, 32), generator: torch.Generator | None = None):
        super().__init__()
        self.net = mlp((obs_dim, *hidden, 1), "tanh", generator)
        # targets are standardised with these (returns range from ~-1 to ~-10^4 across domains)
        self.register_buffer("target_mean", torch.zeros(()))
        self.register_buffer("target_std", torch.ones(()))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1) * self.target_std + self.target_mean

    def fit(self, obs: torch.Tensor, targets: torch.Tensor, opt: torch.optim.Optimizer, epochs: int,
            minibatch: int, generator: torch.Generator | None) -> float:
        """A few epochs of minibatch regression of standardised targets."""
        self.target_mean.fill_(targets.mean())
        self.target_std.fill_(targets.std().clamp_min(1e-6))
        y = (targets - self.target_mean) / self.target_std
        loss = torch.tensor(0.0)
        for _ in range(epochs):
            perm = torch.randperm(len(y), generator=generator)
            for j in range(0, len(y), minibatch):
                idx = perm[j:j + minibatch]
                loss = ((self.net(obs[idx]).squeeze(-1) - y[idx]) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
        return float(loss.item())


def gae(rewards: np.ndarray, values: np.ndarray, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation for fixed-horizon episodes.

    rewards (N, H); values (N, H + 1), V(s_0) .. V(s_H). Episodes are *truncated* at the horizon, never
    terminated, so the last step bootstraps from V(s_H). Returns advantages and value targets, (N, H)."""
    n, h = rewards.shape
    deltas = rewards + gamma * values[:, 1:] - values[:, :-1]
    adv = np.zeros((n, h), np.float64)
    last = np.zeros(n)
    for t in range(h - 1, -1, -1):  # vectorised over episodes; one pass over time
        last = deltas[:, t] + gamma * lam * last
        adv[:, t] = last
    return adv, adv + values[:, :-1]


def _flat_grad(y: torch.Tensor, params, **kw) -> torch.Tensor:
    return torch.cat([g.reshape(-1) for g in torch.autograd.grad(y, params, **kw)])


def _set_flat(params, flat: torch.Tensor) -> None:
    i = 0
    for p in params:
        n = p.numel()
        p.data.copy_(flat[i:i + n].view_as(p))
        i += n


def _conjugate_gradient(fvp, b: torch.Tensor, iters: int) -> torch.Tensor:
    x = torch.zeros_like(b)
    r, p = b.clone(), b.clone()
    rr = r @ r
    for _ in range(iters):
        ap = fvp(p)
        alpha = rr / (p @ ap + 1e-10)
        x += alpha * p
        r -= alpha * ap
        rr_new = r @ r
        if rr_new < 1e-10:
            break
        p = r + rr_new / rr * p
        rr = rr_new
    return x


class TRPO:
    """The optimiser of one policy and its value baseline: ``update(states, actions, rewards)``
    takes one TRPO step; ``state_dict``/``load_state_dict`` checkpoint all three networks' state."""

    def __init__(self, policy: GaussianMLPPolicy, cfg: TRPOConfig = TRPOConfig(),
                 generator: torch.Generator | None = None):
        self.policy, self.cfg = policy, cfg
        if cfg.baseline == "linear":
            self.value = LinearBaseline(policy.obs_dim)
            self.value_opt = None
        else:
            self.value = ValueFunction(policy.obs_dim, cfg.value_hidden, generator)
            self.value_opt = torch.optim.Adam(self.value.parameters(), lr=cfg.value_lr)

    def _advantages(self, states: np.ndarray, rewards: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """GAE advantages and the baseline's regression targets, (N, H) each."""
        cfg, (n, h) = self.cfg, rewards.shape
        r = rewards.astype(np.float64)
        if cfg.baseline == "linear":  # rllab: V = 0 after the last step, targets the discounted returns
            values = np.concatenate([self.value.predict(states[:, :-1]), np.zeros((n, 1))], axis=1)
            return gae(r, values, cfg.gamma, cfg.gae_lambda)[0], discounted_returns(r, cfg.gamma)
        s_all = torch.as_tensor(states, dtype=torch.float32)
        with torch.no_grad():
            values = self.value(s_all.reshape(-1, s_all.shape[-1])).reshape(n, h + 1).double().numpy()
        return gae(r, values, cfg.gamma, cfg.gae_lambda)

    def fit_baseline(self, states: np.ndarray, targets: np.ndarray, generator: torch.Generator | None) -> float:
        """Fit the baseline to ``targets`` (N, H) at ``states[:, :-1]``; its loss."""
        if self.cfg.baseline == "linear":
            return self.value.fit(states[:, :-1], targets)
        n, h = targets.shape
        obs = torch.as_tensor(states[:, :-1], dtype=torch.float32).reshape(n * h, -1)
        return self.value.fit(obs, torch.as_tensor(targets.reshape(-1), dtype=torch.float32), self.value_opt,
                              self.cfg.value_epochs, self.cfg.value_minibatch, generator)

    def update(self, states: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
               generator: torch.Generator | None = None) -> dict[str, float]:
        """One TRPO iteration on N episodes. states (N, H + 1, obs_dim), actions (N, H, act_dim),
        rewards (N, H) (whatever reward the policy is trained on)."""
        cfg, pol = self.cfg, self.policy
        n, h = rewards.shape
        s_all = torch.as_tensor(states, dtype=torch.float32)
        adv, targets = self._advantages(states, rewards)
        obs = s_all[:, :-1].reshape(n * h, -1)
        act = torch.as_tensor(actions, dtype=torch.float32).reshape(n * h, -1)
        adv_t = torch.as_tensor(adv.reshape(-1), dtype=torch.float32)
        if cfg.normalize_advantages:
            adv_t = (adv_t - adv_t.mean()) / (adv_t.std() + 1e-8)

        params = [p for p in pol.parameters()]
        with torch.no_grad():
            old_dist = pol.distribution(obs)
            old_logp = old_dist.log_prob(act).sum(-1)

        def surrogate() -> torch.Tensor:
            dist = pol.distribution(obs)
            ratio = torch.exp(dist.log_prob(act).sum(-1) - old_logp)
            return (ratio * adv_t).mean() + cfg.entropy_weight * dist.entropy().sum(-1).mean()

        def mean_kl() -> torch.Tensor:
            return torch.distributions.kl_divergence(old_dist, pol.distribution(obs)).sum(-1).mean()

        loss = surrogate()
        g = _flat_grad(loss, params)

        def fvp(v: torch.Tensor) -> torch.Tensor:  # Fisher-vector product via the Hessian of the KL
            grad_kl = _flat_grad(mean_kl(), params, create_graph=True)
            return _flat_grad(grad_kl @ v, params) + cfg.cg_damping * v

        step_dir = _conjugate_gradient(fvp, g, cfg.cg_iters)
        shs = 0.5 * step_dir @ fvp(step_dir)
        step = step_dir * torch.sqrt(2 * cfg.max_kl / (shs + 1e-10))
        old_params = torch.cat([p.data.reshape(-1) for p in params])
        expected = g @ step
        accepted, kl, new_loss = False, 0.0, loss.item()
        with torch.no_grad():
            for i in range(cfg.backtrack_iters):
                frac = cfg.backtrack_ratio**i
                _set_flat(params, old_params + frac * step)
                new_loss, kl = surrogate().item(), mean_kl().item()
                if kl <= cfg.max_kl and new_loss - loss.item() > 0 and expected > 0:
                    accepted = True
                    break
            if not accepted:  # report the step actually kept: none
                _set_flat(params, old_params)
                new_loss, kl = loss.item(), 0.0

        vloss = self.fit_baseline(states, targets, generator)
        return {"surrogate_gain": new_loss - loss.item(), "kl": kl, "accepted": float(accepted),
                "value_loss": vloss, "policy_std": float(pol.log_std.exp().mean().item())}

    def state_dict(self) -> dict:
        st = {"policy": self.policy.state_dict(), "value": self.value.state_dict()}
        return st if self.value_opt is None else {**st, "value_opt": self.value_opt.state_dict()}

    def load_state_dict(self, st: dict) -> None:
        self.policy.load_state_dict(st["policy"])
        self.value.load_state_dict(st["value"])
        if self.value_opt is not None:
            self.value_opt.load_state_dict(st["value_opt"])


def fit_value(opt: TRPO, states: np.ndarray, rewards: np.ndarray, g: torch.Generator) -> None:
    """Fit ``opt``'s value baseline to its targets for ``states`` (N, H + 1, d) and ``rewards`` (N, H)
    without a policy step: a warm-started policy with an untrained baseline would otherwise take its first
    steps along noise."""
    _, targets = opt._advantages(states, rewards)
    opt.fit_baseline(states, targets, g)
