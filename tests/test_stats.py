"""The user-study statistics: agreement with statsmodels, error rates, input checks."""

import numpy as np
import pandas as pd
import pytest

from flair_lib.base.seeding import rng
from flair_lib.tabletennis import stats

NULL = {"best": 0.0, "worst": 0.0, "scratch": 0.0}


def test_rm_anova_agrees_with_statsmodels_and_has_the_papers_degrees_of_freedom():
    df = stats.simulate(28, {"best": 1.0, "worst": 0.0, "scratch": 0.5}, 1.0, 1.0, rng(0, "s"))
    ours, theirs = stats.rm_anova(df), stats.anova_statsmodels(df)
    assert (ours["df1"], ours["df2"]) == (2, 54)
    assert ours["F"] == pytest.approx(theirs["F"], rel=1e-9) and ours["p"] == pytest.approx(theirs["p"], rel=1e-6)


def test_no_true_difference_rejects_at_about_alpha():
    rate = stats.rejection_rate(400, 28, NULL, 1.0, 1.0, rng(0, "null"))
    assert 0.02 <= rate <= 0.09  # 0.05 +- 2.4 binomial standard errors of 400 studies


def test_the_power_to_find_a_known_difference_is_the_noncentral_f_power():
    means = {"best": 0.8, "worst": 0.0, "scratch": 0.4}
    rate = stats.rejection_rate(300, 28, means, 1.0, 1.0, rng(0, "alt"))
    power = stats.analytic_power(28, means, 1.0)
    assert 0.5 < power < 0.95  # a case where the test is informative
    assert abs(rate - power) < 3 * np.sqrt(power * (1 - power) / 300)


def test_posthoc_is_one_sided_and_holm_corrected():
    df = stats.simulate(28, {"best": 1.0, "worst": 0.0, "scratch": 0.5}, 1.0, 1.0, rng(1, "s"))
    out = stats.posthoc(df, [("best", "scratch"), ("best", "worst"), ("scratch", "worst")])
    assert (out["dof"] == 27).all() and (out["p_holm"] >= out["p"]).all()
    flipped = stats.posthoc(df, [("scratch", "best")])
    assert flipped["T"].iloc[0] == pytest.approx(-out["T"].iloc[0]) and flipped["p"].iloc[0] > 0.5


def test_bad_input_names_what_is_missing():
    df = stats.simulate(5, NULL, 1.0, 1.0, rng(2, "s"))
    with pytest.raises(ValueError, match="missing column"):
        stats.levene(df.rename(columns={"score": "value"}))
    with pytest.raises(ValueError, match="every policy"):
        stats.rm_anova(df.iloc[1:])
    assert set(stats.levene(df)) == {"W", "p"}
    assert isinstance(df, pd.DataFrame) and np.isfinite(stats.levene(df)["W"])
