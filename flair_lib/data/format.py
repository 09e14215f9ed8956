"""The on-disk format of a set of demonstrations (format ``flair-demos``, version 1).

A dataset is a folder::

    <name>/manifest.json   what the arrays are, where they came from, their sha256
    <name>/arrays.npz      the arrays (numpy .npz, loaded with allow_pickle=False)

Arrays (all trajectories have the domain's fixed horizon ``H``; ``N`` trajectories in all):

    observations       float32 (N, H, obs_dim)   s_t
    actions            float32 (N, H, act_dim)   a_t
    demo_index         int64   (N,)              which demonstration each trajectory belongs to
    next_observations  float32 (N, H, obs_dim)   optional, s_{t+1}
    rewards            float32 (N, H)            optional, environment reward of each step
    returns            float32 (N,)              optional, ground-truth return of each trajectory

Manifest fields: ``format``, ``format_version``, ``name``, ``domain``, ``obs_dim``, ``act_dim``,
``horizon``, ``n_demonstrations``, ``trajectories_per_demonstration`` (list), optional
``strategy_labels`` (list, one per demonstration) and ``mixture_weights`` (list of lists, rows on
the simplex), ``provenance`` (dict, at least ``source``), ``arrays`` (``file``, ``sha256``).

``load_demoset`` checks every one of these and raises ``DataFormatError`` naming the file, the
field and what was expected. ``save_demoset`` never replaces an existing dataset unless asked to,
and then only once the new one is completely written.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flair_lib.base import safe_read
from flair_lib.base.files import sha256_file
from flair_lib.data.domains import DOMAINS, get_domain

FORMAT = "flair-demos"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
ARRAYS = "arrays.npz"
_REQUIRED_ARRAYS = ("observations", "actions", "demo_index")
_OPTIONAL_ARRAYS = ("next_observations", "rewards", "returns")


class DataFormatError(ValueError):
    """A dataset that does not follow the format. The message names file, field and expectation."""


def write_npz_deterministic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Like ``np.savez_compressed`` but byte-identical for identical arrays (fixed zip timestamps),
    so that regenerating a dataset does not change its checksum."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(arrays[name]), allow_pickle=False)


@dataclass
class DemoSet:
    """Demonstrations of one domain; see the module docstring for the shape contract."""

    name: str
    domain: str
    observations: np.ndarray
    actions: np.ndarray
    demo_index: np.ndarray
    provenance: dict[str, Any]
    next_observations: np.ndarray | None = None
    rewards: np.ndarray | None = None
    returns: np.ndarray | None = None
    strategy_labels: list | None = None
    mixture_weights: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_demonstrations(self) -> int:
        return int(self.demo_index.max()) + 1 if self.demo_index.size else 0

    @property
    def horizon(self) -> int:
        return int(self.observations.shape[1])

    def trajectories_per_demonstration(self) -> list[int]:
        return np.bincount(self.demo_index, minlength=self.n_demonstrations).astype(int).tolist()

    def demonstration(self, i: int) -> dict[str, np.ndarray]:
        """Arrays of demonstration ``i`` only: ``observations`` (n_i, H, obs_dim) and so on."""
        sel = self.demo_index == i
        out = {"observations": self.observations[sel], "actions": self.actions[sel]}
        for name in _OPTIONAL_ARRAYS:
            arr = getattr(self, name)
            if arr is not None:
                out[name] = arr[sel]
        return out

    def pooled_states(self, i: int) -> np.ndarray:
        """All states of demonstration ``i`` pooled, shape (n_i * H, obs_dim): the state marginal."""
        obs = self.observations[self.demo_index == i]
        return obs.reshape(-1, obs.shape[-1])

    def transitions(self, demos: int | list[int]) -> tuple[np.ndarray, np.ndarray]:
        """The chosen demonstrations' trajectories as ``(states (n, T + 1, d), actions (n, T, a))``,
        every state followed by the next. T is H, or H - 1 for a set without ``next_observations``
        (the authors' Lunar Lander file has no final state, so its last step is dropped)."""
        sel = np.isin(self.demo_index, np.atleast_1d(demos))
        if self.next_observations is None:
            return self.observations[sel], self.actions[sel][:, :-1]
        return np.concatenate([self.observations[sel], self.next_observations[sel][:, -1:]], axis=1), self.actions[sel]

    def validate(self, where: str = "<in memory>") -> None:
        """Raise ``DataFormatError`` if the arrays break the shape contract of the domain."""
        _validate_arrays(self._arrays(), self.domain, where)
        _validate_labels(self.strategy_labels, self.mixture_weights, self.n_demonstrations, where)

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays = {"observations": self.observations, "actions": self.actions, "demo_index": self.demo_index}
        for name in _OPTIONAL_ARRAYS:
            if getattr(self, name) is not None:
                arrays[name] = getattr(self, name)
        return arrays


def _fail(where: str, fieldname: str, expected: str, got: Any = None) -> None:
    msg = f"{where}: field '{fieldname}': expected {expected}"
    if got is not None:
        msg += f", got {got}"
    raise DataFormatError(msg)


def _validate_arrays(arrays: dict[str, np.ndarray], domain: str, where: str) -> None:
    if domain not in DOMAINS:
        _fail(where, "domain", f"one of {sorted(DOMAINS)}", repr(domain))
    spec = get_domain(domain)
    for name in _REQUIRED_ARRAYS:
        if name not in arrays:
            _fail(where, name, "an array in the npz file", "nothing")
    obs, act, idx = arrays["observations"], arrays["actions"], arrays["demo_index"]
    for name, arr, dim in (("observations", obs, spec.obs_dim), ("actions", act, spec.act_dim)):
        if arr.ndim != 3:
            _fail(where, name, f"3 dimensions (trajectories, horizon, {name[:3]}_dim)", f"shape {arr.shape}")
        if arr.shape[2] != dim:
            _fail(where, name, f"last dimension {dim} for domain {domain!r}", f"shape {arr.shape}")
        if arr.shape[1] != spec.horizon:
            _fail(where, name, f"the fixed horizon {spec.horizon} of {domain!r} as dimension 1", f"shape {arr.shape}")
    if act.shape[:2] != obs.shape[:2]:
        _fail(where, "actions", f"shape {obs.shape[:2]} + (act_dim,) like observations", f"shape {act.shape}")
    if idx.ndim != 1 or idx.shape[0] != obs.shape[0] or idx.dtype.kind not in "iu":
        _fail(where, "demo_index", f"integer array of shape ({obs.shape[0]},)", f"{idx.dtype} {idx.shape}")
    if idx.size and (idx.min() < 0 or np.unique(idx).size != idx.max() + 1):
        _fail(where, "demo_index", "values 0..n_demonstrations-1 with every demonstration present",
              f"values {np.unique(idx)[:10].tolist()}")
    shapes = {"next_observations": obs.shape, "rewards": obs.shape[:2], "returns": obs.shape[:1]}
    for name, shape in shapes.items():
        if name in arrays and arrays[name].shape != shape:
            _fail(where, name, f"shape {shape}", f"shape {arrays[name].shape}")
    for name, arr in arrays.items():
        if arr.dtype.kind not in "iuf":  # numpy counts timedelta64 as an integer
            _fail(where, name, "a real numeric array (integer or floating)", f"dtype {arr.dtype}")
        if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
            bad = np.argwhere(~np.isfinite(arr))[0].tolist()
            _fail(where, name, "finite values (no NaN or inf)", f"{arr[tuple(bad)]} at index {bad}")


def _validate_labels(labels: list | None, weights: np.ndarray | None, n_demos: int, where: str) -> None:
    if labels is not None and len(labels) != n_demos:
        _fail(where, "strategy_labels", f"one label per demonstration ({n_demos})", f"{len(labels)}")
    if weights is not None:
        w = np.asarray(weights, dtype=float)
        if w.ndim != 2 or w.shape[0] != n_demos:
            _fail(where, "mixture_weights", f"a list of {n_demos} weight vectors", f"shape {w.shape}")
        if not np.isfinite(w).all() or (w < -1e-9).any() or not np.allclose(w.sum(axis=1), 1.0, atol=1e-6):
            _fail(where, "mixture_weights", "non-negative rows that sum to 1")


def _manifest_for(ds: DemoSet, sha: str) -> dict[str, Any]:
    spec = get_domain(ds.domain)
    man: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "name": ds.name,
        "domain": ds.domain,
        "obs_dim": spec.obs_dim,
        "act_dim": spec.act_dim,
        "horizon": ds.horizon,
        "n_demonstrations": ds.n_demonstrations,
        "trajectories_per_demonstration": ds.trajectories_per_demonstration(),
        "provenance": ds.provenance,
        "arrays": {"file": ARRAYS, "sha256": sha, "names": sorted(ds._arrays())},
    }
    if ds.strategy_labels is not None:
        man["strategy_labels"] = list(ds.strategy_labels)
    if ds.mixture_weights is not None:
        man["mixture_weights"] = np.asarray(ds.mixture_weights, dtype=float).tolist()
    if ds.extra:
        man["extra"] = ds.extra
    return man


