"""``table2_mixture_optimisers``: the four optimisers of a policy mixture's weights on Inverted Pendulum."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from flair_lib.artifact import demo_sets
from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result
from flair_lib.base.seeding import int_seed
from flair_lib.flair.metrics import cosine_distance
from flair_lib.flair.mixture import OPTIMISERS, MixtureObjective, SearchConfig, make_optimiser, search

TIMING = ("*.wall_s",)  # wall-clock values: they differ from run to run

DOMAIN = "inverted_pendulum"
NAMES = {"random": "random_search", "pso": "pso", "gpo": "gpo", "cmaes": "cmaes"}


def bootstrap_ci(vals: np.ndarray, resamples: int, seed: int) -> list[float]:
    """95% percentile-bootstrap interval of the mean (NaN with fewer than two distinct values)."""
    if len(vals) < 2 or np.allclose(vals, vals[0]):
        return [float("nan")] * 2
    ci = stats.bootstrap((vals,), np.mean, n_resamples=resamples, method="percentile", random_state=seed)
    return [float(ci.confidence_interval.low), float(ci.confidence_interval.high)]


def compute(P: Profile) -> Result:
    """Each optimiser, ``seeds`` times, on mixtures of the pool (true weights known, from the
    scalability set) and on skills outside it. Tables: ``runs`` (one row per search), ``tests``
    (label, states, true weights), ``traces`` ((optimiser, seed, test) -> best KL by candidate)."""
    T, res = P.mixture_optimisers, Result(timing=TIMING)
    sk = demo_sets.skills(DOMAIN, P.name)
    demos = demo_sets.load(DOMAIN, "diayn", P.name)
    scal = demo_sets.load(DOMAIN, "scalability", P.name)
    base = P.demos.scalability_base
    pool = sk.policies[:base]
    tests = [(f"mixture {i - base + 1}", scal.pooled_states(i), np.asarray(scal.mixture_weights)[i])
             for i in range(base, base + T.mixtures)]
    tests += [(f"skill {z} (outside the pool)", demos.pooled_states(z), None) for z in range(base, base + T.novel)]
    cfg = SearchConfig(batch=T.batch, cap=T.cap, epsilon=T.epsilon)
    rows, traces = [], {}
    for name in OPTIMISERS:
        for s in range(T.seeds):
            for d, (label, states, true_w) in enumerate(tests):
                obj = MixtureObjective(DOMAIN, pool, states, rollouts=T.rollouts,
                                       seed=int_seed(P.seed, "table2", "objective", name, s, d))
                out = search(obj, make_optimiser(name, len(pool), int_seed(P.seed, "table2", "optimiser", name, s, d),
                                                 batch=T.batch), cfg)
                cos = float(cosine_distance(out.best_weights, true_w)[0]) if true_w is not None else np.nan
                rows.append({"optimiser": name, "seed": s, "demonstration": label, "best KL": out.best_kl,
                             "candidates": len(out.kl), "episodes": out.episodes, "stopped early": out.stopped_early,
                             "wall s": out.wall_s, "cosine distance to true w": cos})
                traces[name, s, d] = out.best_kl_by_candidate
    runs = pd.DataFrame(rows)
    avg = {}
    for name in OPTIMISERS:
        mine = runs[runs.optimiser == name]
        per_seed = mine.pivot(index="seed", columns="demonstration", values="best KL").mean(axis=1)
        avg[name] = float(mine.groupby("demonstration")["best KL"].mean().mean())
        res.log(f"average_kl.{NAMES[name]}", avg[name])
        res.log(f"average_kl_ci.{NAMES[name]}", bootstrap_ci(mine["best KL"].to_numpy(), T.bootstrap,
                                                             int_seed(P.seed, "table2", "bootstrap", name)))
        res.log(f"average_kl_per_seed.{NAMES[name]}", per_seed.to_numpy())
        res.log(f"episodes.{NAMES[name]}", float(mine["episodes"].mean()))
        res.log(f"per_demonstration.{NAMES[name]}", mine.groupby("demonstration")["best KL"].mean().to_dict())
        res.log(f"weight_cosine_distance.{NAMES[name]}", float(mine["cosine distance to true w"].mean()))
    for name in ("pso", "gpo", "cmaes"):
        res.log(f"relative_pct.{name}", 100 * (avg[name] - avg["random"]) / abs(avg["random"]))
    res.log("ordering", [NAMES[n] for n in sorted(OPTIMISERS, key=lambda n: avg[n])])
    res.tables.update(runs=runs, tests=tests, traces=traces, average=avg)
    return res
