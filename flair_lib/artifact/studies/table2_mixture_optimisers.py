"""``table2_mixture_optimisers``: the four optimisers of a policy mixture's weights on Inverted Pendulum."""

from __future__ import annotations

import functools
from collections import Counter

import numpy as np
import pandas as pd
import torch
from scipy import stats

from flair_lib.artifact import demo_sets
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.pipeline import tasks as pipeline_tasks
from flair_lib.artifact.profiles import Profile, get_profile
from flair_lib.artifact.studies import CONTROL_READS, Artefact, Result, Study, Task
from flair_lib.base.cache import Entry, artefact_key, declare_kind, load_or_build
from flair_lib.base.seeding import int_seed
from flair_lib.flair.metrics import cosine_distance
from flair_lib.flair.mixture import (
    AUTHORS_OPTIMISERS,
    OPTIMISERS,
    MixtureObjective,
    SearchConfig,
    SearchResult,
    make_optimiser,
    search,
)

STUDY = Study(reads=CONTROL_READS, timing=("*.wall_s",),
              cost_leaves_out="GPO's Gaussian process, at the paper's cap costlier than its rollouts (make bench)")

DOMAIN = "inverted_pendulum"
NAMES = {"random": "random_search", "pso": "pso", "gpo": "gpo", "cmaes": "cmaes"}
# the authors' optimisers as their Table 2 script ran them (mixture.AUTHORS_OPTIMISERS) -> the one of ours they stand
# beside; GPO has none (theirs is not in their repository)
THEIRS = {name: name.removesuffix("_authors") for name in AUTHORS_OPTIMISERS}
SEARCHED = OPTIMISERS + AUTHORS_OPTIMISERS


def bootstrap_ci(vals: np.ndarray, resamples: int, seed: int) -> list[float]:
    """95% percentile-bootstrap interval of the mean (NaN with fewer than two distinct values)."""
    if len(vals) < 2 or np.allclose(vals, vals[0]):
        return [float("nan")] * 2
    ci = stats.bootstrap((vals,), np.mean, n_resamples=resamples, method="percentile", random_state=seed)
    return [float(ci.confidence_interval.low), float(ci.confidence_interval.high)]


# one search of the table (kind table2_search): bump when a search's candidates or KLs change
SEARCH_VERSION = declare_kind("table2_search", 2)  # 2: GPO keeps its model through a batch (mixture.GPO; issue 43)


def search_tests(P: Profile) -> list[tuple[str, str, int]]:
    """The tests, without loading anything, as ``(label, set, index)``: the first ``mixtures`` mixtures of the
    scalability set (true weights known), then ``novel`` skills outside the pool, from our DIAYN set."""
    T, base = P.mixture_optimisers, P.demos.scalability_base
    return ([(f"mixture {i - base + 1}", "scalability", i) for i in range(base, base + T.mixtures)]
            + [(f"skill {z} (outside the pool)", "diayn", z) for z in range(base, base + T.novel)])


@functools.lru_cache(maxsize=2)
def _inputs(profile: str, keys: tuple[str, ...]):
    """``inputs`` of ``profile``, loaded once per process (a task worker runs many searches); ``keys``
    (of the skills and sets) name the content, so that data made again is loaded again."""
    P = get_profile(profile)
    sk = demo_sets.train_or_load_skills(DOMAIN, P, progress=False)
    sets = {w: demo_sets.load(DOMAIN, w, P) for w in ("diayn", "scalability")}
    tests = [(label, sets[w].pooled_states(i), np.asarray(sets[w].mixture_weights)[i] if w == "scalability" else None)
             for label, w, i in search_tests(P)]
    return sk.policies[:P.demos.scalability_base], tests


def _input_keys(P: Profile) -> tuple[str, ...]:
    return (demo_sets.skills_key(DOMAIN, P), demo_sets.selection_key(DOMAIN, P),
            *(demo_sets.set_key(DOMAIN, w, P) for w in ("diayn", "scalability")))


