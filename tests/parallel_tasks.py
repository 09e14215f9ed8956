"""A task for tests/test_comparison.py's process pool, in a module that imports nothing heavy (a
spawned worker imports the module of the function it runs)."""

from pathlib import Path


def square(x: int, out: str) -> None:
    if x < 0:
        raise ValueError(f"x: expected >= 0, got {x}")
    Path(out).write_text(str(x * x))
