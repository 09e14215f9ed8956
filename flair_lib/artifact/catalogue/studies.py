"""The catalogue of studies: which exist, and what each declares.

``STUDIES`` are the modules of ``flair_lib.artifact.studies``; the functions here read a study's
``STUDY`` declaration, its cost model and its settings by notebook name, so that the layers above
(results, notebooks, the book, the cache inventory, the lanes) never import a particular study.
"""

from __future__ import annotations

import pkgutil
from collections.abc import Callable
from importlib import import_module

from flair_lib.artifact import studies as _package
from flair_lib.artifact.studies import Study

STUDIES = tuple(sorted(m.name for m in pkgutil.iter_modules(_package.__path__) if not m.name.startswith("_")))


def study(notebook: str):
    """The study module of ``notebook``; a clear error for a notebook that has none yet."""
    if notebook not in STUDIES:
        from flair_lib.artifact.pipeline.names import check_names

        check_names([notebook], STUDIES)  # a typo: "did you mean"
        raise SystemExit(f"error: {notebook}: no library function yet; run it with "
                         f"`flair notebooks run --only {notebook}`")
    return import_module(f"{_package.__name__}.{notebook}")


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


def listed_artefacts(notebook: str, P) -> list | None:
    """What ``notebook``'s study makes at profile ``P`` (its module's ``artefacts``, computed without training),
    or None when it lists none."""
    fn = getattr(study(notebook), "artefacts", None) if notebook in STUDIES else None
    return None if fn is None else fn(P)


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
    fields other studies own and without ``profiles.KEYED_FIELDS``: those enter the keys of the
    artefacts they make, per domain, so the artefacts' keys say which results they change."""
    from flair_lib.artifact.profiles import KEYED_FIELDS

    keep = declared(notebook).reads if notebook in STUDIES else None
    out = {k: v for k, v in settings.items() if keep is None or k in ("name", "seed") or k in keep}
    drop = {(s, n) for (s, n), readers in field_readers().items() if notebook not in readers} | KEYED_FIELDS
    for section, name in drop:
        if isinstance(out.get(section), dict) and name in out[section]:
            out[section] = {k: v for k, v in out[section].items() if k != name}
    return out
