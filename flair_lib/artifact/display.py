"""How the notebooks show numbers: tables with meaningful digits, not raw floats."""

from __future__ import annotations

import math
from pathlib import Path, PurePath

from flair_lib.artifact.pipeline.names import title  # notebooks label their figures with it from here


def readable(x: float) -> str:
    """``-91788.31`` -> ``-91,788``; ``15.1843`` -> ``15.18``; ``0.000123456`` -> ``0.000123``."""
    if not isinstance(x, (int, float)) or not math.isfinite(x):
        return str(x)
    if x == 0:
        return "0"
    if abs(x) >= 1000:
        return f"{x:,.0f}"
    return f"{x:.4g}" if abs(x) >= 1 else f"{x:.3g}"


def sig(x: float | None, digits: int = 3) -> str:
    """``x`` to ``digits`` significant figures in one format, never scientific, halves rounded away from
    zero: ``-16,912.3`` -> ``-16,900``; ``-6525`` -> ``-6,530``; ``65.4286`` -> ``65.4``; ``0.28137`` ->
    ``0.281``; an int keeps no decimals (``12``); None/NaN -> ``—``."""
    from decimal import ROUND_HALF_UP, Decimal

    if x is None or isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return "—"
    if x == 0:
        return "0"
    d = Decimal(repr(x)) if isinstance(x, float) else Decimal(x)
    exp = d.adjusted() - digits + 1  # the place of the last significant digit
    r = d.quantize(Decimal(1).scaleb(exp), rounding=ROUND_HALF_UP)
    if r.adjusted() > d.adjusted():  # 999.6 -> 1,000: one digit fewer after the point
        exp += 1
        r = d.quantize(Decimal(1).scaleb(exp), rounding=ROUND_HALF_UP)
    places = 0 if isinstance(x, int) else max(-exp, 0)
    return f"{r:,.{places}f}"


def heatmap(ax, matrix, rows, columns, *, vmin: float = 0.0, vmax: float = 1.0, cbar: bool = True,
            label: str = "") -> None:
    """``matrix`` (len(rows), len(columns)) as the book's heatmap on ``ax``: integer tick labels, cells
    annotated when few, the colour bar labelled ``label`` in words."""
    import pandas as pd
    import seaborn as sns

    df = pd.DataFrame(matrix, index=[str(r) for r in rows], columns=[str(c) for c in columns])
    sns.heatmap(df, ax=ax, vmin=vmin, vmax=vmax, cmap="viridis", annot=df.size <= 60, fmt=".2f",
                annot_kws={"fontsize": 8}, cbar=cbar, cbar_kws={"label": label} if cbar else None,
                linewidths=0.5, linecolor="white")
    ax.tick_params(axis="y", rotation=0)


def paired_strip(ax, df, *, x: str, y: str, order, unit: str = "demo", labels=None, ylabel: str = "") -> None:
    """Tidy ``df`` (one row per ``unit`` and ``x``) as the book's per-demonstration plot on ``ax``: a dot per row at
    its ``x`` (in ``order``), grey lines joining one ``unit`` across ``order``, a black bar at each mean; the x tick
    labels ``labels`` (default ``order``), the y label ``ylabel`` (default ``title(y)``)."""
    import numpy as np
    import seaborn as sns

    order = list(order)
    wide = df.pivot(index=unit, columns=x, values=y).reindex(columns=order)
    ax.plot(np.arange(len(order)), wide.to_numpy(float).T, color="0.8", lw=0.8, zorder=1)
    sns.stripplot(data=df, x=x, y=y, order=order, hue=x, hue_order=order, jitter=False, size=5, legend=False,
                  ax=ax, zorder=2)
    sns.pointplot(data=df, x=x, y=y, order=order, estimator="mean", errorbar=None, color="k", marker="_",
                  markersize=28, markeredgewidth=2.5, linestyle="none", ax=ax, zorder=3)
    ax.set_xticks(range(len(order)), list(labels) if labels is not None else order)
    ax.set_xlabel("")
    ax.set_ylabel(ylabel or title(y))


def integer_ticks(ax, axis: str = "x") -> None:
    """Whole-number ticks on ``ax``'s ``axis`` ("x", "y" or "both"): iterations, arrivals, strategies."""
    from matplotlib.ticker import MaxNLocator

    for a in ("x", "y") if axis == "both" else (axis,):
        getattr(ax, f"{a}axis").set_major_locator(MaxNLocator(integer=True))