def save_demoset(ds: DemoSet, path: str | Path, overwrite: bool = False) -> Path:
    """Write ``ds`` as the folder ``path``. Refuses to touch an existing ``path`` unless ``overwrite``;
    even then the old dataset stays in place until the new one is complete."""
    path = Path(path)
    ds.validate(where=str(path))
    if "source" not in ds.provenance:
        _fail(str(path), "provenance.source", "a description of where the data came from")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: a dataset already exists there; pass overwrite=True (CLI: --overwrite)")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.tmp-"))
    os.chmod(tmp, 0o755)  # mkdtemp makes it private; a dataset is for everyone to read
    try:
        arrays = ds._arrays()
        arrays["observations"] = arrays["observations"].astype(np.float32)
        arrays["actions"] = arrays["actions"].astype(np.float32)
        arrays["demo_index"] = arrays["demo_index"].astype(np.int64)
        write_npz_deterministic(tmp / ARRAYS, arrays)
        man = _manifest_for(ds, sha256_file(tmp / ARRAYS))
        (tmp / MANIFEST).write_text(json.dumps(man, indent=1) + "\n")
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old)
        else:
            os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def read_manifest(path: str | Path) -> dict[str, Any]:
    """The checked manifest of the dataset folder ``path`` (arrays not read)."""
    path = Path(path)
    mpath = path / MANIFEST
    if path.is_symlink():
        raise DataFormatError(f"{path}: expected a dataset folder, found a symbolic link to {os.readlink(path)}")
    if not path.is_dir():
        raise DataFormatError(f"{path}: expected a dataset folder holding {MANIFEST} and {ARRAYS}")
    if not mpath.exists() and not mpath.is_symlink():
        raise DataFormatError(f"{mpath}: missing; expected the dataset's JSON manifest")
    man = safe_read.read_json(mpath, DataFormatError, folder=path)
    w = str(mpath)
    if not isinstance(man, dict):
        _fail(w, "<top level>", "a JSON object")
    if man.get("format") != FORMAT:
        _fail(w, "format", repr(FORMAT), repr(man.get("format")))
    if man.get("format_version") != FORMAT_VERSION:
        _fail(w, "format_version", f"{FORMAT_VERSION} (the only version this library reads)",
              repr(man.get("format_version")))
    domain = man.get("domain")
    if domain not in DOMAINS:
        _fail(w, "domain", f"one of {sorted(DOMAINS)}", repr(domain))
    spec = get_domain(domain)
    for key, want in (("obs_dim", spec.obs_dim), ("act_dim", spec.act_dim), ("horizon", spec.horizon)):
        if man.get(key) != want:
            _fail(w, key, f"{want} for domain {domain!r}", repr(man.get(key)))
    for key, kind in (("name", str), ("n_demonstrations", int), ("trajectories_per_demonstration", list),
                      ("provenance", dict), ("arrays", dict)):
        if not isinstance(man.get(key), kind):
            _fail(w, key, f"a {kind.__name__}", repr(man.get(key)))
    if not isinstance(man["arrays"].get("sha256"), str) or not isinstance(man["arrays"].get("file"), str):
        _fail(w, "arrays", "{'file': ..., 'sha256': ...}", repr(man["arrays"]))
    return man


