"""Artefact keys: declared versions, not source text; datasets checked against their producer."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flair_lib import cache, diayn_data
from flair_lib.data import DemoSet, save_demoset
from flair_lib.paths import repo_root

_KEYS = "import json, sys; from flair_lib.inventory import artefacts; print(json.dumps(artefacts(sys.argv[1])))"


def _keys(package_parent: Path, profile: str, cache_dir: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(package_parent), "FLAIR_ROOT": str(repo_root()),
           "FLAIR_CACHE": str(cache_dir)}
    out = subprocess.run([sys.executable, "-c", _KEYS, profile], env=env, capture_output=True, text=True, check=True,
                         cwd=package_parent)
    return {(r["kind"], r["name"]): r["key"] for r in json.loads(out.stdout)}


def _edit_docstrings(pkg: Path) -> None:
    """Reword a docstring and a comment in every module that trains or records an artefact."""
    for name in ("experts.py", "trpo.py", "demos.py", "policies.py", "irl/airl.py", "irl/msrd.py", "flair.py",
                 "strike_policies.py", "user_study.py", "table_tennis_airl.py", "cache.py", "envs/table_tennis.py"):
        f = pkg / name
        src = f.read_text()
        i = src.index('"""') + 3
        f.write_text(src[:i] + "Reworded by a test. " + src[i:] + "\n# a comment added by a test\n")


def test_a_docstring_or_comment_edit_changes_no_key(tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(repo_root() / "flair_lib", copy / "flair_lib", ignore=shutil.ignore_patterns("__pycache__"))
    before = _keys(copy, "smoke", tmp_path / "cache")
    _edit_docstrings(copy / "flair_lib")
    after = _keys(copy, "smoke", tmp_path / "cache")
    assert (copy / "flair_lib" / "experts.py").read_text().count("Reworded by a test") == 1
    assert len([k for k in before.values() if k]) >= 20
    assert after == before


def test_a_version_bump_config_or_asset_change_does_change_the_key(monkeypatch):
    from flair_lib import experts
    from flair_lib.envs import table_tennis
    from flair_lib.experts import ExpertConfig

    cfg = ExpertConfig(iterations=3)
    key = experts.expert_key("inverted_pendulum", cfg, 0)
    assert experts.expert_key("inverted_pendulum", ExpertConfig(iterations=4), 0) != key
    assert experts.expert_key("inverted_pendulum", cfg, 1) != key
    monkeypatch.setattr(experts, "EXPERT_VERSION", experts.EXPERT_VERSION + 1)
    assert experts.expert_key("inverted_pendulum", cfg, 0) != key
    monkeypatch.undo()
    assert experts.expert_key("inverted_pendulum", cfg, 0) == key
    from flair_lib.strike_policies import WarmStart, strike_key
    from flair_lib.strikes import STRIKES

    strike = strike_key(STRIKES["push"], WarmStart(), 0)
    monkeypatch.setattr(table_tennis, "scene_sha256", lambda: "0" * 64)  # another MJCF scene
    assert strike_key(STRIKES["push"], WarmStart(), 0) != strike


def test_a_config_value_without_a_json_form_is_refused():
    with pytest.raises(TypeError, match="no JSON form"):
        cache.artefact_key("k", 1, {"f": object()})
    with pytest.raises(ValueError, match="version"):
        cache.artefact_key("k", 0, {})


def _tiny_set(key: str | None) -> DemoSet:
    r = np.random.default_rng(0)
    return DemoSet(name="inverted_pendulum_test_set", domain="inverted_pendulum",
                   observations=r.normal(size=(2, 1000, 4)).astype(np.float32),
                   actions=r.normal(size=(2, 1000, 1)).astype(np.float32), demo_index=np.arange(2),
                   provenance={"source": "tests", "key": key})


def test_a_set_from_another_producer_is_refused_and_make_data_names_the_fix(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))
    path = diayn_data.set_path("inverted_pendulum", "test_set", "smoke")
    assert path.is_relative_to(tmp_path)
    save_demoset(_tiny_set("an-old-producer"), path)
    before = sorted((f.name, f.read_bytes()) for f in path.iterdir())
    with pytest.raises(diayn_data.StaleDataset, match=r"provenance\.key.*make data PROFILE=smoke"):
        diayn_data.load("inverted_pendulum", "test_set", "smoke", make=False)
    assert diayn_data.is_stale("inverted_pendulum", "test_set", "smoke")
    assert sorted((f.name, f.read_bytes()) for f in path.iterdir()) == before  # refused, not replaced
    save_demoset(_tiny_set(diayn_data.set_key("inverted_pendulum", "test_set", "smoke")), path, overwrite=True)
    assert diayn_data.load("inverted_pendulum", "test_set", "smoke", make=False).n_demonstrations == 2
    assert not diayn_data.is_stale("inverted_pendulum", "test_set", "smoke")


def test_committed_sets_are_current():
    for domain in diayn_data.CONTROL_DOMAINS:
        path = diayn_data.set_path(domain, "diayn", diayn_data.COMMITTED_PROFILE)
        assert not diayn_data.is_stale(domain, "diayn", diayn_data.COMMITTED_PROFILE), (
            f"{path}: made by another producer than the code's; `make data PROFILE=quick` and commit it")


def test_cache_keys_lists_every_kind():
    from flair_lib.cli import main
    from flair_lib.inventory import artefacts

    kinds = {r["kind"] for r in artefacts("smoke")}
    assert {"expert", "skills", "set-diayn", "set-test_set", "set-scalability", "lifelong", "strike", "scratch",
            "tt_airl"} <= kinds
    assert main(["cache", "keys", "--profile", "smoke"]) == 0
