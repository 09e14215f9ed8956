"""carry: a profile's cache packed into the repository and restored on another machine."""

from __future__ import annotations

import json

import pytest
import torch

from flair_lib.artifact import cli
from flair_lib.artifact.catalogue import carry
from flair_lib.artifact.profiles import get_profile
from flair_lib.base.cache import Entry, load_checkpoint, save_checkpoint

SMOKE = get_profile("smoke")
RUN = "0123456789abcdef01234567"  # a lifelong run's key, listed beside the inventory's own rows


@pytest.fixture
def machine(tmp_path, monkeypatch):
    """A cache with one made entry (smoke's IP expert), one half-made (its skills' checkpoint) and a lifelong
    run's checkpoint, and a carry folder, both under ``tmp_path``. Returns (tmp_path, expert, skills, run)."""
    from flair_lib.artifact import experiments
    from flair_lib.artifact.catalogue import inventory

    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(carry, "carry_dir", lambda P: tmp_path / "repo" / "carry" / P.name)
    real = inventory.artefacts
    monkeypatch.setattr(inventory, "artefacts", lambda p: real(p) + [{"kind": "lifelong", "name": "run", "key": RUN,
                                                                      "state": "", "where": ""}])
    key = {r["kind"]: r["key"] for r in real(SMOKE) if r["name"] == "inverted_pendulum"}
    expert, skills = Entry("expert", key["expert"]), Entry("skills", key["skills"])
    expert.save({"policy": {"w": torch.arange(6.0).reshape(2, 3)}}, {"what": "test"})
    save_checkpoint(skills.checkpoint_dir / "training.pt", {"iteration": 7, "w": torch.ones(3)})
    run = experiments.checkpoint_path(RUN)
    save_checkpoint(run, {"learner": {"records": [{"decision": "new strategy"}]}})
    return tmp_path, expert, skills, run


def test_pack_then_unpack_restores_entries_and_lifelong_checkpoints_on_an_empty_cache(machine, monkeypatch):
    tmp, expert, skills, run = machine
    m = carry.pack(SMOKE)
    assert sorted(m["units"]) == sorted([f"expert/{expert.key}", f"skills/{skills.key}.work", f"lifelong/{RUN}.pt",
                                         f"lifelong/{RUN}.pt.sha256"])
    assert m["left_out"] == {}
    monkeypatch.setenv("FLAIR_CACHE", str(tmp / "new_machine"))
    assert sorted(carry.unpack(SMOKE)) == sorted(m["units"])
    tensors, meta = Entry("expert", expert.key).load()  # checked against its meta.json as any entry
    assert torch.equal(tensors["policy"]["w"], torch.arange(6.0).reshape(2, 3)) and meta["what"] == "test"
    from flair_lib.artifact import experiments

    assert load_checkpoint(experiments.checkpoint_path(RUN))["learner"]["records"][0]["decision"] == "new strategy"
    assert load_checkpoint(Entry("skills", skills.key).checkpoint_dir / "training.pt")["iteration"] == 7
    assert carry.unpack(SMOKE) == []  # nothing absent any more


def test_unpack_keeps_what_the_cache_already_has(machine):
    tmp, expert, skills, run = machine
    carry.pack(SMOKE)
    save_checkpoint(run, {"learner": {"records": [{}, {}]}})  # further along
    assert carry.unpack(SMOKE) == []
    assert len(load_checkpoint(run)["learner"]["records"]) == 2


def test_an_altered_carried_file_is_refused_by_name_before_anything_is_copied(machine, monkeypatch):
    tmp, expert, skills, run = machine
    carry.pack(SMOKE)
    f = carry.carry_dir(SMOKE) / f"lifelong/{RUN}.pt"
    f.write_bytes(f.read_bytes() + b"x")
    monkeypatch.setenv("FLAIR_CACHE", str(tmp / "new_machine"))
    with pytest.raises(carry.CarryError, match=f"{RUN}.pt: its sha256 does not match"):
        carry.unpack(SMOKE)
    assert not (tmp / "new_machine").exists()


@pytest.mark.parametrize("field, value, says", [
    ("units", ["../../etc"], "expected a path inside the cache"),
    ("files", {"/abs/x": "0" * 64}, "expected a path inside the cache"),
    ("files", {"x": "not a sha"}, "field 'files'"),
])
def test_a_malformed_manifest_names_its_field(machine, field, value, says):
    carry.pack(SMOKE)
    path = carry.carry_dir(SMOKE) / carry.MANIFEST
    m = json.loads(path.read_text())
    path.write_text(json.dumps({**m, field: value}))
    with pytest.raises(carry.CarryError, match=says):
        carry.unpack(SMOKE)


