"""The command line at its boundary: an unknown notebook name stops before anything runs."""

import os
import subprocess
import sys

import pytest

from flair_lib.artifact.pipeline.names import check_names, closest
from flair_lib.artifact.publish.notebooks import toc_notebooks


@pytest.mark.parametrize("typed, meant", [("tabel2", "table2_mixture_optimisers"), ("table6", "table6_bcd_ablation"),
                                          ("figure9", "figure9_threshold_roc"), ("infogail", "infogail_comparison"),
                                          ("table4_policy_metric", "table4_policy_metrics")])
def test_closest_finds_the_notebook_a_typo_means(typed, meant):
    assert closest(typed, toc_notebooks()) == meant


def test_check_names_passes_known_names_and_names_nothing_for_nonsense():
    known = toc_notebooks()
    assert check_names(known[:2], known) == known[:2]
    assert closest("zzzzqqq", known) is None
    with pytest.raises(SystemExit, match="unknown notebook 'zzzzqqq'; the notebooks are: kl_estimator"):
        check_names(["zzzzqqq"], known)


@pytest.mark.parametrize("argv", [["notebooks", "run", "--profile", "smoke", "--only", "tabel2"],
                                  ["run", "tabel2", "--profile", "smoke"],
                                  ["results", "verify", "tabel2", "--profile", "smoke"]])
def test_unknown_notebook_exits_1_before_running_anything(argv, tmp_path):
    # the cache and results point at an empty folder: a run that started would write there
    env = {**os.environ, "FLAIR_CACHE": str(tmp_path / "cache"), "FLAIR_RESULTS": str(tmp_path / "results")}
    proc = subprocess.run([sys.executable, "-m", "flair_lib", *argv], capture_output=True, text=True, timeout=120,
                          env=env)
    assert proc.returncode == 1
    assert "unknown notebook 'tabel2'; did you mean table2_mixture_optimisers?" in proc.stderr
    assert not (tmp_path / "cache").exists() and not (tmp_path / "results").exists()


def test_the_terminal_ledger_has_a_header_rounded_numbers_and_a_summary(tmp_path):
    from flair_lib.artifact.claims import Claim, assess
    from flair_lib.artifact.cli import claims_table

    c = Claim(id="T9.x", source="s", text="A long claim text that the terminal table cuts short, somewhere",
              paper=65.42857142857143, notebook="n", key="v", tol=0.1)
    out = claims_table([assess(c, {"v": 64.123456}, "quick")]).splitlines()
    assert out[0].startswith("claim") and "paper" in out[0] and "verdict" in out[0]
    assert "65.4" in out[1] and "64.1" in out[1] and "65.428" not in out[1] and "…" in out[1]
    assert out[-1] == "1 claims: 1 reproduced; 0 stale"


def test_each_papermill_kernel_has_sockets_of_its_own():
    from flair_lib.artifact.publish.notebooks import ipc_kernel_manager

    cls = ipc_kernel_manager()
    a, b = cls(kernel_name="python3"), cls(kernel_name="python3")
    assert a.transport == b.transport == "ipc"
    assert a.connection_file != b.connection_file and a.ip != b.ip and a.ip.endswith("-ipc")


def test_flair_lifelong_offers_every_training():
    from flair_lib.artifact import cli, experiments

    assert cli.TRAINING_NAMES == tuple(experiments.TRAININGS)
    with pytest.raises(SystemExit):
        cli.main(["lifelong", "--domain", "inverted_pendulum", "--training", "theirs"])
