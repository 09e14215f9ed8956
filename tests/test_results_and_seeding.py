from __future__ import annotations

import json

import numpy as np
import pytest

from flair_lib.artifact.profiles import PROFILE_NAMES, get_profile
from flair_lib.artifact.results import Run, load_results
from flair_lib.base.seeding import rng, torch_generator


def test_results_file_records_provenance(tmp_path):
    run = Run("nb", get_profile("smoke"), root=tmp_path)
    run.log("a.b", np.float32(1.5))
    run.log("n", np.int64(3))
    run.log("nan", float("nan"))
    path = run.save()
    doc = json.loads(path.read_text())
    assert doc["values"] == {"a": {"b": 1.5}, "n": 3, "nan": None}
    assert doc["profile"] == "smoke" and doc["seed"] == get_profile("smoke").seed
    assert doc["settings"]["name"] == "smoke"
    assert {"python", "packages", "git"} <= set(doc["environment"])
    assert "torch" in doc["environment"]["packages"]
    assert doc["wall_time_s"] >= 0 and doc["cpu_time_s"] >= 0
    assert load_results("nb", "smoke", root=tmp_path)["values"]["n"] == 3


def test_load_results_rejects_foreign_files(tmp_path):
    (tmp_path / "nb.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="field 'format'"):
        load_results("nb", "smoke", root=tmp_path)


def test_profiles_exist_and_bad_name_is_clear():
    assert set(PROFILE_NAMES) == {"smoke", "quick", "paper"}
    with pytest.raises(ValueError, match="expected one of"):
        get_profile("fast")


def test_streams_are_reproducible_and_independent():
    a = rng(1, "kl", 3).normal(size=5)
    assert np.array_equal(a, rng(1, "kl", 3).normal(size=5))
    assert not np.array_equal(a, rng(1, "kl", 4).normal(size=5))
    assert not np.array_equal(a, rng(2, "kl", 3).normal(size=5))
    import torch

    x = torch.randn(3, generator=torch_generator(1, "policy"))
    assert torch.equal(x, torch.randn(3, generator=torch_generator(1, "policy")))


def test_torch_and_blas_run_at_the_pinned_thread_count_and_the_cache_key_records_it(monkeypatch):
    import scipy.linalg  # noqa: F401  (loads scipy's own OpenBLAS, after flair_lib pinned the count)
    import sklearn.gaussian_process  # noqa: F401  (and scikit-learn's OpenMP)
    import torch
    from threadpoolctl import threadpool_info

    from flair_lib.base import cache
    from flair_lib.base.seeding import THREADS_VARIABLE, pin_threads, torch_threads

    def blas_threads():
        return {p["num_threads"] for p in threadpool_info()}

    assert torch.get_num_threads() == torch_threads()  # import flair_lib pinned it
    assert blas_threads() == {torch_threads()}  # numpy's and scipy's BLAS too
    key = cache.artefact_key("k", 1, {"a": 1})
    before = torch.get_num_threads()
    try:
        monkeypatch.setenv(THREADS_VARIABLE, str(before + 1))
        assert pin_threads() == before + 1 == torch.get_num_threads()
        assert blas_threads() == {before + 1}
        assert cache.artefact_key("k", 1, {"a": 1}) != key  # other threads, other weights: other entry
    finally:
        monkeypatch.delenv(THREADS_VARIABLE, raising=False)
        pin_threads()
    assert cache.artefact_key("k", 1, {"a": 1}) == key
    for bad in ("0", "two", ""):
        monkeypatch.setenv(THREADS_VARIABLE, bad)
        with pytest.raises(ValueError, match=f"{THREADS_VARIABLE}: expected a positive integer"):
            torch_threads()


def test_results_record_the_thread_count(tmp_path):
    import torch

    path = Run("nb", get_profile("smoke"), root=tmp_path).save()
    assert json.loads(path.read_text())["environment"]["torch_threads"] == torch.get_num_threads()


def test_results_record_the_commit_the_run_started_from(tmp_path, monkeypatch):
    from flair_lib.artifact import results

    monkeypatch.setattr(results, "environment", lambda: {"git": {"commit": "a" * 40, "dirty": False}})
    monkeypatch.setattr(results, "git_commit", lambda: {"commit": "a" * 40, "dirty": False})
    run = Run("nb", get_profile("smoke"), root=tmp_path)
    assert json.loads(run.save().read_text())["environment"]["git"] == {"commit": "a" * 40, "dirty": False}
    # a commit made while the kernel ran the code of the start: recorded beside it, not instead
    monkeypatch.setattr(results, "git_commit", lambda: {"commit": "b" * 40, "dirty": False})
    git = json.loads(run.save().read_text())["environment"]["git"]
    assert git == {"commit": "a" * 40, "dirty": False, "at_save": {"commit": "b" * 40, "dirty": False}}


def test_the_repository_root_does_not_depend_on_the_working_directory(tmp_path, monkeypatch):
    from flair_lib.base.paths import data_dir, repo_root

    monkeypatch.delenv("FLAIR_ROOT", raising=False)
    monkeypatch.chdir(tmp_path)
    assert (repo_root() / "pyproject.toml").is_file() and (data_dir() / "MANIFEST.json").is_file()


def test_a_run_writing_results_does_not_make_the_tree_dirty(tmp_path, monkeypatch):
    import subprocess

    from flair_lib.base.provenance import git_commit

    def git(*a):
        subprocess.run(["git", *a], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "results" / "quick").mkdir(parents=True)
    (tmp_path / "results" / "quick" / "x.json").write_text("{}")
    (tmp_path / "code.py").write_text("x = 1\n")
    git("add", "-A")
    git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "c")
    monkeypatch.setenv("FLAIR_ROOT", str(tmp_path))
    assert git_commit()["dirty"] is False
    (tmp_path / "results" / "quick" / "x.json").write_text('{"a": 1}')  # a notebook rewrote its results
    assert git_commit()["dirty"] is False
    (tmp_path / "code.py").write_text("x = 2\n")
    assert git_commit()["dirty"] is True
