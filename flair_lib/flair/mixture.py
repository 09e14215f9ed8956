"""Mixture optimisation: the weights of known strategies that best explain a new demonstration.

    result = search(MixtureObjective(domain, strategies, demo_states, rollouts=1, seed=...),
                    make_optimiser("random", k=len(strategies), seed=...), SearchConfig(...))

The objective of a weight vector w on the simplex is ``kl_knn(demonstration states || states of the
mixture policy w)``. Candidates come in batches that the engine rolls out together (30 for IP,
9 for LL/BW in the paper), ``rollouts`` episodes each; the search stops early once a batch holds a
candidate below ``epsilon``, or when ``cap`` candidates have been tried; the best so far is kept.

Four optimisers behind one ask/tell interface: random search (the paper's: the K one-hot vectors
first, then U(0,1)^K draws divided by their sum), particle swarm (pymoo), Gaussian-process Bayesian
optimisation (scikit-learn's GP, fitted once a batch) and CMA-ES (cma).

The simplex constraint, the same for all four: every optimiser searches the box [0, 1]^K and a point x
is mapped to w = x / sum(x) (uniform weights if x = 0). For random search that *is* the paper's
sampling; for the others the map is many-to-one (x and c*x give the same w), which costs them nothing
but a flat direction, and keeps the libraries' own box handling.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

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
    """Gaussian-process Bayesian optimisation that keeps its model through a batch.

    Model and acquisition are bayes_opt's defaults (the library this search used before): scikit-learn's GP on
    -KL with a Matern 5/2 kernel (one length scale in [1e-5, 1e5]), alpha 1e-6, normalised targets, its marginal
    likelihood maximised from 1 + ``restarts`` starts; UCB with ``kappa`` 2.576, maximised over ``n_random``
    uniform points, then L-BFGS-B from the best ``n_smart`` of them. The first batch, with nothing seen, is
    uniform. A batch is made with the *constant liar*: each suggestion is registered with the worst KL seen so far
    and the GP conditioned on it with its hyper-parameters kept; the next batch refits on the true values.

    Written here rather than through bayes_opt, whose ``suggest`` refits the hyper-parameters at every call: fed a
    batch's lies, the length scale fell to its lower bound within 2-6 suggestions at 300 points (issue 43), so
    the rest of the batch came from a model with no correlation left; bayes_opt also copies its cache at every
    ``register``. ``length_scales``: the fitted one per batch (what the lies no longer move)."""

    def __init__(self, k: int, seed: int, n_random: int = 10_000, n_smart: int = 10, restarts: int = 5,
                 kappa: float = 2.576):
        self.k, self.n_random, self.n_smart, self.restarts, self.kappa = k, n_random, n_smart, restarts, kappa
        self.r = np.random.default_rng(seed)
        self.x: list[np.ndarray] = []
        self.y: list[float] = []
        self.length_scales: list[float] = []

    def _fit(self, x: np.ndarray, target: np.ndarray, kernel=None):
        """The GP on ``(x, target)``: hyper-parameters fitted when ``kernel`` is None, else ``kernel``'s kept."""
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import Matern

        gp = GaussianProcessRegressor(kernel=Matern(nu=2.5) if kernel is None else kernel, alpha=1e-6,
                                      normalize_y=True, optimizer="fmin_l_bfgs_b" if kernel is None else None,
                                      n_restarts_optimizer=self.restarts if kernel is None else 0,
                                      random_state=int(self.r.integers(2**31)))
        with warnings.catch_warnings():  # as bayes_opt: an unconverged likelihood fit still gives a usable GP
            warnings.simplefilter("ignore", ConvergenceWarning)
            return gp.fit(x, target)

    def _ucb(self, gp, x: np.ndarray) -> np.ndarray:
        mu, sd = gp.predict(x, return_std=True)
        return mu + self.kappa * sd

    def _suggest(self, gp) -> np.ndarray:
        """UCB's maximiser: the best of ``n_random`` uniform points, polished by L-BFGS-B from the best few. Each
        polish step takes the value and its forward differences in one ``predict`` of K + 1 rows (a GP
        prediction costs O(points seen^2) however few rows it has)."""
        from scipy.optimize import minimize

        cand = self.r.uniform(0.0, 1.0, (self.n_random, self.k))
        u = self._ucb(gp, cand)
        order = np.argsort(-u, kind="stable")
        best, best_u = cand[order[0]], u[order[0]]
        h = 1e-6

        def neg_and_grad(x):
            step = np.where(x + h <= 1.0, h, -h)  # stay inside the box at its upper face
            v = self._ucb(gp, np.vstack([x, x + np.diag(step)]))
            return -v[0], -(v[1:] - v[0]) / step

        for x0 in cand[order[: self.n_smart]]:
            res = minimize(neg_and_grad, x0, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * self.k)
            if -res.fun > best_u:
                best, best_u = np.clip(res.x, 0.0, 1.0), -res.fun
        return best

    def ask(self, n: int) -> np.ndarray:
        if not self.x:
            return self.r.uniform(0.0, 1.0, (n, self.k))
        x, target = np.array(self.x), -np.array(self.y)
        gp = self._fit(x, target)
        self.length_scales.append(float(gp.kernel_.length_scale))
        lie, out = target.min(), []
        for i in range(n):
            if i:  # the last suggestion registered at the lie, the kernel kept
                x, target = np.vstack([x, out[-1]]), np.append(target, lie)
                gp = self._fit(x, target, gp.kernel_)
            out.append(self._suggest(gp))
        return np.array(out)

    def tell(self, x: np.ndarray, kl: np.ndarray) -> None:
        self.x += list(np.asarray(x, dtype=np.float64))
        self.y += [float(v) for v in kl]


