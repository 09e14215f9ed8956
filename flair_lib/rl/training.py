"""A resumable, deterministic training loop shared by the expert (TRPO on the true reward) and AIRL.

Every iteration draws its randomness from ``(seed, name, iteration)`` streams, never from state
carried over in a generator, so a run resumed from a checkpoint continues exactly as the
uninterrupted run would have. Progress is a tqdm bar with the current return and, where there is
one, the discriminator's accuracy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

from flair_lib.base.progress import tqdm
from flair_lib.base.resume import Checkpoint


class Trainer(Protocol):
    def iteration(self, i: int) -> dict[str, float]: ...
    def state(self) -> dict: ...
    def load_state(self, state: dict) -> None: ...


def run(trainer: Trainer, iterations: int, checkpoint: Path | None = None, every: int = 10,
        desc: str = "training", show: tuple[str, ...] = ("return", "disc_acc"),
        progress: bool = True) -> list[dict[str, float]]:
    """Run ``iterations`` iterations, checkpointing to ``checkpoint`` every ``every`` of them and
    resuming from it if present (``resume.Checkpoint``). Returns the per-iteration statistics."""
    history: list[dict[str, float]] = []
    start = 0
    # the run is the cache entry the checkpoint lives in (its key); its total may grow: iteration i draws
    # from (seed, name, i) streams, so 2 then 2 more iterations are the 4 of one run
    ck = Checkpoint(checkpoint, {}, f"training ({desc})")
    if (saved := ck.load()) is not None:
        trainer.load_state(saved["trainer"])
        history, start = list(saved["history"]), int(saved["iteration"])
    bar = tqdm(range(start, iterations), desc=desc, initial=start, total=iterations, disable=not progress,
               mininterval=2.0)
    for i in bar:
        stats = trainer.iteration(i)
        history.append(stats)
        bar.set_postfix({k: f"{stats[k]:.3g}" for k in show if k in stats}, refresh=False)
        if ck.due(i + 1, iterations, every):
            ck.save({"trainer": trainer.state(), "history": history, "iteration": i + 1})
    bar.close()
    return history
