"""The vision protocol: how well the robot's ball estimate tracks the true ball (table_tennis_vision).

A feeder launch is one episode with the arm held still; at every control step the EKF's estimate,
the overhead camera's own triangulation and the mean of all cameras are compared with the
simulator's true ball while the ball is on the robot's side of the net's far end (x > -2 m).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from flair_lib.tabletennis.environment import TableTennisEnv
from flair_lib.tabletennis.vision import naive_estimates

ESTIMATES = {"ekf": "EKF (fused, gated)", "single": "one camera (overhead)", "average": "mean of the cameras"}


def track_launch(seed: int, outliers: bool) -> tuple[dict[str, np.ndarray], TableTennisEnv, tuple]:
    """One launch: ``(errors, env, series)``. ``errors[k]``: the estimate's distance (m) to the true
    ball per kept step, for k in ``ESTIMATES``; ``series``: ``(t, ekf, single, average, true)``."""
    env = TableTennisEnv(outliers=outliers)
    env.reset(seed=seed, options={"q0": np.zeros(7)})
    ts, est, tru = [], [], []
    for _ in range(env.robot.horizon):
        obs, *_, info = env.step(np.zeros(7))
        ts.append(env.t), est.append(obs[14:]), tru.append(info["ball_true"])
    ts, est, tru = map(np.array, (ts, est, tru))
    one, avg = naive_estimates(env.detections, ts, len(env.cameras))
    keep = tru[:, 0] > -2.0
    errs = {k: np.linalg.norm(e - tru, axis=1)[keep] for k, e in (("ekf", est), ("single", one), ("average", avg))}
    return errs, env, (ts[keep], est[keep], one[keep], avg[keep], tru[keep])


def tracking_study(seeds: list[int]) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Every launch of ``seeds``, without and with false detections: ``(errors, ekf, examples)``.
    ``errors``: one row per (condition, launch, estimate, step) with ``error_mm``; ``ekf``: one row
    per (condition, launch) with the filter's rejected detections and resets and the cameras'
    false and total detections; ``examples[condition]``: the first launch's ``(env, series)``."""
    rows, book, examples = [], [], {}
    for outliers in (False, True):
        cond = "with_outliers" if outliers else "without_outliers"
        for i, seed in enumerate(seeds):
            errs, env, series = track_launch(seed, outliers)
            if i == 0:
                examples[cond] = (env, series)
            rows += [{"condition": cond, "launch": i, "estimate": k, "step": t, "error_mm": 1000 * x}
                     for k, v in errs.items() for t, x in enumerate(v)]
            book.append({"condition": cond, "launch": i, "rejected": env.ekf.rejected, "resets": env.ekf.resets,
                         "false_detections": sum(d[4] for d in env.detections), "detections": len(env.detections)})
    errors = pd.DataFrame(rows)
    return errors[errors.error_mm.notna()], pd.DataFrame(book), examples


def error_table(errors: pd.DataFrame) -> pd.DataFrame:
    """RMSE, median, 95th percentile (mm) and sample count per condition and estimate."""
    return errors.groupby(["condition", "estimate"])["error_mm"].agg(
        rmse=lambda x: float(np.sqrt(np.mean(np.square(x)))), median="median",
        p95=lambda x: float(np.percentile(x, 95)), samples="size")
