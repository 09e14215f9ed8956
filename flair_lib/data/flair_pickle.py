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
import math
import pickle
import struct
from pathlib import Path

import numpy as np

from flair_lib.base import safe_read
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


class _NdarrayClass:
    """What the pickle gets for ``numpy.ndarray``: a token only ``_reconstruct`` accepts, so the
    pickle cannot call ``ndarray(shape)`` and allocate whatever shape it names."""


class SafeUnpickler(pickle._Unpickler):  # noqa: S301 - find_class below is the safeguard
    """Unpickler that admits only numpy arrays of numeric dtype, lists, dicts and plain scalars.

    The pure-Python unpickler, not the C one: the C one allocates the length a BINBYTES opcode
    declares before reading it, the Python one reads what the file holds. The files are small."""

    def __init__(self, data: bytes):
        super().__init__(io.BytesIO(data))
        self._budget = len(data)  # no array may hold more bytes than the whole file

    def _reconstruct(self, cls, shape, dtype, *rest):
        if cls is not _NdarrayClass:
            raise pickle.UnpicklingError(f"array subclass {cls!r} is not allowed")
        dt = _safe_dtype(dtype)
        n = math.prod(int(s) for s in (shape if isinstance(shape, tuple) else (shape,)))
        if n * dt.itemsize > self._budget:
            raise pickle.UnpicklingError(f"an array of shape {shape} and dtype {dt} is larger than the file")
        return _np_reconstruct(np.ndarray, shape, dt, *rest)

    def find_class(self, module: str, name: str):
        if (module, name) in (("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct")):
            return self._reconstruct
        if (module, name) == ("numpy", "ndarray"):
            return _NdarrayClass
        if (module, name) == ("numpy", "dtype"):
            return _safe_dtype
        raise pickle.UnpicklingError(
            f"refusing to load '{module}.{name}': only numpy arrays, lists and dicts are allowed"
        )


def safe_load_pickle(path: str | Path):
    """Load ``path`` with ``SafeUnpickler``; any refusal or corruption becomes ``DataFormatError``.
    The file must be a regular file (no link) of at most ``safe_read.ARRAY_CAP`` bytes."""
    path = Path(path)
    data = safe_read.read_capped(path, DataFormatError, cap=safe_read.ARRAY_CAP)
    try:
        return SafeUnpickler(data).load()
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError,
            OverflowError, MemoryError, RecursionError, struct.error, UnicodeDecodeError) as e:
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
