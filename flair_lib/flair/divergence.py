"""k-nearest-neighbour estimates of the divergence between two state distributions: ours and the authors'.

Ours (``form="forward"``), the paper's text (after f-IRL) and the authors' LL/BW code:

    KL(P || Q) ~ log(m / (n - 1)) + (d / n) * sum_i [log nu_k(x_i) - log rho_k(x_i)]

x_1..x_n are samples of P (the demonstration's states), y_1..y_m samples of Q (the rollouts'),
rho_k(x_i) the Chebyshev (L-infinity) distance from x_i to its k-th nearest *other* x, nu_k(x_i) the
distance to its k-th nearest y (NOTES.md; Kozachenko-Leonenko, as in f-IRL). The estimate can be
negative. Raw, unnormalised observations.

The authors' IP code (``form="authors_ip"``; ``rllab_implementation/inverse_rl/utils/divergence_utils.py``
11-15, called in ``algos/dmsrd_algo.py`` 288-291 and ``utils/eval_utils.py`` 22-24) builds the tree on the
*demonstration* and queries it with the *rollout's* points:

    log(m / (n - 1)) + d * [mean_j log nu_k(y_j) - mean_i log rho_k'(x_i)]

nu_k(y_j) the distance from rollout point y_j to its k-th nearest demonstration point, k' = k except in
their FLAIR evaluation (``tests/test_dmsrd.py`` 393: 13). With k-NN densities this tends to
log(m / n) + psi(k) - psi(k') + KL(Q || P) + H(Q) - H(P): the *reverse* KL plus an entropy difference, so
a rollout narrower than the demonstration (a smooth policy inside a chattering demonstrator's cloud)
scores low. ``KLEstimator`` also names the data each was computed on (which recordings, which steps, one
estimate per rollout episode or one over all).

Duplicate points (a lander at rest repeats one observation for hundreds of steps) would make
rho_k = 0 and the estimate infinite. We floor both distances at the data's resolution: the smallest
positive k-th-neighbour distance among the demonstration states. Without duplicates the floor never
binds and the estimate is the textbook one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

FORMS = ("forward", "authors_ip")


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
    are computed once here. ``p``: (n, d) demonstration states; ``form`` and ``k_rho`` as in the module
    docstring (``k_rho`` None: ``k``)."""

    def __init__(self, p: np.ndarray, k: int = 3, workers: int = -1, form: str = "forward", k_rho: int | None = None):
        if k < 1:
            raise ValueError(f"k: expected a positive integer, got {k}")
        if form not in FORMS:
            raise ValueError(f"form: expected one of {', '.join(FORMS)}, got {form!r}")
        self.k_rho = k if k_rho is None else int(k_rho)
        self.p = _check("p", p, k, min_n=max(k, self.k_rho) + 1)
        self.k, self.workers, self.form = k, workers, form
        n = self.p.shape[0]
        self.tree = cKDTree(self.p)
        # k + 1 because the nearest point of each x_i in its own sample is x_i itself
        dist = self.tree.query(self.p, k=max(k, self.k_rho) + 1, p=np.inf, workers=workers)[0]
        rho = dist[:, self.k_rho]
        positive = dist[:, k][dist[:, k] > 0]  # the floor: the data's resolution at nu's neighbour k
        self.floor = float(positive.min()) if positive.size else 1e-12
        self.log_rho_sum = float(np.log(np.maximum(rho, self.floor)).sum())
        self.n, self.d = n, self.p.shape[1]

    def divergence(self, q: np.ndarray) -> float:
        """The estimate for rollout states ``q`` (m, d)."""
        q = _check("q", q, self.k, d=self.d, min_n=self.k)
        if self.form == "forward":
            nu = cKDTree(q).query(self.p, k=self.k, p=np.inf, workers=self.workers)[0]
            nu = nu[:, -1] if nu.ndim == 2 else nu
            log_nu_sum = float(np.log(np.maximum(nu, self.floor)).sum())
            # this order of operations is the one the cached artefacts were made with: keep it
            return float(np.log(q.shape[0] / (self.n - 1)) + self.d / self.n * (log_nu_sum - self.log_rho_sum))
        nu = self.tree.query(q, k=self.k, p=np.inf, workers=self.workers)[0]  # authors_ip: from every rollout point
        nu = nu[:, -1] if nu.ndim == 2 else nu
        mean_log_nu = float(np.log(np.maximum(nu, self.floor)).mean())
        return float(np.log(q.shape[0] / (self.n - 1)) + self.d * (mean_log_nu - self.log_rho_sum / self.n))


