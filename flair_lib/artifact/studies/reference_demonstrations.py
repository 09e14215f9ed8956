"""``reference_demonstrations``: the original authors' Lunar Lander demonstrations, summarised."""

from __future__ import annotations

import numpy as np
import pandas as pd

from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result, Study
from flair_lib.base.paths import data_dir, shared_dir
from flair_lib.data import load_demoset

STUDY = Study(reads=("reference_demos",))

NAMES = ["x", "y", "vx", "vy", "angle", "ang_vel", "leg_l", "leg_r"]


def compute(P: Profile) -> Result:
    """Counts, the cross-check against the independently converted npz (where the shared folder
    has it), and per-strategy state statistics. Tables: ``dataset`` (the ``DemoSet``), ``stats``,
    ``reference_npz`` (the path checked, or None when absent)."""
    res = Result()
    ds = load_demoset(data_dir() / "reference" / "lunar_lander_flair_original")
    res.tables["dataset"] = ds
    res.log("n_strategies", ds.n_demonstrations)
    res.log("n_trajectories", len(ds.demo_index))
    res.log("horizon", ds.horizon)
    ref_npz = shared_dir() / "reference" / "lunar_lander_flair_original.npz"
    res.tables["reference_npz"] = ref_npz if ref_npz.exists() else None
    if ref_npz.exists():
        with np.load(ref_npz, allow_pickle=False) as z:
            ref_obs = z["observations"].reshape(-1, ds.horizon, 8)
            ref_act = z["actions"].reshape(-1, ds.horizon, 2)
        same = bool(np.array_equal(ref_obs, ds.observations) and np.array_equal(ref_act, ds.actions))
        res.log("matches_reference_npz", same)
        if not same:
            raise AssertionError(f"{ref_npz}: the imported dataset differs from the reference conversion")
    res.log("pickle_sha256", ds.provenance["imported_sha256"])
    rows = []
    for i in range(ds.n_demonstrations):
        obs = ds.demonstration(i)["observations"]  # (3, 500, 8)
        flat, final = obs.reshape(-1, 8), obs[:, -1, :]
        row = {"strategy": i}
        for j, n in enumerate(NAMES[:6]):
            row[f"{n} mean"] = flat[:, j].mean()
            row[f"{n} sd"] = flat[:, j].std()
        row["final x"] = final[:, 0].mean()
        row["final y"] = final[:, 1].mean()
        row["landed (both legs, last step)"] = f"{int(((final[:, 6] > 0.5) & (final[:, 7] > 0.5)).sum())}/{len(final)}"
        row["mean |action|"] = np.abs(ds.demonstration(i)["actions"]).mean()
        rows.append(row)
    stats = pd.DataFrame(rows).set_index("strategy")
    res.log("per_strategy", stats.reset_index().to_dict(orient="list"))
    res.tables["stats"] = stats
    return res
