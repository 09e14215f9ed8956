"""Policies: Gaussian MLP strategies and policy mixtures, evaluated in batches.

Shapes: ``obs`` is ``(N, obs_dim)``, actions ``(N, act_dim)``. Every policy has
``act(obs, generator, deterministic=False) -> np.ndarray (N, act_dim)``, which the rollout engine
calls once per step for all environment copies.

A *policy mixture* (NOTES.md) acts with ``a = sum_k w_k a_k``, each ``a_k`` sampled independently
from strategy ``k``: for Gaussian strategies ``a ~ N(sum_k w_k mu_k, sum_k w_k^2 sigma_k^2)``. To keep
M candidate mixtures over N environments one computation per step, the K strategy networks are
stacked into batched weight tensors and evaluated with ``torch.baddbmm`` (``StackedMLP``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

# The original code fixes the action std of every method to exp(-2.767) for the log-likelihood metric.
LIKELIHOOD_LOG_STD = -2.767

_ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


@torch.no_grad()
def init_uniform_(module: nn.Module, generator: torch.Generator) -> nn.Module:
    """torch's default Linear initialisation, U(-1/sqrt(fan_in), 1/sqrt(fan_in)), drawn from
    ``generator`` instead of torch's global RNG, so that every network flows from the run's seed."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            bound = 1.0 / math.sqrt(m.in_features)
            m.weight.uniform_(-bound, bound, generator=generator)
            m.bias.uniform_(-bound, bound, generator=generator)
    return module


def mlp(sizes: Sequence[int], activation: str = "tanh", generator: torch.Generator | None = None) -> nn.Sequential:
    """Linear layers of the given sizes with ``activation`` between them (none after the last);
    initialised from ``generator`` when given, else by torch's default."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(_ACTIVATIONS[activation]())
    net = nn.Sequential(*layers)
    return init_uniform_(net, generator) if generator is not None else net


class GaussianMLPPolicy(nn.Module):
    """``N(mu(s), diag(exp(log_std))^2)``: MLP mean, learned state-independent log-std.

    The paper's strategies are (32, 32) tanh MLPs (garage's GaussianMLPPolicy)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (32, 32),
                 activation: str = "tanh", init_log_std: float = 0.0, generator: torch.Generator | None = None):
        super().__init__()
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.hidden, self.activation = tuple(hidden), activation
        self.mean_net = mlp((obs_dim, *hidden, act_dim), activation, generator)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))

    @classmethod
    def from_weights(cls, state: dict, obs_dim: int, act_dim: int, hidden: Sequence[int] = (32, 32),
                     activation: str = "tanh") -> GaussianMLPPolicy:
        """A policy holding the weights of ``state`` (a ``state_dict``), e.g. read from the cache."""
        p = cls(obs_dim, act_dim, hidden, activation)
        p.load_state_dict(state)
        return p

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Mean action, ``(N, obs_dim) -> (N, act_dim)``."""
        return self.mean_net(obs)

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self(obs), self.log_std.exp())

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``log pi(a|s)`` summed over action dimensions, shape ``(N,)``."""
        return self.distribution(obs).log_prob(act).sum(-1)

    def select(self, lo: int, hi: int) -> GaussianMLPPolicy:
        """The policy of environment copies lo..hi-1: the same for every copy."""
        return self

    @torch.no_grad()
    def act(self, obs: np.ndarray, generator: torch.Generator | None = None, deterministic: bool = False):
        o = torch.as_tensor(obs, dtype=torch.float32)
        mu = self(o)
        if deterministic:
            return mu.numpy()
        eps = torch.randn(mu.shape, generator=generator)
        return (mu + eps * self.log_std.exp()).numpy()

    def actor(self) -> GaussianActor:
        """This policy's weights as they are now, for a rollout's many small calls (see ``GaussianActor``)."""
        linears = [m for m in self.mean_net if isinstance(m, nn.Linear)]
        with torch.no_grad():
            return GaussianActor([(m.weight.detach(), m.bias.detach()) for m in linears],
                                 self.log_std.detach().exp(), self.activation)


class GaussianActor:
    """``GaussianMLPPolicy.act`` without ``nn.Module`` calls: the same torch kernels on the same tensors,
    so the same actions to the last bit (tests/test_box2d_fast.py), in half the time of a call on the
    few rows a rollout group steps (about 140 against 70 us, 2026-12-22). A snapshot: it shares the
    policy's weights, so an update of the policy is seen, but not a new parameter tensor."""

    def __init__(self, layers: list[tuple[torch.Tensor, torch.Tensor]], std: torch.Tensor, activation: str):
        self.layers, self.std, self.activation = layers, std, activation  # a name: workers unpickle it

    def select(self, lo: int, hi: int) -> GaussianActor:
        return self

    def act(self, obs: np.ndarray, generator: torch.Generator | None = None, deterministic: bool = False):
        # no torch.no_grad(): nothing here requires a gradient, so autograd records nothing anyway
        f32 = isinstance(obs, np.ndarray) and obs.dtype == np.float32
        h = torch.from_numpy(obs) if f32 else torch.as_tensor(obs, dtype=torch.float32)  # as_tensor's tensor
        last, act_fn = len(self.layers) - 1, torch.tanh if self.activation == "tanh" else torch.relu
        for i, (w, b) in enumerate(self.layers):
            h = nn.functional.linear(h, w, b)  # what nn.Linear calls
            if i < last:
                h = act_fn(h)
        if deterministic:
            return h.numpy()
        return (h + torch.randn(h.shape, generator=generator) * self.std).numpy()


