"""Every reader under hostile input: truncation, byte flips, header edits, wrong dtypes and shapes,
duplicate members, oversized declarations and links. Each must end in the reader's own error type
(or read a file that is still valid), allocate no more than the file allows, and change nothing on
disk except what its quarantine moves aside (kept whole).

Examples per test: ``HYPOTHESIS_PROFILE=fuzz`` (``make fuzz``) runs many more than ``make test``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import shutil
import struct
import tempfile
import tracemalloc
import warnings
import zipfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import make_demoset
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flair_lib.artifact.claims import ClaimsError, load_claims
from flair_lib.artifact.cli import main as cli
from flair_lib.artifact.results import ResultsFormatError, load_results
from flair_lib.base import provenance
from flair_lib.base.cache import CorruptEntry, Entry, load_checkpoint, load_or_build, save_checkpoint
from flair_lib.base.files import sha256_file
from flair_lib.data import DataFormatError, load_demoset, save_demoset
from flair_lib.data.flair_pickle import safe_load_pickle

settings.register_profile("ci", max_examples=12, deadline=None, derandomize=True, database=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("fuzz", max_examples=400, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

MB = 1 << 20


def _tree(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): sha256_file(p) for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.is_symlink()}


@contextmanager
def _allocates_at_most(limit: int):
    """numpy and Python allocations during the block stay below ``limit`` bytes (tracemalloc sees
    both; numpy reports its buffers to it)."""
    tracemalloc.start()
    try:
        yield
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < limit, f"peak allocation {peak} bytes, more than {limit}"


# -- mutations of a file's bytes -------------------------------------------------------------------

@st.composite
def mutated(draw, data: bytes) -> bytes:
    """``data`` truncated, with bytes flipped, or with a run of bytes overwritten."""
    kind = draw(st.sampled_from(["truncate", "flip", "overwrite"]))
    b = bytearray(data)
    if kind == "truncate":
        return bytes(b[: draw(st.integers(0, len(b) - 1))])
    if kind == "flip":
        for i in draw(st.lists(st.integers(0, len(b) - 1), min_size=1, max_size=8)):
            b[i] ^= draw(st.integers(1, 255))
        return bytes(b)
    at = draw(st.integers(0, len(b) - 1))
    run = draw(st.binary(min_size=1, max_size=16))
    b[at : at + len(run)] = run
    return bytes(b)


def _npy(arr: np.ndarray, shape: tuple | None = None, descr: str | None = None) -> bytes:
    """An .npy member of ``arr``'s bytes whose header may declare another ``shape`` or dtype."""
    from numpy.lib import format as npformat

    out = io.BytesIO()
    npformat.write_array_header_1_0(out, {"descr": descr or npformat.dtype_to_descr(arr.dtype),
                                          "fortran_order": False, "shape": arr.shape if shape is None else shape})
    out.write(np.ascontiguousarray(arr).tobytes())
    return out.getvalue()


def _write_npz(path: Path, members: list[tuple[str, bytes]]) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns on duplicate names, which is the point
        with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, data in members:
                zf.writestr(name, data)


def _reseal(folder: Path) -> None:
    """Make the manifest's checksum match the arrays again, as a hostile writer would."""
    man = json.loads((folder / "manifest.json").read_text())
    man["arrays"]["sha256"] = sha256_file(folder / "arrays.npz")
    (folder / "manifest.json").write_text(json.dumps(man))


@pytest.fixture(scope="module")
def dataset():
    with tempfile.TemporaryDirectory() as tmp:
        yield save_demoset(make_demoset(), Path(tmp) / "d")


def _load_dataset_or_fail(folder: Path) -> None:
    before = _tree(folder)
    size = sum((folder / f).stat().st_size for f in before)
    try:
        with _allocates_at_most(64 * size + 64 * MB):
            load_demoset(folder)
    except DataFormatError as e:
        assert str(folder) in str(e)
    assert _tree(folder) == before


# -- datasets (manifest.json + arrays.npz) ---------------------------------------------------------

@given(data=st.data(), target=st.sampled_from(["arrays.npz", "manifest.json"]))
def test_dataset_with_a_mutated_file(dataset, data, target):
    raw = (dataset / target).read_bytes()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(shutil.copytree(dataset, Path(tmp) / "d"))
        (d / target).write_bytes(data.draw(mutated(raw)))
        if target == "arrays.npz":
            _reseal(d)  # so the archive's own checks decide, not the checksum
        _load_dataset_or_fail(d)


@given(shape=st.lists(st.integers(0, 1 << 40), min_size=1, max_size=4),
       field=st.sampled_from(["observations", "actions", "demo_index"]))
