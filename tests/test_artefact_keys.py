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

from flair_lib.artifact import demo_sets
from flair_lib.artifact.profiles import get_profile
from flair_lib.base import cache
from flair_lib.base.paths import repo_root
from flair_lib.data import DemoSet, save_demoset

_KEYS = ("import json, sys; from flair_lib.artifact.catalogue.inventory import artefacts; "
         "from flair_lib.artifact.profiles import get_profile; print(json.dumps(artefacts(get_profile(sys.argv[1]))))")


def _keys(package_parent: Path, profile: str, cache_dir: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(package_parent), "FLAIR_ROOT": str(repo_root()),
           "FLAIR_CACHE": str(cache_dir)}
    out = subprocess.run([sys.executable, "-c", _KEYS, profile], env=env, capture_output=True, text=True, check=True,
                         cwd=package_parent)
    return {(r["kind"], r["name"]): r["key"] for r in json.loads(out.stdout)}


def _edit_docstrings(pkg: Path) -> None:
    """Reword a docstring and a comment in every module that trains or records an artefact."""
    for name in ("rl/experts.py", "rl/trpo.py", "rl/policies.py", "demos/diayn.py", "irl/airl.py", "irl/train.py",
                 "irl/msrd.py", "flair/lifelong.py", "tabletennis/strike_policies.py", "tabletennis/user_study.py",
                 "tabletennis/robot_airl.py", "tabletennis/environment.py", "base/cache.py", "sim/rollout.py"):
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
    assert (copy / "flair_lib" / "rl" / "experts.py").read_text().count("Reworded by a test") == 1
    assert len([k for k in before.values() if k]) >= 20
    assert after == before


def test_a_version_bump_config_or_asset_change_does_change_the_key(monkeypatch):
    from flair_lib.rl import experts
    from flair_lib.rl.experts import ExpertConfig
    from flair_lib.tabletennis import environment

    cfg = ExpertConfig(iterations=3)
    key = experts.expert_key("inverted_pendulum", cfg, 0)
    assert experts.expert_key("inverted_pendulum", ExpertConfig(iterations=4), 0) != key
    assert experts.expert_key("inverted_pendulum", cfg, 1) != key
    monkeypatch.setattr(experts, "EXPERT_VERSION", experts.EXPERT_VERSION + 1)
    assert experts.expert_key("inverted_pendulum", cfg, 0) != key
    monkeypatch.undo()
    assert experts.expert_key("inverted_pendulum", cfg, 0) == key
    from flair_lib.tabletennis.strike_policies import WarmStart, strike_key
    from flair_lib.tabletennis.strikes import STRIKES

    strike = strike_key(STRIKES["push"], WarmStart(), 0)
    monkeypatch.setattr(environment, "scene_sha256", lambda: "0" * 64)  # another MJCF scene
    assert strike_key(STRIKES["push"], WarmStart(), 0) != strike


def test_a_variant_field_at_its_default_leaves_the_key_as_it_was():
    from dataclasses import dataclass

    from flair_lib.base.cache import artefact_key, variant

    @dataclass(frozen=True)
    class Before:
        x: int = 1

    @dataclass(frozen=True)
    class After:
        x: int = 1
        form: str = variant("ours")

    assert artefact_key("k", 1, After()) == artefact_key("k", 1, Before())
    assert artefact_key("k", 1, {"c": After(x=2)}) == artefact_key("k", 1, {"c": Before(x=2)})
    assert artefact_key("k", 1, After(form="authors")) != artefact_key("k", 1, Before())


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
    path = demo_sets.set_path("inverted_pendulum", "test_set", get_profile("smoke"))
    assert path.is_relative_to(tmp_path)
    save_demoset(_tiny_set("an-old-producer"), path)
    before = sorted((f.name, f.read_bytes()) for f in path.iterdir())
    with pytest.raises(demo_sets.StaleDataset, match=r"provenance\.key.*make data PROFILE=smoke"):
        demo_sets.load("inverted_pendulum", "test_set", get_profile("smoke"), make=False)
    assert demo_sets.is_stale("inverted_pendulum", "test_set", get_profile("smoke"))
    assert sorted((f.name, f.read_bytes()) for f in path.iterdir()) == before  # refused, not replaced
    smoke = get_profile("smoke")
    save_demoset(_tiny_set(demo_sets.set_key("inverted_pendulum", "test_set", smoke)), path, overwrite=True)
    assert demo_sets.load("inverted_pendulum", "test_set", get_profile("smoke"), make=False).n_demonstrations == 2
    assert not demo_sets.is_stale("inverted_pendulum", "test_set", get_profile("smoke"))


def test_committed_sets_are_current():
    for domain in demo_sets.CONTROL_DOMAINS:
        path = demo_sets.set_path(domain, "diayn", get_profile(demo_sets.COMMITTED_PROFILE))
        assert not demo_sets.is_stale(domain, "diayn", get_profile(demo_sets.COMMITTED_PROFILE)), (
            f"{path}: made by another producer than the code's; `make data PROFILE=quick` and commit it")


def test_cache_keys_lists_every_kind():
    from flair_lib.artifact.catalogue.inventory import artefacts
    from flair_lib.artifact.cli import main
    from flair_lib.artifact.profiles import get_profile

    kinds = {r["kind"] for r in artefacts(get_profile("smoke"))}
    assert {"expert", "skills", "set-diayn", "set-test_set", "set-scalability", "lifelong", "strike", "scratch",
            "tt_airl", "airl", "baseline"} <= kinds
    assert main(["cache", "keys", "--profile", "smoke"]) == 0


def test_a_loader_never_trains_a_missing_set_is_an_error_naming_make_data(tmp_path, monkeypatch):
    from flair_lib.data import DataFormatError

    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(demo_sets, "train_or_load_skills", lambda *a, **k: pytest.fail("the loader trained skills"))
    with pytest.raises(DataFormatError, match=r"missing; run `make data PROFILE=smoke`"):
        demo_sets.load("inverted_pendulum", "scalability", get_profile("smoke"))
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").rglob("*.npz"))


def test_every_kind_is_declared_once_where_it_is_made():
    from flair_lib.artifact.catalogue.inventory import current_version, declared_kinds
    from flair_lib.base.cache import declare_kind
    from flair_lib.rl import experts

    kinds = declared_kinds()
    assert {"expert", "skills", "selection", "airl", "lifelong", "baseline", "infogail", "strike", "strike_mix",
            "scratch", "tt_airl", "figure9_cases", "table6_known_weights", "table6_fall", "table2_search",
            "set-diayn", "set-test_set", "set-scalability"} == set(kinds)
    assert current_version("expert") == experts.EXPERT_VERSION
    assert declare_kind("expert", experts.EXPERT_VERSION) == experts.EXPERT_VERSION  # the same declaration again
    with pytest.raises(ValueError, match="'expert': declared at version"):
        declare_kind("expert", experts.EXPERT_VERSION + 1)
    with pytest.raises(KeyError, match="unknown artefact kind 'nothing'"):
        current_version("nothing")


def test_cache_keys_says_how_far_a_lifelong_run_has_come(tmp_path, monkeypatch):
    from flair_lib.artifact import experiments
    from flair_lib.artifact.catalogue import inventory

    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path))
    assert inventory._lifelong_row("run", "k")["state"] == "missing"
    state = {"learner": {"records": [{}, {}]}, "meta": {"order": [3, 1, 2]}}
    cache.save_checkpoint(experiments.checkpoint_path("k"), state)
    assert inventory._lifelong_row("run", "k")["state"] == "checkpointed: 2 of 3 arrivals"
