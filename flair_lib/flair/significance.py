"""The statistics of the main comparison (supplementary §3.5.1-3.5.2): tidy frames in, tidy out.

- Table 5: per metric, Shapiro-Wilk per method and Levene across methods (the assumptions the paper
  found violated), a Friedman test over the methods with demonstrations as blocks (scipy; Kendall's
  W = Q / (n (k - 1)) as its effect size), then Nemenyi post-hoc tests of FLAIR against each baseline
  (p from scikit-posthocs) with the matched-pairs rank-biserial correlation (pingouin) beside them.
  The paper's q is the studentized range statistic of the mean-rank difference,
  ``|R_i - R_j| / sqrt(k (k + 1) / (12 n))`` (its values exceed the other common scaling's maximum).
- §3.5.2: correlations of several learned rewards with the *same* true returns on the *same* test
  trajectories. The paper compares them with Fisher's r-to-z test for independent samples; Steiger's
  (1980) test is the one for dependent correlations with a variable in common. No maintained Python
  library has it (pingouin compares none, R's cocor does), so it is written here from the formula.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pingouin as pg
import scikit_posthocs as sp
from scipy import stats


def _check(df: pd.DataFrame, dv: str, within: str, subject: str) -> pd.DataFrame:
    missing = [c for c in (dv, within, subject) if c not in df.columns]
    if missing:
        raise ValueError(f"expected columns {dv!r}, {within!r}, {subject!r}; missing {missing}")
    wide = df.pivot_table(index=subject, columns=within, values=dv, aggfunc="first")
    if wide.isna().any().any():
        raise ValueError(f"{dv}: every {subject} needs a value for every {within} (a complete block design)")
    return wide


def friedman_nemenyi(df: pd.DataFrame, dv: str, reference: str = "flair", within: str = "method",
                     subject: str = "demo") -> dict:
    """Table 5 for one metric. ``{"friedman_Q", "friedman_p", "kendall_W", "blocks", "shapiro_min_p",
    "levene_p", "nemenyi_<m>_q", "nemenyi_<m>_p", "rank_biserial_<m>", "mean_rank_<m>"}`` for each
    method m other than ``reference`` (rank-biserial > 0: ``reference`` higher). Higher values rank
    higher (the tests are symmetric; read a lower-is-better metric's ranks the other way)."""
    wide = _check(df, dv, within, subject)
    k, n = wide.shape[1], wide.shape[0]
    fr = stats.friedmanchisquare(*(wide[m] for m in wide.columns))
    out = {"friedman_Q": float(fr.statistic), "friedman_p": float(fr.pvalue),
           "kendall_W": float(fr.statistic / (n * (k - 1))), "blocks": int(n)}
    out["shapiro_min_p"] = float(min(stats.shapiro(wide[m]).pvalue for m in wide.columns)) if n >= 3 else np.nan
    out["levene_p"] = float(stats.levene(*(wide[m] for m in wide.columns)).pvalue)
    p = sp.posthoc_nemenyi_friedman(wide.to_numpy())
    p.index = p.columns = list(wide.columns)
    ranks = wide.rank(axis=1).mean()
    scale = np.sqrt(k * (k + 1) / (12 * n))
    for m in wide.columns:
        out[f"mean_rank_{m}"] = float(ranks[m])
        if m != reference:
            out[f"nemenyi_{m}_q"] = float(abs(ranks[reference] - ranks[m]) / scale)
            out[f"nemenyi_{m}_p"] = float(p.loc[reference, m])
            diff = wide[reference] - wide[m]
            out[f"rank_biserial_{m}"] = (float(pg.wilcoxon(wide[reference], wide[m])["RBC"].iloc[0])
                                         if (diff != 0).any() else 0.0)
    return out


def fisher_z(r1: float, r2: float, n1: int, n2: int) -> tuple[float, float]:
    """Fisher's r-to-z test of r1 against r2 as if from independent samples (as the paper computes
    it): ``(z, two-sided p)``."""
    z = (np.arctanh(r1) - np.arctanh(r2)) / np.sqrt(1 / (n1 - 3) + 1 / (n2 - 3))
    return float(z), float(2 * stats.norm.sf(abs(z)))


def steiger_z(r_y1: float, r_y2: float, r_12: float, n: int) -> tuple[float, float]:
    """Steiger's (1980) Z for dependent correlations with a variable in common: r(y, x1) against
    r(y, x2) on the same n cases, with r(x1, x2) = ``r_12``: ``(z, two-sided p)``.

    Source: J. H. Steiger, "Tests for comparing elements of a correlation matrix", Psychological
    Bulletin 87(2), 245-251 (1980), equations 14-15 with the pooled r-bar of his Z2* (the form R's
    cocor calls ``steiger1980``): z = (z_y1 - z_y2) sqrt(n - 3) / sqrt(2 - 2 s), with Fisher's z_y
    = atanh(r_y), r-bar = (r_y1 + r_y2) / 2, psi = r_12 (1 - 2 r-bar^2) - r-bar^2 (1 - 2 r-bar^2 -
    r_12^2) / 2 and s = psi / (1 - r-bar^2)^2."""
    rbar = (r_y1 + r_y2) / 2
    psi = r_12 * (1 - 2 * rbar**2) - 0.5 * rbar**2 * (1 - 2 * rbar**2 - r_12**2)
    s = psi / (1 - rbar**2) ** 2
    z = (np.arctanh(r_y1) - np.arctanh(r_y2)) * np.sqrt(n - 3) / np.sqrt(2 - 2 * s)
    return float(z), float(2 * stats.norm.sf(abs(z)))


def steiger_rejection_rate(n: int, rho_y1: float, rho_y2: float, rho_12: float, trials: int, seed: int,
                           alpha: float = 0.05) -> dict:
    """Monte-Carlo check of ``steiger_z`` (and, beside it, ``fisher_z``): the share of ``trials``
    samples of n cases from a trivariate normal with these correlations (y, x1, x2) in which each
    test rejects at ``alpha``. Equal ``rho_y1`` and ``rho_y2``: the type-I rate; else the power."""
    cov = np.array([[1.0, rho_y1, rho_y2], [rho_y1, 1.0, rho_12], [rho_y2, rho_12, 1.0]])
    r = np.random.default_rng(seed)
    steiger = fisher = 0
    for _ in range(trials):
        c = np.corrcoef(r.multivariate_normal(np.zeros(3), cov, size=n).T)
        steiger += steiger_z(c[0, 1], c[0, 2], c[1, 2], n)[1] < alpha
        fisher += fisher_z(c[0, 1], c[0, 2], n, n)[1] < alpha
    return {"n": n, "rho_y1": rho_y1, "rho_y2": rho_y2, "rho_12": rho_12, "trials": trials,
            "steiger": steiger / trials, "fisher": fisher / trials}
