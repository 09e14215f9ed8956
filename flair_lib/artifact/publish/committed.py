"""Executed notebooks kept beside their results, so that a book can be built without re-running them.

Every successful papermill run copies its executed notebook to ``results/<profile>/<name>.ipynb``
beside the ``<name>.json`` it wrote, with that file's sha256 in the notebook's metadata. Where
``results/<profile>/`` is committed (quick, paper), a fresh clone can build the whole book from these
copies in minutes instead of regenerating hours of training: ``flair notebooks run --reuse`` takes a
kept copy when its results file is still the one it was executed with and is not stale
(``inventory.stale_reasons``) and its code cells are still the source's, and runs the notebook
otherwise. The copy placed in ``build/<profile>/notebooks/`` is the *current* source with the kept code
cells' outputs, so an edited explanation shows without re-running anything; it says where it came from
(``origin``), and the book's front page lists it.
"""

from __future__ import annotations

import json
import os
import tempfile
from datetime import UTC, datetime
from pathlib import Path

from flair_lib.artifact.catalogue.inventory import stale_reasons
from flair_lib.artifact.results import load_results
from flair_lib.base.files import sha256_file
from flair_lib.base.paths import repo_root, results_dir

KEY = "flair"  # the notebook metadata entry this module writes


def _write_notebook(nb: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(nb, f, indent=1, ensure_ascii=False)
        f.write("\n")
    os.chmod(tmp, 0o644)  # mkstemp's 0600 would make a committed file unreadable to others
    os.replace(tmp, path)


def _origin(doc: dict, kind: str) -> dict:
    git = doc.get("environment", {}).get("git", {})
    return {"kind": kind, "results": f"results/{doc.get('profile')}/{doc.get('notebook')}.json",
            "started": doc.get("started"), "commit": git.get("commit"), "dirty": git.get("dirty"),
            "wall_time_s": doc.get("wall_time_s")}


def keep(name: str, profile: str, executed: Path) -> Path | None:
    """After a successful run: the executed copy into ``results/<profile>/``, tied to the results file
    it wrote; the copy in ``build/`` is marked as computed now. None when it wrote no results file."""
    res = results_dir(profile) / f"{name}.json"
    doc = load_results(name, profile)
    if doc is None:
        return None
    nb = json.loads(executed.read_text())
    nb.setdefault("metadata", {})[KEY] = {"results_sha256": sha256_file(res)}
    out = results_dir(profile) / f"{name}.ipynb"
    _write_notebook(nb, out)
    nb["metadata"][KEY]["origin"] = _origin(doc, "computed")
    _write_notebook(nb, executed)
    return out


def _injected(cell: dict) -> bool:
    return "injected-parameters" in (cell.get("metadata", {}).get("tags") or [])


def _code(cells: list[dict]) -> list[str]:
    return ["".join(c.get("source", "")) for c in cells if c.get("cell_type") == "code" and not _injected(c)]


def merged(source: dict, kept: dict) -> dict | None:
    """The source notebook with the kept copy's executed code cells (outputs included) in place of its
    own, papermill's injected parameters after the parameters cell; None when the code cells differ."""
    if _code(source["cells"]) != _code(kept["cells"]):
        return None
    ran = [c for c in kept["cells"] if c.get("cell_type") == "code" and not _injected(c)]
    injected = [c for c in kept["cells"] if _injected(c)]
    cells = []
    for cell in source["cells"]:
        if cell.get("cell_type") != "code":
            cells.append(cell)
            continue
        cells.append(ran.pop(0))
        if "parameters" in (cell.get("metadata", {}).get("tags") or []):
            cells += injected
    return {**kept, "cells": cells}


def _source(name: str) -> dict:
    return json.loads((repo_root() / "notebooks" / f"{name}.ipynb").read_text())


def reusable(name: str, profile: str) -> tuple[dict | None, str]:
    """``(results, "")`` when the kept copy of ``name`` can stand for a run, else ``(None, why not)``."""
    res, kept = results_dir(profile) / f"{name}.json", results_dir(profile) / f"{name}.ipynb"
    if not res.exists():
        return None, "no results file"
    if not kept.exists():
        return None, "no executed copy beside its results"
    try:
        doc = load_results(name, profile)
        nb = json.loads(kept.read_text())
    except (ValueError, OSError) as e:  # unreadable: run it again rather than build from it
        return None, f"unreadable ({type(e).__name__}: {e})"
    meta = nb.get("metadata", {}).get(KEY, {}) if isinstance(nb, dict) else {}
    if not isinstance(meta, dict) or meta.get("results_sha256") != sha256_file(res):
        return None, "its results file is not the one it was executed with"
    if merged(_source(name), nb) is None:
        return None, "its code cells changed since it ran"
    why = stale_reasons(doc)
    if why:
        return None, "stale: " + "; ".join(why)
    return doc, ""


def place(name: str, profile: str, doc: dict, build: Path) -> Path:
    """The kept copy of ``name``, under the current source's explanations, into the build folder
    ``build``, marked as committed."""
    nb = merged(_source(name), json.loads((results_dir(profile) / f"{name}.ipynb").read_text()))
    nb["metadata"][KEY]["origin"] = _origin(doc, "committed")
    out = build / f"{name}.ipynb"
    _write_notebook(nb, out)
    return out


def origins(names: list[str], build: Path) -> list[dict]:
    """Per notebook in ``build``, where its executed copy came from (``origin`` of ``keep``/``place``)."""
    rows = []
    for name in names:
        p = build / f"{name}.ipynb"
        meta = json.loads(p.read_text()).get("metadata", {}).get(KEY, {}) if p.exists() else {}
        rows.append({"notebook": name, **meta.get("origin", {"kind": "unknown"})})
    return rows


def origins_markdown(rows: list[dict]) -> str:
    """The front page's table: which results were computed for this build and which were committed."""
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = ["", "## Where these results come from", "",
             f"Built {now}. *computed* means executed for this build; *committed* means the executed notebook "
             "kept beside its results file in the repository, still current for today's code (not stale), "
             "built as it was; `make reproduce` recomputes every one of them from an empty cache.", "",
             "| notebook | results | made | at commit | run time |", "|---|---|---|---|---|"]
    for r in rows:
        commit = (r.get("commit") or "unknown")[:10] + (" (uncommitted changes)" if r.get("dirty") else "")
        wall = f"{r['wall_time_s'] / 60:.1f} min" if isinstance(r.get("wall_time_s"), (int, float)) else "?"
        lines.append(f"| {r['notebook']} | {r.get('results', '?')} | {r['kind']}, {r.get('started') or '?'} "
                     f"| {commit} | {wall} |")
    return "\n".join(lines) + "\n"
