"""One way for a long loop to checkpoint and resume: the same metadata check and the same message everywhere.

A loop states what makes a checkpoint its own in ``meta`` (plain values: its total iterations, its order,
configuration, seed). ``Checkpoint(path, meta, what).load()`` returns the state saved by the same run, or
None when there is none (or it was corrupt: ``cache.load_checkpoint`` quarantines it); a checkpoint whose
``meta`` differ is another run's and raises ``CheckpointMismatch``, naming the file, the first field that
differs, what was expected and what was found. Resuming another run's state would silently mix two runs;
starting over would silently discard hours, so neither happens without the user's word. ``save(state)``
writes ``state`` with ``meta`` atomically (``cache.save_checkpoint``).

A checkpoint written before its loop recorded ``meta`` (no ``meta`` field) is taken as its own: such files
live inside the cache entry whose key already names the run, and runs under way when this check came in
resume; their next save records the ``meta``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flair_lib.base.cache import load_checkpoint, save_checkpoint

META = "meta"


class CheckpointMismatch(ValueError):
    """A checkpoint of another run than the one that asked for it."""


def _first_difference(want: Any, got: Any, where: str) -> tuple[str, Any, Any] | None:
    if isinstance(want, Mapping) and isinstance(got, Mapping):
        for k in list(want) + [k for k in got if k not in want]:
            if k not in got or k not in want:
                return f"{where}.{k}", want.get(k, "<absent>"), got.get(k, "<absent>")
            if (d := _first_difference(want[k], got[k], f"{where}.{k}")) is not None:
                return d
        return None
    return None if want == got else (where, want, got)


class Checkpoint:
    """The checkpoint of one run of a loop at ``path`` (None: the loop is not checkpointed), for the run
    ``meta`` describes; ``what`` names the loop in messages ("AIRL training", "FLAIR's lifelong run")."""

    def __init__(self, path: Path | str | None, meta: Mapping[str, Any], what: str):
        self.path = None if path is None else Path(path)
        self.meta, self.what = dict(meta), what

    def load(self) -> dict | None:
        """The state this run saved (without ``meta``), or None when there is none."""
        if self.path is None or (state := load_checkpoint(self.path)) is None:
            return None
        got = state.pop(META, None)
        if got is not None and (d := _first_difference(self.meta, got, META)) is not None:
            field, want, found = d
            raise self.mismatch(field, repr(want), repr(found))
        return state

    def mismatch(self, field: str, expected: str, found: str) -> CheckpointMismatch:
        """The error for a checkpoint of another run, by ``field`` of what it holds (for a loop that checks
        its state's content beyond ``meta``, too)."""
        return CheckpointMismatch(
            f"{self.path}: a checkpoint of another {self.what}: field '{field}': expected {expected}, found "
            f"{found}; delete the file (and its .sha256) to start this run over, or pass another path")

    def save(self, state: Mapping[str, Any]) -> None:
        """Write ``state`` (tensors and plain containers) with this run's ``meta``; nothing without a path."""
        if META in state:
            raise ValueError(f"state: the field '{META}' is the checkpoint's own; name it otherwise")
        if self.path is not None:
            save_checkpoint(self.path, {**state, META: self.meta})

    @staticmethod
    def due(done: int, total: int, every: int) -> bool:
        """Whether a loop saves after ``done`` of ``total`` steps: every ``every``-th, and the last."""
        return done % every == 0 or done == total
