"""Reading files that may be hostile: no links, nothing outside its folder, declared sizes checked
against the file before anything is allocated, and a cap on what is read.

Every check raises the *caller's* error type (``error``), with one line naming the file, the field,
what was expected and what was found, so each reader keeps its own exception.
"""

from __future__ import annotations

import json
import math
import os
import struct
import tokenize
import zipfile
import zlib
from pathlib import Path
from typing import Any

# what a reader will take in at most; FLAIR_MAX_READ_BYTES raises the array cap for larger sets
TEXT_CAP = 64 << 20  # JSON and TOML documents
ARRAY_CAP = int(os.environ.get("FLAIR_MAX_READ_BYTES", 8 << 30))  # decompressed arrays of one file
HEADER_CAP = 1 << 20  # a safetensors or .npy header
# deflate expands at most 1032:1; a member that declares more is lying about its size
DEFLATE_RATIO = 1032
# what numpy, zipfile and zlib raise on a damaged archive: each reader turns these into its own error
READ_ERRORS = (ValueError, OSError, EOFError, KeyError, TypeError, SyntaxError, OverflowError, MemoryError,
               NotImplementedError, RecursionError, zipfile.BadZipFile, zlib.error, struct.error,
               tokenize.TokenError)  # numpy parses an .npy header's dict with Python's tokenizer


def fail(error: type[Exception], where: Path | str, field: str, expected: str, found: Any) -> None:
    raise error(f"{where}: field '{field}': expected {expected}, found {found}")


def regular_file(path: Path, folder: Path | None, error: type[Exception], field: str = "<file>") -> Path:
    """``path`` if it is a regular file, not a symbolic link, and (when ``folder`` is given) directly
    or deeper inside ``folder``, itself no link; else ``error``."""
    path = Path(path)
    if path.is_symlink():
        fail(error, path, field, "a regular file, not a symbolic link", f"a link to {os.readlink(path)}")
    if folder is not None:
        folder = Path(folder)
        if folder.is_symlink():
            fail(error, folder, "<folder>", "a folder, not a symbolic link", f"a link to {os.readlink(folder)}")
        try:
            path.resolve().relative_to(folder.resolve())
        except ValueError:
            fail(error, path, field, f"a file inside {folder}", f"a path that resolves to {path.resolve()}")
    if not path.is_file():
        fail(error, path, field, "a regular file", "none" if not path.exists() else "something else")
    return path


def read_capped(path: Path, error: type[Exception], cap: int = TEXT_CAP, folder: Path | None = None) -> bytes:
    """The bytes of ``path`` (a regular file, at most ``cap`` bytes)."""
    regular_file(path, folder, error)
    size = path.stat().st_size
    if size > cap:
        fail(error, path, "<size>", f"at most {cap} bytes", f"{size} bytes")
    try:
        return path.read_bytes()
    except OSError as e:
        raise error(f"{path}: cannot read ({e})") from None


def read_json(path: Path, error: type[Exception], cap: int = TEXT_CAP, folder: Path | None = None) -> Any:
    """``path`` parsed as JSON, with ``read_capped``'s checks; non-UTF-8 or invalid JSON is ``error``."""
    data = read_capped(path, error, cap, folder)
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise error(f"{path}: not valid JSON ({type(e).__name__}: {e})") from None


def _open_zip(path: Path, error: type[Exception], what: str) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except (zipfile.LargeZipFile, *READ_ERRORS) as e:
        raise error(f"{path}: not a readable {what} ({type(e).__name__}: {e})") from None


def _member_sizes(path: Path, zf: zipfile.ZipFile, error: type[Exception]) -> list[zipfile.ZipInfo]:
    """The members, after checking names are unique, nothing is encrypted and no member declares
    more bytes than its compressed data can hold."""
    infos = zf.infolist()
    names = [i.filename for i in infos]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        fail(error, path, "members", "unique member names", f"duplicates {dup}")
    total, real = 0, path.stat().st_size
    for i in infos:
        if i.flag_bits & 0x1:
            fail(error, path, i.filename, "an unencrypted member", "an encrypted one")
        if i.compress_type == zipfile.ZIP_STORED:
            limit = i.compress_size
        elif i.compress_type == zipfile.ZIP_DEFLATED:
            limit = DEFLATE_RATIO * i.compress_size + 1024
        else:
            fail(error, path, i.filename, "a stored or deflated member", f"compression method {i.compress_type}")
        if i.compress_size > real or i.file_size > limit:
            fail(error, path, i.filename, f"at most {min(limit, real)} bytes for its {i.compress_size} "
                 "compressed bytes", f"{i.file_size} declared")
        total += i.file_size
    if total > ARRAY_CAP:
        fail(error, path, "members", f"at most {ARRAY_CAP} decompressed bytes (FLAIR_MAX_READ_BYTES)",
             f"{total} declared")
    return infos


