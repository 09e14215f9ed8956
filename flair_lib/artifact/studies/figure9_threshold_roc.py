"""``figure9_threshold_roc``: how well "best mixture KL > epsilon" predicts that a new strategy is better."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pandas as pd
import torch
from sklearn.metrics import roc_auc_score, roc_curve

from flair_lib.artifact import experiments
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.pipeline import tasks as pipeline_tasks
from flair_lib.artifact.profiles import Profile, get_profile
from flair_lib.artifact.studies import CONTROL_READS, Artefact, Result, Study, Task
from flair_lib.base.cache import Entry, artefact_key, declare_kind, load_or_build
from flair_lib.base.seeding import int_seed
from flair_lib.data import DataFormatError
from flair_lib.flair.threshold import threshold_cases
from flair_lib.irl.train import airl_key, train_airl

STUDY = Study(reads=CONTROL_READS, lifelong=True)

DOMAIN = "inverted_pendulum"
# the version of what ``_cases`` computes (its cache entries: kind "figure9_cases")
CASES_VERSION = declare_kind("figure9_cases", 1)
KLS = ("ours", "authors_ip")  # the estimators the cases are made with (divergence.ESTIMATORS), ours first


def _auc(y: np.ndarray, score: np.ndarray) -> float:
    return roc_auc_score(y, score) if 0 < y.sum() < len(y) else np.nan


def _auc_interval(y: np.ndarray, score: np.ndarray, seed: int, n: int = 1000) -> tuple[float, float]:
    """95% percentile interval of the AUC over bootstrap resamples drawn *within* each class.
    By hand because ``scipy.stats.bootstrap`` cannot stratify: with few positives (7 of 40 here)
    some plain resamples hold none, their AUC is undefined, and the interval came out NaN."""
    r = np.random.default_rng(seed)
    pos, neg = np.flatnonzero(y), np.flatnonzero(~y)
    aucs = [roc_auc_score(np.r_[np.ones(len(pos)), np.zeros(len(neg))],
                          np.r_[score[r.choice(pos, len(pos))], score[r.choice(neg, len(neg))]]) for _ in range(n)]
    lo, hi = np.percentile(aucs, [2.5, 97.5])
    return float(lo), float(hi)


def _strategy(P: Profile, demo: tuple[np.ndarray, np.ndarray], i: int, progress: bool = True):
    """The AIRL strategy of demonstration ``i``, ``demo`` its ``(states, actions)`` (cached training)."""
    cfg = experiments.config_from_profile(DOMAIN, P)
    return train_airl(DOMAIN, *demo, cfg.airl, P.seed, progress=progress, label=f"AIRL demo {i}")[0].policy


def _train_task(profile: str, i: int) -> None:
    P = get_profile(profile)
    _strategy(P, experiments.load_demos(DOMAIN, "diayn", P).transitions(i), i, progress=False)


def _airl_keys(P: Profile) -> list[str]:
    """The key of each demonstration's AIRL strategy: the lifelong loop's settings for a new strategy, so the
    lifelong runs of the same profile and seed train (and load) these same entries."""
    cfg = experiments.config_from_profile(DOMAIN, P)
    ds = experiments.load_demos(DOMAIN, "diayn", P)
    return [airl_key(DOMAIN, *ds.transitions(i), cfg.airl, P.seed) for i in range(ds.n_demonstrations)]


def tasks(P: Profile) -> list[Task]:
    """Each demonstration's AIRL training (the lifelong runs' new strategies too); until the IP demonstrations
    exist they wait for them."""
    work = costs.airl(DOMAIN, P.lifelong.airl_iterations[DOMAIN])
    try:
        keys = _airl_keys(P)
    except DataFormatError:
        return [Task(Artefact("airl", "Figure 9's AIRL strategies (IP)", waits="the IP demonstrations (make data)",
                              cost=Counter({k: n * costs.SET_SIZE for k, n in work.items()})))]
    return [Task(Artefact("airl", f"Figure 9's AIRL strategy (IP demo {i})", key, cost=work), _train_task,
                 {"profile": P.name, "i": i}, done=Entry("airl", key).exists()) for i, key in enumerate(keys)]


def prepare(P: Profile) -> None:
    """Every demonstration's AIRL training that is not cached yet, side by side
    (``Comparison.parallel``); ``compute`` then loads them."""
    pipeline_tasks.run(tasks(P), "AIRL trainings", P.comparison.parallel)


def cases_key(P: Profile, kl: str = "ours") -> str:
    """The key of the cases: the search settings, the pools and seed, every strategy's AIRL key
    (which holds its demonstration's content) and, unless ours, the KL estimator (``divergence.ESTIMATORS``)."""
    cfg, airl = experiments.config_from_profile(DOMAIN, P, kl=kl), _airl_keys(P)
    variant = {} if kl == "ours" else {"kl": cfg.kl}  # ours keeps the key it had before estimators were variants
    return artefact_key("figure9_cases", CASES_VERSION,
                        {"domain": DOMAIN, "search": cfg.search, "optimiser": cfg.optimiser, "rollouts": cfg.rollouts,
                         "pools": P.lifelong.roc_pools, "max_pool": P.lifelong.roc_max_pool, "seed": P.seed,
                         **variant}, airl)


def artefacts(P: Profile) -> list[Artefact]:
    """Each demonstration's AIRL strategy (the lifelong runs' new strategies too) and its cases, once per
    estimator (``KLS``); until the IP demonstrations exist they wait for them."""
    out, work = pipeline_tasks.artefacts(tasks(P)), _cases_cost(P)
    for kl in KLS:
        name = "Figure 9's cases (IP)" + ("" if kl == "ours" else f", by the {kl} KL")
        try:
            out.append(Artefact("figure9_cases", name, cases_key(P, kl), cost=work))
        except DataFormatError:
            out.append(Artefact("figure9_cases", name, waits="the IP demonstrations (make data)", cost=work))
    return out


def _cases(P: Profile, demos, strategies, kl: str = "ours") -> pd.DataFrame:
    """``threshold_cases`` of the profile with every KL by estimator ``kl``, cached, and checkpointed by case
    while it is built."""
    cfg, L = experiments.config_from_profile(DOMAIN, P, kl=kl), P.lifelong

    def build(work):
        rows = threshold_cases(DOMAIN, demos, strategies, cfg, L.roc_pools, L.roc_max_pool, P.seed,
                               checkpoint=work / "cases.pt")
        pools = torch.full((len(rows), L.roc_max_pool), -1, dtype=torch.int64)
        for r, row in enumerate(rows):
            pools[r, : len(row["pool"])] = torch.tensor(row["pool"])
        col = {k: torch.tensor([row[k] for row in rows], dtype=dt) for k, dt in
               (("demo", torch.int64), ("best mixture KL", torch.float64), ("new strategy KL", torch.float64),
                ("new is better", torch.bool), ("episodes", torch.int64))}
        return {"cases": {**col, "pool": pools}}, {"domain": DOMAIN}

    tensors, _, _ = load_or_build(Entry("figure9_cases", cases_key(P, kl)), build)
    t = {k: v.tolist() for k, v in tensors["cases"].items()}
    return pd.DataFrame({"demo": t["demo"], "pool": [[j for j in r if j >= 0] for r in t["pool"]],
                         **{k: t[k] for k in ("best mixture KL", "new strategy KL", "new is better", "episodes")}})


def _roc(res: Result, cases: pd.DataFrame, eps: float, seed: int, prefix: str = ""):
    """Log the ROC of one set of cases under ``prefix``; returns (fpr, tpr), or None with one class only."""
    res.log(f"{prefix}n_cases", len(cases))
    res.log(f"{prefix}n_positive", int(cases["new is better"].sum()))
    y, score = cases["new is better"].to_numpy(), cases["best mixture KL"].to_numpy()
    new_kl = cases["new strategy KL"].to_numpy()
    res.log(f"{prefix}best_mixture_kl_range", [float(score.min()), float(score.max())])
    res.log(f"{prefix}new_strategy_kl_range", [float(new_kl.min()), float(new_kl.max())])
    if not 0 < y.sum() < len(y):
        res.log(f"{prefix}auc", None)
        return None
    fpr, tpr, thr = roc_curve(y, score)
    res.log(f"{prefix}auc", float(_auc(y, score)))
    res.log(f"{prefix}auc_ci", list(_auc_interval(y, score, seed)))
    res.log(f"{prefix}paper_epsilon_operating_point", {"tpr": float((score[y] > eps).mean()),
                                                       "fpr": float((score[~y] > eps).mean())})
    res.log(f"{prefix}roc", {"fpr": fpr, "tpr": tpr, "threshold": np.where(np.isfinite(thr), thr, np.nan)})
    return fpr, tpr


def cost(P: Profile) -> costs.Work:
    """An AIRL strategy per demonstration, then the cases' searches to their caps, once per estimator."""
    airl = [costs.airl(DOMAIN, P.lifelong.airl_iterations[DOMAIN]) for _ in range(costs.SET_SIZE)]
    return [airl, [Counter({k: n * len(KLS) for k, n in _cases_cost(P).items()})]]


def _cases_cost(P: Profile) -> costs.Task:
    """One estimator's cases: every demonstration's pools, each searched to the cap."""
    L = P.lifelong
    return Counter({("candidate", DOMAIN): costs.SET_SIZE * L.roc_pools * L.cap[DOMAIN]})


def compute(P: Profile, kls: tuple[str, ...] = KLS) -> Result:
    """The cases (``flair.threshold``) on Inverted Pendulum's demonstrations with their own AIRL
    strategies, and the ROC of the best mixture's KL as the score (with a bootstrap interval of
    its AUC and the paper's epsilon as an operating point), with every KL by each estimator of ``kls``
    (``divergence.ESTIMATORS``; ours first, its values at the top, another's under ``variants.<name>.``).
    Tables: ``cases``, ``roc`` (ours), ``by_kl`` (name -> (cases, roc))."""
    if not kls or kls[0] != "ours":
        raise ValueError(f"parameter kls: expected 'ours' first, got {list(kls)!r}")
    res = Result()
    cfg = experiments.config_from_profile(DOMAIN, P)
    ds = experiments.load_demos(DOMAIN, "diayn", P)
    demos = [ds.transitions(i) for i in range(ds.n_demonstrations)]
    prepare(P)
    strategies = [_strategy(P, d, i) for i, d in enumerate(demos)]
    by_kl = {}
    for kl in kls:
        cases = _cases(P, demos, strategies, kl)
        prefix = "" if kl == "ours" else f"variants.{kl}."
        res.log(f"{prefix}cases", cases.to_dict(orient="records"))
        by_kl[kl] = cases, _roc(res, cases, cfg.search.epsilon, int_seed(P.seed, "figure9", "bootstrap"), prefix)
    res.tables.update(cases=by_kl["ours"][0], roc=by_kl["ours"][1], config=cfg, by_kl=by_kl)
    return res
