"""``table_tennis_vision``: the robot's ball tracking (EKF) against naive estimates, with and without
false detections (the protocol is ``flair_lib.tabletennis.tracking``)."""

from __future__ import annotations

from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result, Study
from flair_lib.base.seeding import int_seed
from flair_lib.tabletennis.tracking import error_table, tracking_study

STUDY = Study(reads=("table_tennis",))


def compute(P: Profile) -> Result:
    """Error statistics per condition and estimate, the filter's bookkeeping, and whether the EKF
    beats the better naive estimate. Tables: ``errors``, ``errors_table``, ``ekf``, ``examples``."""
    res = Result()
    seeds = [int_seed(P.seed, "tt-vision", i) for i in range(P.table_tennis.vision_launches)]
    err, book, examples = tracking_study(seeds)
    table = error_table(err)
    for (cond, est), r in table.iterrows():
        for key in ("rmse", "median", "p95"):
            res.log(f"{cond}.{est}.{key}_mm", float(r[key]))
    for cond, g in book.groupby("condition"):
        res.log(f"{cond}.ekf_rejected", int(g.rejected.sum()))
        res.log(f"{cond}.ekf_resets", int(g.resets.sum()))
        res.log(f"{cond}.false_detections", int(g.false_detections.sum()))
        res.log(f"{cond}.detections", int(g.detections.sum()))
    for cond in ("without_outliers", "with_outliers"):
        best_naive = min(res.values[f"{cond}.single.rmse_mm"], res.values[f"{cond}.average.rmse_mm"])
        res.log(f"{cond}.ekf_beats_naive", bool(res.values[f"{cond}.ekf.rmse_mm"] < best_naive))
    res.tables.update(errors=err, errors_table=table, ekf=book, examples=examples)
    return res