def test_dataset_member_declaring_another_shape(dataset, shape, field):
    with np.load(dataset / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(shutil.copytree(dataset, Path(tmp) / "d"))
        members = [(f"{k}.npy", _npy(v, tuple(shape) if k == field else None)) for k, v in arrays.items()]
        _write_npz(d / "arrays.npz", members)
        _reseal(d)
        if tuple(shape) == arrays[field].shape:
            load_demoset(d)
        else:
            with pytest.raises(DataFormatError, match=f"field '{field}.npy'"):
                _load_dataset_or_fail(d)
                load_demoset(d)


@given(descr=st.sampled_from(["<f8", "<i4", "|b1", "<c16", "|S4", "<U3", "<f2", ">f4", "|u1", "<m8[s]"]),
       field=st.sampled_from(["observations", "actions", "demo_index", "rewards"]),
       duplicate=st.booleans())
def test_dataset_with_wrong_dtypes_and_duplicate_members(dataset, descr, field, duplicate):
    with np.load(dataset / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(shutil.copytree(dataset, Path(tmp) / "d"))
        bad = np.zeros(arrays["demo_index"].shape if field == "rewards" else arrays[field].shape, dtype=descr)
        members = [(f"{k}.npy", _npy(v)) for k, v in arrays.items() if k != field] + [(f"{field}.npy", _npy(bad))]
        if duplicate:
            members.append(("observations.npy", _npy(arrays["observations"])))
        _write_npz(d / "arrays.npz", members)
        _reseal(d)
        if field in ("observations", "actions") and descr[1] in "fiu" and not duplicate:
            load_demoset(d)  # a real dtype of the right shape is a valid file
        else:
            with pytest.raises(DataFormatError):
                _load_dataset_or_fail(d)
                load_demoset(d)


def test_enormous_declared_shape_is_refused_by_data_check_naming_file_and_field(dataset, tmp_path, capsys):
    d = Path(shutil.copytree(dataset, tmp_path / "d"))
    with np.load(d / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    members = [(f"{k}.npy", _npy(v, (1 << 22, 1 << 20, 8) if k == "observations" else None)) for k, v in arrays.items()]
    _write_npz(d / "arrays.npz", members)  # 29 TiB declared over a few kB
    _reseal(d)
    assert cli(["data", "check", str(d)]) == 1
    err = capsys.readouterr().err
    assert str(d / "arrays.npz") in err and "'observations.npy'" in err and "declaring" in err
    assert err.count("\n") == 1  # one line, no traceback


@pytest.mark.parametrize("which", ["arrays.npz", "manifest.json", "folder"])
def test_links_are_refused(dataset, tmp_path, capsys, which):
    outside = Path(shutil.copytree(dataset, tmp_path / "outside"))
    d = Path(shutil.copytree(dataset, tmp_path / "d"))
    if which == "folder":
        shutil.rmtree(d)
        d.symlink_to(outside)
    else:
        (d / which).unlink()
        (d / which).symlink_to(outside / which)
    with pytest.raises(DataFormatError, match="symbolic link"):
        load_demoset(d)
    assert cli(["data", "check", str(d)]) == 1 and "symbolic link" in capsys.readouterr().err
    assert _tree(outside) == _tree(dataset)


# -- the restricted unpickler (the authors' files) -------------------------------------------------

_PICKLE = pickle.dumps([{"observations": [np.arange(8, dtype=np.float32)] * 4,
                         "actions": [np.zeros((1, 2), np.float32)] * 4}], protocol=2)


def _unpickle_or_fail(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "x.pkl"
        p.write_bytes(data)
        try:
            with _allocates_at_most(64 * len(data) + 64 * MB):
                safe_load_pickle(p)
        except DataFormatError as e:
            assert str(p) in str(e)
        assert p.read_bytes() == data


@given(data=st.data())
def test_pickle_mutated(data):
    _unpickle_or_fail(data.draw(mutated(_PICKLE)))


@given(n=st.integers(1 << 31, 1 << 62))
def test_pickle_declaring_enormous_lengths(n):
    _unpickle_or_fail(b"\x80\x04\x8e" + struct.pack("<Q", n) + b"abc")  # BINBYTES8 of n bytes, 3 present
    _unpickle_or_fail(b"\x80\x02X" + struct.pack("<I", n & 0xFFFFFFFF) + b"abc")  # BINUNICODE
    reconstruct = (b"\x80\x02cnumpy.core.multiarray\n_reconstruct\nq\x00cnumpy\nndarray\nq\x01J" +
                   struct.pack("<i", min(n, 2**31 - 1)) + b"\x85cnumpy\ndtype\nX\x02\x00\x00\x00f8\x85R\x87R.")
    _unpickle_or_fail(reconstruct)  # _reconstruct(ndarray, (n,), dtype('f8')): refused before allocating
    call_ndarray = b"\x80\x02cnumpy\nndarray\nJ" + struct.pack("<i", min(n, 2**31 - 1)) + b"\x85R."
    _unpickle_or_fail(call_ndarray)  # ndarray((n,)) directly


# -- cache entries (safetensors + meta.json) -------------------------------------------------------

def _build(_):
    return {"policy": {"w": torch.arange(64, dtype=torch.float32).reshape(8, 8)}}, {"note": "x"}


@given(data=st.data(), target=st.sampled_from(["policy.safetensors", "meta.json"]), reseal=st.booleans())
def test_cache_entry_mutated_is_quarantined_and_rebuilt(data, target, reseal):
    with tempfile.TemporaryDirectory() as tmp, pytest.MonkeyPatch.context() as mp:
        mp.setenv("FLAIR_CACHE", tmp)
        mp.setattr(provenance, "_USED", [])  # kind 'thing' must not reach later runs' provenance
        entry = Entry("thing", "k1", Path(tmp))
        load_or_build(entry, _build)
        f = entry.path / target
        good = f.read_bytes()
        bad = data.draw(mutated(good))
        f.write_bytes(bad)
        resealed = reseal and target == "policy.safetensors"
        if resealed:  # as a hostile writer would: the header checks, not the checksum, decide
            meta = json.loads((entry.path / "meta.json").read_text())
            meta["files"]["policy"] = hashlib.sha256(bad).hexdigest()
            (entry.path / "meta.json").write_text(json.dumps(meta))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            tensors, _, _ = load_or_build(entry, _build)
        if not caught and resealed:  # a valid file with other numbers: nothing can tell
            assert tensors["policy"]["w"].shape == (8, 8)
        else:
            assert torch.equal(tensors["policy"]["w"], _build(None)[0]["policy"]["w"])
        quarantined = list((Path(tmp) / "quarantine" / "thing").glob("*/k1"))
        if caught:  # reported once, and the bad copy kept whole beside its reason
            assert len([w for w in caught if "corrupt" in str(w.message)]) == 1
            assert len(quarantined) == 1 and (quarantined[0] / target).exists()
            assert (quarantined[0].parent / "reason.txt").read_text().strip()


@pytest.mark.parametrize("hostile", ["link", "outside name", "header length"])
def test_cache_entry_hostile_is_quarantined(hostile, tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path))
    monkeypatch.setattr(provenance, "_USED", [])
    entry = Entry("thing", "k1", tmp_path)
    load_or_build(entry, _build)
    f = entry.path / "policy.safetensors"
    meta = json.loads((entry.path / "meta.json").read_text())
    if hostile == "link":
        outside = tmp_path / "elsewhere.safetensors"
        shutil.copy(f, outside)
        f.unlink()
        f.symlink_to(outside)
    elif hostile == "outside name":
        meta["files"] = {"../../elsewhere": meta["files"]["policy"]}
    else:
        data = bytearray(f.read_bytes())
        data[:8] = struct.pack("<Q", 1 << 50)
        f.write_bytes(bytes(data))
        meta["files"]["policy"] = hashlib.sha256(bytes(data)).hexdigest()
    (entry.path / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(CorruptEntry):
        entry.load()
    with pytest.warns(UserWarning, match="corrupt"):
        load_or_build(entry, _build)
    assert entry.load()[0]["policy"]["w"].shape == (8, 8)


# -- training and lifelong checkpoints -------------------------------------------------------------

@given(data=st.data(), reseal=st.booleans())
def test_checkpoint_mutated_is_quarantined_and_training_starts_over(data, reseal):
    with tempfile.TemporaryDirectory() as tmp:
        ck = Path(tmp) / "run" / "checkpoint.pt"
        save_checkpoint(ck, {"iteration": 3, "weights": torch.ones(16), "records": [{"a": 1}]})
        bad = data.draw(mutated(ck.read_bytes()))
        ck.write_bytes(bad)
        if reseal:
            ck.with_name("checkpoint.pt.sha256").write_text(hashlib.sha256(bad).hexdigest() + "\n")
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            state = load_checkpoint(ck)
        if state is None:
            (moved,) = list((ck.parent / "quarantine").glob("*/checkpoint.pt"))
            assert moved.read_bytes() == bad and not ck.exists()
        else:
            assert isinstance(state, dict)


def test_checkpoint_hostile_pickle_and_link_are_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (os.system, ("touch pwned",))

    ck = tmp_path / "checkpoint.pt"
    torch.save({"x": Evil()}, ck)
    ck.with_name("checkpoint.pt.sha256").write_text(sha256_file(ck) + "\n")
    with pytest.warns(UserWarning, match="not readable"):
        assert load_checkpoint(ck) is None
    assert not (tmp_path / "pwned").exists()
    good = tmp_path / "elsewhere" / "c.pt"
    save_checkpoint(good, {"iteration": 1})
    link = tmp_path / "linked.pt"
    link.symlink_to(good)
    shutil.copy(good.with_name("c.pt.sha256"), tmp_path / "linked.pt.sha256")
    with pytest.warns(UserWarning, match="symbolic link"):
        assert load_checkpoint(link) is None
    assert load_checkpoint(good) == {"iteration": 1}  # the link's target is untouched


# -- results JSON and claims.toml ------------------------------------------------------------------

def _results_doc() -> bytes:
    return json.dumps({"format": "flair-results", "format_version": 1, "notebook": "n", "profile": "quick",
                       "artefacts": [{"kind": "expert", "key": "k", "version": 1}], "figures": [],
                       "values": {"a": {"b": 1.5}}}).encode()


@given(data=st.data())
def test_results_file_mutated(data):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "n.json"
        bad = data.draw(mutated(_results_doc()))
        p.write_bytes(bad)
        try:
            load_results("n", "quick", root=Path(tmp))
        except ResultsFormatError as e:
            assert str(p) in str(e)
        assert p.read_bytes() == bad


def test_results_file_hostile_shapes(tmp_path):
    for body in (b"[" * 100000 + b"]" * 100000, b'{"format": "flair-results", "format_version": 1, "artefacts": [1]}',
                 b'{"format": "flair-results", "format_version": 1, "values": []}', b"\xff\xfe"):
        (tmp_path / "n.json").write_bytes(body)
        with pytest.raises(ResultsFormatError, match="n.json"):
            load_results("n", "quick", root=tmp_path)
    (tmp_path / "n.json").unlink()
    (tmp_path / "n.json").symlink_to(tmp_path / "elsewhere.json")
    (tmp_path / "elsewhere.json").write_bytes(_results_doc())
    with pytest.raises(ResultsFormatError, match="symbolic link"):
        load_results("n", "quick", root=tmp_path)


_CLAIMS = (b'[[claim]]\nid = "a"\nsource = "s"\ntext = "t"\npaper = 1.5\nnotebook = "n"\nkey = "k"\ntol = 0.1\n'
           b'direction = ["k", "<", 2]\n')


@given(data=st.data())
def test_claims_file_mutated(data):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "claims.toml"
        bad = data.draw(mutated(_CLAIMS))
        p.write_bytes(bad)
        try:
            load_claims(p)
        except ClaimsError as e:
            assert str(p) in str(e)
        assert p.read_bytes() == bad


def test_claims_file_hostile_values(tmp_path):
    p = tmp_path / "claims.toml"
    for edit in (b"paper = inf", b"paper = true", b'id = 3', b'direction = "k < 2"', b"tol = nan"):
        key = edit.split(b" =")[0]
        lines = [ln for ln in _CLAIMS.splitlines() if not ln.startswith(key + b" =")]
        p.write_bytes(b"\n".join(lines + [edit]) + b"\n")
        with pytest.raises(ClaimsError, match="claims.toml"):
            load_claims(p)
    p.write_bytes(b"claim = 3\n")
    with pytest.raises(ClaimsError, match="array of tables"):
        load_claims(p)


def test_a_broken_results_file_stops_the_ledger_and_the_cli_says_which(tmp_path, capsys, monkeypatch):
    from flair_lib.artifact.claims import Claim, ledger

    (tmp_path / "quick").mkdir()
    (tmp_path / "quick" / "n.json").write_bytes(b'{"format": "flair-results", "format_version": 1, "values": 3}')
    claim = Claim(id="a", source="s", text="t", paper=1.0, notebook="n", key="k", tol=0.1)
    with pytest.raises(ResultsFormatError, match="n.json: field 'values'"):
        ledger([claim], results_root=tmp_path)  # the book build calls this: it fails, it does not drop the file
    monkeypatch.setenv("FLAIR_RESULTS", str(tmp_path))
    assert cli(["results", "check"]) == 1
    assert "n.json: field 'values'" in capsys.readouterr().err


def test_a_reader_that_does_not_own_a_checkpoint_moves_nothing(tmp_path):
    """An inventory that reads a run's checkpoint between its replacement and its sidecar's sees None, and the
    run's file stays where the run will write it next."""
    ck = tmp_path / "run.pt"
    save_checkpoint(ck, {"iteration": 1})
    ck.with_name("run.pt.sha256").write_text("0" * 64 + "\n")  # the sidecar not yet replaced
    assert load_checkpoint(ck, owner=False) is None
    assert ck.exists() and not (tmp_path / "quarantine").exists()
    with pytest.warns(UserWarning, match="starting over"):
        assert load_checkpoint(ck) is None
    assert not ck.exists()
