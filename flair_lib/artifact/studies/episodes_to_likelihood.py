"""``episodes_to_likelihood``: how many episodes AIRL and MSRD need to model a demonstration as well
as FLAIR's mixture does (supplementary Figure 7; the abstract's "78% fewer episodes").

For every demonstration FLAIR explained as a mixture in the comparison runs of
``table4_policy_metrics``: FLAIR's episodes are those it spent on that demonstration (the mixture
search, and the AIRL training it started and then rejected, if any); the target is the
demonstration's log-likelihood under FLAIR's mixture; a baseline's episodes are those after which
its own policy for the demonstration (AIRL: trained on it alone; MSRD: its strategy) first reaches
the target, from the log-likelihood it recorded after every iteration.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import CONTROL_READS, Result, Study
from flair_lib.artifact.studies import table4_policy_metrics as table4
from flair_lib.flair import baselines, metrics

STUDY = Study(reads=(*CONTROL_READS, "comparison"), lifelong=True)

FIGURE_DOMAINS = ("lunar_lander", "bipedal_walker")  # the paper's Figure 7


def episodes_per_demo(P: Profile, domain: str) -> pd.DataFrame:
    """One row per demonstration FLAIR explained as a mixture: its id, the target log-likelihood,
    and the episodes of each method (NaN: the baseline never reached the target within its budget,
    whose size is in ``budget``)."""
    run = table4.comparison(P, domain, P.seed)
    lr, e = run["learner"], P.learning.episodes
    rows = []
    for pos, rec in enumerate(lr.records):
        if rec["decision"] != "mixture":
            continue
        states, actions = lr.demos[pos]
        target = metrics.log_likelihood(lr.strategies, lr.weights[pos], states, actions)
        airl = [h["log_likelihood"] for h in run["airl"][pos].history]
        msrd = [h["log_likelihoods"][pos] for h in run["msrd_history"]]
        rows.append({"demo": rec["demo"], "position": pos, "target": target,
                     "flair": float(rec["mixture_episodes"] + rec["airl_episodes"]),
                     "airl": baselines.episodes_to_reach(np.asarray(airl), target, e),
                     "msrd": baselines.episodes_to_reach(np.asarray(msrd), target, e),
                     "budget": float(run["budget"]["airl_episodes_each"]),
                     "airl final": airl[-1], "msrd final": msrd[-1]})
    return pd.DataFrame(rows)


def compute(P: Profile, domains: list[str] | None = None) -> Result:
    """Per domain and method: mean and median episodes over the mixture demonstrations (when all
    reached the target; ``reached_mean_episodes``: over those that did), how many never reached it,
    and the censored mean and median (a miss counted at the budget: lower bounds, which the ledger
    shows when some demonstration missed). ``summary.fewer_episodes_pct``: FLAIR's mean against the
    baselines' censored means, averaged over them and over the Figure 7 domains that ran."""
    res = Result()
    domains = list(P.comparison.domains) if domains is None else domains
    frames, fewer, averaged = {}, [], []
    for domain in domains:
        short, df = table4.SHORT[domain], episodes_per_demo(P, domain)
        frames[domain] = df
        res.log(f"{short}.mixtures", len(df))
        if df.empty:
            continue
        for m in ("airl", "msrd", "flair"):
            x = df[m].to_numpy(float)
            hit = x[~np.isnan(x)]
            # the mean and median of all demonstrations only when every one reached the target: the
            # ledger then falls back to the censored bounds, never to a mean of the easy ones
            every = hit.size == x.size
            res.log(f"{short}.{m}.mean_episodes", float(hit.mean()) if every else float("nan"))
            res.log(f"{short}.{m}.median_episodes", float(np.median(hit)) if every else float("nan"))
            res.log(f"{short}.{m}.reached_mean_episodes", float(hit.mean()) if hit.size else float("nan"))
            res.log(f"{short}.{m}.never_reached", int(np.isnan(x).sum()))
            censored = np.where(np.isnan(x), df["budget"], x)
            res.log(f"{short}.{m}.censored_mean_episodes", float(censored.mean()))
            res.log(f"{short}.{m}.censored_median_episodes", float(np.median(censored)))
        if domain in FIGURE_DOMAINS:
            f = res.values[f"{short}.flair.censored_mean_episodes"]
            fewer += [100 * (1 - f / res.values[f"{short}.{b}.censored_mean_episodes"]) for b in ("airl", "msrd")]
            averaged.append(domain)
    res.log("summary.fewer_episodes_pct", float(np.mean(fewer)) if fewer else float("nan"))
    res.log("summary.domains", averaged)  # the domains that summary averages
    res.tables.update(per_demo=frames)
    return res
