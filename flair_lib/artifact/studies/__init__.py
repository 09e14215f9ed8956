"""One library function per table or figure: a profile's settings in, its results out.

Each study module has ``compute(profile, **parameters) -> Result``. A notebook calls it, logs
``result.values`` into its results file, and shows, plots and explains ``result.tables``;
``flair run NOTEBOOK --profile P`` calls the same function and writes the same values, so a table
can be regenerated without a notebook. ``STUDIES`` lists the notebooks that have one. A study may
declare ``VERSION`` (default 1), which its results record: bump it when what it computes from the same
artefacts changes, and the results made before are stale.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from importlib import import_module
from typing import Any

STUDIES = ("kl_estimator_validation", "reference_demonstrations", "rollout_throughput", "table_tennis_vision",
           "table2_mixture_optimisers", "table6_bcd_ablation", "table6_bcd_fall", "figure9_threshold_roc",
           "table_tennis_strikes", "table1_user_study", "demonstrations", "airl_learning_curves",
           "table4_policy_metrics", "task_reward_correlation", "episodes_to_likelihood", "infogail_comparison",
           "figure8_scalability")


@dataclass
class Result:
    """``values``: dotted key -> JSON value, exactly what the results file holds; ``tables``: the
    frames and arrays the notebook shows; ``timing``: key patterns that are wall-clock measurements
    (they differ between runs, so comparisons leave them out)."""

    values: dict[str, Any] = field(default_factory=dict)
    tables: dict[str, Any] = field(default_factory=dict)
    timing: tuple[str, ...] = ()

    def log(self, key: str, value: Any) -> Any:
        self.values[key] = value
        return value

    def is_timing(self, key: str) -> bool:
        return any(fnmatch.fnmatchcase(key, p) for p in self.timing)


def study_version(notebook: str) -> int:
    """The version ``notebook``'s study declares (``VERSION``, default 1): bumped when what it computes
    from the same artefacts changes, so that results made before are marked stale."""
    return getattr(study(notebook), "VERSION", 1) if notebook in STUDIES else 1


def timing_patterns(notebook: str) -> tuple[str, ...]:
    """The value keys of ``notebook``'s results that are wall-clock measurements (its study's ``TIMING``)."""
    return getattr(study(notebook), "TIMING", ()) if notebook in STUDIES else ()


def study(notebook: str):
    """The study module of ``notebook``; a clear error for a notebook that has none yet."""
    if notebook not in STUDIES:
        from flair_lib.artifact.names import check_names

        check_names([notebook], STUDIES)  # a typo: "did you mean"
        raise SystemExit(f"error: {notebook}: no library function yet; run it with "
                         f"`flair notebooks run --only {notebook}`")
    return import_module(f"{__name__}.{notebook}")
