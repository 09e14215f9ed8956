"""k-nearest-neighbour estimate of the forward KL divergence between two state distributions.

    KL(P || Q) ~ log(m / (n - 1)) + (d / n) * sum_i [log nu_k(x_i) - log rho_k(x_i)]

x_1..x_n are samples of P (the demonstration's states), y_1..y_m samples of Q (the rollouts'),
rho_k(x_i) the Chebyshev (L-infinity) distance from x_i to its k-th nearest *other* x, nu_k(x_i) the
distance to its k-th nearest y (NOTES.md; Kozachenko-Leonenko, as in f-IRL). The estimate can be
negative. Raw, unnormalised observations.

Duplicate points (a lander at rest repeats one observation for hundreds of steps) would make
rho_k = 0 and the estimate infinite. We floor both distances at the data's resolution: the smallest
positive k-th-neighbour distance among the demonstration states. Without duplicates the floor never
binds and the estimate is the textbook one.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _check(name: str, x: np.ndarray, k: int, d: int | None = None, min_n: int = 1) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D array (samples, dimensions), got shape {x.shape}")
    if x.shape[0] < min_n:
        raise ValueError(f"{name}: expected at least {min_n} samples for k = {k}, got {x.shape[0]}")
    if d is not None and x.shape[1] != d:
        raise ValueError(f"{name}: expected {d} dimensions like p, got {x.shape[1]}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name}: contains NaN or inf")
    return x


class KnnKL:
    """The estimator with the demonstration side precomputed: ``KnnKL(p).divergence(q)``.

    FLAIR scores thousands of candidate mixtures against one demonstration; its KD-tree and rho_k
    are computed once here. ``p``: (n, d) demonstration states."""

    def __init__(self, p: np.ndarray, k: int = 3, workers: int = -1):
        if k < 1:
            raise ValueError(f"k: expected a positive integer, got {k}")
        self.p = _check("p", p, k, min_n=k + 1)
        self.k, self.workers = k, workers
        n = self.p.shape[0]
        # k + 1 because the nearest point of each x_i in its own sample is x_i itself
        rho = cKDTree(self.p).query(self.p, k=k + 1, p=np.inf, workers=workers)[0][:, k]
        positive = rho[rho > 0]
        self.floor = float(positive.min()) if positive.size else 1e-12
        self.log_rho_sum = float(np.log(np.maximum(rho, self.floor)).sum())
        self.n, self.d = n, self.p.shape[1]

    def divergence(self, q: np.ndarray) -> float:
        """KL(P || Q) for rollout states ``q`` (m, d)."""
        q = _check("q", q, self.k, d=self.d, min_n=self.k)
        nu = cKDTree(q).query(self.p, k=self.k, p=np.inf, workers=self.workers)[0]
        nu = nu[:, -1] if nu.ndim == 2 else nu
        log_nu_sum = float(np.log(np.maximum(nu, self.floor)).sum())
        return float(np.log(q.shape[0] / (self.n - 1)) + self.d / self.n * (log_nu_sum - self.log_rho_sum))


def kl_knn(p: np.ndarray, q: np.ndarray, k: int = 3) -> float:
    """Forward KL(p || q) from samples ``p`` (n, d), the demonstration, and ``q`` (m, d), the rollouts."""
    return KnnKL(p, k).divergence(q)


def gaussian_kl(mu0: np.ndarray, cov0: np.ndarray, mu1: np.ndarray, cov1: np.ndarray) -> float:
    """Closed-form KL(N(mu0, cov0) || N(mu1, cov1)), for validating the estimator."""
    mu0, mu1 = np.asarray(mu0, float), np.asarray(mu1, float)
    d = mu0.shape[0]
    inv1 = np.linalg.inv(cov1)
    diff = mu1 - mu0
    _, logdet0 = np.linalg.slogdet(cov0)
    _, logdet1 = np.linalg.slogdet(cov1)
    return float(0.5 * (np.trace(inv1 @ cov0) + diff @ inv1 @ diff - d + logdet1 - logdet0))


def kl_matrix(ds, k: int = 3) -> np.ndarray:
    """``m[i, j] = kl_knn(demonstration i || demonstration j)`` over a ``DemoSet``'s pooled states,
    shape (n, n), NaN on the diagonal."""
    n = ds.n_demonstrations
    m = np.full((n, n), np.nan)
    for i in range(n):
        for j in range(n):
            if i != j:
                m[i, j] = kl_knn(ds.pooled_states(i), ds.pooled_states(j), k)
    return m


def near_duplicates(m: np.ndarray, epsilon: float) -> list[tuple[int, int]]:
    """Pairs ``(i, j)``, i < j, whose KL lies below ``epsilon`` in *both* directions: a mixture
    threshold of ``epsilon`` could explain either demonstration by the other."""
    both = np.fmax(m, m.T)
    return [(int(i), int(j)) for i, j in zip(*np.triu_indices(len(m), 1), strict=True) if both[i, j] < epsilon]
