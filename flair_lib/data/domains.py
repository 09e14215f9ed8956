"""The domains of the paper and the facts the data format checks against.

Kept free of gymnasium/MuJoCo imports so that loading data never needs a simulator.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DomainSpec:
    """Shape contract of one domain: observations are ``(obs_dim,)``, actions ``(act_dim,)``.

    ``horizon`` is the fixed episode length of the paper's modified environments.
    """

    name: str
    obs_dim: int
    act_dim: int
    horizon: int
    title: str


DOMAINS: dict[str, DomainSpec] = {
    d.name: d
    for d in (
        DomainSpec("inverted_pendulum", 4, 1, 1000, "Inverted Pendulum (MuJoCo)"),
        DomainSpec("lunar_lander", 8, 2, 500, "Lunar Lander, continuous (Box2D)"),
        DomainSpec("bipedal_walker", 24, 4, 1000, "Bipedal Walker (Box2D)"),
        DomainSpec("table_tennis", 17, 7, 100, "Simulated table-tennis robot (MuJoCo)"),
    )
}


def get_domain(name: str) -> DomainSpec:
    """Look a domain up by name; a clear ``KeyError`` lists the known names."""
    try:
        return DOMAINS[name]
    except KeyError:
        raise KeyError(f"unknown domain {name!r}; expected one of {sorted(DOMAINS)}") from None


# FLAIR's KL threshold per domain (NOTES.md, settings table): below it a mixture "explains" a
# demonstration. Used also to call two demonstrations near-duplicates.
EPSILON: dict[str, float] = {"inverted_pendulum": 1.0, "lunar_lander": 40.0, "bipedal_walker": 8.0}
