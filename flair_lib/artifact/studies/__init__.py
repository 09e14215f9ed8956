"""One library function per table or figure: a profile's settings in, its results out.

Each study module has ``compute(profile, **parameters) -> Result``. A notebook calls it, logs
``result.values`` into its results file, and shows, plots and explains ``result.tables``;
``flair run NOTEBOOK --profile P`` calls the same function and writes the same values, so a table
can be regenerated without a notebook.

Everything else the artifact layer needs to know of a study is declared once, in its module: ``STUDY``
(a ``Study``: the profile sections it reads, its version, its wall-clock keys, whether it shares FLAIR's
lifelong runs), where its training has a cost model ``cost(profile) -> costs.Work``, and where it makes
cache artefacts of its own ``artefacts(profile) -> list[Artefact]`` (computed without training); a study
that trains declares each training once, as a ``Task`` (``pipeline.tasks``), and lists and runs that. Staleness,
the lanes of ``make book`` and the Reproducing page's cost table read them from here; a new study
needs its module, its notebook, its claims and its table-of-contents entry. The catalogue
(``flair_lib.artifact.catalogue.studies``) lists these modules and reads their declarations.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from typing import Any

from flair_lib.artifact.pipeline.tasks import Artefact, Task  # noqa: F401  (the studies import them from here)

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
    ``expected_cost``: what its ``cost(P, expected=True)`` assumes, when it has that second estimate.
    ``cost_leaves_out``: work its cost model does not count, named wherever the estimate is shown."""

    reads: tuple[str, ...] | None
    owns: tuple[tuple[str, str], ...] = ()
    version: int = 1
    timing: tuple[str, ...] = ()
    lifelong: bool = False
    expected_cost: str | None = None
    cost_leaves_out: str = ""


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
