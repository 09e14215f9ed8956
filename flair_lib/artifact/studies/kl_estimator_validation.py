"""``kl_estimator_validation``: the k-NN KL estimate against closed-form Gaussian KLs."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result
from flair_lib.base.seeding import rng
from flair_lib.flair.divergence import gaussian_kl, kl_knn

TIMING = ("gaussian.*.ms_per_call",)  # wall-clock values: they differ from run to run

COLUMNS = ("truth", "mean_estimate", "bias", "sd", "rmse", "relative_bias", "same_dist_mean", "ms_per_call")


def compute(P: Profile) -> Result:
    """Bias, spread and cost of ``kl_knn`` over the profile's dimensions and sample sizes, the
    estimate between two samples of one distribution, and its behaviour on duplicated states.
    Tables: ``summary`` (one row per dimension and sample size), ``duplicates``."""
    cfg, res = P.kl_validation, Result(timing=TIMING)
    rows = []
    for d in cfg.dims:
        truth = gaussian_kl(np.zeros(d), np.eye(d), np.full(d, cfg.shift), cfg.scale**2 * np.eye(d))
        for n in cfg.sample_sizes:
            for s in range(cfg.seeds):
                r = rng(P.seed, "kl-validation", d, n, s)
                p = r.normal(size=(n, d))
                q = cfg.shift + cfg.scale * r.normal(size=(n, d))
                q_same = r.normal(size=(n, d))
                t0 = time.perf_counter()
                est = kl_knn(p, q, k=cfg.k)
                dt = time.perf_counter() - t0
                rows.append({"d": d, "n": n, "seed": s, "truth": truth, "estimate": est,
                             "same_dist": kl_knn(p, q_same, k=cfg.k), "seconds": dt})
    df = pd.DataFrame(rows)
    df["error"] = df["estimate"] - df["truth"]
    summary = (df.groupby(["d", "n"])
               .agg(truth=("truth", "first"), mean_estimate=("estimate", "mean"), bias=("error", "mean"),
                    sd=("estimate", "std"), rmse=("error", lambda e: float(np.sqrt(np.mean(e**2)))),
                    same_dist_mean=("same_dist", "mean"), ms_per_call=("seconds", lambda x: 1e3 * x.mean()))
               .reset_index())
    summary["relative_bias"] = summary["bias"] / summary["truth"]
    for _, row in summary.iterrows():
        for col in COLUMNS:
            res.log(f"gaussian.d{int(row.d)}.n{int(row.n)}.{col}", row[col])
    res.tables["summary"] = summary

    # a lander at rest repeats one observation: the estimate must stay finite
    r = rng(P.seed, "kl-duplicates")
    n = max(cfg.sample_sizes)
    p, q = r.normal(size=(n, 4)), r.normal(size=(n, 4))
    p_dup = p.copy()
    p_dup[: n // 3] = p[0]
    res.log("duplicates.clean", kl_knn(p, q))
    res.log("duplicates.with_repeats", kl_knn(p_dup, q))

    largest = summary[summary["n"] == summary["n"].max()]
    res.log("summary.max_abs_relative_bias_at_largest_n", float(largest["relative_bias"].abs().max()))
    res.log("summary.error_shrinks_in_every_dim", bool(all(
        abs(g.sort_values("n")["bias"].iloc[-1]) < abs(g.sort_values("n")["bias"].iloc[0])
        for _, g in summary.groupby("d"))))
    return res