def inputs(P: Profile):
    """The pool (the scalability set's base skills) and the tests (``search_tests``), ``(label, states (n, d),
    true weights (K,) or None)``."""
    return _inputs(P.name, _input_keys(P))


def _config(P: Profile, name: str) -> SearchConfig:
    """The profile's search; the authors' optimisers without the early stop (their script runs each to its
    budget) at the same cap."""
    T = P.mixture_optimisers
    return SearchConfig(batch=T.batch, cap=T.cap, epsilon=-np.inf if name in THEIRS else T.epsilon)


def _seeds(P: Profile, name: str, s: int, d: int) -> tuple[int, int]:
    return (int_seed(P.seed, "table2", "objective", name, s, d), int_seed(P.seed, "table2", "optimiser", name, s, d))


def search_key(P: Profile, name: str, s: int, d: int) -> str:
    """The key of optimiser ``name``'s search ``s`` on test ``d`` (``search_tests``): the search settings, its
    two seeds, the test, and the keys of what it is made from (the pool's skills and their selection, the
    test's set); computed without loading any of them."""
    T = P.mixture_optimisers
    label, which, _ = search_tests(P)[d]
    return artefact_key("table2_search", SEARCH_VERSION,
                        {"domain": DOMAIN, "optimiser": name, "search": _config(P, name), "test": label,
                         "pool": P.demos.scalability_base, "rollouts": T.rollouts,
                         "seeds": list(_seeds(P, name, s, d))},
                        [demo_sets.selection_key(DOMAIN, P), demo_sets.set_key(DOMAIN, which, P)])


def tasks(P: Profile) -> list[Task]:
    """One per search: every optimiser, seed and test (listing loads nothing)."""
    out, work = [], Counter({("candidate", DOMAIN): P.mixture_optimisers.cap})  # the authors' run to it
    for name in SEARCHED:
        for s in range(P.mixture_optimisers.seeds):
            for d, (label, _, _) in enumerate(search_tests(P)):
                key = search_key(P, name, s, d)
                out.append(Task(Artefact("table2_search", f"Table 2: {name} seed {s}, {label}", key, cost=work), _task,
                                {"profile": P.name, "name": name, "s": s, "d": d},
                                done=Entry("table2_search", key).exists()))
    return out


def artefacts(P: Profile) -> list[Artefact]:
    """One per search (``tasks``)."""
    return pipeline_tasks.artefacts(tasks(P))


def _search(P: Profile, name: str, s: int, d: int) -> SearchResult:
    """One search of the table on ``inputs(P)``, cached."""
    T = P.mixture_optimisers
    obj_seed, opt_seed = _seeds(P, name, s, d)

    def build(_work):
        pool, tests = inputs(P)
        obj = MixtureObjective(DOMAIN, pool, tests[d][1], rollouts=T.rollouts, seed=obj_seed)
        cfg = _config(P, name)
        out = search(obj, make_optimiser(name, len(pool), opt_seed, batch=T.batch, cap=cfg.cap), cfg)
        return ({"search": {"weights": torch.as_tensor(out.weights), "kl": torch.as_tensor(out.kl)}},
                {"episodes": out.episodes, "stopped_early": out.stopped_early, "wall_s": out.wall_s,
                 "reported": out.reported})

    tensors, meta, _ = load_or_build(Entry("table2_search", search_key(P, name, s, d)), build)
    return SearchResult(tensors["search"]["weights"].numpy(), tensors["search"]["kl"].numpy(),
                        int(meta["episodes"]), bool(meta["stopped_early"]), float(meta["wall_s"]),
                        meta.get("reported"))


def _task(profile: str, name: str, s: int, d: int) -> None:
    _search(get_profile(profile), name, s, d)


def prepare(P: Profile) -> None:
    """Every search not cached yet, side by side (``Comparison.parallel``); ``compute`` then loads them."""
    pipeline_tasks.run(tasks(P), "Table 2 searches", P.comparison.parallel)


