"""Notebooks in lanes of processes (flair_lib.artifact.catalogue.lanes)."""

import sys

import pytest

from flair_lib.artifact.catalogue import lanes
from flair_lib.artifact.publish.notebooks import toc_notebooks


def test_split_keeps_book_order_and_the_lifelong_notebooks_together():
    names = toc_notebooks()
    assert lanes.split(names, 1) == [names]
    first, rest = lanes.split(names, 2)
    assert sorted(first + rest) == sorted(names)
    assert first == [n for n in names if lanes.on_lifelong(n)] and rest == [n for n in names if n not in first]
    assert first == ["table4_policy_metrics", "task_reward_correlation", "episodes_to_likelihood",
                     "infogail_comparison", "figure8_scalability", "table6_bcd_ablation", "table6_bcd_fall",
                     "figure9_threshold_roc"]  # every study that reads FLAIR's lifelong runs (Study.lifelong)
    assert lanes.split(["kl_estimator_validation"], 2) == [["kl_estimator_validation"]]
    with pytest.raises(ValueError, match="jobs"):
        lanes.split(names, 0)


def test_run_lanes_waits_for_every_lane_and_reports_a_failure(tmp_path):
    def argv(lane):
        code = 3 if "table4_policy_metrics" in lane else 0
        return [sys.executable, "-c", f"import os, pathlib, sys; pathlib.Path(r'{tmp_path}', '{lane[0]}')"
                f".write_text(os.environ['FLAIR_WORKERS']); sys.exit({code})"]

    assert lanes.run_lanes(argv, ["kl_estimator_validation", "table4_policy_metrics"], 2) == 3
    assert (tmp_path / "kl_estimator_validation").read_text() == "1"  # the other lane ran to its end
    assert lanes.run_lanes(argv, ["kl_estimator_validation"], 2) == 0