class StackedMLP:
    """K MLPs of one architecture evaluated together: ``(N, in) -> (K, N, out)`` in one batched pass.

    Hand-written because ``torch.func.stack_module_state`` + ``vmap`` costs more per call at these
    sizes than three ``baddbmm`` calls."""

    def __init__(self, policies: Sequence[GaussianMLPPolicy]):
        if not policies:
            raise ValueError("StackedMLP needs at least one policy")
        arch = {(p.obs_dim, p.act_dim, p.hidden, p.activation) for p in policies}
        if len(arch) != 1:
            raise ValueError(f"all strategies must share one architecture, got {sorted(arch)}")
        linears = [[m for m in p.mean_net if isinstance(m, nn.Linear)] for p in policies]
        with torch.no_grad():
            # weights as (K, in, out) so that x @ W works with baddbmm; biases (K, 1, out)
            layers = range(len(linears[0]))
            self.weights = [torch.stack([ls[i].weight.T for ls in linears]).contiguous() for i in layers]
            self.biases = [torch.stack([ls[i].bias for ls in linears]).unsqueeze(1) for i in layers]
            self.std = torch.stack([p.log_std.exp() for p in policies])  # (K, act_dim)
        self.act_fn = torch.tanh if policies[0].activation == "tanh" else torch.relu
        self.k = len(policies)

    @torch.no_grad()
    def means(self, obs: torch.Tensor) -> torch.Tensor:
        return self._forward(obs.unsqueeze(0).expand(self.k, *obs.shape), self.weights, self.biases)

    @torch.no_grad()
    def group_means(self, obs: torch.Tensor, which: torch.Tensor | None = None) -> torch.Tensor:
        """``(G, c, in) -> (G, c, out)``: group g's observations through network ``which[g]`` only
        (all K in order when ``which`` is None)."""
        if which is None:
            return self._forward(obs, self.weights, self.biases)
        return self._forward(obs, [w[which] for w in self.weights], [b[which] for b in self.biases])

    def _forward(self, h: torch.Tensor, weights, biases) -> torch.Tensor:
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if i < len(weights) - 1:
                h = self.act_fn(h)
        return h


class MixturePolicy:
    """Policy mixture of K strategies with per-environment weights.

    ``weights`` is ``(K,)`` (one mixture for every environment) or ``(N, K)`` (row n is the mixture of
    environment copy n; ``for_candidates`` builds it for M candidates with R rollouts each)."""

    def __init__(self, policies: Sequence[GaussianMLPPolicy], weights: np.ndarray | Sequence[float]):
        self.policies = list(policies)
        self.stack = StackedMLP(self.policies)
        w = np.asarray(weights, dtype=np.float64)
        if w.ndim not in (1, 2) or w.shape[-1] != len(self.policies):
            raise ValueError(f"weights: expected shape (K,) or (N, K) with K = {len(self.policies)}, got {w.shape}")
        if not np.isfinite(w).all() or (w < 0).any():
            raise ValueError("weights: expected finite non-negative values")
        self.weights = w
        self._w = torch.as_tensor(w, dtype=torch.float32)
        self._groups = _one_hot_groups(w, len(self.policies))

    @classmethod
    def for_candidates(cls, policies, candidates: np.ndarray, repeats: int = 1) -> MixturePolicy:
        """M candidate weight vectors, each rolled out ``repeats`` times: environment n has candidate
        ``n // repeats``."""
        return cls(policies, np.repeat(np.asarray(candidates, dtype=np.float64), repeats, axis=0))

    def select(self, lo: int, hi: int) -> MixturePolicy:
        """The mixture policy of environment copies lo..hi-1 (for engines that split the copies)."""
        return self if self.weights.ndim == 1 else MixturePolicy(self.policies, self.weights[lo:hi])

    @torch.no_grad()
    def act(self, obs: np.ndarray, generator: torch.Generator | None = None, deterministic: bool = False):
        o = torch.as_tensor(obs, dtype=torch.float32)
        if self._groups is not None and o.shape[0] == self._w.shape[0]:
            return self._act_one_hot(o, generator, deterministic)
        mu = self.stack.means(o)  # (K, N, A)
        if not deterministic:
            mu = mu + torch.randn(mu.shape, generator=generator) * self.stack.std[:, None, :]
        w = self._w if self._w.ndim == 2 else self._w.expand(o.shape[0], -1)
        if w.shape[0] != o.shape[0]:
            raise ValueError(f"weights are for {w.shape[0]} environments, got {o.shape[0]} observations")
        return torch.einsum("nk,kna->na", w, mu).numpy()

    def _act_one_hot(self, o: torch.Tensor, generator, deterministic: bool) -> np.ndarray:
        # Every copy follows one strategy (snapshot selection: 1,010 candidates at once). The dense
        # path evaluates all K networks on all N copies, K times the work (1.1 s a step at K = 256);
        # this evaluates each network on its own copies only. The actions are bit for bit the dense
        # path's (tests/test_rollout.py): each group is padded to at least GROUP_ROWS rows, because
        # the BLAS rounds a matrix of few rows differently, and the noise is still drawn as (K, N, A).
        group, rank, which, rows = self._groups
        x = o.new_zeros((len(which), rows, o.shape[1]))
        x[group, rank] = o
        out = self.stack.group_means(x, which)[group, rank]
        if not deterministic:
            owner = which[group]
            noise = torch.randn((self.stack.k, o.shape[0], out.shape[1]), generator=generator)
            out = out + noise[owner, torch.arange(o.shape[0])] * self.stack.std[owner]
        return out.numpy()


