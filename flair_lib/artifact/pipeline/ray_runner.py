"""The experiments' independent trainings as Ray tasks: ``parallel.run_tasks`` when ``FLAIR_RAY`` (``local``,
``auto`` or a cluster address) or Ray's own ``RAY_ADDRESS`` is set.

A task is a call whose product is cache artefacts, exactly as on the local runner; Ray only decides where
it runs. What travels:

- *to the workers*, once per sweep (one object in Ray's store): the cache files of every artefact the
  driver has used so far (the experts, skills and runs the tasks start from) and the profile's cached data
  sets, unpacked on a worker only where its own cache lacks them; and the settings in ``ENV``;
- *back to the driver*: the cache files of every artefact a task used or made, written into the driver's
  cache where missing (an entry's ``meta.json`` last, so that it counts as present only when whole), and
  the task's printed output, kept in ``build/tasks/<sweep>/<task>.log``, and the CPU seconds it took
  (counted in the driver's results, ``cputime.cpu_seconds``).

A worker that sees the driver's own cache folder (one machine, or a shared file system: the same token
file in it) skips both. Every node needs a checkout of the same commit set up with ``make setup``
(the code is imported there, never sent). A worker killed mid-task (a lost node, the out-of-memory
killer) is retried ``RETRIES`` times and resumes from its last checkpoint in its cache; a task that
raises fails the sweep at once, with its own error and a note naming it, and what finished before stays.
"""

from __future__ import annotations

import io
import os
import re
import secrets
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

from flair_lib.artifact.pipeline.order import After, ready, waits
from flair_lib.base import numerics, progress
from flair_lib.base.cputime import add_task_cpu, timed
from flair_lib.base.paths import cache_dir, repo_root
from flair_lib.base.progress import tqdm
from flair_lib.base.provenance import used_since

RETRIES = 3  # re-runs of a task whose worker died (not of one that raised)
ENV = ("FLAIR_TORCH_THREADS", "FLAIR_PROFILE")  # as the driver has them
TOKEN = ".flair-cache-token"  # in a cache folder: which driver's it is


def _init(address: str, workers: int) -> None:
    import ray

    if ray.is_initialized():
        return
    kw = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address == "local":
        ray.init(num_cpus=workers, **kw)
    else:
        ray.init(address=address, **kw)


def _token() -> str | None:
    p = cache_dir() / TOKEN
    return p.read_text().strip() if p.exists() else None


def _driver_token() -> str:
    tok = _token()
    if tok is None:
        cache_dir().mkdir(parents=True, exist_ok=True)
        tok = secrets.token_hex(16)
        (cache_dir() / TOKEN).write_text(tok + "\n")
    return tok


def _files_of(kind: str, key: str) -> list[Path]:
    """The cache files of one artefact (an entry's folder, a lifelong checkpoint and its sidecar)."""
    root = cache_dir()
    if kind == "lifelong":
        return [p for p in (root / "lifelong" / f"{key}.pt", root / "lifelong" / f"{key}.pt.sha256") if p.exists()]
    folder = root / kind / key
    if not (folder / "meta.json").is_file():
        return []
    return sorted(p for p in folder.iterdir() if p.is_file())


def pack(paths: list[Path]) -> dict[str, bytes]:
    """Files under the cache folder as ``{relative path: bytes}``."""
    root = cache_dir()
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in paths}


def unpack(files: dict[str, bytes]) -> list[str]:
    """Write the files the cache lacks (each by temporary file and rename; ``meta.json`` files last);
    return those written. A path that would leave the cache folder is refused."""
    root, written = cache_dir().resolve(), []
    for rel in sorted(files, key=lambda r: (r.endswith("meta.json"), r)):
        dst = (root / rel).resolve()
        if root not in dst.parents:
            raise ValueError(f"artefact file {rel!r}: expected a path inside the cache folder {root}")
        if dst.exists():
            continue
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_name(f".{dst.name}.{secrets.token_hex(4)}.tmp")
        tmp.write_bytes(files[rel])
        os.replace(tmp, dst)
        written.append(rel)
    return written


