"""How pages show numbers, tables, paths and settings to a reader."""

import math

import numpy as np
import pandas as pd
import pytest

from flair_lib.artifact import display
from flair_lib.artifact.display import LONG_TABLE, WIDE_TABLE, filled, frame_html, shown_path, sig
from flair_lib.artifact.profiles import get_profile
from flair_lib.base.paths import repo_root


@pytest.mark.parametrize("x, shown", [(-16912.3, "-16,900"), (-6525, "-6,530"), (65.42857, "65.4"), (0.28137, "0.281"),
                                      (999.6, "1,000"), (0.9996, "1.00"), (12, "12"), (4e-5, "0.0000400"),
                                      (0.0, "0"), (math.nan, "—"), (None, "—"), (True, "—")])
def test_sig_gives_three_significant_figures_in_one_format(x, shown):
    assert sig(x) == shown


def test_filled_tables_have_no_nan_none_or_booleans():
    df = pd.DataFrame({"kl": [1.5, np.nan, None], "ok": [True, False, np.bool_(True)], "name": ["a", None, "c"]})
    out = filled(df)
    assert out["kl"].tolist() == ["1.5", "—", "—"] and out["ok"].tolist() == ["yes", "no", "yes"]
    assert out["name"].tolist() == ["a", "—", "c"]
    html = frame_html(df)
    assert "NaN" not in html and "None" not in html and "True" not in html and "<details>" not in html


def test_long_tables_fold_and_wide_ones_turn():
    long = pd.DataFrame({"a": range(LONG_TABLE + 1)})
    assert frame_html(long).startswith(f"<details><summary>{LONG_TABLE + 1} rows")
    wide = pd.DataFrame([range(WIDE_TABLE + 1)], columns=[f"c{i}" for i in range(WIDE_TABLE + 1)],
                        index=["the only row"])
    html = frame_html(wide)
    assert "Transposed to fit the page" in html and html.count("<tr>") > WIDE_TABLE
    assert "Transposed" not in frame_html(pd.DataFrame({"a": [1, 2]}))


def test_paths_are_shown_relative_to_the_repository():
    assert shown_path(repo_root() / "results" / "quick" / "x.json") == "results/quick/x.json"
    assert shown_path("/somewhere/else/y.json") == "y.json"


def test_settings_print_without_a_python_repr():
    text = str(get_profile("quick").lifelong)
    assert "airl_iterations: IP 400, LL 200, BW 200" in text
    assert "{" not in text and "Lifelong(" not in text


def test_a_wide_table_turns_only_when_its_rows_have_names():
    cols = {f"metric {i}": [float(i), float(i) + 1] for i in range(WIDE_TABLE)}
    named = pd.DataFrame({"run": ["ip", "ll"], "arm": ["with", "without"], **cols})
    html = frame_html(named)
    assert "Transposed" in html and "ip · with" in html and "<th>0</th>" not in html
    numbered = pd.DataFrame({f"c{i}": [1.0, 2.0] for i in range(WIDE_TABLE + 1)})
    assert "Transposed" not in frame_html(numbered)


def test_paired_strip_draws_a_dot_per_row_a_line_per_demonstration_and_the_means():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    df = pd.DataFrame({"demo": [0, 0, 1, 1, 2, 2], "method": ["a", "b"] * 3, "kl": [1.0, 2.0, 3.0, 5.0, 2.0, 8.0]})
    fig, ax = plt.subplots()
    display.paired_strip(ax, df, x="method", y="kl", order=["a", "b"], labels=["A", "B"])
    joins = [line for line in ax.lines if line.get_color() == "0.8"]
    assert len(joins) == 3 and list(joins[1].get_ydata()) == [3.0, 5.0]  # demo 1, a then b
    dots = np.concatenate([c.get_offsets()[:, 1] for c in ax.collections])
    assert sorted(dots) == sorted(df.kl)
    means = [line for line in ax.lines if line.get_marker() == "_"]
    assert np.allclose(np.concatenate([m.get_ydata() for m in means]), [2.0, 5.0])
    assert [t.get_text() for t in ax.get_xticklabels()] == ["A", "B"] and ax.get_ylabel() == "kl"
    plt.close(fig)


def test_integer_ticks_are_whole_numbers():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1, 2], [0.0, 0.5, 1.0])
    display.integer_ticks(ax, "x")
    fig.canvas.draw()
    assert all(float(t).is_integer() for t in ax.get_xticks())
    plt.close(fig)
