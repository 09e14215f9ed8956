"""The Makefile rebuilds the venv only when a lock changes: a pyproject.toml edit only installs the
project again, so that jobs running from the venv go on (``make -n -W FILE``: what make would run were
FILE changed, without running it)."""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

from flair_lib.base.paths import repo_root


def _plan(changed: str) -> str:
    root = repo_root()
    if shutil.which("make") is None or not (root / ".venv" / ".environment").exists():
        pytest.skip("needs make and a venv built by `make setup`")
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}  # under make test
    out = subprocess.run(["make", "-n", "-W", changed, "setup"], cwd=root, env=env, capture_output=True, text=True,
                         check=True)
    return out.stdout


def test_a_pyproject_edit_installs_the_project_again_and_keeps_the_venv():
    plan = _plan("pyproject.toml")
    assert "rm -rf .venv" not in plan and "pip sync" not in plan
    assert "pip install" in plan and "-e ." in plan


def test_a_lock_change_rebuilds_the_venv():
    plan = _plan("environment.lock")
    assert "rm -rf .venv" in plan and "pip sync" in plan and "-e ." in plan