def check_npz(path: Path, allowed: set[str], error: type[Exception]) -> None:
    """Before ``np.load``: every member is ``<name>.npy`` with ``name`` in ``allowed``, appears once,
    holds a numeric (non-object) array header, and its declared shape times its item size is
    exactly the bytes the member holds after its header."""
    import numpy as np
    from numpy.lib import format as npformat

    with _open_zip(path, error, ".npz file") as zf:
        for info in _member_sizes(path, zf, error):
            name = info.filename
            if not name.endswith(".npy") or name[:-4] not in allowed:
                fail(error, path, name, f"one of {sorted(a + '.npy' for a in allowed)}", repr(name))
            try:
                with zf.open(info) as f:
                    major, minor = npformat.read_magic(f)
                    read = {(1, 0): npformat.read_array_header_1_0, (2, 0): npformat.read_array_header_2_0}
                    if (major, minor) not in read:
                        fail(error, path, name, "an .npy header of version 1.0 or 2.0", f"{major}.{minor}")
                    shape, _, dtype = read[(major, minor)](f, max_header_size=HEADER_CAP)
                    header = f.tell()
            except error:
                raise
            except READ_ERRORS as e:
                raise error(f"{path}: field '{name}': not a readable .npy member ({type(e).__name__}: {e})") from None
            if not isinstance(dtype, np.dtype) or dtype.hasobject:
                fail(error, path, name, "a numeric dtype", repr(dtype))
            declared = math.prod(int(s) for s in shape) * dtype.itemsize
            if declared != info.file_size - header:
                fail(error, path, name, f"{info.file_size - header} data bytes (what the member holds)",
                     f"shape {tuple(shape)} of {dtype} declaring {declared}")


def check_torch_zip(path: Path, error: type[Exception]) -> None:
    """Before ``torch.load``: the checkpoint is a zip archive whose members' declared sizes fit the
    file (torch stores them uncompressed), so no record asks for more memory than the file has."""
    with _open_zip(path, error, "checkpoint (a zip archive)") as zf:
        _member_sizes(path, zf, error)


_SAFETENSORS_ITEM = {"BOOL": 1, "U8": 1, "I8": 1, "F8_E5M2": 1, "F8_E4M3": 1, "I16": 2, "U16": 2, "F16": 2,
                     "BF16": 2, "I32": 4, "U32": 4, "F32": 4, "I64": 8, "U64": 8, "F64": 8}


def check_safetensors(path: Path, error: type[Exception]) -> None:
    """Before loading: the header length fits the file, the header is a JSON object, and each
    tensor's dtype, shape and byte range agree and lie inside the data."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(8)
        if len(head) < 8:
            fail(error, path, "<header length>", "8 bytes", f"{len(head)}")
        n = int.from_bytes(head, "little")
        if n > min(HEADER_CAP, size - 8):
            fail(error, path, "<header length>", f"at most {min(HEADER_CAP, size - 8)} bytes", n)
        raw = f.read(n)
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise error(f"{path}: field '<header>': not valid JSON ({type(e).__name__})") from None
    if not isinstance(header, dict):
        fail(error, path, "<header>", "a JSON object", type(header).__name__)
    data = size - 8 - n
    for name, t in header.items():
        if name == "__metadata__":
            continue
        if not isinstance(t, dict) or t.get("dtype") not in _SAFETENSORS_ITEM:
            fail(error, path, name, f"a dtype among {sorted(_SAFETENSORS_ITEM)}", repr(t)[:80])
        shape, offs = t.get("shape"), t.get("data_offsets")
        if (not isinstance(shape, list) or not all(isinstance(s, int) and s >= 0 for s in shape)
                or not isinstance(offs, list) or len(offs) != 2 or not all(isinstance(o, int) for o in offs)):
            fail(error, path, name, "a shape of non-negative ints and two data offsets", repr(t)[:80])
        begin, end = offs
        if not 0 <= begin <= end <= data or math.prod(shape) * _SAFETENSORS_ITEM[t["dtype"]] != end - begin:
            fail(error, path, name, f"shape x item size = its byte range, inside the {data} data bytes",
                 f"shape {shape}, offsets {offs}")
