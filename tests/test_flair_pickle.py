"""The importer of the original pickles: faithful on the real file, and never runs code from one."""

from __future__ import annotations

import io
import pickle

import numpy as np
import pytest

from flair_lib.artifact.cli import main as cli
from flair_lib.base.paths import shared_dir
from flair_lib.data import DataFormatError, import_flair_pickle, load_demoset, safe_load_pickle


def test_real_reference_file(reference_pkl):
    ds = import_flair_pickle(reference_pkl, "lunar_lander")
    assert ds.observations.shape == (30, 500, 8)
    assert ds.actions.shape == (30, 500, 2)
    assert ds.trajectories_per_demonstration() == [3] * 10
    npz = shared_dir() / "reference" / "lunar_lander_flair_original.npz"
    with np.load(npz, allow_pickle=False) as z:
        np.testing.assert_array_equal(z["observations"].reshape(30, 500, 8), ds.observations)
        np.testing.assert_array_equal(z["actions"].reshape(30, 500, 2), ds.actions)
    assert ds.provenance["imported_sha256"] == "d274f9b4122619e9a689ae66d9b890cba5bddf58051b2ce72e6006f0ab12bbbc"


def test_cli_import_then_check(tmp_path, reference_pkl):
    out = tmp_path / "ll"
    assert cli(["data", "import-flair-pickle", str(reference_pkl), "--domain", "lunar_lander", "--out", str(out)]) == 0
    assert cli(["data", "check", str(out)]) == 0
    assert load_demoset(out).n_demonstrations == 10
    # a second import without --overwrite refuses and leaves the data alone
    before = (out / "arrays.npz").read_bytes()
    assert cli(["data", "import-flair-pickle", str(reference_pkl), "--domain", "lunar_lander", "--out", str(out)]) == 1
    assert (out / "arrays.npz").read_bytes() == before


class _Boom:
    """Unpickling this would call os.system: the classic malicious pickle."""

    def __reduce__(self):
        import os

        return (os.system, ("touch PWNED",))


def test_refuses_code_execution(tmp_path):
    bad = tmp_path / "evil.pkl"
    bad.write_bytes(pickle.dumps([{"observations": [_Boom()], "actions": []}]))
    with pytest.raises(DataFormatError, match=r"refusing to load '(posix|os)\.system'"):
        safe_load_pickle(bad)
    assert not (tmp_path / "PWNED").exists()


def test_refuses_object_arrays(tmp_path):
    bad = tmp_path / "obj.pkl"
    bad.write_bytes(pickle.dumps([{"observations": np.array([1, "a"], dtype=object), "actions": []}]))
    with pytest.raises(DataFormatError, match="object dtype|refusing"):
        safe_load_pickle(bad)


def test_refuses_other_globals(tmp_path):
    bad = tmp_path / "set.pkl"
    bad.write_bytes(pickle.dumps([{"observations": np.float64(1.0)}]))  # numpy scalar: not admitted
    with pytest.raises(DataFormatError, match="refusing to load"):
        safe_load_pickle(bad)


def test_truncated_pickle(tmp_path, reference_pkl):
    bad = tmp_path / "cut.pkl"
    bad.write_bytes(reference_pkl.read_bytes()[:10_000])
    with pytest.raises(DataFormatError, match="not a plain FLAIR demonstration pickle"):
        safe_load_pickle(bad)


def _write(tmp_path, obj):
    p = tmp_path / "demo.pkl"
    buf = io.BytesIO()
    pickle.dump(obj, buf, protocol=3)
    p.write_bytes(buf.getvalue())
    return p


def test_wrong_dimensions_for_domain(tmp_path):
    obj = [{"observations": [np.zeros(4, np.float32)] * 500, "actions": [np.zeros((1, 2), np.float32)] * 500}]
    with pytest.raises(DataFormatError, match="expected observations of size 8"):
        import_flair_pickle(_write(tmp_path, obj), "lunar_lander")


def test_not_whole_trajectories(tmp_path):
    obj = [{"observations": [np.zeros(8, np.float32)] * 700, "actions": [np.zeros((1, 2), np.float32)] * 700}]
    with pytest.raises(DataFormatError, match="whole number of 500-step trajectories"):
        import_flair_pickle(_write(tmp_path, obj), "lunar_lander")


def test_wrong_top_level(tmp_path):
    with pytest.raises(DataFormatError, match="expected a non-empty list"):
        import_flair_pickle(_write(tmp_path, {"observations": []}), "lunar_lander")
