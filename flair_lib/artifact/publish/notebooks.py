"""Run the book's notebooks with papermill, and check that their committed sources are clean.

The book's table of contents (``book/_toc.yml``) is the one list of notebooks: every
``notebooks/<name>`` entry is run, in that order, with ``profile`` as its papermill parameter.
Executed copies go to ``build/<profile>/notebooks/``, and beside their results in
``results/<profile>/`` (``committed``); the sources stay untouched.
"""

from __future__ import annotations

import fnmatch
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml

from flair_lib.artifact.pipeline.names import check_names
from flair_lib.artifact.profiles import get_profile
from flair_lib.artifact.publish import committed
from flair_lib.base import progress
from flair_lib.base.paths import environ, repo_root


def toc_notebooks(root: Path | None = None) -> list[str]:
    """Names of the notebooks listed in ``book/_toc.yml``, in book order."""
    root = root or repo_root()
    toc = yaml.safe_load((root / "book" / "_toc.yml").read_text())
    names: list[str] = []

    def walk(node):
        if isinstance(node, dict):
            f = node.get("file")
            if isinstance(f, str) and f.startswith("notebooks/"):
                names.append(f.removeprefix("notebooks/").removesuffix(".ipynb"))
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(toc)
    return names


def executed_dir(profile: str, root: Path | None = None) -> Path:
    return (root or repo_root()) / "build" / profile / "notebooks"


def check_sources(root: Path | None = None) -> list[str]:
    """Problems with the committed notebooks: outputs left in, no ``parameters`` cell, no ``profile``
    parameter, or a notebook missing from (or absent but listed in) the book's table of contents."""
    root = root or repo_root()
    problems = []
    listed = set(toc_notebooks(root))
    present = {p.stem for p in (root / "notebooks").glob("*.ipynb")}
    for name in sorted(present - listed):
        problems.append(f"notebooks/{name}.ipynb: not listed in book/_toc.yml")
    for name in sorted(listed - present):
        problems.append(f"book/_toc.yml: lists notebooks/{name} but the file does not exist")
    for name in sorted(present):
        path = root / "notebooks" / f"{name}.ipynb"
        cells = json.loads(path.read_text())["cells"]
        params = [c for c in cells if "parameters" in c.get("metadata", {}).get("tags", [])]
        if not params:
            problems.append(f"{path.relative_to(root)}: no cell tagged 'parameters'")
        elif "profile" not in "".join(params[0]["source"]):
            problems.append(f"{path.relative_to(root)}: the parameters cell does not set 'profile'")
        for i, c in enumerate(cells):
            if c.get("cell_type") == "code" and (c.get("outputs") or c.get("execution_count")):
                problems.append(f"{path.relative_to(root)}: cell {i} has outputs (commit sources clean)")
                break
    return problems


def _source_cell_index(executed: Path, index: int) -> int:
    """Index of the executed copy's cell ``index`` in the source notebook (papermill inserts an
    ``injected-parameters`` cell)."""
    cells = json.loads(executed.read_text())["cells"]
    injected = sum("injected-parameters" in c.get("metadata", {}).get("tags", []) for c in cells[:index])
    return index - injected


def run_notebooks(profile: str, only: list[str] | None = None, root: Path | None = None,
                  parameters: dict | None = None) -> list[dict]:
    """Execute every book notebook at ``profile`` (``parameters``: more papermill parameters, e.g. a
    subset of domains). On a failure, print the notebook and the cell and exit non-zero; the partly
    executed copy is kept for inspection."""
    get_profile(profile)  # fail early on a bad name
    root = root or repo_root()
    if only is not None:
        check_names(only, toc_notebooks(root))
    names = [n for n in toc_notebooks(root) if only is None or n in only]
    out_dir = executed_dir(profile, root)
    out_dir.mkdir(parents=True, exist_ok=True)
    with environ(FLAIR_EXECUTION="papermill"):  # the kernels inherit it: results say how they were made
        return _run_each(names, profile, root, out_dir, parameters)


def reuse_committed(profile: str, names: list[str], root: Path | None = None) -> list[str]:
    """Place the kept executed copy of every notebook of ``names`` that can stand for a run
    (``committed.reusable``) into ``build/<profile>/notebooks/``; return the others, to be run."""
    out_dir = executed_dir(profile, root)
    out_dir.mkdir(parents=True, exist_ok=True)
    todo = []
    for name in names:
        doc, why = committed.reusable(name, profile)
        if doc is None:
            print(f"run: {name}: {why}")
            todo.append(name)
        else:
            committed.place(name, profile, doc, out_dir)
            print(f"reuse: {name}: results/{profile}/{name}.ipynb (run {doc.get('started')})")
    return todo


def ipc_kernel_manager():
    """The kernel manager papermill starts kernels with: over Unix sockets (IPC), not TCP. The kernels
    are this machine's own, so no port is opened and ipykernel has no unencrypted-TCP warning to print."""
    import uuid

    from jupyter_client.manager import AsyncKernelManager
    from traitlets import Unicode, default

    class IPCKernelManager(AsyncKernelManager):
        transport = Unicode("ipc")

        @default("connection_file")
        def _own_connection_file(self) -> str:
            # each kernel its own file, so its sockets (named after it: "<file>-ipc-<n>") are its own: with
            # the library's default ("kernel-ipc" in the working folder) two lanes' kernels shared sockets
            return str(Path(tempfile.gettempdir()) / f"flair-kernel-{uuid.uuid4().hex}.json")

    return IPCKernelManager


