"""``task_reward_correlation``: learned task rewards against true returns (supplementary §3.5.2,
Figures 2 and 6).

On each domain's test set (trajectories from failing to solving, ``demonstrations``), Pearson's r
between each method's learned task reward summed over a trajectory and the trajectory's return:
FLAIR's and MSRD's task reward r_T (the comparison runs of ``table4_policy_metrics``), and, for AIRL,
AIRL Batch (one AIRL on all demonstrations pooled, as the authors' correlation script uses) trained
to FLAIR's episode budget. Beside them the floor (untrained reward nets on the same set), Fisher's
z as the paper computes it and Steiger's z for correlations that share the true returns.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from flair_lib.artifact import demo_sets
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import CONTROL_READS, Result, Study
from flair_lib.artifact.studies import table4_policy_metrics as table4
from flair_lib.base.seeding import int_seed
from flair_lib.flair import metrics, significance

STUDY = Study(reads=(*CONTROL_READS, "comparison"), lifelong=True)

METHODS = ("airl", "msrd", "flair")


def task_rewards(P: Profile, domain: str) -> dict:
    """Each method's learned task reward, ``method -> fn((N, H, d) observations) -> (N, H)``: AIRL
    Batch's reward, MSRD's and FLAIR's r_T (the comparison runs at the profile's seed)."""
    run = table4.comparison(P, domain, P.seed)
    return {"airl": table4.train(P, domain, P.seed, "airl_batch").strategy_reward, "msrd": run["msrd"].rewards,
            "flair": run["learner"].msrd.rewards}


def learned_returns(P: Profile, domain: str, test) -> dict[str, np.ndarray]:
    """Each method's learned task reward summed over every test trajectory, ``method -> (N,)``."""
    return {m: fn(test.observations).sum(axis=1) for m, fn in task_rewards(P, domain).items()}


# the check of Steiger's test: n cases, rho(y, x2) and rho(x1, x2) fixed, rho(y, x1) = rho_y + difference
CHECK_N, CHECK_RHO_Y, CHECK_RHO_12 = 200, 0.5, (0.5, 0.9)
CHECK_DIFFERENCES = (0.0, 0.02, 0.05, 0.1, 0.15)


def steiger_check(P: Profile) -> pd.DataFrame:
    """Rejection rates of Steiger's and Fisher's tests at alpha 0.05 on simulated trivariate normal
    samples: the type-I rate at difference 0, the power above it."""
    rows = [significance.steiger_rejection_rate(CHECK_N, CHECK_RHO_Y + d, CHECK_RHO_Y, r12, P.comparison.steiger_trials,
                                                int_seed(P.seed, "steiger-check", i, j))
            for i, r12 in enumerate(CHECK_RHO_12) for j, d in enumerate(CHECK_DIFFERENCES)]
    df = pd.DataFrame(rows)
    df["difference"] = df["rho_y1"] - df["rho_y2"]
    return df


def cost(P: Profile) -> costs.Work:
    """Its own training: the pooled AIRL baseline of each domain, at the comparison run's episodes."""
    return [[costs.comparison(P, d, batch=True)[1][-1] for d in P.comparison.domains]]


def compute(P: Profile, domains: list[str] | None = None) -> Result:
    """Per domain: r of each method, the untrained floor, Fisher's and Steiger's z of FLAIR against
    each baseline. Tables: ``points`` (per test trajectory: return and every method's learned sum),
    ``correlations`` and ``tests``, each row with the results key of the claim it holds (``claim``,
    ``claim z``: ``notebook.beside_paper`` sets the paper's value beside it)."""
    res = Result()
    domains = list(P.comparison.domains) if domains is None else domains
    table4.prepare(P, domains, batch=True)  # every training, on the machine's cores
    points, corr, tests = {}, [], []
    for domain in domains:
        short = table4.SHORT[domain]
        test = demo_sets.load(domain, "test_set", P)
        ret = np.asarray(test.returns, dtype=np.float64)
        learned = learned_returns(P, domain, test)
        points[domain] = pd.DataFrame({"return": ret, **learned})
        floor = metrics.untrained_reward_correlations(test, P.lifelong.floor_nets, int_seed(P.seed, "floor", short))
        res.log(f"{short}.floor_mean_abs", float(np.abs(floor).mean()))
        res.log(f"{short}.trajectories", len(ret))
        r = {m: float(stats.pearsonr(learned[m], ret).statistic) if np.ptp(learned[m]) > 0 else float("nan")
             for m in METHODS}
        for m in METHODS:
            res.log(f"{short}.{m}.r", r[m])
            corr.append({"domain": domain, "method": m, "r": r[m], "floor mean |r|": float(np.abs(floor).mean()),
                         "trajectories": len(ret), "claim": f"{short}.{m}.r"})
        n = len(ret)
        for b in ("airl", "msrd"):
            z, p = significance.fisher_z(r["flair"], r[b], n, n)
            r12 = float(stats.pearsonr(learned["flair"], learned[b]).statistic)
            zs, ps = significance.steiger_z(r["flair"], r[b], r12, n)
            res.log(f"{short}.z_flair_vs_{b}", z)
            res.log(f"{short}.p_flair_vs_{b}", p)
            res.log(f"{short}.steiger_z_flair_vs_{b}", zs)
            res.log(f"{short}.steiger_p_flair_vs_{b}", ps)
            tests.append({"domain": domain, "against": b, "r FLAIR": r["flair"], "r baseline": r[b],
                          "r between the learned sums": r12, "Fisher z": z, "Fisher p": p, "Steiger z": zs,
                          "Steiger p": ps, "claim z": f"{short}.z_flair_vs_{b}"})
    check = steiger_check(P)
    for r12, g in check.groupby("rho_12"):
        null = g[g["difference"].abs() < 1e-12].iloc[0]
        res.log(f"steiger_check.rho_12_{round(r12 * 100)}.type_one_rate", float(null["steiger"]))
        res.log(f"steiger_check.rho_12_{round(r12 * 100)}.fisher_type_one_rate", float(null["fisher"]))
        res.log(f"steiger_check.rho_12_{round(r12 * 100)}.power", g["steiger"].round(4).tolist())
    res.log("steiger_check.differences", list(CHECK_DIFFERENCES))
    res.log("steiger_check.trials", P.comparison.steiger_trials)
    res.tables.update(steiger_check=check, points=points,
                      correlations=pd.DataFrame(corr).set_index(["domain", "method"]),
                      tests=pd.DataFrame(tests).set_index(["domain", "against"]))
    return res
