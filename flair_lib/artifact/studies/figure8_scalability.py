"""``figure8_scalability``: FLAIR's lifelong loop over a hundred demonstrations per domain
(supplementary §3.5.4, Figure 8).

Each domain's scalability set holds ``Demos.scalability_base`` base skills and mixtures of them with
flat-Dirichlet weights; FLAIR sees them in the seeded arrival order with ``Lifelong``'s settings. Per
arriving demonstration: the finished learner's return, log-likelihood and KL for it (Table 4's
metrics), the strategies the learner had after it, and, because only we know the
true weights, how far the recovered weights are from them and whether FLAIR's decision was right.
The reference lines are the ten-demonstration AIRL, MSRD and FLAIR means of ``table4_policy_metrics``
(the same cached runs) and their task-reward correlations (``task_reward_correlation``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import nnls

from flair_lib.artifact import demo_sets, experiments
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import CONTROL_READS, Result, Study
from flair_lib.artifact.studies import table4_policy_metrics as table4
from flair_lib.artifact.studies import task_reward_correlation as trc
from flair_lib.base.seeding import int_seed
from flair_lib.flair import metrics

STUDY = Study(reads=(*CONTROL_READS, "comparison", "scalability"), timing=("*.wall_s",), lifelong=True,
              expected_cost="one new strategy per base skill")

METRICS = ("return", "log_likelihood", "kl")


def recovered_weights(learner, truth: np.ndarray) -> np.ndarray:
    """Each demonstration's weights over the *base* skills, ``(N, B)``: its weights over the learner's
    strategies times each strategy's true weights (those of the demonstration it was trained on)."""
    sources = np.stack([truth[learner.demo_ids[p]] for p in learner.pure])  # (K, B)
    return np.stack(learner.weights) @ sources


def closest_mixture_l1(target: np.ndarray, sources: np.ndarray) -> float:
    """L1 distance from ``target`` ``(B,)`` to the nearest convex combination of the rows of ``sources``
    ``(K, B)`` (inf when K = 0): non-negative least squares with a heavily weighted sum-to-one row."""
    if len(sources) == 0:
        return float("inf")
    big = 1e3
    a = np.vstack([sources.T, big * np.ones(len(sources))])
    w, _ = nnls(a, np.append(target, big))
    return float(np.abs(sources.T @ w - target).sum())


def decisions(learner, truth: np.ndarray, tol: float) -> pd.DataFrame:
    """Per arrival: FLAIR's decision and the right one given the strategies known before it (a
    mixture if one of their convex combinations lies within ``tol`` L1 of its true weights)."""
    rows = []
    for pos, demo in enumerate(learner.demo_ids):
        known = np.array([truth[learner.demo_ids[p]] for p in learner.pure if p < pos]).reshape(-1, truth.shape[1])
        gap = closest_mixture_l1(truth[demo], known)
        right = "mixture" if gap <= tol else "new strategy"
        made = learner.records[pos]["decision"]
        rows.append({"position": pos, "demo": demo, "base": bool(truth[demo].max() == 1.0), "decision": made,
                     "right decision": right, "correct": made == right, "closest mixture L1": gap,
                     # a new strategy trained, then dropped for a mixture that explained the demonstration better
                     "trained": learner.records[pos].get("new_kl") is not None})
    return pd.DataFrame(rows)


def reference(P: Profile, domain: str, test) -> dict:
    """Table 4's ten-demonstration means per method and metric, and each method's task-reward r on
    the test set ``test``."""
    run = table4.comparison(P, domain, P.seed)
    means = table4.score(domain, run, P.comparison.eval_episodes, P.seed).groupby("method")[list(METRICS)].mean()
    r = {m: metrics.task_reward_correlation(fn, test.observations, test.returns)
         for m, fn in trc.task_rewards(P, domain).items()}
    return {m: {**{k: float(means.loc[m, k]) for k in METRICS}, "task_reward_correlation": r[m]}
            for m in table4.METHODS}


def cost(P: Profile, expected: bool = False) -> costs.Work:
    """FLAIR over each domain's scalability set. The set is mixtures of its base skills: a FLAIR that
    works keeps one strategy per base skill; ``expected``: and trains only those, every mixture explained
    by a mixture of them (the searches still charged to their caps)."""
    S = P.scalability
    n = S.max_demos or P.demos.scalability_base + P.demos.scalability_mixtures
    base = min(P.demos.scalability_base, n)
    return [[costs.lifelong_run(S.lifelong or P.lifelong, d, n, base, new=base if expected else None)
             for d in S.domains]]