def _run_each(names: list[str], profile: str, root: Path, out_dir: Path, parameters: dict | None) -> list[dict]:
    import papermill as pm
    from tqdm.auto import tqdm

    report = []
    for name in (bar := tqdm(names, desc=f"notebooks ({profile})", unit="nb", file=sys.stdout)):
        bar.set_postfix_str(name)
        src, dst = root / "notebooks" / f"{name}.ipynb", out_dir / f"{name}.ipynb"
        t0 = time.perf_counter()
        try:
            # the kernel and its task workers publish their bars (flair_lib.base.progress); shown here
            with (tempfile.TemporaryDirectory(prefix="flair-progress-") as where,
                  environ(**{progress.VARIABLE: where}), progress.Watcher(Path(where))):
                pm.execute_notebook(
                    str(src), str(dst), parameters={**(parameters or {}), "profile": profile},
                    cwd=str(root / "notebooks"), kernel_name="python3", progress_bar=False, report_mode=False,
                    kernel_manager_class=ipc_kernel_manager(),
                )
        except pm.PapermillExecutionError as e:
            cell = _source_cell_index(dst, e.cell_index)
            first_line = (e.source or "").strip().splitlines()[:1]
            print(
                f"\nerror: notebook notebooks/{name}.ipynb failed in cell {cell} (counting from 0; "
                f"execution count {e.exec_count}): {e.ename}: {e.evalue}\n"
                f"       the cell begins: {first_line[0] if first_line else ''}\n"
                f"       the executed copy with the traceback is {dst.relative_to(root)}",
                file=sys.stderr,
            )
            raise SystemExit(1) from None
        committed.keep(name, profile, dst)
        report.append({"notebook": name, "seconds": round(time.perf_counter() - t0, 1)})
        tqdm.write(f"  {name}: {report[-1]['seconds']} s", file=sys.stdout)
    return report


REPRODUCE_MARK = ".flair-reproduce"  # a cache folder verify(empty_cache=...) may empty: it made it


def _empty_cache(folder: Path) -> None:
    """Empty ``folder`` for a run from nothing; refuse the configured cache and folders not made here."""
    import shutil

    from flair_lib.base.paths import cache_dir

    folder = folder.resolve()
    if folder == cache_dir().resolve():
        raise SystemExit(f"error: --empty-cache {folder}: that is the cache in use (FLAIR_CACHE); name another folder")
    if folder.exists() and any(folder.iterdir()) and not (folder / REPRODUCE_MARK).exists():
        raise SystemExit(f"error: --empty-cache {folder}: not empty and not made by `flair results verify`; "
                         "name an empty or new folder")
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    (folder / REPRODUCE_MARK).write_text("made by flair results verify --empty-cache; emptied by the next one\n")


def verify(notebooks: list[str], profile: str, root: Path | None = None, empty_cache: Path | None = None,
           jobs: int = 1) -> dict[str, list[dict]]:
    """Run ``notebooks`` at ``profile`` into a scratch results folder and compare their values, one by
    one and leaving wall-clock values out (``catalogue.studies.timing_patterns``), with the committed
    ``results/<profile>/<notebook>.json``. ``empty_cache``: a folder to use as the cache, emptied first
    (every artefact is trained again; the profile's data sets are made first). Returns the differences
    per notebook."""
    from flair_lib.artifact.catalogue import lanes
    from flair_lib.artifact.catalogue.studies import timing_patterns
    from flair_lib.artifact.results import diff_values, load_results
    from flair_lib.base.paths import results_dir

    committed_docs = {n: load_results(n, profile) for n in notebooks}
    if missing := [n for n, d in committed_docs.items() if d is None]:
        raise SystemExit(f"error: {results_dir(profile)}: no committed results to verify for {missing}")
    with tempfile.TemporaryDirectory(prefix="flair-verify-") as tmp:
        cache = str(Path(empty_cache).resolve()) if empty_cache is not None else os.environ.get("FLAIR_CACHE")
        with environ(FLAIR_RESULTS=tmp, FLAIR_CACHE=cache):  # the notebooks' kernels inherit them
            if empty_cache is not None:
                _empty_cache(Path(empty_cache))
                from flair_lib.artifact.pipeline.registry import make_data

                make_data(profile)
            if jobs > 1:
                if code := lanes.run_notebook_lanes(profile, notebooks, jobs):
                    raise SystemExit(code)
            else:
                run_notebooks(profile, only=notebooks, root=root)
        out = {}
        for n in notebooks:
            fresh = load_results(n, profile, root=Path(tmp) / profile)
            timing = timing_patterns(n)
            out[n] = [d for d in diff_values(committed_docs[n]["values"], fresh["values"])
                      if not any(fnmatch.fnmatchcase(d["key"], p) for p in timing)]
    return out
