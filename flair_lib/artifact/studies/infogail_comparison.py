"""``infogail_comparison``: FLAIR against InfoGAIL on Inverted Pendulum's ten demonstrations
(supplementary §3.5.6).

InfoGAIL (``flair_lib.irl.infogail``) is trained once, from scratch, on all demonstrations pooled
without labels, for the episodes FLAIR spent in the comparison run of ``table4_policy_metrics``
(the same run, the same budget rule as AIRL Batch). Each demonstration is scored with the code the
posterior assigns it, with Table 4's metrics and rollout seeds, so FLAIR's numbers here are Table 4's.
The paper's percentages: how much worse InfoGAIL is than FLAIR, relative to FLAIR's value.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import CONTROL_READS, Result, Study
from flair_lib.artifact.studies import table4_policy_metrics as table4
from flair_lib.base.seeding import int_seed
from flair_lib.flair import baselines, metrics
from flair_lib.irl.infogail import InfoGAILConfig, train_infogail

STUDY = Study(reads=(*CONTROL_READS, "comparison"), lifelong=True)

DOMAIN = "inverted_pendulum"  # the paper compares on IP only
METRICS = ("log_likelihood", "return", "kl")


def config(P: Profile, learner) -> InfoGAILConfig:
    """One code per demonstration; FLAIR's episodes in batches of the profile's episodes per iteration."""
    e = P.learning.episodes
    its = baselines.matched_iterations(table4.flair_episodes(learner), 1, e)
    return InfoGAILConfig(codes=len(learner.demos), iterations=its, episodes_per_iteration=e)


def worse_pct(metric: str, infogail: float, flair: float) -> float:
    """How much worse InfoGAIL is than FLAIR, in % of |FLAIR| (positive: worse; KL: higher is worse)."""
    gap = infogail - flair if not table4.HIGHER_IS_BETTER[metric] else flair - infogail
    return float(100 * gap / abs(flair))


def cost(P: Profile) -> costs.Work:
    """InfoGAIL on IP at the comparison's pooled budget, one InfoGAIL iteration as one AIRL iteration."""
    return [[costs.comparison(P, DOMAIN, batch=True)[1][-1]]]


def compute(P: Profile) -> Result:
    """Tables: ``scores`` (tidy: demo, position, method, code, the three metrics), ``summary`` (means
    and percentages) and ``history`` (InfoGAIL's training statistics per iteration)."""
    res = Result()
    learner = table4.train(P, DOMAIN, P.seed, "lifelong")
    cfg = config(P, learner)
    model, history = train_infogail(DOMAIN, learner.demos, cfg, P.seed)
    res.log("ip.budget.flair_episodes", table4.flair_episodes(learner))
    res.log("ip.budget.infogail_iterations", cfg.iterations)
    res.log("ip.budget.infogail_episodes", cfg.iterations * cfg.episodes_per_iteration)
    rows, episodes = [], P.comparison.eval_episodes
    for pos, ((states, actions), demo) in enumerate(zip(learner.demos, learner.demo_ids, strict=True)):
        seed = int_seed(P.seed, "table4-eval", demo)  # Table 4's: the same episode starts for every method
        w = learner.weights[pos]
        ret, kl = metrics.return_and_kl(DOMAIN, learner.strategies, w, states, episodes, seed)
        rows.append({"demo": demo, "position": pos, "method": "flair", "code": None, "return": ret, "kl": kl,
                     "log_likelihood": metrics.log_likelihood(learner.strategies, w, states, actions)})
        code = model.assign(states, actions)
        ret, kl = metrics.policy_return_and_kl(DOMAIN, model.acting(code, episodes), states, episodes, seed)
        rows.append({"demo": demo, "position": pos, "method": "infogail", "code": code, "return": ret, "kl": kl,
                     "log_likelihood": model.log_likelihood(states, actions, code)})
    scores = pd.DataFrame(rows)
    means = scores.groupby("method")[list(METRICS)].mean()
    summary = []
    for m in METRICS:
        for method in ("flair", "infogail"):
            res.log(f"ip.{method}.{m}", float(means.loc[method, m]))
        pct = res.log(f"ip.infogail.{m}_worse_pct", worse_pct(m, means.loc["infogail", m], means.loc["flair", m]))
        summary.append({"metric": m, "FLAIR": means.loc["flair", m], "InfoGAIL": means.loc["infogail", m],
                        "InfoGAIL worse by (%)": pct})
    codes = scores.loc[scores.method == "infogail", "code"].astype(int)
    res.log("ip.infogail.distinct_codes", int(codes.nunique()))
    last = history[-min(10, len(history)):]
    res.log("ip.infogail.final_posterior_accuracy", float(np.mean([h["posterior_accuracy"] for h in last])))
    res.log("ip.infogail.final_training_return", float(np.mean([h["return"] for h in last])))
    res.tables.update(scores=scores, summary=pd.DataFrame(summary).set_index("metric"),
                      history=pd.DataFrame(history))
    return res