def test_pack_refuses_more_than_the_cap(machine, monkeypatch):
    monkeypatch.setattr(carry, "MAX_BYTES", 10)
    with pytest.raises(carry.CarryError, match="above the"):
        carry.pack(SMOKE)
    assert not carry.carry_dir(SMOKE).exists()


def test_a_command_that_makes_a_profile_restores_its_carry_first(machine, monkeypatch, capsys):
    tmp, expert, skills, run = machine
    carry.pack(SMOKE)
    monkeypatch.setenv("FLAIR_CACHE", str(tmp / "new_machine"))
    ran = []
    monkeypatch.setattr(cli, "_cmd_lifelong", lambda args: ran.append(Entry("expert", expert.key).exists()) or 0)
    assert cli.main(["lifelong", "--domain", "inverted_pendulum", "--profile", "smoke"]) == 0
    assert ran == [True] and "restored 4 items" in capsys.readouterr().err


def test_an_item_over_the_unit_cap_is_left_out_and_named(machine, monkeypatch):
    tmp, expert, skills, run = machine
    save_checkpoint(run, {"learner": {"records": [], "buffer": torch.zeros(100_000)}})  # 400 kB; the others 1 kB
    monkeypatch.setattr(carry, "MAX_UNIT_BYTES", 100_000)
    m = carry.pack(SMOKE)
    assert sorted(m["units"]) == sorted([f"expert/{expert.key}", f"skills/{skills.key}.work"])
    assert list(m["left_out"]) == [f"lifelong/{RUN}.pt"] and "over" in m["left_out"][f"lifelong/{RUN}.pt"]


def test_an_item_with_a_file_over_the_file_cap_is_left_out_and_named(machine, monkeypatch):
    tmp, expert, skills, run = machine
    save_checkpoint(run, {"learner": {"records": [], "buffer": torch.zeros(100_000)}})  # one 400 kB file
    monkeypatch.setattr(carry, "MAX_FILE_BYTES", 100_000)  # the unit cap (10 MiB) admits it
    m = carry.pack(SMOKE)
    assert f"lifelong/{RUN}.pt" not in m["units"] and f"expert/{expert.key}" in m["units"]
    assert "a file" in m["left_out"][f"lifelong/{RUN}.pt"]


def test_a_build_that_has_not_checkpointed_yet_is_not_an_item(machine, monkeypatch):
    from flair_lib.artifact.catalogue import inventory

    Entry("expert", "0" * 24).checkpoint_dir.mkdir(parents=True)  # load_or_build's folder, still empty
    listed = inventory.artefacts
    monkeypatch.setattr(inventory, "artefacts",
                        lambda p: listed(p) + [{"kind": "expert", "name": "x", "key": "0" * 24, "where": ""}])
    assert not any("0" * 24 in u for u in carry.pack(SMOKE)["units"])


def test_a_carried_item_whose_key_the_code_no_longer_makes_is_left_and_said(machine, monkeypatch, capsys):
    """A carry packed before a re-key restores only what the code still names; the rest stays in the carry."""
    from flair_lib.artifact.catalogue import inventory

    tmp, expert, skills, run = machine
    carry.pack(SMOKE)
    listed = inventory.artefacts
    monkeypatch.setattr(inventory, "artefacts",  # the expert's key has changed since the pack
                        lambda p: [r for r in listed(p) if r["key"] != expert.key])
    monkeypatch.setenv("FLAIR_CACHE", str(tmp / "new_machine"))
    skipped = []
    assert sorted(carry.unpack(SMOKE, skipped)) == sorted([f"skills/{skills.key}.work", f"lifelong/{RUN}.pt",
                                                           f"lifelong/{RUN}.pt.sha256"])
    assert skipped == [f"expert/{expert.key}"] and not Entry("expert", expert.key).exists()
    monkeypatch.setenv("FLAIR_CACHE", str(tmp / "third_machine"))
    cli._unpack("smoke", quiet=True)
    err = capsys.readouterr().err
    assert "restored 3 items" in err and f"left 1 item whose key the code no longer makes (e.g. expert/{expert.key})" \
        in err
