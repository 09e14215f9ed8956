"""What every run records about itself: git commit, package versions, machine."""

from __future__ import annotations

import platform
import subprocess
import sys
from importlib import metadata

import torch

from flair_lib.base import numerics
from flair_lib.base.paths import repo_root

_PACKAGES = (
    "numpy", "scipy", "pandas", "torch", "gymnasium", "mujoco", "box2d", "numba", "matplotlib",
    "pingouin", "scikit-posthocs", "statsmodels", "cma", "pymoo", "bayesian-optimization",
    "papermill", "jupyter-book",
)


def git_commit() -> dict:
    """``{"commit": sha or None, "dirty": bool}`` of the repository the code runs from."""
    def run(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=repo_root(), capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        sha = run("rev-parse", "HEAD")
        # results/ is written by the runs themselves (results/quick/ is committed): not a code change
        dirty = bool(run("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)results"))
        return {"commit": sha, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


_USED: list[tuple[str, str]] = []  # (kind, key) of every artefact this process loaded or made


def note_use(kind: str, key: str) -> None:
    """Record that this process used the artefact ``kind``/``key`` (results files list them)."""
    if (kind, key) not in _USED:
        _USED.append((kind, key))


def used_since(mark: int = 0) -> list[tuple[str, str]]:
    """The artefacts used after the first ``mark`` (``len`` of this list at an earlier time)."""
    return list(_USED[mark:])


def environment() -> dict:
    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "packages": package_versions(),
        "git": git_commit(),
        "torch_threads": torch.get_num_threads(),  # pinned by ``import flair_lib`` (seeding.torch_threads)
        "numerics": numerics.numerics_record(),  # mode, processor, kernels in use, numeric libraries' versions
    }
