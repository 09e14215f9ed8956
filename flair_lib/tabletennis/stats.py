"""The user study's statistics (supplementary §1.4), on pingouin: tidy DataFrames in, tidy out.

The analysis of the paper, per score (task, strategy): Levene's test of equal variances across the
three policies, a one-way repeated-measures ANOVA (F(2, 54) for 28 participants), paired post-hoc
t-tests (t(27)) with Holm-Bonferroni correction. The paper's post-hoc p-values are one-sided (its
t(27) = 1.93 comes with p = 0.032), so ``posthoc`` takes the alternative hypothesis.

``simulate`` and ``rejection_rate`` check the pipeline itself: with no true difference it must reject
at about alpha; with a known difference its rejection rate is the power.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pingouin as pg


def _check(df: pd.DataFrame, dv: str = "score") -> None:
    missing = [c for c in ("participant", "policy", dv) if c not in df.columns]
    if missing:
        raise ValueError(f"scores: missing column(s) {missing}; expected participant, policy, {dv}")
    counts = df.groupby("participant")["policy"].nunique()
    if (counts != df["policy"].nunique()).any():
        raise ValueError("scores: every participant needs a score for every policy (a repeated-measures design)")


def levene(df: pd.DataFrame, dv: str = "score") -> dict:
    """Levene's test across policies: ``{"W", "p"}``."""
    _check(df, dv)
    r = pg.homoscedasticity(df, dv=dv, group="policy", method="levene")
    return {"W": float(r["W"].iloc[0]), "p": float(r["pval"].iloc[0])}


def rm_anova(df: pd.DataFrame, dv: str = "score") -> dict:
    """One-way repeated-measures ANOVA over policies: ``{"F", "df1", "df2", "p", "ng2"}``."""
    _check(df, dv)
    r = pg.rm_anova(df, dv=dv, within="policy", subject="participant", detailed=True)
    row, err = r.iloc[0], r.iloc[1]
    return {"F": float(row["F"]), "df1": int(row["DF"]), "df2": int(err["DF"]), "p": float(row["p_unc"]),
            "ng2": float(row["ng2"])}


def posthoc(df: pd.DataFrame, pairs: list[tuple[str, str]], dv: str = "score",
            alternative: str = "greater") -> pd.DataFrame:
    """Paired t-tests of ``a`` against ``b`` for each (a, b) in ``pairs``, Holm-Bonferroni corrected
    across them. ``alternative="greater"``: a scores higher than b. Columns: a, b, T, dof, p, p_holm."""
    _check(df, dv)
    wide = df.pivot(index="participant", columns="policy", values=dv)
    rows = []
    for a, b in pairs:
        t = pg.ttest(wide[a], wide[b], paired=True, alternative=alternative)
        rows.append({"a": a, "b": b, "T": float(t["T"].iloc[0]), "dof": float(t["dof"].iloc[0]),
                     "p": float(t["p_val"].iloc[0])})
    out = pd.DataFrame(rows)
    out["p_holm"] = pg.multicomp(out["p"].to_numpy(), method="holm")[1]
    return out


def anova_statsmodels(df: pd.DataFrame, dv: str = "score") -> dict:
    """The same ANOVA by statsmodels' AnovaRM (the cross-check)."""
    from statsmodels.stats.anova import AnovaRM

    _check(df, dv)
    t = AnovaRM(df, dv, "participant", within=["policy"]).fit().anova_table
    return {"F": float(t["F Value"].iloc[0]), "df1": int(t["Num DF"].iloc[0]), "df2": int(t["Den DF"].iloc[0]),
            "p": float(t["Pr > F"].iloc[0])}


def simulate(n: int, means: dict[str, float], subject_sd: float, noise_sd: float,
             r: np.random.Generator) -> pd.DataFrame:
    """A repeated-measures study: participant effect ~ N(0, subject_sd), each score = policy mean
    + participant effect + N(0, noise_sd). Tidy: participant, policy, score."""
    subj = r.normal(0.0, subject_sd, n)
    return pd.DataFrame([{"participant": i, "policy": p, "score": m + subj[i] + r.normal(0.0, noise_sd)}
                         for i in range(n) for p, m in means.items()])


def rejection_rate(studies: int, n: int, means: dict[str, float], subject_sd: float, noise_sd: float,
                   r: np.random.Generator, alpha: float = 0.05) -> float:
    """Share of simulated studies whose repeated-measures ANOVA rejects at ``alpha``."""
    return float(np.mean([rm_anova(simulate(n, means, subject_sd, noise_sd, r))["p"] < alpha
                          for _ in range(studies)]))


def analytic_power(n: int, means: dict[str, float], noise_sd: float, alpha: float = 0.05) -> float:
    """Power of the one-way repeated-measures ANOVA when the participant effect is additive (so
    sphericity holds): noncentral F with lambda = n * sum (mu_j - mu)^2 / noise_sd^2."""
    from scipy.stats import f, ncf

    m = np.array(list(means.values()), dtype=float)
    df1, df2 = len(m) - 1, (len(m) - 1) * (n - 1)
    lam = n * float(((m - m.mean()) ** 2).sum()) / noise_sd**2
    return float(ncf.sf(f.ppf(1 - alpha, df1, df2), df1, df2, lam))
