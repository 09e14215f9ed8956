"""The experiments' tasks on Ray (``flair_lib.artifact.pipeline.ray_runner``), on a local cluster of 2 CPUs: the same
products as the local runner, a task's own error at once and named, a killed worker retried from its
checkpoint, and artefacts carried back to the driver when the workers have a cache of their own."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import torch

ray = pytest.importorskip("ray")  # in the lock; skipped only where someone removed it


def _weights(model) -> list[torch.Tensor]:
    return [p.detach().clone() for p in model.parameters()]


def test_tasks_on_a_local_ray_cluster(tmp_path, monkeypatch):
    from parallel_tasks import count_with_checkpoint, needs, square, tiny_expert

    from flair_lib.artifact.pipeline import parallel, ray_runner
    from flair_lib.base.cache import Entry
    from flair_lib.rl.experts import ExpertConfig, expert_key, train_expert

    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "driver-cache"))
    # the cluster's workers import the tasks' module as the driver does (they inherit its environment)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv(parallel.RAY_VARIABLE, "local")
    monkeypatch.setenv(parallel.VARIABLE, "2")
    monkeypatch.setattr(ray_runner, "repo_root", lambda: tmp_path)  # task logs under tmp_path/build/tasks
    try:
        # the same products as the local runner, and every task's printed output kept
        tasks = {f"square {x}": {"x": x, "out": str(tmp_path / f"{x}.txt")} for x in range(4)}
        parallel.run_tasks(square, tasks, "squares")
        assert [(tmp_path / f"{x}.txt").read_text() for x in range(4)] == ["0", "1", "4", "9"]
        assert sorted(p.name for p in (tmp_path / "build" / "tasks" / "squares").iterdir()) == [
            f"square_{x}.log" for x in range(4)]
        # a task given first that waits for a slower one is submitted only once that one is done
        chain = {"second": {"before": str(tmp_path / "first"), "out": str(tmp_path / "second")},
                 "first": {"before": str(tmp_path / "0.txt"), "out": str(tmp_path / "first"), "delay": 0.5}}
        parallel.run_tasks(needs, chain, "chain", after={"second": ["first"]})
        assert (tmp_path / "second").read_text() == "done"
        # a task's own error: raised at once, of its own type, naming the task; what finished stays
        with pytest.raises(ValueError, match="expected >= 0") as e:
            parallel.run_tasks(square, {"bad": {"x": -1, "out": str(tmp_path / "bad.txt")}}, "squares")
        assert any("in task bad" in n for n in e.value.__notes__)
        assert (tmp_path / "3.txt").read_text() == "9"
        # a worker that dies mid-task: retried, and the retry resumes from the last checkpoint
        out = tmp_path / "count.json"
        parallel.run_tasks(count_with_checkpoint, {"count": {
            "n": 6, "checkpoint": str(tmp_path / "ck.json"), "out": str(out), "die_at": 3,
            "marker": str(tmp_path / "died")}}, "counting")
        assert (tmp_path / "died").exists() and json.loads(out.read_text()) == {"resumed_from": 3, "reached": 6}
        # workers with a cache of their own: the artefact comes back into the driver's, identical to one
        # trained here
        cfg = ExpertConfig(iterations=3, episodes_per_iteration=2)
        entry = Entry("expert", expert_key("inverted_pendulum", cfg, 5))
        ray_runner.run_tasks(tiny_expert, {"expert": {"seed": 5}}, "experts", "local", 2,
                             worker_env={"FLAIR_CACHE": str(tmp_path / "worker-cache")})
        assert (tmp_path / "worker-cache" / "expert" / entry.key / "meta.json").exists()
        assert entry.exists()  # in the driver's cache now
        carried, _, _ = train_expert("inverted_pendulum", cfg, seed=5, progress=False)  # loads it
        monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "serial-cache"))
        here, _, built = train_expert("inverted_pendulum", cfg, seed=5, progress=False)
        assert built and all(torch.equal(a, b) for a, b in zip(_weights(carried), _weights(here), strict=True))
    finally:
        ray.shutdown()


def test_unpack_refuses_a_path_outside_the_cache(tmp_path, monkeypatch):
    from flair_lib.artifact.pipeline import ray_runner

    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))
    assert ray_runner.unpack({"expert/k/meta.json": b"{}", "expert/k/a.safetensors": b"x"}) == [
        "expert/k/a.safetensors", "expert/k/meta.json"]  # meta.json last: the entry is whole when it appears
    with pytest.raises(ValueError, match="expected a path inside the cache folder"):
        ray_runner.unpack({"../escape.txt": b"x"})
    assert not (tmp_path / "escape.txt").exists()