def book_theme() -> None:
    """The one look of the book's figures (seaborn): white grid, readable type, a colour-blind palette."""
    import seaborn as sns

    sns.set_theme(style="whitegrid", context="notebook", palette="colorblind",
                  rc={"axes.titleweight": "bold", "legend.fontsize": 10, "figure.dpi": 110})


LONG_TABLE = 15  # rows; a longer table is shown folded behind a toggle


def tidy() -> None:
    """Set how a notebook shows its results (call once per notebook): floats with ``readable``'s digits;
    tables with no NaN, None or True/False cells (``filled``) and folded when longer than ``LONG_TABLE``
    rows; paths relative to the repository, never a machine's absolute path; the book's figure theme."""
    import numpy as np
    import pandas as pd

    pd.set_option("display.float_format", readable)
    pd.set_option("display.max_columns", 40)
    np.set_printoptions(precision=4, suppress=True)
    book_theme()
    try:
        from IPython import get_ipython
    except ImportError:
        return
    shell = get_ipython()
    if shell is None:  # a plain interpreter: nothing renders rich output
        return
    formatters = shell.display_formatter.formatters
    formatters["text/html"].for_type(pd.DataFrame, frame_html)
    formatters["text/plain"].for_type(PurePath, lambda p, printer, cycle: printer.text(shown_path(p)))
    from flair_lib.artifact.profiles import Settings

    formatters["text/plain"].for_type(Settings, lambda s, printer, cycle: printer.text(str(s)))


def shown_path(path) -> str:
    """``path`` as a reader should see it: relative to the repository (``results/quick/x.json``), or just its
    name when it lies elsewhere; never a machine's absolute path."""
    from flair_lib.base.paths import repo_root

    p = Path(path)
    for base in (repo_root(), Path.cwd()):
        try:
            return str(p.resolve().relative_to(base.resolve()))
        except ValueError:
            continue
    return p.name


WIDE_TABLE = 8  # columns; a wider table with fewer rows than columns is shown transposed, to fit the column


def frame_html(df) -> str:
    """``df`` as the book's HTML table: ``filled``'s cells; transposed (and saying so) when it is wider than
    ``WIDE_TABLE`` columns and has fewer rows than columns; folded behind a toggle when it is long."""
    note = ""
    if df.shape[1] > WIDE_TABLE and df.shape[0] < df.shape[1] and (labelled := _labelled(df)) is not None:
        df, note = labelled.T, '<p class="flair-caption">Transposed to fit the page: one column per row.</p>'
    html = note + filled(df).to_html(border=0, classes="dataframe", max_rows=200, notebook=True)
    if len(df) <= LONG_TABLE:
        return html
    return f"<details><summary>{len(df)} rows (show the table)</summary>{html}</details>"


def _labelled(df):
    """``df`` with rows a reader can name: as it is when its index has labels, else indexed by its leading text
    columns ("ip · with_bcd"); None when its rows have no names (transposed, they would be numbered columns)."""
    import pandas as pd

    if not isinstance(df.index, pd.RangeIndex):
        return df
    lead = []
    for col in df.columns:
        if not pd.api.types.is_numeric_dtype(df[col]) or pd.api.types.is_bool_dtype(df[col]):
            lead.append(col)
        else:
            break
    if not lead or len(lead) == df.shape[1]:
        return None
    names = df[lead].astype(str).agg(" · ".join, axis=1)
    return df.drop(columns=lead).set_axis(names.rename(" · ".join(map(str, lead))), axis=0)


def filled(df):
    """``df`` for display: floats by ``readable``, a missing value (None, NaN) as an em dash, and True/False
    as yes/no, so that a table with gaps (a metric a run has no value for) shows no NaN."""
    import numpy as np
    import pandas as pd

    def cell(x):
        if x is None or (isinstance(x, float) and math.isnan(x)):
            return "—"
        if isinstance(x, (bool, np.bool_)):
            return "yes" if x else "no"
        return readable(x) if isinstance(x, (float, np.floating)) else x

    return df.map(cell) if isinstance(df, (pd.DataFrame, pd.Series)) else df
