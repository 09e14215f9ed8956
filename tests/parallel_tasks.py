"""A task for tests/test_comparison.py's process pool, in a module that imports nothing heavy (a
spawned worker imports the module of the function it runs)."""

from pathlib import Path


def square(x: int, out: str) -> None:
    if x < 0:
        raise ValueError(f"x: expected >= 0, got {x}")
    Path(out).write_text(str(x * x))


def count_with_checkpoint(n: int, checkpoint: str, out: str, die_at: int, marker: str) -> None:
    """Count to ``n``, checkpointing each step to ``checkpoint``; on the first attempt (no ``marker``
    yet) the process dies at step ``die_at`` as a killed worker would. ``out``: where this attempt
    started from, and how far it got."""
    import json
    import os

    ck = Path(checkpoint)
    start = json.loads(ck.read_text())["i"] if ck.exists() else 0
    for i in range(start, n):
        if i == die_at and not Path(marker).exists():
            Path(marker).write_text("died once")
            os._exit(1)
        ck.write_text(json.dumps({"i": i + 1}))
    Path(out).write_text(json.dumps({"resumed_from": start, "reached": n}))


def tiny_expert(seed: int) -> None:
    """A three-iteration Inverted Pendulum expert, cached under its key."""
    from flair_lib.rl.experts import ExpertConfig, train_expert

    train_expert("inverted_pendulum", ExpertConfig(iterations=3, episodes_per_iteration=2), seed=seed, progress=False)


def environment(name: str, out: str) -> None:
    """Write the worker's value of the environment variable ``name`` (or ``-``) to ``out``."""
    import os

    Path(out).write_text(os.environ.get(name, "-"))


def burn(seconds: float) -> None:
    """Use ``seconds`` of CPU time in this process."""
    import time

    t0 = time.process_time()
    while time.process_time() - t0 < seconds:
        pass


def needs(before: str, out: str, delay: float = 0.0) -> None:
    """Write ``out`` after ``delay`` seconds; fail when the file ``before`` (another task's product) is not
    there yet."""
    import time

    if not Path(before).exists():
        raise FileNotFoundError(f"{before}: expected the product of the task this one waits for")
    time.sleep(delay)
    Path(out).write_text("done")
