"""One checkpoint helper for every resumable loop (flair_lib.base.resume)."""

from __future__ import annotations

import pytest
import torch

from flair_lib.base.cache import save_checkpoint
from flair_lib.base.resume import Checkpoint, CheckpointMismatch
from flair_lib.rl import training


def test_a_run_reads_back_its_own_state_without_the_meta(tmp_path):
    ck = Checkpoint(tmp_path / "ck.pt", {"iterations": 5, "config": {"lr": 0.1}}, "training")
    assert ck.load() is None
    ck.save({"iteration": 3, "w": torch.ones(2)})
    state = Checkpoint(tmp_path / "ck.pt", {"iterations": 5, "config": {"lr": 0.1}}, "training").load()
    assert set(state) == {"iteration", "w"} and state["iteration"] == 3


@pytest.mark.parametrize("meta, field, want, found", [
    ({"iterations": 6, "config": {"lr": 0.1}}, "meta.iterations", "6", "5"),
    ({"iterations": 5, "config": {"lr": 0.2}}, "meta.config.lr", "0.2", "0.1"),
    ({"iterations": 5, "config": {"lr": 0.1}, "seed": 1}, "meta.seed", "1", "'<absent>'"),
])
def test_another_runs_checkpoint_is_refused_naming_the_field_and_kept(tmp_path, meta, field, want, found):
    Checkpoint(tmp_path / "ck.pt", {"iterations": 5, "config": {"lr": 0.1}}, "training").save({"iteration": 3})
    with pytest.raises(CheckpointMismatch) as e:
        Checkpoint(tmp_path / "ck.pt", meta, "AIRL training").load()
    assert f"ck.pt: a checkpoint of another AIRL training: field '{field}': expected {want}, found {found}; " \
           "delete the file" in str(e.value)
    assert (tmp_path / "ck.pt").exists()


def test_a_checkpoint_from_before_the_meta_is_taken_as_its_runs_and_gains_it_at_the_next_save(tmp_path):
    save_checkpoint(tmp_path / "ck.pt", {"iteration": 2})
    ck = Checkpoint(tmp_path / "ck.pt", {"iterations": 5}, "training")
    assert ck.load() == {"iteration": 2}
    ck.save({"iteration": 3})
    with pytest.raises(CheckpointMismatch):
        Checkpoint(tmp_path / "ck.pt", {"iterations": 9}, "training").load()


def test_no_path_saves_nothing_and_meta_is_not_a_state_field(tmp_path):
    ck = Checkpoint(None, {"a": 1}, "training")
    ck.save({"x": 1})
    assert ck.load() is None
    with pytest.raises(ValueError, match="'meta' is the checkpoint's own"):
        ck.save({"meta": 1})
    assert [d for d in range(1, 8) if Checkpoint.due(d, 7, 3)] == [3, 6, 7]


class _Counter:
    def __init__(self):
        self.w = 0

    def iteration(self, i):
        self.w += 1
        return {"return": float(self.w)}

    def state(self):
        return {"w": self.w}

    def load_state(self, state):
        self.w = int(state["w"])


def test_training_resumes_its_own_run_and_may_continue_it_to_a_longer_total(tmp_path):
    ck = tmp_path / "checkpoint.pt"
    training.run(_Counter(), 4, ck, every=2, progress=False)
    t = _Counter()
    assert len(training.run(t, 4, ck, every=2, progress=False)) == 4 and t.w == 4  # loaded, nothing run again
    t = _Counter()
    assert len(training.run(t, 6, ck, every=2, progress=False)) == 6 and t.w == 6  # 4 loaded, 2 more run


_TRY = "import fcntl, sys; f = open(sys.argv[1], 'w')\ntry:\n    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)\n" \
       "except BlockingIOError:\n    sys.exit(1)"


def _free(path) -> bool:
    """Whether another process could take the lock on ``path`` now."""
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", _TRY, str(path)]).returncode == 0


def test_a_lock_holds_other_processes_off_until_its_block_ends(tmp_path):
    from flair_lib.base.cache import locked

    with locked(tmp_path / "a" / "run.lock"):
        assert not _free(tmp_path / "a" / "run.lock")
    assert _free(tmp_path / "a" / "run.lock")


def test_a_lifelong_run_holds_its_lock_while_it_trains(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from flair_lib.artifact import experiments
    from flair_lib.artifact.profiles import get_profile

    ck = tmp_path / "lifelong" / "k.pt"
    monkeypatch.setattr(experiments, "_lifelong_run", lambda P, spec: (None, [0], None, 0, "k", ck))
    held = []
    monkeypatch.setattr(experiments, "run", lambda *a, **k: held.append(not _free(ck.with_suffix(".lock"))) or
                        SimpleNamespace())
    experiments.lifelong(get_profile("smoke"), experiments.LifelongSpec("inverted_pendulum"), progress=False)
    assert held == [True] and _free(ck.with_suffix(".lock"))
