"""Which snapshot of each skill becomes its demonstration, and which recorded trajectories fail."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from flair_lib.base.cache import declare_kind
from flair_lib.base.progress import tqdm
from flair_lib.base.resume import Checkpoint
from flair_lib.base.seeding import seed_sequence
from flair_lib.data import DataFormatError, DemoSet
from flair_lib.demos.diayn import Skills
from flair_lib.rl.experts import normalised
from flair_lib.rl.policies import MixturePolicy
from flair_lib.sim.rollout import rollout

# candidates per rollout call: each policy's tensors reach the workers as file descriptors, and 1,010
# at once exhausted the open files. The first chunk keeps the stream's name, so old sets are made alike.
SELECTION_CHUNK = 256
# the version of what ``select_successful`` chooses (its cache entries: kind "selection")
SELECTION_VERSION = declare_kind("selection", 1)


def select_successful(sk: Skills, random: float, expert: float, threshold: float, episodes: int,
                      seed: int, progress: bool = True, checkpoint: Path | None = None) -> list[int]:
    """Per skill, the index into ``sk.snapshots`` of its last snapshot whose normalised return (random
    0, expert 1) is at least ``threshold`` in *every one* of ``episodes`` rollouts (a mean let
    through walkers that fell in one rollout of five); -1 is the final policy. The final policy is
    kept when it passes; when nothing of the skill passes, its candidate with the most passing
    rollouts is kept (the latest among ties), so a skill that solves the task most of the time is
    not replaced by a final policy that rarely does.

    With ``checkpoint`` (a file), the returns of each finished chunk of candidates are saved there,
    and a call that finds them resumes after the last one."""
    k = len(sk.policies)
    cands = sk.snapshots + sk.policies  # the final policies last
    ck = Checkpoint(checkpoint, {"candidates": len(cands), "episodes": episodes, "chunk": SELECTION_CHUNK},
                    f"snapshot selection ({sk.domain})")
    returns = _resume(ck, len(cands), episodes)
    chunks = range(0, len(cands), SELECTION_CHUNK)
    bar = tqdm(total=len(chunks), initial=len(returns), desc=f"selection {sk.domain}", unit="chunk",
               disable=not progress, leave=False)
    for c in chunks[len(returns):]:
        part = cands[c : c + SELECTION_CHUNK]
        stream = seed_sequence(seed, "skill-selection") if c == 0 else seed_sequence(seed, "skill-selection", c)
        traj = rollout(sk.domain, MixturePolicy.for_candidates(part, np.eye(len(part)), repeats=episodes),
                       len(part) * episodes, stream)
        returns.append(traj.returns.reshape(len(part), episodes))
        ck.save({"returns": [torch.from_numpy(r) for r in returns]})
        bar.update()
    bar.close()
    passes = (normalised(np.concatenate(returns), random, expert) >= threshold).sum(axis=1)
    chosen = []
    for z in range(k):
        final = len(sk.snapshots) + z
        mine = list(range(z, len(sk.snapshots), k)) + [final]  # in training order
        full = [j for j in mine if passes[j] == episodes]
        if passes[final] == episodes:
            best = final
        elif full:
            best = full[-1]
        else:
            best = max(reversed(mine), key=lambda j: passes[j])  # reversed: ties go to the latest
        chosen.append(-1 if best == final else best)
    return chosen


def _resume(ck: Checkpoint, candidates: int, episodes: int) -> list[np.ndarray]:
    """The chunks' returns the selection's checkpoint holds (none when there is none)."""
    if (state := ck.load()) is None:
        return []
    parts = state.get("returns")
    sizes = [min(SELECTION_CHUNK, candidates - c) for c in range(0, candidates, SELECTION_CHUNK)]
    fits = isinstance(parts, list) and len(parts) <= len(sizes) and all(
        isinstance(r, torch.Tensor) and tuple(r.shape) == (n, episodes) for r, n in zip(parts, sizes, strict=False))
    if not fits:
        found = [tuple(getattr(r, "shape", ())) for r in parts] if isinstance(parts, list) else type(parts).__name__
        raise ck.mismatch("returns", f"one (chunk size, {episodes}) array per finished chunk", str(found))
    return [r.numpy() for r in parts]


def failed_trajectories(ds: DemoSet, random: float, expert: float, threshold: float) -> list[dict]:
    """One row per demonstration with a trajectory whose normalised return (random 0, expert 1) is
    below ``threshold``, the rule ``select_successful`` applies to a snapshot's rollouts: the
    demonstration, how many of its trajectories fail, and its worst trajectory's return. The
    recorded trajectories are fresh episodes, so a snapshot that passed selection can still fail."""
    if ds.returns is None:
        raise DataFormatError(f"{ds.name}: field 'returns' is missing; expected one return per trajectory")
    norm = normalised(np.asarray(ds.returns, float), random, expert)
    rows = []
    for i in range(ds.n_demonstrations):
        mine = ds.demo_index == i
        below = int((norm[mine] < threshold).sum())
        if below:
            rows.append({"demonstration": i, "trajectories below threshold": below, "of": int(mine.sum()),
                         "worst return": float(ds.returns[mine].min()), "worst normalised": float(norm[mine].min())})
    return rows
