"""Results files: every notebook writes ``results/<profile>/<notebook>.json`` and its figures beside it.

    run = Run("kl_estimator_validation", profile)
    run.log("bias.d8.n1000", 0.03)
    run.figure(fig, "bias", "Bias of the estimator ...")
    run.save()

The file holds the values plus the provenance the standards ask for: profile (and its settings),
seed, git commit, package versions and wall time. Writes are atomic (temporary file + rename).
"""

from __future__ import annotations

import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from flair_lib.artifact.catalogue.studies import study_version
from flair_lib.artifact.profiles import Profile
from flair_lib.base import numerics, safe_read
from flair_lib.base.cputime import cpu_seconds
from flair_lib.base.files import to_jsonable, write_json_atomic
from flair_lib.base.paths import results_dir
from flair_lib.base.provenance import environment, git_commit, used_since

FORMAT = "flair-results"
FORMAT_VERSION = 1


class ResultsFormatError(ValueError):
    """A results file that is not a results document; the message names the file and the field."""


def get_path(values: dict, key: str) -> Any:
    """``get_path(v, "a.b.c")`` is ``v["a"]["b"]["c"]``; ``KeyError`` if any part is missing."""
    node: Any = values
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(key)
        node = node[part]
    return node


# How a results file was made: the runners set FLAIR_EXECUTION for the kernels they start
# (``flair notebooks run``: papermill; ``flair run``: the library function); anything else, a notebook
# opened in JupyterLab among them, is "interactive".
EXECUTIONS = ("papermill", "flair run", "interactive")


def execution_mode() -> str:
    import os

    mode = os.environ.get("FLAIR_EXECUTION", "interactive")
    return mode if mode in EXECUTIONS else "interactive"


class Run:
    """One execution of one notebook at one profile."""

    def __init__(self, notebook: str, profile: Profile, root: Path | None = None, execution: str | None = None):
        self.notebook = notebook
        self.profile = profile
        self.dir = Path(root) if root is not None else results_dir(profile.name)
        self.values: dict[str, Any] = {}
        self.figures: list[dict] = []
        self._t0, self._cpu0 = time.perf_counter(), cpu_seconds()
        self._uses = 0  # a notebook is one kernel: every artefact the process used counts
        self.started = datetime.now(UTC).isoformat(timespec="seconds")
        numerics.check()  # a results-writing run: refuse kernels other than those asked for
        self.environment = environment()  # the code's commit when the run starts, not when it saves
        self.execution = execution or execution_mode()
        if self.execution == "interactive":
            print(self.banner())

    def banner(self) -> str:
        """What an interactive reader needs first: the profile, how long the committed run of this
        notebook took, and how to choose the cheap one."""
        prof, path = self.profile.name, self.path
        try:
            before = load_results(self.notebook, prof, root=self.dir)
        except ResultsFormatError:
            before = None
        if before is not None and isinstance(before.get("wall_time_s"), (int, float)):
            how = ", ".join(str(x) for x in (before.get("execution"), before.get("started")) if x)
            took = f"its last run at {prof} took {before['wall_time_s'] / 60:.1f} min ({how})"
        else:
            took = f"it has no readable results at {prof} yet"
        return (f"{self.notebook}: profile {prof!r}; {took}. Cached training is reused, so a re-run after "
                f"`make book` takes minutes. FLAIR_PROFILE=smoke (e.g. `FLAIR_PROFILE=smoke make lab`) "
                f"checks the wiring in seconds. Results go to {path} marked 'interactive'.")

    @property
    def seed(self) -> int:
        return self.profile.seed

    @property
    def path(self) -> Path:
        return self.dir / f"{self.notebook}.json"

    @property
    def figure_dir(self) -> Path:
        return self.dir / self.notebook

    def log(self, key: str, value: Any) -> Any:
        """Store ``value`` under the dotted ``key`` (``"a.b"`` nests); returns the value."""
        node = self.values
        *parents, last = key.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = to_jsonable(value)
        return value

    def log_values(self, values: dict[str, Any]) -> None:
        """``log`` every dotted key of ``values`` (a study's ``Result.values``), in order."""
        for key, value in values.items():
            self.log(key, value)

    def figure(self, fig, name: str, caption: str, show: bool = True):
        """Save ``fig`` as ``<results>/<notebook>/<name>.png`` and show it with a caption that links
        the notebook and the results file that made it."""
        self.figure_dir.mkdir(parents=True, exist_ok=True)
        png = self.figure_dir / f"{name}.png"
        fig.savefig(png, dpi=110, bbox_inches="tight")
        self.figures.append({"name": name, "file": f"{self.notebook}/{name}.png", "caption": caption})
        if show:
            from IPython.display import HTML, display

            display(fig)
            display(HTML(self.caption_html(caption)))
        import matplotlib.pyplot as plt

        plt.close(fig)

    def caption_html(self, caption: str) -> str:
        # Relative to the book page notebooks/<name>.html; book.build copies both targets there.
        prof = self.profile.name
        return (
            f'<p class="flair-caption">{caption} <em>Made by '
            f'<a href="../sources/{self.notebook}.ipynb">notebooks/{self.notebook}.ipynb</a> '
            f'(profile <code>{prof}</code>, seed {self.seed}); numbers in '
            f'<a href="../results/{prof}/{self.notebook}.json">results/{prof}/{self.notebook}.json</a>.'
            f"</em></p>"
        )

    def artefacts(self) -> list[dict]:
        """Every trained or recorded artefact this run used: kind, key and its producer's version."""
        used = used_since(self._uses)
        if not used:
            return []
        from flair_lib.artifact.catalogue.inventory import current_version

        return [{"kind": k, "key": key, "version": current_version(k)} for k, key in used]

    def _environment(self) -> dict:
        """The environment at the start; a commit (or uncommitted change) made while the run went on is
        recorded beside it, since the kernel had already imported the code of the start."""
        env, now = dict(self.environment), git_commit()
        if now != env["git"]:
            env["git"] = {**env["git"], "at_save": now}
        return env

    def save(self) -> Path:
        doc = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "notebook": self.notebook,
            "profile": self.profile.name,
            "seed": self.seed,
            "execution": self.execution,
            "settings": self.profile.to_dict(),
            "started": self.started,
            "wall_time_s": round(time.perf_counter() - self._t0, 3),
            "cpu_time_s": round(cpu_seconds() - self._cpu0, 3),
            "cpu_time_counts_task_workers": True,
            "study_version": study_version(self.notebook),
            "environment": self._environment(),
            "artefacts": self.artefacts(),
            "figures": self.figures,
            "values": self.values,
        }
        write_json_atomic(self.path, doc)
        return self.path


