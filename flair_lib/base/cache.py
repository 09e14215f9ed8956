"""Content-addressed cache of expensive results, and training checkpoints, in safe formats only.

An artefact's key hashes its kind, the version its producing module declares, its typed
configuration, the sha256 of its inputs (data by content, assets by file, upstream artefacts by
their keys) and torch's thread count. The source text is not part of it: a comment or docstring
never retrains anything, and a change of behaviour is declared by bumping the version (the
fingerprint tests in ``tests/test_fingerprints.py`` fail until it is). Entries hold safetensors files plus a
``meta.json`` with each file's sha256; an entry whose files are missing or do not match is reported
as corrupt and rebuilt, never silently loaded. Checkpoints are ``torch.save`` files read back with
``weights_only=True`` (tensors and plain containers only), with a sha256 sidecar.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import os
import re
import shutil
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from flair_lib.base import numerics, safe_read
from flair_lib.base.files import sha256_file, to_jsonable
from flair_lib.base.paths import cache_dir
from flair_lib.base.provenance import note_use

KINDS: dict[str, int] = {}  # artefact kind -> the version its producer declares (``declare_kind``)


def declare_kind(name: str, version: int) -> int:
    """Declare, where artefacts of kind ``name`` are made, the version they are made at (bumped when what
    they hold changes); returns ``version``. ``KINDS`` then lists every kind the code makes."""
    if KINDS.setdefault(name, version) != version:
        raise ValueError(f"artefact kind {name!r}: declared at version {KINDS[name]} and at {version}")
    return version


def artefact_key(kind: str, version: int, config: Any, inputs: Iterable[str] = ()) -> str:
    """The name of an artefact: a hash of ``kind``, its producer's declared ``version``, its
    ``config`` (dataclasses and plain values), the sha256 or keys of its ``inputs`` and the thread
    count torch computes with (the same seed trains other weights at another count); and, only when the
    process's numerics are not the pinned ones (``base.numerics``), their mode, so that pinned keys stay as
    they were and a native run never reuses a pinned artefact or the reverse."""
    if not isinstance(version, int) or version < 1:
        raise ValueError(f"{kind}: version: expected a positive int, got {version!r}")
    blob = json.dumps({"kind": kind, "version": version, "config": _plain(config), "inputs": list(inputs),
                       "torch_threads": torch.get_num_threads(), **numerics.key_material()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def variant(default: Any) -> Any:
    """A configuration field that names a variant added after artefacts were cached (for example the authors'
    choice beside ours): at ``default``, which must be the behaviour from before the field existed, it is left
    out of the key, so every existing key (and every committed result that lists one) stays as it was; set
    to anything else, it is part of the key. ``default`` must be immutable (a frozen dataclass or a plain
    value)."""
    return dataclasses.field(default=default, metadata={"variant": True})


def _default_variant(x: Any, f: dataclasses.Field) -> bool:
    return bool(f.metadata.get("variant")) and getattr(x, f.name) == f.default


def keyed_asdict(x: Any) -> Any:
    """``dataclasses.asdict`` without ``variant`` fields at their default: the same dict as before such a
    field existed (for checkpoint metadata that compares configurations)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: keyed_asdict(getattr(x, f.name)) for f in dataclasses.fields(x) if not _default_variant(x, f)}
    if isinstance(x, (list, tuple)):
        return type(x)(keyed_asdict(v) for v in x)
    if isinstance(x, dict):
        return {k: keyed_asdict(v) for k, v in x.items()}
    return x