def compute(P: Profile, domains: list[str] | None = None) -> Result:
    """Tables: ``arrivals`` (tidy, one row per domain and arrival: metrics, strategies, weight errors,
    decisions), ``summary`` (per domain) and ``reference`` (domain -> Table 4's means)."""
    S, res = P.scalability, Result(timing=STUDY.timing)
    domains = list(S.domains) if domains is None else domains
    unknown = [d for d in domains if d not in table4.SHORT]
    if unknown:
        raise ValueError(f"parameter domains: expected some of {list(table4.SHORT)}, got {unknown}")
    frames, summary, refs = [], [], {}
    for domain in domains:
        short = table4.SHORT[domain]
        ds = experiments.load_demos(domain, "scalability", P)
        truth = np.asarray(ds.mixture_weights, float)
        learner = experiments.lifelong(P, experiments.LifelongSpec(domain, "scalability"))
        test = demo_sets.load(domain, "test_set", P)
        every, scalars = metrics.evaluate_learner(learner, P.comparison.eval_episodes,
                                                  int_seed(P.seed, "figure8", domain), test,
                                                  evaluations=metrics.evaluations_for(domain))
        rows = every[every.evaluation == "ours"].drop(columns="evaluation").reset_index(drop=True)
        for ev, mine in every[every.evaluation != "ours"].groupby("evaluation"):  # the ledger's [[variant]]s
            tail = mine.iloc[-max(1, len(mine) // 10):]  # the last tenth of the arrivals, as below
            for m in ("log_likelihood", "kl"):
                res.log(f"variants.{ev}.{short}.flair.{m}", float(mine[m].mean()))
                res.log(f"variants.{ev}.{short}.flair.{m}_last_tenth", float(tail[m].mean()))
        got = recovered_weights(learner, truth)
        want = truth[learner.demo_ids]
        rows["cosine distance"] = metrics.cosine_distance(got, want)
        rows["L1 error"] = np.abs(got - want).sum(axis=1)
        rows["strategies"] = [r["strategies_after"] for r in learner.records]
        dec = decisions(learner, truth, S.representable_l1)
        rows = rows.merge(dec.drop(columns=["demo"]), on="position").assign(domain=domain)
        frames.append(rows)
        last = rows.iloc[-max(1, len(rows) // 10):]  # the last tenth of the arrivals
        for m in METRICS:
            res.log(f"{short}.flair.{m}", float(rows[m].mean()))
            res.log(f"{short}.flair.{m}_last_tenth", float(last[m].mean()))
        res.log(f"{short}.flair.task_reward_correlation", scalars["task_reward_correlation"])
        res.log(f"{short}.arrivals", len(rows))
        res.log(f"{short}.base_skills", int(truth.shape[1]))
        res.log(f"{short}.strategies", scalars["strategies"])
        res.log(f"{short}.weights.cosine_distance", float(rows["cosine distance"].mean()))
        res.log(f"{short}.weights.l1_error", float(rows["L1 error"].mean()))
        res.log(f"{short}.decisions.correct_share", float(rows["correct"].mean()))
        res.log(f"{short}.decisions.new_strategy_when_mixture_was_right",
                int(((rows.decision == "new strategy") & (rows["right decision"] == "mixture")).sum()))
        res.log(f"{short}.decisions.mixture_when_new_was_right",
                int(((rows.decision == "mixture") & (rows["right decision"] == "new strategy")).sum()))
        res.log(f"{short}.decisions.trained_new_strategy", int(rows["trained"].sum()))
        res.log(f"{short}.decisions.trained_then_dropped", int((rows["trained"] & (rows.decision == "mixture")).sum()))
        res.log(f"{short}.wall_s", float(sum(r["wall_s"] for r in learner.records)))
        refs[domain] = ref = reference(P, domain, test)
        for m, vals in ref.items():
            for k, v in vals.items():
                res.log(f"{short}.ten_demos.{m}.{k}", v)
        summary.append({"domain": domain, "arrivals": len(rows), "strategies": scalars["strategies"],
                        "base skills": truth.shape[1], "decisions correct": rows["correct"].mean(),
                        "weights cosine distance": rows["cosine distance"].mean(),
                        "weights L1 error": rows["L1 error"].mean(),
                        **{f"{m} (mean)": rows[m].mean() for m in METRICS},
                        **{f"{m}, ten-demo FLAIR": ref["flair"][m] for m in METRICS},
                        "task-reward r": scalars["task_reward_correlation"],
                        "task-reward r, ten-demo FLAIR": ref["flair"]["task_reward_correlation"]})
    res.tables.update(arrivals=pd.concat(frames, ignore_index=True), summary=pd.DataFrame(summary).set_index("domain"),
                      reference=refs)
    return res
