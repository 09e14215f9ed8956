"""Mixture optimisation: the weights of known strategies that best explain a new demonstration.

    result = search(MixtureObjective(domain, strategies, demo_states, rollouts=1, seed=...),
                    make_optimiser("random", k=len(strategies), seed=...), SearchConfig(...))

The objective of a weight vector w on the simplex is ``kl_knn(demonstration states || states of the
mixture policy w)``. Candidates come in batches that the engine rolls out together (30 for IP,
9 for LL/BW in the paper), ``rollouts`` episodes each; the search stops early once a batch holds a
candidate below ``epsilon``, or when ``cap`` candidates have been tried; the best so far is kept.

Four optimisers behind one ask/tell interface: random search (the paper's: the K one-hot vectors
first, then U(0,1)^K draws divided by their sum), particle swarm (pymoo), Gaussian-process Bayesian
optimisation (bayesian-optimization) and CMA-ES (cma).

The simplex constraint, the same for all four: every optimiser searches the box [0, 1]^K and a point x
is mapped to w = x / sum(x) (uniform weights if x = 0). For random search that *is* the paper's
sampling; for the others the map is many-to-one (x and c*x give the same w), which costs them nothing
but a flat direction, and keeps the libraries' own box handling.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from flair_lib.base.seeding import seed_sequence
from flair_lib.flair.divergence import OURS, KLEstimator
from flair_lib.rl.policies import GaussianMLPPolicy, MixturePolicy
from flair_lib.sim.rollout import rollout

OPTIMISERS = ("random", "pso", "gpo", "cmaes")


def to_simplex(x: np.ndarray) -> np.ndarray:
    """Rows of the box [0, 1]^K mapped to the simplex, ``(M, K) -> (M, K)``."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, None)
    s = x.sum(axis=1, keepdims=True)
    return np.where(s > 0, x / np.where(s > 0, s, 1.0), 1.0 / x.shape[1])


@dataclass(frozen=True)
class SearchConfig:
    batch: int = 30  # candidates rolled out together
    cap: int = 2000  # candidates at most
    epsilon: float = 1.0  # stop once a candidate's KL is below this

    def __str__(self) -> str:  # for a reader: "batches of 30, at most 2000 candidates, stop below KL 1"
        return f"batches of {self.batch}, at most {self.cap} candidates, stop below KL {self.epsilon:g};"


class MixtureObjective:
    """KL of candidate mixtures to one demonstration. ``demo_states``: (n, d) states of the
    demonstration; each call rolls out every candidate ``rollouts`` times in one engine call, whose states
    are pooled into one estimate by ``estimator`` (ours by default; ``divergence.KLEstimator``)."""

    def __init__(self, domain: str, strategies: list[GaussianMLPPolicy], demo_states: np.ndarray,
                 rollouts: int = 1, seed: int = 0, estimator: KLEstimator = OURS):
        self.domain, self.strategies, self.rollouts, self.seed = domain, list(strategies), rollouts, seed
        self.kl = estimator.of(demo_states)
        self.calls = 0

    @classmethod
    def for_trajectories(cls, domain: str, strategies: list[GaussianMLPPolicy], states: np.ndarray,
                         rollouts: int = 1, seed: int = 0, estimator: KLEstimator = OURS) -> MixtureObjective:
        """The objective for a demonstration given as trajectories ``states`` (N, T + 1, d), as
        ``DemoSet.transitions`` returns them: the recordings and steps ``estimator`` uses (ours: its N * T
        states before the last) are the target."""
        return cls(domain, strategies, estimator.sample(states), rollouts, seed, estimator)

    def __call__(self, weights: np.ndarray) -> np.ndarray:
        """KL of each row of ``weights`` (M, K), shape (M,)."""
        w = np.asarray(weights, dtype=np.float64)
        traj = rollout(self.domain, MixturePolicy.for_candidates(self.strategies, w, repeats=self.rollouts),
                       len(w) * self.rollouts, seed_sequence(self.seed, "mixture-objective", self.calls))
        self.calls += 1
        r = self.rollouts
        return np.array([self.kl.divergence(traj.state_samples(slice(m * r, (m + 1) * r))) for m in range(len(w))])


class RandomSearch:
    """The paper's random search: the K one-hot vectors first, then U(0, 1)^K draws."""

    def __init__(self, k: int, seed: int):
        self.k, self.r, self.asked = k, np.random.default_rng(seed), 0

    def ask(self, n: int) -> np.ndarray:
        rows = []
        for _ in range(n):
            rows.append(np.eye(self.k)[self.asked] if self.asked < self.k else self.r.uniform(0, 1, self.k))
            self.asked += 1
        return np.array(rows)

    def tell(self, x: np.ndarray, kl: np.ndarray) -> None:
        pass