def doc_numerics(doc: dict) -> str:
    """The numerics a results document was made with: ``pinned``, ``native`` or ``custom``
    (``base.numerics``). Files from before numerics were recorded count as pinned: they were made with
    the AVX2 kernels the pin chose then (NOTES.md, round 3)."""
    rec = (doc.get("environment") or {}).get("numerics") if isinstance(doc, dict) else None
    mode = rec.get("mode") if isinstance(rec, dict) else None
    return mode if mode in ("pinned", "native", "custom") else "pinned"


def load_results(notebook: str, profile: str, root: Path | None = None) -> dict | None:
    """The results document of ``notebook`` at ``profile``, or ``None`` if it was not run.

    A file that is not a results document (or is a link, or too large) raises
    ``ResultsFormatError`` naming the file and the field."""
    folder = Path(root) if root else results_dir(profile)
    path = folder / f"{notebook}.json"
    if not path.exists() and not path.is_symlink():
        return None
    doc = safe_read.read_json(path, ResultsFormatError, folder=folder)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ResultsFormatError(f"{path}: field 'format': expected {FORMAT!r}, found {got!r}"[:300])
    if doc.get("format_version") != FORMAT_VERSION:
        got = doc.get("format_version")
        raise ResultsFormatError(f"{path}: field 'format_version': expected {FORMAT_VERSION}, found {got!r}"[:300])
    for field, kind in (("values", dict), ("artefacts", list), ("figures", list), ("settings", dict)):
        if field in doc and not isinstance(doc[field], kind):
            raise ResultsFormatError(f"{path}: field '{field}': expected a {kind.__name__}, "
                                     f"found {type(doc[field]).__name__}")
    bad = [a for a in doc.get("artefacts", []) if not isinstance(a, dict) or not all(
        isinstance(a.get(k), str) for k in ("kind", "key"))]
    if bad:
        raise ResultsFormatError(f"{path}: field 'artefacts': expected objects with a string kind and key, "
                                 f"found {repr(bad[0])[:80]}")
    return doc


def flatten(values: dict, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``: one entry per leaf value."""
    out: dict[str, Any] = {}
    for k, v in values.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out |= flatten(v, key + ".")
        else:
            out[key] = v
    return out


def diff_values(old: dict, new: dict) -> list[dict]:
    """Value by value, every dotted key of either document whose value differs (``old``/``new``
    None where the key is missing on that side)."""
    a, b = flatten(old), flatten(new)
    return [{"key": k, "old": a.get(k), "new": b.get(k)} for k in sorted(a.keys() | b.keys())
            if a.get(k) != b.get(k) or (k in a) != (k in b)]


def check_all(root: Path | None = None) -> tuple[list[str], list[str]]:
    """``(errors, stale)`` over every ``<profile>/<notebook>.json`` under the results folder: files
    that do not parse as results documents, and files whose artefacts the code no longer makes."""
    from flair_lib.artifact.catalogue.inventory import stale_reasons

    base = Path(root) if root else results_dir()
    errors, stale = [], []
    for path in sorted(base.glob("*/*.json")):
        if path.parent.name not in ("smoke", "quick", "paper"):
            continue
        try:
            doc = load_results(path.stem, path.parent.name, root=path.parent)
        except ValueError as e:
            errors.append(str(e))
            continue
        if why := stale_reasons(doc):
            stale.append(f"{path}: stale: {'; '.join(why)}")
    return errors, stale
