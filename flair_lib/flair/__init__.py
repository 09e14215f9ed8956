"""FLAIR itself: the k-NN KL estimate, the mixture search, the lifelong loop and its metrics.

``from flair_lib import flair`` gives the lifelong loop's API (``flair.run``, ``flair.Flair``, ...);
the settings a profile gives it are resolved in ``flair_lib.artifact.experiments``.
"""

from flair_lib.flair.lifelong import LIFELONG_VERSION, Flair, FlairConfig, arrival_order, lifelong_key, run

__all__ = ["LIFELONG_VERSION", "Flair", "FlairConfig", "arrival_order", "lifelong_key", "run"]