def cost(P: Profile) -> costs.Work:
    """Every search (``tasks``) at its cap (the authors' run to it; ours may stop early), GPO's own model left
    out."""
    return [[t.artefact.cost for t in tasks(P)]]


def compute(P: Profile) -> Result:
    """Each optimiser, ``seeds`` times, on mixtures of the pool (true weights known, from the
    scalability set) and on skills outside it; every search cached (``prepare``). Tables: ``runs``
    (one row per search), ``tests`` (label, states, true weights), ``traces`` ((optimiser, seed, test)
    -> best KL by candidate)."""
    T, res = P.mixture_optimisers, Result(timing=STUDY.timing)
    prepare(P)
    tests = inputs(P)[1]
    rows, traces = [], {}
    for name in SEARCHED:
        for s in range(T.seeds):
            for d, (label, _, true_w) in enumerate(tests):
                out = _search(P, name, s, d)
                cos = float(cosine_distance(out.best_weights, true_w)[0]) if true_w is not None else np.nan
                rows.append({"optimiser": name, "seed": s, "demonstration": label, "best KL": out.best_kl,
                             "reported KL": out.best_kl if out.reported is None else out.reported,
                             "candidates": len(out.kl), "episodes": out.episodes, "stopped_early": out.stopped_early,
                             "wall s": out.wall_s, "cosine distance to true w": cos})
                traces[name, s, d] = out.best_kl_by_candidate
    runs = pd.DataFrame(rows)

    def average(name: str, column: str = "best KL") -> float:  # the table's: per demonstration, then over them
        return float(runs[runs.optimiser == name].groupby("demonstration")[column].mean().mean())

    def relative_pct(a: float, random: float) -> float:
        return 100 * (a - random) / abs(random)

    avg = {}
    for name in OPTIMISERS:
        mine = runs[runs.optimiser == name]
        per_seed = mine.pivot(index="seed", columns="demonstration", values="best KL").mean(axis=1)
        avg[name] = average(name)
        res.log(f"average_kl.{NAMES[name]}", avg[name])
        res.log(f"average_kl_ci.{NAMES[name]}", bootstrap_ci(mine["best KL"].to_numpy(), T.bootstrap,
                                                             int_seed(P.seed, "table2", "bootstrap", name)))
        res.log(f"average_kl_per_seed.{NAMES[name]}", per_seed.to_numpy())
        res.log(f"episodes.{NAMES[name]}", float(mine["episodes"].mean()))
        res.log(f"per_demonstration.{NAMES[name]}", mine.groupby("demonstration")["best KL"].mean().to_dict())
        res.log(f"weight_cosine_distance.{NAMES[name]}", float(mine["cosine distance to true w"].mean()))
    for name in ("pso", "gpo", "cmaes"):
        res.log(f"relative_pct.{name}", relative_pct(avg[name], avg["random"]))
    res.log("ordering", [NAMES[n] for n in sorted(OPTIMISERS, key=lambda n: avg[n])])
    # the authors' optimisers, under the ledger's [[variant]] prefixes: what their script reported
    # (variants.authors.) and the best of every candidate they tried (variants.authors_best.); GPO is ours in both
    for prefix, column in (("authors", "reported KL"), ("authors_best", "best KL")):
        theirs = {col: average(name, column) for name, col in THEIRS.items()} | {"gpo": avg["gpo"]}
        for col, v in theirs.items():
            res.log(f"variants.{prefix}.average_kl.{NAMES[col]}", v)
        for col in ("pso", "gpo", "cmaes"):
            res.log(f"variants.{prefix}.relative_pct.{col}", relative_pct(theirs[col], theirs["random"]))
    for name in THEIRS:
        res.log(f"episodes.{name}", float(runs[runs.optimiser == name]["episodes"].mean()))
    res.tables.update(runs=runs, tests=tests, traces=traces, average=avg)
    return res