def _bundle() -> dict[str, bytes]:
    """What the driver's tasks may start from: every artefact it used so far and its cached data sets."""
    paths = [p for kind, key in used_since() for p in _files_of(kind, key)]
    data = cache_dir() / "data"
    if data.exists():
        paths += sorted(p for p in data.rglob("*") if p.is_file() and not p.name.endswith(".tmp"))
    return pack(sorted(set(paths)))


def _task(fn: Callable[..., None], kwargs: dict, env: dict, token: str, bundle: list) -> dict:
    """One task on a worker: its inputs unpacked where this worker's cache lacks them, ``fn`` run, the
    artefacts it used or made packed for the driver."""
    import ray

    os.environ.update(env)
    from flair_lib.base.seeding import pin_threads
    from flair_lib.sim import rollout

    numerics.check()  # the kernels came with the worker's start (its runtime_env): refuse others

    pin_threads()  # the driver's thread count, not the node's: part of what a seed means
    rollout.DEFAULT_WORKERS = 1  # one core per task, as on the local runner
    shared = _token() == token
    if not shared:
        unpack(ray.get(bundle[0]))
    mark = len(used_since())
    log = io.StringIO()
    with redirect_stdout(log), redirect_stderr(log):
        cpu = timed(fn, kwargs)
    made = {} if shared else pack([p for kind, key in used_since(mark) for p in _files_of(kind, key)])
    return {"files": made, "log": log.getvalue(), "cpu_s": cpu}


def run_tasks(fn: Callable[..., None], tasks: dict[str, dict], desc: str, address: str, workers: int,
              worker_env: dict | None = None, after: After | None = None) -> None:
    """``parallel.run_tasks`` on Ray (``address``: ``local`` starts a cluster of ``workers`` CPUs on this
    machine), each task submitted once those ``after`` names for it are done. ``worker_env``: more environment
    variables for the workers (tests: another cache)."""
    import ray

    deps = waits(tasks, after)
    _init(address, workers)
    env = {k: os.environ[k] for k in ENV if k in os.environ}
    token, bundle = _driver_token(), [ray.put(_bundle())]
    remote = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=False)(_task)
    # the numeric pin in the workers' environment from their start, before they load numpy (base.numerics)
    remote = remote.options(runtime_env={"env_vars": {**numerics.pinned_env(), **(worker_env or {})}})
    refs, done, pending = {}, set(), []
    logs = repo_root() / "build" / "tasks" / _safe(desc)
    with tqdm(total=len(tasks), desc=f"{desc} (Ray, {address})", unit="task") as bar:
        while len(done) < len(tasks):
            new = {remote.remote(fn, tasks[n], env, token, bundle): n
                   for n in ready(deps, done, set(refs.values()))}
            refs.update(new)
            pending += list(new)
            finished, pending = ray.wait(pending, num_returns=1)
            name = refs[finished[0]]
            try:
                out = ray.get(finished[0])
            except ray.exceptions.RayTaskError as e:
                _cancel(pending)
                err = e.as_instanceof_cause()
                err.add_note(f"in task {name}")
                raise err from None
            except ray.exceptions.RayError as e:  # the worker died RETRIES + 1 times
                _cancel(pending)
                raise RuntimeError(f"task {name}: its worker died {RETRIES + 1} times: {type(e).__name__}: {e}") \
                    from None
            unpack(out["files"])
            add_task_cpu(out["cpu_s"])
            logs.mkdir(parents=True, exist_ok=True)
            (logs / f"{_safe(name)}.log").write_text(out["log"])
            done.add(name)
            bar.update()
            progress.note(f"  {desc}: {name} finished ({len(done)} of {len(tasks)}, on Ray)")


def _safe(name: str) -> str:
    return re.sub(r"[^\w.-]+", "_", name)


def _cancel(refs: list) -> None:
    import ray

    for r in refs:
        ray.cancel(r, force=True)