class RefitEveryGPO:
    """The GPO Table 2 used until ``table2_mixture_optimisers.SEARCH_VERSION`` 2, kept as ``make bench``'s
    baseline: bayes_opt (UCB), rebuilt from every point seen at each batch, its hyper-parameters refitted at
    every suggestion, the lies included."""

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


class RandomSearchAuthors:
    """The authors' random search for Table 2 (``scripts/inverted_pendulum_dmsrd_optimize.py`` 90-91): U(0, 1)^K
    draws, then the rows of ``diag(0, 1, ..., K - 1)`` *last*; normalised, row 0 (all zeros) is the uniform
    mixture, so strategy 1's pure weights are never tried. ``cap`` candidates in all (K of them the diagonal's).
    Reports the best of every candidate, as theirs."""

    def __init__(self, k: int, seed: int, cap: int):
        self.k, self.cap, self.r, self.asked = k, cap, np.random.default_rng(seed), 0

    def ask(self, n: int) -> np.ndarray:
        rows = []
        for _ in range(n):
            j = self.asked - (self.cap - self.k)  # >= 0: the diagonal's row j
            rows.append(np.eye(self.k)[j] * j if j >= 0 else self.r.uniform(0, 1, self.k))
            self.asked += 1
        return np.array(rows)

    def tell(self, x: np.ndarray, kl: np.ndarray) -> None:
        pass

    def reported(self, kl: np.ndarray) -> float:
        return float(np.min(kl))


class CMAESAuthors:
    """The authors' CMA-ES for Table 2 (``scripts/inverted_pendulum_dmsrd_optimize.py`` 136-177): cma from a
    random simplex point with step 1.0, bounds [0, inf], cma's default population (4 + 3 ln K, 8 at K = 5), whole
    generations only (``grid_shots // popsize``); ``tell`` is given the simplex-normalised weights rather than the
    points cma asked for, and the script reports the best of the **last generation** (``reported``)."""

    whole_batches = True

    def __init__(self, k: int, seed: int):
        import cma

        r = np.random.default_rng(seed)
        x0 = to_simplex(r.uniform(0.0, 1.0, (1, k)))[0]
        self.es = cma.CMAEvolutionStrategy(x0, 1.0, {"bounds": [0.0, np.inf], "seed": int(r.integers(1, 2**31)),
                                                     "verbose": -9})
        self.batch, self.x = self.es.popsize, None

    @property
    def stopped(self) -> bool:
        return bool(self.es.stop())

    def ask(self, n: int) -> np.ndarray:
        self.x = np.array(self.es.ask())
        return self.x[:n]

    def tell(self, x: np.ndarray, kl: np.ndarray) -> None:
        if len(kl) == len(self.x):  # a generation cut by a cap below one (smoke) ends the search untold
            self.es.tell(list(to_simplex(self.x)), [float(v) for v in kl])  # theirs: the normalised rows (172)

    def reported(self, kl: np.ndarray) -> float:
        return float(np.min(kl[-self.batch:]))