def load_demoset(path: str | Path) -> DemoSet:
    """Read and fully validate the dataset folder ``path``."""
    path = Path(path)
    man = read_manifest(path)
    apath = path / man["arrays"]["file"]
    if apath.parent != path:
        _fail(str(path / MANIFEST), "arrays.file", "a file name inside the dataset folder", repr(man["arrays"]["file"]))
    if not apath.exists() and not apath.is_symlink():
        raise DataFormatError(f"{apath}: missing; expected the arrays named in {path / MANIFEST}")
    safe_read.regular_file(apath, path, DataFormatError, "arrays.file")
    sha = sha256_file(apath)
    if sha != man["arrays"]["sha256"]:
        raise DataFormatError(
            f"{apath}: field 'arrays.sha256': checksum mismatch, expected {man['arrays']['sha256']}, got {sha} "
            "(the file is corrupted or was changed after the manifest was written)"
        )
    # sizes and names first: np.load allocates whatever shape a member's header declares
    safe_read.check_npz(apath, set(_REQUIRED_ARRAYS) | set(_OPTIONAL_ARRAYS), DataFormatError)
    try:
        with np.load(apath, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except safe_read.READ_ERRORS as e:
        raise DataFormatError(f"{apath}: not a readable .npz file ({type(e).__name__}: {e})") from None
    unknown = set(arrays) - set(_REQUIRED_ARRAYS) - set(_OPTIONAL_ARRAYS)
    if unknown:
        _fail(str(apath), "arrays", f"only {list(_REQUIRED_ARRAYS + _OPTIONAL_ARRAYS)}", sorted(unknown))
    _validate_arrays(arrays, man["domain"], str(apath))
    counts = np.bincount(arrays["demo_index"]).tolist()
    if counts != man["trajectories_per_demonstration"] or len(counts) != man["n_demonstrations"]:
        _fail(str(path / MANIFEST), "trajectories_per_demonstration",
              f"{counts} (counted from demo_index)", repr(man["trajectories_per_demonstration"]))
    weights = np.asarray(man["mixture_weights"], dtype=float) if "mixture_weights" in man else None
    _validate_labels(man.get("strategy_labels"), weights, man["n_demonstrations"], str(path / MANIFEST))
    return DemoSet(
        name=man["name"],
        domain=man["domain"],
        observations=arrays["observations"],
        actions=arrays["actions"],
        demo_index=arrays["demo_index"],
        next_observations=arrays.get("next_observations"),
        rewards=arrays.get("rewards"),
        returns=arrays.get("returns"),
        provenance=man["provenance"],
        strategy_labels=man.get("strategy_labels"),
        mixture_weights=weights,
        extra=man.get("extra", {}),
    )
