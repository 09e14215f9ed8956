"""The statistics of the main comparison (supplementary §3.5.1-3.5.2): tidy frames in, tidy out.

- Table 5: per metric, Shapiro-Wilk per method and Levene across methods (the assumptions the paper
  found violated), a Friedman test over the methods with demonstrations as blocks (pingouin, with
  Kendall's W), then Nemenyi post-hoc tests of FLAIR against each baseline (p from
  scikit-posthocs). The paper's q is the studentized range statistic of the mean-rank difference,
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
    "levene_p", "nemenyi_<m>_q", "nemenyi_<m>_p", "mean_rank_<m>"}`` for each method m other than
    ``reference``. Ranks: higher values rank higher (flip the sign of a lower-is-better metric to
    compare directions; the tests themselves are symmetric)."""
    wide = _check(df, dv, within, subject)
    k, n = wide.shape[1], wide.shape[0]
    fr = pg.friedman(df, dv=dv, within=within, subject=subject)
    out = {"friedman_Q": float(fr["Q"].iloc[0]), "friedman_p": float(fr["p_unc"].iloc[0]),
           "kendall_W": float(fr["W"].iloc[0]), "blocks": int(n)}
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
    return out


def fisher_z(r1: float, r2: float, n1: int, n2: int) -> tuple[float, float]:
    """Fisher's r-to-z test of r1 against r2 as if from independent samples (as the paper computes
    it): ``(z, two-sided p)``."""
    z = (np.arctanh(r1) - np.arctanh(r2)) / np.sqrt(1 / (n1 - 3) + 1 / (n2 - 3))
    return float(z), float(2 * stats.norm.sf(abs(z)))


def steiger_z(r_y1: float, r_y2: float, r_12: float, n: int) -> tuple[float, float]:
    """Steiger's (1980) Z for dependent correlations with a variable in common: r(y, x1) against
    r(y, x2) on the same n cases, with r(x1, x2) = ``r_12`` (his pooled-r form, Z2*):
    ``(z, two-sided p)``."""
    rbar = (r_y1 + r_y2) / 2
    psi = r_12 * (1 - 2 * rbar**2) - 0.5 * rbar**2 * (1 - 2 * rbar**2 - r_12**2)
    s = psi / (1 - rbar**2) ** 2
    z = (np.arctanh(r_y1) - np.arctanh(r_y2)) * np.sqrt(n - 3) / np.sqrt(2 - 2 * s)
    return float(z), float(2 * stats.norm.sf(abs(z)))