# rows of the smallest matrix the one-hot path multiplies (see ``MixturePolicy._act_one_hot``)
GROUP_ROWS = 64


def _one_hot_groups(w: np.ndarray, k: int):
    """For ``(N, K)`` weights whose every row is one-hot and ``N >= GROUP_ROWS``: ``(group (N,), rank
    (N,), which (G,), rows)``, copy n being row ``rank[n]`` of group ``group[n]``, which follows
    strategy ``which[group[n]]``; ``rows`` the padded rows per group. None for any other weights."""
    if w.ndim != 2 or w.shape[0] < GROUP_ROWS or not (np.isin(w, (0.0, 1.0)).all() and (w.sum(axis=1) == 1).all()):
        return None
    owner = w.argmax(axis=1)
    which, group, counts = np.unique(owner, return_inverse=True, return_counts=True)
    order = np.argsort(group, kind="stable")
    rank = np.empty(len(owner), np.int64)
    rank[order] = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    return (torch.as_tensor(group), torch.as_tensor(rank), torch.as_tensor(which), max(int(counts.max()), GROUP_ROWS))


@torch.no_grad()
def mixture_log_likelihood(policies: Sequence[GaussianMLPPolicy], weights: Sequence[float], obs: np.ndarray,
                           actions: np.ndarray, log_std: float = LIKELIHOOD_LOG_STD) -> float:
    """Log-likelihood of demonstration ``actions`` (T, A) at ``obs`` (T, d) under the moment-matched
    Gaussian of the mixture (NOTES.md): mean ``sum w mu``, variance
    ``sum w sigma^2 + sum w mu^2 - (sum w mu)^2`` with ``sigma = exp(log_std)`` for every strategy;
    summed over all steps and action dimensions."""
    w = torch.as_tensor(np.asarray(weights, dtype=np.float64), dtype=torch.float64)
    mu = StackedMLP(policies).means(torch.as_tensor(obs, dtype=torch.float32)).double()  # (K, T, A)
    mean = torch.einsum("k,kta->ta", w, mu)
    var = w.sum() * math.exp(2 * log_std) + torch.einsum("k,kta->ta", w, mu**2) - mean**2
    a = torch.as_tensor(actions, dtype=torch.float64)
    ll = -0.5 * ((a - mean) ** 2 / var + torch.log(2 * math.pi * var))
    return float(ll.sum())


def density_mixture_log_likelihood(policies: Sequence[GaussianMLPPolicy], weights: Sequence[float], obs: np.ndarray,
                                   actions: np.ndarray) -> float:
    """The authors' Table 6 log-likelihood (``scripts/inverted_pendulum_dmsrd_ablation.py`` 327-337 with
    ``eval_expert_probs(fix=False)`` and ``utils/likelihood_utils.grid_objective``): per step, the log of the
    weighted sum of every strategy's density, each Gaussian with its own *learned* std, ``sum_t log sum_k
    w_k N(a_t; mu_k, sigma_k)``; the density floored at 1e-37 as theirs. ``obs`` (T, d), ``actions`` (T, A)."""
    w = torch.as_tensor(np.asarray(weights, dtype=np.float64), dtype=torch.float64)
    obs_t = torch.as_tensor(obs, dtype=torch.float32)
    a = torch.as_tensor(actions, dtype=torch.float64)
    with torch.no_grad():  # scoring only: no graph to keep
        logp = torch.stack([torch.distributions.Normal(p(obs_t).double(), p.log_std.exp().double()).log_prob(a).sum(-1)
                            for p in policies])  # (K, T)
    dens = torch.einsum("k,kt->t", w, logp.exp())
    return float(torch.log(dens.clamp_min(1e-37)).sum())


class UniformRandomPolicy:
    """Actions uniform over the action box: the 'random policy' that normalised returns call 0."""

    def __init__(self, low: np.ndarray, high: np.ndarray):
        self.low, self.high = np.asarray(low, np.float32), np.asarray(high, np.float32)

    def select(self, lo: int, hi: int) -> UniformRandomPolicy:
        return self

    def act(self, obs: np.ndarray, generator: torch.Generator | None = None, deterministic: bool = False):
        u = torch.rand((obs.shape[0], self.low.shape[0]), generator=generator).numpy()
        return self.low + u * (self.high - self.low)
