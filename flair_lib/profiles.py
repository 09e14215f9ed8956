"""The three run profiles, in one place. Notebooks read their budgets from here, never from literals.

- ``smoke``: CI; checks the wiring in seconds to a couple of minutes per notebook. Its numbers
  are not evidence of anything.
- ``quick``: the default of ``make book``; meaningful results on a 2-core laptop.
- ``paper``: the paper's own budgets (supplementary Table 3 and NOTES.md).

Each experiment has a frozen dataclass; a profile is one instance of each.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

PROFILE_NAMES = ("smoke", "quick", "paper")


@dataclass(frozen=True)
class KLValidation:
    """``kl_estimator_validation``: the k-NN KL estimate against closed-form Gaussian KLs."""

    sample_sizes: tuple[int, ...]
    dims: tuple[int, ...]
    seeds: int
    k: int = 3
    # Mean shift and scale of q relative to p = N(0, I); chosen so that the true KL is O(1) per dim.
    shift: float = 0.5
    scale: float = 1.3


@dataclass(frozen=True)
class ReferenceDemos:
    """``reference_demonstrations``: summary of the original authors' Lunar Lander demonstrations."""

    trajectories_plotted: int  # per strategy


@dataclass(frozen=True)
class Profile:
    name: str
    seed: int
    kl_validation: KLValidation
    reference_demos: ReferenceDemos

    def to_dict(self) -> dict:
        return asdict(self)


_SEED = 20221214  # one seed for every profile: the CoRL 2022 presentation date

PROFILES: dict[str, Profile] = {
    "smoke": Profile(
        name="smoke",
        seed=_SEED,
        kl_validation=KLValidation(sample_sizes=(100, 1000), dims=(2, 8), seeds=2),
        reference_demos=ReferenceDemos(trajectories_plotted=1),
    ),
    "quick": Profile(
        name="quick",
        seed=_SEED,
        kl_validation=KLValidation(sample_sizes=(100, 300, 1000, 3000, 10000), dims=(2, 4, 8, 17, 24), seeds=10),
        reference_demos=ReferenceDemos(trajectories_plotted=3),
    ),
    "paper": Profile(
        name="paper",
        seed=_SEED,
        kl_validation=KLValidation(sample_sizes=(100, 300, 1000, 3000, 10000), dims=(2, 4, 8, 17, 24), seeds=30),
        reference_demos=ReferenceDemos(trajectories_plotted=3),
    ),
}


def get_profile(name: str) -> Profile:
    """The profile called ``name``; a clear error lists the valid names."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; expected one of {list(PROFILE_NAMES)}") from None
