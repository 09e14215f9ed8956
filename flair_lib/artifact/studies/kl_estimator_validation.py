"""``kl_estimator_validation``: the k-NN KL estimate against closed-form Gaussian KLs, and the authors' IP
form of the estimate beside ours."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result, Study
from flair_lib.base.paths import repo_root
from flair_lib.base.seeding import rng
from flair_lib.data import load_demoset
from flair_lib.flair.divergence import AUTHORS_IP, OURS, gaussian_kl, kl_knn

# version 2: the authors' IP form beside ours (Gaussian limits, a narrow sample, our IP demonstrations)
STUDY = Study(reads=("kl_validation",), version=2, timing=("gaussian.*.ms_per_call",))
SMOOTHING = 10  # steps of the moving average that stands in for a smooth policy inside a demonstration's cloud

COLUMNS = ("truth", "mean_estimate", "bias", "sd", "rmse", "relative_bias", "same_dist_mean", "ms_per_call")


def compute(P: Profile) -> Result:
    """Bias, spread and cost of ``kl_knn`` over the profile's dimensions and sample sizes, the
    estimate between two samples of one distribution, and its behaviour on duplicated states.
    Tables: ``summary`` (one row per dimension and sample size), ``duplicates``."""
    cfg, res = P.kl_validation, Result(timing=STUDY.timing)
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

    _forms(P, res)
    largest = summary[summary["n"] == summary["n"].max()]
    res.log("summary.max_abs_relative_bias_at_largest_n", float(largest["relative_bias"].abs().max()))
    res.log("summary.error_shrinks_in_every_dim", bool(all(
        abs(g.sort_values("n")["bias"].iloc[-1]) < abs(g.sort_values("n")["bias"].iloc[0])
        for _, g in summary.groupby("d"))))
    return res


def _entropy(cov: np.ndarray) -> float:
    return 0.5 * float(np.linalg.slogdet(2 * np.pi * np.e * cov)[1])


def _forms(P: Profile, res: Result) -> None:
    """Ours and the authors' IP form on the same samples. Gaussians (the largest n, each dimension): ours
    against KL(P || Q), theirs against its limit KL(Q || P) + H(Q) - H(P) (m = n, k = k'). A rollout three
    times narrower than the demonstration. Our committed IP demonstrations: demonstration 0 (all three
    recordings for ours, the first for theirs) against a moving average of its first recording and against
    demonstration 1's first recording. Table ``forms``."""
    cfg, rows = P.kl_validation, []
    n = max(cfg.sample_sizes)
    for d in cfg.dims:
        r = rng(P.seed, "kl-forms", d)
        p, q = r.normal(size=(n, d)), cfg.shift + cfg.scale * r.normal(size=(n, d))
        cov_q = cfg.scale**2 * np.eye(d)
        limit = (gaussian_kl(np.full(d, cfg.shift), cov_q, np.zeros(d), np.eye(d))
                 + _entropy(cov_q) - _entropy(np.eye(d)))
        rows.append({"case": f"Gaussian, d = {d}", "ours": kl_knn(p, q, cfg.k),
                     "ours_limit": gaussian_kl(np.zeros(d), np.eye(d), np.full(d, cfg.shift), cov_q),
                     "authors_ip": kl_knn(p, q, cfg.k, form="authors_ip"), "authors_ip_limit": limit})
    r = rng(P.seed, "kl-forms", "narrow")
    p, q = r.normal(size=(n, 4)), 0.3 * r.normal(size=(n, 4))
    rows.append({"case": "narrow rollout (SD 0.3) inside N(0, I), d = 4", "ours": kl_knn(p, q, cfg.k),
                 "ours_limit": gaussian_kl(np.zeros(4), np.eye(4), np.zeros(4), 0.09 * np.eye(4)),
                 "authors_ip": kl_knn(p, q, cfg.k, form="authors_ip"),
                 "authors_ip_limit": gaussian_kl(np.zeros(4), 0.09 * np.eye(4), np.zeros(4), np.eye(4))
                 + _entropy(0.09 * np.eye(4)) - _entropy(np.eye(4))})
    ds = load_demoset(repo_root() / "data" / "demos" / "inverted_pendulum_diayn")  # committed (quick's)
    states = ds.transitions(0)[0]  # (recordings, T + 1, d)
    first = states[0, :-1]
    kernel = np.ones(SMOOTHING) / SMOOTHING
    smooth = np.stack([np.convolve(first[:, j], kernel, mode="valid") for j in range(first.shape[1])], 1)
    other = ds.transitions(1)[0][0, :-1]
    for case, q in ((f"our IP demonstration 0 vs its first recording smoothed ({SMOOTHING}-step mean)", smooth),
                    ("our IP demonstration 0 vs demonstration 1's first recording", other)):
        rows.append({"case": case, "ours": OURS.of(OURS.sample(states)).divergence(q), "ours_limit": np.nan,
                     "authors_ip": AUTHORS_IP.of(AUTHORS_IP.sample(states)).divergence(q),
                     "authors_ip_limit": np.nan})
    forms = pd.DataFrame(rows)
    for i, row in forms.iterrows():
        for col in ("ours", "ours_limit", "authors_ip", "authors_ip_limit"):
            if np.isfinite(row[col]):
                res.log(f"forms.case{i}.{col}", float(row[col]))
    res.tables["forms"] = forms
