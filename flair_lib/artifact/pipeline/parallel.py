"""Independent trainings side by side on the machine's cores.

A task is a call whose product is a cache artefact (an AIRL baseline, a lifelong run): workers
build and write it, the parent then loads it from the cache as if it had built it itself. Nothing
random depends on which worker runs what or in which order (every stream is named by the task's
own seed and inputs), so any number of workers gives the same artefacts. A task may wait for others
(``after``: its budget is counted from their product), and starts once they are done; the rest go in the
order given. ``FLAIR_TASK_WORKERS``
sets the number of processes (default: one per core; 1 runs the tasks here, in order). With
``FLAIR_RAY`` (``local``, ``auto`` or an address) or Ray's ``RAY_ADDRESS`` set, the tasks run on
Ray instead (``ray_runner``).
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from flair_lib.artifact.pipeline.order import After, ready, waits
from flair_lib.base import progress
from flair_lib.base.cputime import add_task_cpu, timed
from flair_lib.base.progress import tqdm
from flair_lib.base.seeding import positive_int_from_env

VARIABLE = "FLAIR_TASK_WORKERS"
RAY_VARIABLE = "FLAIR_RAY"


def ray_address() -> str | None:
    """Where tasks go when not to local processes: ``FLAIR_RAY``, else Ray's ``RAY_ADDRESS``, else None."""
    return os.environ.get(RAY_VARIABLE) or os.environ.get("RAY_ADDRESS") or None


def runner(side_by_side: bool) -> Callable[..., None]:
    """The runner a study's ``prepare`` uses: Ray when asked for, else processes side by side
    (``side_by_side``, a profile's choice) or this process."""
    if ray_address():
        return run_tasks
    return run_tasks if side_by_side else run_serially


def task_workers() -> int:
    """Processes for independent tasks: ``FLAIR_TASK_WORKERS``, else the machine's cores."""
    return positive_int_from_env(VARIABLE, os.cpu_count() or 1)


# what every task worker imports first, imported once by the forkserver: a pool after a process's
# first then starts in under a second, where each spawned worker imported torch and MuJoCo again
# (about 6 s; book/reproducing.md)
PRELOAD = ["torch", "mujoco", "gymnasium", "Box2D"]


def _context():
    """forkserver (with ``PRELOAD``) where the platform has it, else spawn; never fork, whose child
    would inherit torch's threads."""
    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def _init_worker(env: dict[str, str] | None = None) -> None:
    import signal

    if env is not None:  # a forkserver's child has the server's environment, not its parent's now
        os.environ.clear()
        os.environ.update(env)
    from flair_lib.sim import rollout

    rollout.DEFAULT_WORKERS = 1  # one core per task: a task's rollouts stay in its own process
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's; it shuts the pool down


def run_serially(fn: Callable[..., None], tasks: dict[str, dict], desc: str = "tasks",
                 after: After | None = None) -> None:
    """``run_tasks`` in this process: in the order given, each after the tasks it waits for."""
    deps, done = waits(tasks, after), set()
    with tqdm(total=len(tasks), desc=desc, unit="task", disable=len(tasks) < 2) as bar:
        while todo := ready(deps, done, done):
            name = todo[0]
            try:
                fn(**tasks[name])
            except Exception as e:
                e.add_note(f"in task {name}")
                raise
            done.add(name)
            bar.update()
            progress.note(f"  {desc}: {name} finished ({len(done)} of {len(tasks)})")


def run_tasks(fn: Callable[..., None], tasks: dict[str, dict], desc: str = "tasks",
              after: After | None = None) -> None:
    """Call ``fn(**kwargs)`` for every ``name -> kwargs`` of ``tasks`` (``fn`` importable, its
    arguments picklable), on ``task_workers()`` processes (or Ray's, ``ray_address``), each once the tasks
    ``after`` names for it are done; the first task that fails stops the rest, and its error (of its own
    type) carries a note naming it."""
    if not tasks:
        return
    if (address := ray_address()) is not None:
        from flair_lib.artifact.pipeline import ray_runner

        ray_runner.run_tasks(fn, tasks, desc, address, task_workers(), after=after)
        return
    workers = min(task_workers(), len(tasks))
    if workers <= 1:
        run_serially(fn, tasks, desc, after)
        return
    deps = waits(tasks, after)  # before the pool starts: a bad order is refused with nothing run
    ctx = _context()
    children = ctx.get_start_method() != "forkserver"  # spawned workers are counted when the pool ends
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(dict(os.environ),)) as pool:
        futures, done = {}, set()
        try:
            with tqdm(total=len(tasks), unit="task", desc=f"{desc} ({workers} processes)") as bar:
                while len(done) < len(tasks):
                    # the pool queues what is ready in order; a waiting task is submitted when its last
                    # prerequisite is done
                    started = set(futures.values())
                    futures.update({pool.submit(timed, fn, tasks[n]): n for n in ready(deps, done, started)})
                    running = [f for f, n in futures.items() if n not in done]
                    finished, _ = wait(running, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        try:
                            used = fut.result()
                            if not children:
                                add_task_cpu(used)
                        except Exception as e:
                            e.add_note(f"in task {futures[fut]}")
                            raise
                        done.add(futures[fut])
                        bar.update()
                        progress.note(f"  {desc}: {futures[fut]} finished ({len(done)} of {len(tasks)})")
        except BaseException:
            for f in futures:
                f.cancel()
            raise
