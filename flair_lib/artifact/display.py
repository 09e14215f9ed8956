"""How the notebooks show numbers: tables with meaningful digits, not raw floats."""

from __future__ import annotations

import math


def readable(x: float) -> str:
    """``-91788.31`` -> ``-91,788``; ``15.1843`` -> ``15.18``; ``0.000123456`` -> ``0.000123``."""
    if not isinstance(x, (int, float)) or not math.isfinite(x):
        return str(x)
    if x == 0:
        return "0"
    if abs(x) >= 1000:
        return f"{x:,.0f}"
    return f"{x:.4g}" if abs(x) >= 1 else f"{x:.3g}"


def tidy() -> None:
    """Set pandas and numpy to print floats with ``readable``'s digits (call once per notebook)."""
    import numpy as np
    import pandas as pd

    pd.set_option("display.float_format", readable)
    pd.set_option("display.max_columns", 40)
    np.set_printoptions(precision=4, suppress=True)


def filled(df):
    """``df`` for display: floats by ``readable``, a missing value (None, NaN) as an em dash, so that a
    table with gaps (a metric a run has no value for) shows no NaN."""
    import pandas as pd

    def cell(x):
        if x is None or (isinstance(x, float) and math.isnan(x)):
            return "—"
        return readable(x) if isinstance(x, float) else x

    return df.map(cell) if isinstance(df, pd.DataFrame) else df