def _plain(x: Any) -> Any:
    """``x`` as JSON values; a value with no faithful JSON form is an error, not its repr. A ``variant``
    field at its default is left out (see ``variant``)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x) if not _default_variant(x, f)}
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    x = to_jsonable(x)
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    raise TypeError(f"artefact config: {type(x).__name__} has no JSON form for a key")


def tensors_sha256(tensors: Mapping[str, Any]) -> str:
    """sha256 of named tensors (a state dict, or a dict of them), in name order: the identity of
    weights, for fingerprints and for artefacts made from a policy that has no key."""
    h = hashlib.sha256()

    def add(prefix: str, node: Any) -> None:
        if isinstance(node, Mapping):
            for k in sorted(node):
                add(f"{prefix}/{k}", node[k])
        else:
            t = torch.as_tensor(node).detach().contiguous()
            h.update(f"{prefix}:{t.dtype}:{tuple(t.shape)}".encode())
            h.update(t.numpy().tobytes())

    add("", tensors)
    return h.hexdigest()


def arrays_sha256(*arrays: Any) -> str:
    """sha256 of numpy arrays' dtypes, shapes and bytes: the identity of in-memory data."""
    import numpy as np

    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class CorruptEntry(RuntimeError):
    """A cache entry whose files are missing, altered, links, or not what their headers declare."""


class CorruptCheckpoint(RuntimeError):
    """A checkpoint that fails its checksum or cannot be read as tensors and plain containers."""


_FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}")


def quarantine(paths: Iterable[Path], folder: Path, reason: str) -> Path:
    """Move ``paths`` aside into a new folder under ``folder`` with ``reason.txt``, and warn once."""
    dest = Path(tempfile.mkdtemp(dir=_mkdir(folder), prefix=time.strftime("%Y%m%dT%H%M%S-")))
    for p in paths:
        if p.exists() or p.is_symlink():
            os.replace(p, dest / p.name)
    (dest / "reason.txt").write_text(reason + "\n")
    warnings.warn(f"{reason}; moved aside to {dest}", stacklevel=3)
    return dest


def _mkdir(p: Path) -> Path:
    p.mkdir(parents=True, exist_ok=True)
    return p


class Entry:
    """One cache entry: ``<cache>/<kind>/<key>/`` with ``*.safetensors`` and ``meta.json``."""

    def __init__(self, kind: str, key: str, root: Path | None = None):
        self.kind, self.key = kind, key
        self.path = (root or cache_dir()) / kind / key

    @property
    def checkpoint_dir(self) -> Path:
        return self.path.with_name(self.key + ".work")

    def exists(self) -> bool:
        return (self.path / "meta.json").exists()

    def load(self) -> tuple[dict[str, dict[str, torch.Tensor]], dict]:
        """``({name: tensors}, meta)``; ``CorruptEntry`` if any file is missing, altered, a link,
        outside the entry, or declares more than it holds."""
        if self.path.is_symlink():
            raise CorruptEntry(f"{self.path}: expected the entry's folder, found a symbolic link")
        meta = safe_read.read_json(self.path / "meta.json", CorruptEntry, folder=self.path)
        files = meta.get("files") if isinstance(meta, dict) else None
        if not isinstance(files, dict) or not all(isinstance(v, str) for v in files.values()):
            safe_read.fail(CorruptEntry, self.path / "meta.json", "files", "an object of name: sha256",
                           repr(files)[:80])
        out = {}
        for name, sha in files.items():
            if not _FILE_NAME.fullmatch(name):
                safe_read.fail(CorruptEntry, self.path / "meta.json", "files", "plain file names", repr(name)[:80])
            f = safe_read.regular_file(self.path / f"{name}.safetensors", self.path, CorruptEntry, name)
            if sha256_file(f) != sha:
                raise CorruptEntry(f"{f}: field 'files.{name}': its sha256 does not match meta.json")
            safe_read.check_safetensors(f, CorruptEntry)
            try:
                out[name] = load_file(f)
            except Exception as e:  # safetensors raises its own error types; all mean the same here
                raise CorruptEntry(f"{f}: not readable as safetensors ({type(e).__name__}: {e})") from None
        return out, meta

    def save(self, tensors: dict[str, dict[str, torch.Tensor]], meta: dict) -> None:
        """Write all files to a temporary folder, then move it into place in one rename."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=self.path.parent, prefix=f".{self.key}.tmp-"))
        try:
            files = {}
            for name, tdict in tensors.items():
                f = tmp / f"{name}.safetensors"
                save_file({k: v.detach().contiguous() for k, v in tdict.items()}, f)
                files[name] = sha256_file(f)
            meta = {**meta, "numerics": numerics.numerics_record(), "files": files}
            (tmp / "meta.json").write_text(json.dumps(to_jsonable(meta), indent=1))
            shutil.rmtree(self.path, ignore_errors=True)
            os.replace(tmp, self.path)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def locked(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on the file ``path`` (made if absent) for the block: a second process asking
    for it waits. The operating system releases it when its holder dies, so a killed run leaves no lock."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def load_or_build(entry: Entry, build: Callable[[Path], tuple[dict, dict]]):
    """The entry's contents, building (and saving) them first if absent or corrupt.

    ``build(checkpoint_dir)`` returns ``(tensors, meta)``; it may checkpoint into that folder so that an
    interrupted build resumes. Two processes asking for the same entry do not both build it: the
    second waits on a lock file and then loads what the first saved. Returns ``(tensors, meta, built)``."""
    note_use(entry.kind, entry.key)
    with locked(entry.path.with_name(entry.key + ".lock")):
        return _load_or_build_locked(entry, build)


def _load_or_build_locked(entry: Entry, build):
    if entry.exists():
        try:
            tensors, meta = entry.load()
            return tensors, meta, False
        except CorruptEntry as e:
            quarantine([entry.path], cache_dir() / "quarantine" / entry.kind,
                       f"cache entry {entry.kind}/{entry.key} is corrupt, rebuilding it: {e}")
    numerics.check()  # training starts here: refuse kernels other than those asked for
    entry.checkpoint_dir.mkdir(parents=True, exist_ok=True)
    tensors, meta = build(entry.checkpoint_dir)
    entry.save(tensors, meta)
    shutil.rmtree(entry.checkpoint_dir, ignore_errors=True)
    tensors, meta = entry.load()
    return tensors, meta, True


def save_checkpoint(path: Path, state: dict) -> None:
    """Atomically write ``state`` (tensors, numbers, strings, lists, dicts) and its sha256."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    sha = sha256_file(tmp)
    os.replace(tmp, path)
    side = path.with_name(path.name + ".sha256")
    side_tmp = side.with_name(side.name + ".tmp")
    side_tmp.write_text(sha + "\n")
    os.replace(side_tmp, side)


