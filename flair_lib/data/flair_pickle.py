"""Import the original FLAIR demonstration pickles without running code from them.

The original release stores demonstrations as a pickled list with one dict per strategy,
``{"observations": [array (obs_dim,), ...], "actions": [array (1, act_dim) or (act_dim,), ...]}``,
the trajectories of a strategy concatenated step by step (e.g. Lunar Lander: 3 x 500 steps).

A pickle is a program: ``pickle.load`` would run whatever callables it names. ``SafeUnpickler`` only
admits the three numpy callables needed to rebuild plain numeric arrays and refuses anything else,
including object arrays (whose elements would be further pickles).
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np

from flair_lib.base.files import sha256_file
from flair_lib.data.domains import get_domain
from flair_lib.data.format import DataFormatError, DemoSet

try:  # numpy >= 2
    from numpy._core.multiarray import _reconstruct as _np_reconstruct
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core.multiarray import _reconstruct as _np_reconstruct


def _safe_dtype(*args):
    dt = np.dtype(*args)
    if dt.hasobject:
        raise pickle.UnpicklingError(f"object dtype {dt} is not allowed")
    return dt


def _safe_reconstruct(cls, *args):
    if cls is not np.ndarray:
        raise pickle.UnpicklingError(f"array subclass {cls!r} is not allowed")
    return _np_reconstruct(cls, *args)


_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"): _safe_reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _safe_reconstruct,
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): _safe_dtype,
}


class SafeUnpickler(pickle.Unpickler):  # noqa: S301 - find_class below is the safeguard
    """Unpickler that admits only numpy arrays of numeric dtype, lists, dicts and plain scalars."""

    def find_class(self, module: str, name: str):
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(
                f"refusing to load '{module}.{name}': only numpy arrays, lists and dicts are allowed"
            ) from None


def safe_load_pickle(path: str | Path):
    """Load ``path`` with ``SafeUnpickler``; any refusal or corruption becomes ``DataFormatError``."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise DataFormatError(f"{path}: cannot read ({e})") from None
    try:
        return SafeUnpickler(io.BytesIO(data)).load()
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError) as e:
        raise DataFormatError(f"{path}: not a plain FLAIR demonstration pickle ({type(e).__name__}: {e})") from None


def import_flair_pickle(path: str | Path, domain: str, name: str | None = None) -> DemoSet:
    """Turn an original FLAIR demonstration pickle into a ``DemoSet`` (one demonstration per strategy).

    Every strategy's steps must be a whole number of fixed-horizon trajectories of ``domain``.
    """
    path = Path(path)
    spec = get_domain(domain)
    obj = safe_load_pickle(path)
    if not isinstance(obj, list) or not obj:
        raise DataFormatError(f"{path}: field '<top level>': expected a non-empty list of strategy dicts, "
                              f"got {type(obj).__name__}")
    obs_all, act_all, idx_all = [], [], []
    for i, entry in enumerate(obj):
        where = f"{path}: strategy {i}"
        if not isinstance(entry, dict) or not {"observations", "actions"} <= set(entry):
            raise DataFormatError(f"{where}: expected a dict with 'observations' and 'actions'")
        try:
            obs = np.asarray(np.stack([np.asarray(o, dtype=np.float32).reshape(-1) for o in entry["observations"]]))
            act = np.asarray(np.stack([np.asarray(a, dtype=np.float32).reshape(-1) for a in entry["actions"]]))
        except (ValueError, TypeError) as e:
            raise DataFormatError(f"{where}: field 'observations'/'actions': expected lists of equal-size "
                                  f"numeric arrays ({e})") from None
        if obs.shape[1] != spec.obs_dim or act.shape[1] != spec.act_dim:
            raise DataFormatError(f"{where}: expected observations of size {spec.obs_dim} and actions of size "
                                  f"{spec.act_dim} for {domain!r}, got {obs.shape[1]} and {act.shape[1]}")
        if len(obs) != len(act) or len(obs) % spec.horizon:
            raise DataFormatError(f"{where}: expected a whole number of {spec.horizon}-step trajectories, "
                                  f"got {len(obs)} observations and {len(act)} actions")
        n = len(obs) // spec.horizon
        obs_all.append(obs.reshape(n, spec.horizon, spec.obs_dim))
        act_all.append(act.reshape(n, spec.horizon, spec.act_dim))
        idx_all.append(np.full(n, i, dtype=np.int64))
    ds = DemoSet(
        name=name or path.stem,
        domain=domain,
        observations=np.concatenate(obs_all),
        actions=np.concatenate(act_all),
        demo_index=np.concatenate(idx_all),
        strategy_labels=list(range(len(obj))),
        provenance={
            "source": "original FLAIR release (CORE-Robotics-Lab/FLAIR, commit ea5ba0b, MIT licence)",
            "imported_from": path.name,
            "imported_sha256": sha256_file(path),
            "importer": "flair_lib.data.import_flair_pickle (restricted unpickler)",
            "note": "one demonstration per original strategy; trajectories split at the fixed horizon",
        },
    )
    ds.validate(where=str(path))
    return ds
