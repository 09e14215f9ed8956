"""The demonstration format: round trip, and a clear error for every kind of bad file."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from conftest import REFERENCE_DATASET, make_demoset

from flair_lib.artifact.cli import main as cli
from flair_lib.data import DataFormatError, load_demoset, save_demoset


def test_round_trip(tmp_path, tiny):
    save_demoset(tiny, tmp_path / "d")
    back = load_demoset(tmp_path / "d")
    np.testing.assert_array_equal(back.observations, tiny.observations)
    np.testing.assert_array_equal(back.actions, tiny.actions)
    assert back.trajectories_per_demonstration() == [2, 2]
    assert back.pooled_states(1).shape == (2 * 500, 8)


def test_save_is_deterministic(tmp_path, tiny):
    save_demoset(tiny, tmp_path / "a")
    save_demoset(tiny, tmp_path / "b")
    assert (tmp_path / "a" / "arrays.npz").read_bytes() == (tmp_path / "b" / "arrays.npz").read_bytes()


def test_never_overwrites_unless_asked(tmp_path, tiny):
    save_demoset(tiny, tmp_path / "d")
    before = (tmp_path / "d" / "arrays.npz").read_bytes()
    other = make_demoset(seed=1)
    with pytest.raises(FileExistsError, match="already exists"):
        save_demoset(other, tmp_path / "d")
    assert (tmp_path / "d" / "arrays.npz").read_bytes() == before
    save_demoset(other, tmp_path / "d", overwrite=True)
    np.testing.assert_array_equal(load_demoset(tmp_path / "d").observations, other.observations)


def test_a_failed_save_keeps_the_old_dataset(tmp_path, tiny):
    save_demoset(tiny, tmp_path / "d")
    bad = make_demoset(seed=2)
    bad.observations[0, 0, 0] = np.nan
    with pytest.raises(DataFormatError):
        save_demoset(bad, tmp_path / "d", overwrite=True)
    np.testing.assert_array_equal(load_demoset(tmp_path / "d").observations, tiny.observations)


@pytest.fixture
def saved(tmp_path, tiny):
    return save_demoset(tiny, tmp_path / "d")


def _edit_manifest(path, **changes):
    man = json.loads((path / "manifest.json").read_text())
    man.update(changes)
    (path / "manifest.json").write_text(json.dumps(man))


def _rewrite_arrays(path, **arrays):
    """Replace arrays and fix the checksum, so that only the content is wrong."""
    from flair_lib.base.files import sha256_file
    from flair_lib.data.format import write_npz_deterministic

    with np.load(path / "arrays.npz") as z:
        current = {k: z[k] for k in z.files}
    current.update(arrays)
    write_npz_deterministic(path / "arrays.npz", current)
    man = json.loads((path / "manifest.json").read_text())
    man["arrays"]["sha256"] = sha256_file(path / "arrays.npz")
    (path / "manifest.json").write_text(json.dumps(man))


def test_wrong_observation_dimension(saved, tiny):
    _rewrite_arrays(saved, observations=np.zeros((4, 500, 7), np.float32))
    with pytest.raises(DataFormatError, match=r"arrays.npz: field 'observations': expected last dimension 8"):
        load_demoset(saved)


def test_manifest_dimension_disagrees_with_domain(saved):
    _edit_manifest(saved, act_dim=4)
    with pytest.raises(DataFormatError, match=r"manifest.json: field 'act_dim': expected 2 for domain 'lunar_lander'"):
        load_demoset(saved)


def test_wrong_horizon(saved):
    _rewrite_arrays(saved, observations=np.zeros((4, 499, 8), np.float32), actions=np.zeros((4, 499, 2), np.float32))
    with pytest.raises(DataFormatError, match=r"field 'observations': expected the fixed horizon 500"):
        load_demoset(saved)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf(saved, tiny, bad):
    act = tiny.actions.copy()
    act[1, 7, 0] = bad
    _rewrite_arrays(saved, actions=act)
    with pytest.raises(DataFormatError, match=r"field 'actions': expected finite values .* at index \[1, 7, 0\]"):
        load_demoset(saved)


def test_truncated_npz(saved):
    from flair_lib.base.files import sha256_file

    data = (saved / "arrays.npz").read_bytes()
    (saved / "arrays.npz").write_bytes(data[: len(data) // 2])
    _edit_manifest(saved, arrays={"file": "arrays.npz", "sha256": sha256_file(saved / "arrays.npz")})
    with pytest.raises(DataFormatError, match=r"arrays.npz: not a readable .npz file"):
        load_demoset(saved)


def test_not_an_npz_at_all(saved):
    from flair_lib.base.files import sha256_file

    (saved / "arrays.npz").write_text("observations,actions\n1,2\n")
    _edit_manifest(saved, arrays={"file": "arrays.npz", "sha256": sha256_file(saved / "arrays.npz")})
    with pytest.raises(DataFormatError, match=r"not a readable .npz file"):
        load_demoset(saved)


def test_checksum_mismatch(saved):
    data = bytearray((saved / "arrays.npz").read_bytes())
    data[-30] ^= 0xFF
    (saved / "arrays.npz").write_bytes(bytes(data))
    with pytest.raises(DataFormatError, match=r"field 'arrays.sha256': checksum mismatch"):
        load_demoset(saved)


def test_unknown_format_version(saved):
    _edit_manifest(saved, format_version=2)
    with pytest.raises(DataFormatError, match=r"field 'format_version': expected 1 .*, got 2"):
        load_demoset(saved)


def test_unknown_domain(saved):
    _edit_manifest(saved, domain="cartpole")
    with pytest.raises(DataFormatError, match=r"field 'domain': expected one of"):
        load_demoset(saved)


def test_manifest_not_json(saved):
    (saved / "manifest.json").write_text("{not json")
    with pytest.raises(DataFormatError, match=r"manifest.json: not valid JSON"):
        load_demoset(saved)


def test_missing_folder(tmp_path):
    with pytest.raises(DataFormatError, match=r"expected a dataset folder"):
        load_demoset(tmp_path / "nope")


def test_counts_must_match_manifest(saved):
    _edit_manifest(saved, trajectories_per_demonstration=[3, 1])
    with pytest.raises(DataFormatError, match=r"field 'trajectories_per_demonstration': expected \[2, 2\]"):
        load_demoset(saved)


def test_mixture_weights_must_be_on_the_simplex(tmp_path, tiny):
    tiny.mixture_weights = np.array([[0.5, 0.6], [1.0, 0.0]])
    with pytest.raises(DataFormatError, match=r"field 'mixture_weights': expected non-negative rows that sum to 1"):
        save_demoset(tiny, tmp_path / "d")


def test_committed_reference_dataset_is_valid():
    ds = load_demoset(REFERENCE_DATASET)
    assert ds.domain == "lunar_lander"
    assert ds.n_demonstrations == 10
    assert ds.trajectories_per_demonstration() == [3] * 10


def test_cli_check_exit_codes(tmp_path, saved, capsys):
    assert cli(["data", "check", str(saved)]) == 0
    shutil.copytree(saved, tmp_path / "bad")
    _edit_manifest(tmp_path / "bad", format_version=9)
    assert cli(["data", "check", str(tmp_path / "bad")]) == 1
    assert "format_version" in capsys.readouterr().err
