"""Hand-made controllers of the domains, as batched policies of the rollout engine.

``HeuristicLander``: gymnasium's own heuristic Lunar Lander pilot (``lunar_lander.heuristic``,
continuous actions), called once per environment copy. In our fixed-horizon Lunar Lander it lands
and rests (+100 a step); it is the teacher the Lunar Lander expert is warm-started from
(``flair_lib.rl.experts``), because TRPO on the fixed-horizon reward learns to hover (book/settings.md).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from gymnasium.envs.box2d.lunar_lander import heuristic

# what ``heuristic(env, s)`` reads of its environment: only whether actions are continuous
_CONTINUOUS = SimpleNamespace(unwrapped=SimpleNamespace(continuous=True))


class HeuristicLander:
    """gymnasium's heuristic pilot: ``act(obs (N, 8)) -> (N, 2)``, deterministic whatever is asked."""

    def select(self, lo: int, hi: int) -> HeuristicLander:
        return self

    def act(self, obs: np.ndarray, generator=None, deterministic: bool = False) -> np.ndarray:
        return np.stack([heuristic(_CONTINUOUS, o) for o in np.asarray(obs)]).astype(np.float32)


TEACHERS = {"heuristic_lander": HeuristicLander}


def get_teacher(name: str):
    """The controller called ``name``; a clear error lists the known ones."""
    try:
        return TEACHERS[name]()
    except KeyError:
        raise KeyError(f"unknown teacher {name!r}; expected one of {sorted(TEACHERS)}") from None