class PSO:
    """pymoo's particle swarm, driven by ask/tell; the swarm is the batch."""

    def __init__(self, k: int, seed: int, batch: int):
        from pymoo.algorithms.soo.nonconvex.pso import PSO as _PSO
        from pymoo.core.problem import Problem

        self.algo = _PSO(pop_size=batch)
        self.algo.setup(Problem(n_var=k, n_obj=1, xl=0.0, xu=1.0), termination=("n_eval", 10**9), seed=seed,
                        verbose=False)
        self.pop = None

    def ask(self, n: int) -> np.ndarray:
        self.pop = self.algo.ask()
        return self.pop.get("X")[:n]

    def tell(self, x: np.ndarray, kl: np.ndarray) -> None:
        f = np.full(len(self.pop), np.inf)
        f[: len(kl)] = kl
        self.pop.set("F", f[:, None])
        self.algo.tell(infills=self.pop)


class GPO:
    """Gaussian-process Bayesian optimisation (bayesian-optimization, UCB). The library suggests one
    point at a time; a batch is made with the *constant liar*: each suggestion is registered with
    the worst KL seen so far until the batch is full, then the lies are replaced by the true values."""

    def __init__(self, k: int, seed: int):
        self.k, self.seed = k, seed
        self.x: list[np.ndarray] = []
        self.y: list[float] = []
        self.rounds = 0

    def _optimiser(self):
        from bayes_opt import BayesianOptimization

        opt = BayesianOptimization(f=None, pbounds={f"x{i}": (0.0, 1.0) for i in range(self.k)}, verbose=0,
                                   random_state=int(self.seed + self.rounds), allow_duplicate_points=True)
        for x, y in zip(self.x, self.y, strict=True):
            opt.register(params=x, target=-y)
        return opt

    def ask(self, n: int) -> np.ndarray:
        opt, out = self._optimiser(), []
        lie = -max(self.y) if self.y else 0.0
        for _ in range(n):
            p = opt.suggest()
            x = np.array([p[f"x{i}"] for i in range(self.k)])
            out.append(x)
            opt.register(params=x, target=lie)
        self.rounds += 1
        return np.array(out)

    def tell(self, x: np.ndarray, kl: np.ndarray) -> None:
        self.x += list(np.asarray(x))
        self.y += [float(v) for v in kl]


class CMAES:
    """cma's CMA-ES with the batch as its population, bounded to [0, 1]^K."""

    def __init__(self, k: int, seed: int, batch: int):
        import cma

        self.es = cma.CMAEvolutionStrategy(np.full(k, 0.5), 0.3, {"bounds": [0.0, 1.0], "popsize": batch,
                                                                    "seed": int(seed) + 1, "verbose": -9})
        self.x = None

    def ask(self, n: int) -> np.ndarray:
        self.x = self.es.ask()
        return np.array(self.x[:n])

    def tell(self, x: np.ndarray, kl: np.ndarray) -> None:
        f = list(kl) + [float(np.max(kl))] * (len(self.x) - len(kl))  # a short last batch: pad with its worst
        self.es.tell(self.x, f)


def make_optimiser(name: str, k: int, seed: int, batch: int = 30):
    """One of ``OPTIMISERS`` for K strategies."""
    if name == "random":
        return RandomSearch(k, seed)
    if name == "pso":
        return PSO(k, seed, batch)
    if name == "gpo":
        return GPO(k, seed)
    if name == "cmaes":
        return CMAES(k, seed, batch)
    raise ValueError(f"optimiser: expected one of {list(OPTIMISERS)}, got {name!r}")


@dataclass
class SearchResult:
    """Every candidate tried, in order, and the best."""

    weights: np.ndarray  # (M, K) on the simplex
    kl: np.ndarray  # (M,)
    episodes: int
    stopped_early: bool
    wall_s: float
    best_kl_by_candidate: np.ndarray = field(init=False)  # running minimum, (M,)

    def __post_init__(self):
        self.best_kl_by_candidate = np.minimum.accumulate(self.kl) if len(self.kl) else self.kl

    @property
    def best(self) -> int:
        return int(np.argmin(self.kl))

    @property
    def best_weights(self) -> np.ndarray:
        return self.weights[self.best]

    @property
    def best_kl(self) -> float:
        return float(self.kl[self.best])


def search(objective: MixtureObjective, optimiser, cfg: SearchConfig) -> SearchResult:
    """Batches of candidates until one is below ``cfg.epsilon`` or ``cfg.cap`` are tried."""
    t0, ws, kls, early = time.perf_counter(), [], [], False
    k = len(objective.strategies)
    if k == 1:  # one strategy: the only mixture is w = [1]
        kl = objective(np.ones((1, 1)))
        return SearchResult(np.ones((1, 1)), kl, objective.rollouts, bool(kl[0] < cfg.epsilon),
                            time.perf_counter() - t0)
    tried = 0
    while tried < cfg.cap:
        x = optimiser.ask(min(cfg.batch, cfg.cap - tried))
        w = to_simplex(x)
        kl = objective(w)
        optimiser.tell(x, kl)
        ws.append(w)
        kls.append(kl)
        tried += len(kl)
        if (kl < cfg.epsilon).any():
            early = True
            break
    w_all, kl_all = np.concatenate(ws), np.concatenate(kls)
    return SearchResult(w_all, kl_all, len(kl_all) * objective.rollouts, early, time.perf_counter() - t0)
