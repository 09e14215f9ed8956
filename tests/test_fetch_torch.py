"""``scripts/fetch_torch.py``, what ``make setup`` runs to find torch's CPU wheel: sources in order, hashes
from the lock, a wrong wheel refused and named."""

from __future__ import annotations

import hashlib
import importlib.util
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("fetch_torch", ROOT / "scripts" / "fetch_torch.py")
fetch_torch = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fetch_torch)

REQ = "torch==2.13.0+cpu"
WHEEL = "torch-2.13.0+cpu-cp311-cp311-manylinux_2_28_x86_64.whl"
GOOD, BAD = b"the pinned wheel", b"some other build"


def _hashes():
    return {hashlib.sha256(GOOD).hexdigest()}


def test_the_lock_s_hashes_are_read_per_requirement(tmp_path):
    assert fetch_torch.lock_hashes(ROOT / "environment.lock", REQ)  # the real lock pins torch's wheel
    lock = tmp_path / "environment.lock"
    lock.write_text(f"numpy==2.0 \\\n    --hash=sha256:{'a' * 64} \\\n    --hash=sha256:{'b' * 64}\n    # via x\n"
                    f"{REQ} \\\n    --hash=sha256:{'c' * 64}\n")
    assert fetch_torch.lock_hashes(lock, "numpy==2.0") == {"a" * 64, "b" * 64}
    assert fetch_torch.lock_hashes(lock, REQ) == {"c" * 64}
    with pytest.raises(fetch_torch.FetchError, match=r"environment.lock: field 'scipy==1': expected"):
        fetch_torch.lock_hashes(lock, "scipy==1")


def _download(contents: dict):
    """A stand-in for pip: writes ``contents[index]`` as the wheel, or fails like pip when None."""
    tried = []

    def download(req, dest, index):
        tried.append(index)
        if contents.get(index) is None:
            raise subprocess.CalledProcessError(1, ["pip", "download", req])
        (dest / WHEEL).write_bytes(contents[index])

    return download, tried


def test_the_pytorch_index_is_tried_when_pip_s_own_fails(tmp_path):
    download, tried = _download({fetch_torch.PYTORCH_CPU_INDEX: GOOD})
    whl = fetch_torch.fetch(tmp_path / "wheels", REQ, _hashes(), download=download)
    assert tried == [None, fetch_torch.PYTORCH_CPU_INDEX]
    assert whl == tmp_path / "wheels" / WHEEL and whl.read_bytes() == GOOD
    # a second call finds it in the folder and downloads nothing
    download2, tried2 = _download({})
    assert fetch_torch.fetch(tmp_path / "wheels", REQ, _hashes(), download=download2) == whl and tried2 == []


def test_a_wheel_with_another_hash_is_refused_and_named(tmp_path):
    folder = tmp_path / "wheels"
    download, tried = _download({None: BAD, fetch_torch.PYTORCH_CPU_INDEX: BAD})
    with pytest.raises(fetch_torch.FetchError) as e:
        fetch_torch.fetch(folder, REQ, _hashes(), download=download)
    msg = str(e.value)
    assert f"{WHEEL}: sha256 {hashlib.sha256(BAD).hexdigest()} is not the lock's" in msg and "refused" in msg
    assert "TORCH_WHEEL_DIR" in msg and len(tried) == 2
    assert not list(folder.glob("*.whl"))  # never moved where uv would install it from
    # a wrong wheel already in the folder: named, left in place (not ours to delete), nothing downloaded
    (folder / WHEEL).write_bytes(BAD)
    download, tried = _download({None: GOOD})
    with pytest.raises(fetch_torch.FetchError, match=re.escape(str(folder / WHEEL)) + r": sha256 .* remove the file"):
        fetch_torch.fetch(folder, REQ, _hashes(), download=download)
    assert tried == [] and (folder / WHEEL).read_bytes() == BAD