def load_checkpoint(path: Path, owner: bool = True) -> dict | None:
    """The checkpoint at ``path``, or ``None`` if there is none. One that fails its checksum, is a
    link, or cannot be read as tensors and plain containers is quarantined (moved aside into
    ``quarantine/`` beside it, with its reason) and reported, and the caller starts over. A reader that is
    not the loop writing it (``owner=False``: an inventory looking while a run goes on, which may read
    between the file's replacement and its sidecar's) gets ``None`` and moves nothing."""
    path = Path(path)
    side = path.with_name(path.name + ".sha256")
    if not (path.exists() or path.is_symlink()) or not (side.exists() or side.is_symlink()):
        return None
    try:
        return _read_checkpoint(path, side)
    except CorruptCheckpoint as e:
        if owner:
            quarantine([path, side], path.parent / "quarantine", f"{e}; starting over")
        return None


def _read_checkpoint(path: Path, side: Path) -> dict:
    want = safe_read.read_capped(side, CorruptCheckpoint, cap=1024, folder=path.parent).decode("ascii", "replace")
    safe_read.regular_file(path, path.parent, CorruptCheckpoint)
    if sha256_file(path) != want.strip():
        raise CorruptCheckpoint(f"{path}: field '<sha256>': expected {want.strip()[:64]!r} (its sidecar), "
                                "found another checksum")
    safe_read.check_torch_zip(path, CorruptCheckpoint)
    try:
        state = torch.load(path, weights_only=True)
    except Exception as e:  # torch raises many types for a bad archive or a refused global
        raise CorruptCheckpoint(f"{path}: not readable as tensors and plain containers ({type(e).__name__}: "
                                f"{str(e)[:200]})") from None
    if not isinstance(state, dict):
        raise CorruptCheckpoint(f"{path}: field '<top level>': expected a dict, found {type(state).__name__}")
    return state