@dataclass(frozen=True)
class KLEstimator:
    """Which estimate of the divergence FLAIR's decision and the metrics compute, and on which data.

    ``form``: ``forward`` (ours) or ``authors_ip`` (module docstring); ``k`` the neighbour of nu (and of rho,
    unless ``k_rho``); ``recordings``: how many of a demonstration's recordings are its sample (0: all, ours;
    1: the first, as the authors' IP code, n = 1000); ``steps``: the first so many steps of each (0: all;
    their FLAIR evaluation loads 100-step chunks, ``tests/test_dmsrd.py`` 41); ``per_episode``: evaluation
    scores each rollout episode on its own and averages (their ``get_rewdiv``, ten 1000-step rollouts),
    instead of one estimate over all episodes pooled (ours). A search candidate's rollouts are pooled
    either way, as both codes do."""

    form: str = "forward"
    k: int = 3
    k_rho: int | None = None
    recordings: int = 0
    steps: int = 0
    per_episode: bool = False

    def __post_init__(self):
        if self.form not in FORMS:
            raise ValueError(f"KLEstimator.form: expected one of {', '.join(FORMS)}, got {self.form!r}")
        if self.recordings < 0 or self.steps < 0:
            raise ValueError(f"KLEstimator: recordings and steps must be >= 0, got {self.recordings}, {self.steps}")

    def sample(self, states: np.ndarray) -> np.ndarray:
        """A demonstration's sample from its trajectories ``states`` (N, T + 1, d): the recordings and steps
        this estimator uses, the final state of each left out (as a policy's rollout of T steps visits T)."""
        s = np.asarray(states)
        if s.ndim != 3:
            raise ValueError(f"states: expected (recordings, steps + 1, d), got shape {s.shape}")
        s = s[: self.recordings or None, :-1]
        s = s[:, : self.steps or None]
        return s.reshape(-1, s.shape[-1])

    def of(self, demo_states: np.ndarray) -> KnnKL:
        """The estimator against one demonstration sample ``demo_states`` (n, d)."""
        return KnnKL(demo_states, self.k, form=self.form, k_rho=self.k_rho)

    def evaluate(self, states: np.ndarray, traj) -> float:
        """The divergence of a demonstration (trajectories ``states`` (N, T + 1, d)) from a rollout set
        ``traj`` (``sim.rollout.Trajectories``): pooled, or the mean over its episodes (``per_episode``)."""
        est = self.of(self.sample(states))
        if not self.per_episode:
            return est.divergence(traj.state_samples())
        return float(np.mean([est.divergence(traj.state_samples(slice(e, e + 1))) for e in range(traj.n)]))


OURS = KLEstimator()
AUTHORS_IP = KLEstimator(form="authors_ip", recordings=1, per_episode=True)  # their loop's and baselines' estimate
AUTHORS_FLAIR_EVAL = KLEstimator(form="authors_ip", k_rho=13, recordings=1, steps=100, per_episode=True)
ESTIMATORS = {"ours": OURS, "authors_ip": AUTHORS_IP, "authors_flair_eval": AUTHORS_FLAIR_EVAL}


def kl_knn(p: np.ndarray, q: np.ndarray, k: int = 3, form: str = "forward") -> float:
    """Forward KL(p || q) from samples ``p`` (n, d), the demonstration, and ``q`` (m, d), the rollouts
    (``form="authors_ip"``: the authors' IP estimate instead)."""
    return KnnKL(p, k, form=form).divergence(q)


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
