"""Figure 9's cases: is FLAIR's test "best mixture KL above epsilon" a good reason to train a new strategy?

For each demonstration i and each of ``pools`` random pools of the *other* demonstrations'
strategies, the best mixture of the pool is searched to the full cap (no early stop), and compared
with the KL of demonstration i's own AIRL strategy: a case is positive when the new strategy
explains the demonstration better than any mixture of the pool.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flair_lib.base.resume import Checkpoint
from flair_lib.base.seeding import int_seed, rng
from flair_lib.flair.lifelong import FlairConfig
from flair_lib.flair.mixture import MixtureObjective, SearchConfig, make_optimiser, search
from flair_lib.rl.policies import GaussianMLPPolicy


def threshold_cases(domain: str, demos: list[tuple[np.ndarray, np.ndarray]], strategies: list[GaussianMLPPolicy],
                    cfg: FlairConfig, pools: int, max_pool: int, seed: int,
                    checkpoint: Path | None = None) -> list[dict]:
    """One row per (demonstration, pool): ``demo``, ``pool`` (strategy indices), ``best mixture
    KL``, ``new strategy KL``, ``new is better``, ``episodes``. ``demos[i]`` is demonstration i's
    ``(states (N, T + 1, d), actions)`` and ``strategies[i]`` the AIRL policy trained on it.

    With ``checkpoint`` (a file), the rows are saved after each case, and a call that finds them
    searches only the cases after the last one saved (at paper, 40 searches of 2,000 candidates)."""
    n = len(demos)
    if len(strategies) != n or n < 2:
        raise ValueError(f"strategies: expected one per demonstration (at least 2), got {len(strategies)} for {n}")

    def objective(i: int, pols, *tag) -> MixtureObjective:
        return MixtureObjective.for_trajectories(domain, pols, demos[i][0], cfg.rollouts,
                                                 int_seed(seed, "figure9", i, *tag), cfg.kl)

    new_kl = [float(objective(i, [strategies[i]], "new")(np.ones((1, 1)))[0]) for i in range(n)]
    no_stop = SearchConfig(batch=cfg.search.batch, cap=cfg.search.cap, epsilon=float("-inf"))
    pick = rng(seed, "figure9", "pools")
    ck = Checkpoint(checkpoint, {"demonstrations": n, "pools": pools, "max_pool": max_pool, "seed": seed},
                    "Figure 9 case search")
    rows = list(state["rows"]) if (state := ck.load()) is not None else []
    for i in range(n):
        others = [j for j in range(n) if j != i]
        for p in range(pools):
            size = int(pick.integers(1, min(max_pool, len(others)) + 1))
            pool = sorted(int(j) for j in pick.choice(others, size=size, replace=False))
            if i * pools + p < len(rows):  # done before: the pool draws above still keep the stream in step
                if rows[i * pools + p]["pool"] != pool:
                    raise ck.mismatch(f"rows[{i * pools + p}].pool", str(pool), str(rows[i * pools + p]["pool"]))
                continue
            res = search(objective(i, [strategies[j] for j in pool], "pool", p),
                         make_optimiser(cfg.optimiser, size, int_seed(seed, "figure9", "opt", i, p),
                                        batch=cfg.search.batch), no_stop)
            rows.append({"demo": i, "pool": pool, "best mixture KL": res.best_kl, "new strategy KL": new_kl[i],
                         "new is better": bool(new_kl[i] < res.best_kl), "episodes": int(res.episodes)})
            ck.save({"rows": rows})
    return rows
