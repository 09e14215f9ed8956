"""One library function per table or figure: a profile's settings in, its results out.

Each study module has ``compute(profile, **parameters) -> Result``. A notebook calls it, logs
``result.values`` into its results file, and shows, plots and explains ``result.tables``;
``flair run NOTEBOOK --profile P`` calls the same function and writes the same values, so a table
can be regenerated without a notebook.

Everything else the artifact layer needs to know of a study is declared once, in its module: ``STUDY``
(a ``Study``: the profile sections it reads, its version, its wall-clock keys, whether it shares FLAIR's
lifelong runs), where its training has a cost model ``cost(profile) -> costs.Work``, and where it makes
cache artefacts of its own ``artefacts(profile) -> list[Artefact]`` (computed without training). Staleness,
the lanes of ``make book`` and the Reproducing page's cost table read them from here; a new study
needs its module, its notebook, its claims and its table-of-contents entry. ``STUDIES`` are the
modules of this package.
"""

from __future__ import annotations

import fnmatch
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import import_module
from typing import Any

STUDIES = tuple(sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_")))
# the profile sections a control-domain study reads (the data and expert settings through ``demo_sets``)
CONTROL_READS = ("learning", "demos", "mixture_optimisers", "lifelong")


@dataclass(frozen=True)
class Study:
    """A study's declaration (``STUDY`` in its module).

    ``reads``: the profile sections it reads, directly or through the library (its results go stale
    when one of them changes, and only then); None: every section. ``owns``: fields of a shared section
    that only the studies owning them read, as ``(section, field)`` (the section's other readers stay
    current when one changes). ``version``: bumped when what it computes from the same artefacts
    changes (results made before are stale). ``timing``: key patterns of its wall-clock values (left out
    of comparisons). ``lifelong``: it reads FLAIR's lifelong runs, which several studies share, so all such
    studies run in one lane (a run is locked while it trains: in another lane they would wait for it).
    ``expected_cost``: what its ``cost(P, expected=True)`` assumes, when it has that second estimate."""

    reads: tuple[str, ...] | None
    owns: tuple[tuple[str, str], ...] = ()
    version: int = 1
    timing: tuple[str, ...] = ()
    lifelong: bool = False
    expected_cost: str | None = None


@dataclass(frozen=True)
class Artefact:
    """One cache artefact a study makes at a profile (its module's ``artefacts(profile)`` lists them for
    ``flair cache keys``): its kind, a name for people, and its key, or, while its inputs are still to be
    made, None and what it waits for."""

    kind: str
    name: str
    key: str | None = None
    waits: str = ""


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


def study(notebook: str):
    """The study module of ``notebook``; a clear error for a notebook that has none yet."""
    if notebook not in STUDIES:
        from flair_lib.artifact.names import check_names

        check_names([notebook], STUDIES)  # a typo: "did you mean"
        raise SystemExit(f"error: {notebook}: no library function yet; run it with "
                         f"`flair notebooks run --only {notebook}`")
    return import_module(f"{__name__}.{notebook}")


def declared(notebook: str) -> Study:
    """The declaration of ``notebook``'s study; a study module without one is an error."""
    try:
        return study(notebook).STUDY
    except AttributeError:
        raise TypeError(f"flair_lib/artifact/studies/{notebook}.py: expected a module-level STUDY = Study(...)") \
            from None


def study_version(notebook: str) -> int:
    """The version ``notebook``'s study declares (1 for a notebook without a study)."""
    return declared(notebook).version if notebook in STUDIES else 1


def timing_patterns(notebook: str) -> tuple[str, ...]:
    """The value keys of ``notebook``'s results that are wall-clock measurements."""
    return declared(notebook).timing if notebook in STUDIES else ()


def cost_model(notebook: str) -> Callable | None:
    """``notebook``'s ``cost(profile) -> costs.Work``, or None when its study has no cost model."""
    return getattr(study(notebook), "cost", None) if notebook in STUDIES else None


def cost_models() -> dict[str, Callable]:
    """Every study's cost model (its module's ``cost``), by notebook."""
    return {nb: m for nb in STUDIES if (m := cost_model(nb)) is not None}


def field_readers() -> dict[tuple[str, str], tuple[str, ...]]:
    """``(section, field)`` -> the studies that own it (``Study.owns``)."""
    out: dict[tuple[str, str], tuple[str, ...]] = {}
    for nb in STUDIES:
        for owned in declared(nb).owns:
            out[owned] = (*out.get(owned, ()), nb)
    return out


def settings_read_by(notebook: str, settings: dict) -> dict:
    """The part of a profile's ``settings`` (``Profile.to_dict()``) that ``notebook`` depends on: its
    name, seed and the sections its study reads (every one for a notebook without a study), without the
    fields other studies own."""
    keep = declared(notebook).reads if notebook in STUDIES else None
    out = {k: v for k, v in settings.items() if keep is None or k in ("name", "seed") or k in keep}
    for (section, name), readers in field_readers().items():
        if notebook not in readers and isinstance(out.get(section), dict) and name in out[section]:
            out[section] = {k: v for k, v in out[section].items() if k != name}
    return out
