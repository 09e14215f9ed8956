"""Where things live. Everything is relative to the repository root or set by environment variables.

``FLAIR_ROOT``    repository root (default: the folder above this package, if it holds pyproject.toml,
                  else the current directory)
``FLAIR_RESULTS`` results folder (default ``<root>/results``)
``FLAIR_CACHE``   cache of expensive steps (default ``<root>/.cache/flair``)
``FLAIR_SHARED``  the team's shared folder with the paper and reference data (default ``<root>/../shared``)
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def repo_root() -> Path:
    if "FLAIR_ROOT" in os.environ:
        return Path(os.environ["FLAIR_ROOT"]).resolve()
    here = Path(__file__).resolve().parents[2]  # flair_lib/base/paths.py -> the repository
    if (here / "pyproject.toml").exists():
        return here
    return Path.cwd().resolve()


def results_dir(profile: str | None = None) -> Path:
    base = Path(os.environ.get("FLAIR_RESULTS", repo_root() / "results"))
    return base / profile if profile else base


def cache_dir() -> Path:
    return Path(os.environ.get("FLAIR_CACHE", repo_root() / ".cache" / "flair"))


def data_dir() -> Path:
    return repo_root() / "data"


def shared_dir() -> Path:
    return Path(os.environ.get("FLAIR_SHARED", repo_root().parent / "shared"))


@contextmanager
def environ(**values: str | None) -> Iterator[None]:
    """Environment variables set (None: unset) for a block, then put back as they were; child
    processes started inside (kernels, lanes, task workers) inherit them."""
    saved = {k: os.environ.get(k) for k in values}
    try:
        _put(values)
        yield
    finally:
        _put(saved)


def _put(values: dict[str, str | None]) -> None:
    for k, v in values.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