class PSOAuthors:
    """The authors' PSO for Table 2 (``scripts/inverted_pendulum_dmsrd_optimize.py`` 179-209), on pyswarms'
    backend as theirs: 20 particles, star topology, c1 0.5, c2 1.5, w 0.6, in [0, 1]^K. An iteration evaluates the
    20 positions and re-evaluates the 20 personal bests, of which the first's value stands for all
    (``rollout(...)[0]``, line 194), so it asks 40 candidates; new positions are normalised to the simplex. The
    script reports the swarm's ``best_cost``, a minimum over noisy evaluations (``reported``). pyswarms draws
    from NumPy's global generator: each call runs on this optimiser's own saved state, the caller's restored. Its
    reporters, made at import and with the topology, would set up the root logger with a ``report.log`` in the
    working directory; ``LOG_CFG`` points them at a configuration that sets up nothing."""

    whole_batches = True
    particles = 20

    def __init__(self, k: int, seed: int):
        from flair_lib.base.paths import environ

        with environ(LOG_CFG=str(Path(__file__).parents[1] / "assets" / "pyswarms_logging.yaml")):
            import pyswarms.backend as ps
            from pyswarms.backend.topology import Star

            self.ps, self.topology = ps, Star()
        self.state = np.random.RandomState(np.random.default_rng(seed).integers(2**31)).get_state()
        self.swarm = self._global(lambda: ps.create_swarm(
            n_particles=self.particles, dimensions=k, options={"c1": 0.5, "c2": 1.5, "w": 0.6},
            bounds=(np.zeros(k), np.ones(k))))
        self.batch = 2 * self.particles

    def _global(self, fn):
        outer = np.random.get_state()
        np.random.set_state(self.state)
        try:
            return fn()
        finally:
            self.state = np.random.get_state()
            np.random.set_state(outer)

    def ask(self, n: int) -> np.ndarray:
        return np.vstack([self.swarm.position, self.swarm.pbest_pos])[:n]

    def tell(self, x: np.ndarray, kl: np.ndarray) -> None:
        sw, p = self.swarm, self.particles
        if len(kl) < self.batch:  # an iteration cut by a cap below one (smoke) ends the search: keep its best
            sw.best_cost = min(float(sw.best_cost), float(np.min(kl)))
            return
        sw.current_cost = np.asarray(kl[:p], dtype=np.float64)
        sw.pbest_cost = float(kl[p])  # theirs: the first personal best's value, broadcast
        sw.pbest_pos, sw.pbest_cost = self.ps.compute_pbest(sw)
        if np.min(sw.pbest_cost) < sw.best_cost:
            sw.best_pos, sw.best_cost = self.topology.compute_gbest(sw)
        sw.velocity = self._global(lambda: self.topology.compute_velocity(sw))
        sw.position = to_simplex(self.topology.compute_position(sw))

    def reported(self, kl: np.ndarray) -> float:
        return float(self.swarm.best_cost)


AUTHORS_OPTIMISERS = ("random_authors", "pso_authors", "cmaes_authors")  # GPO's is not in their repository


def make_optimiser(name: str, k: int, seed: int, batch: int = 30, cap: int = 2000):
    """One of ``OPTIMISERS`` or ``AUTHORS_OPTIMISERS`` for K strategies (``cap``: the search's, which the
    authors' random search needs to place its diagonal last)."""
    if name == "random":
        return RandomSearch(k, seed)
    if name == "pso":
        return PSO(k, seed, batch)
    if name == "gpo":
        return GPO(k, seed)
    if name == "cmaes":
        return CMAES(k, seed, batch)
    if name == "random_authors":
        return RandomSearchAuthors(k, seed, cap)
    if name == "pso_authors":
        return PSOAuthors(k, seed)
    if name == "cmaes_authors":
        return CMAESAuthors(k, seed)
    raise ValueError(f"optimiser: expected one of {list(OPTIMISERS + AUTHORS_OPTIMISERS)}, got {name!r}")


@dataclass
class SearchResult:
    """Every candidate tried, in order, and the best."""

    weights: np.ndarray  # (M, K) on the simplex
    kl: np.ndarray  # (M,)
    episodes: int
    stopped_early: bool
    wall_s: float
    reported: float | None = None  # the authors' optimisers: the value their script reported (None: ours)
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


def search(objective: MixtureObjective, optimiser, cfg: SearchConfig, desc: str | None = None) -> SearchResult:
    """Batches of candidates until one is below ``cfg.epsilon`` or ``cfg.cap`` are tried; ``desc``: a progress
    bar of that name over the candidates, with the best KL so far (none without)."""
    from flair_lib.base.progress import tqdm

    t0, ws, kls, early = time.perf_counter(), [], [], False
    k = len(objective.strategies)
    if k == 1:  # one strategy: the only mixture is w = [1]
        kl = objective(np.ones((1, 1)))
        return SearchResult(np.ones((1, 1)), kl, objective.rollouts, bool(kl[0] < cfg.epsilon),
                            time.perf_counter() - t0)
    tried, batch = 0, getattr(optimiser, "batch", cfg.batch)  # the authors' optimisers keep their own
    bar = tqdm(total=cfg.cap, desc=desc, disable=desc is None, unit="candidate", mininterval=2.0, leave=False)
    best = np.inf
    while tried < cfg.cap:
        n = min(batch, cfg.cap - tried)
        if tried and getattr(optimiser, "whole_batches", False) and (n < batch or getattr(optimiser, "stopped", False)):
            break  # theirs run whole generations (iterations) only, CMA-ES until cma says stop; a cap below one: cut
        x = optimiser.ask(n)
        w = to_simplex(x)
        kl = objective(w)
        optimiser.tell(x, kl)
        ws.append(w)
        kls.append(kl)
        tried += len(kl)
        best = min(best, float(np.min(kl)))
        bar.set_postfix({"best KL": f"{best:.3g}"}, refresh=False)
        bar.update(len(kl))
        if (kl < cfg.epsilon).any():
            early = True
            break
    bar.close()
    w_all, kl_all = np.concatenate(ws), np.concatenate(kls)
    reported = optimiser.reported(kl_all) if hasattr(optimiser, "reported") else None
    return SearchResult(w_all, kl_all, len(kl_all) * objective.rollouts, early, time.perf_counter() - t0, reported)
