"""Bars published by a kernel or a task worker reach the watching process (flair_lib.base.progress)."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time

import pytest

from flair_lib.base import progress

CHILD = """
import time
from flair_lib.base import progress
from flair_lib.base.progress import tqdm
for i in tqdm(range(6), desc="AIRL inverted_pendulum", mininterval=0):
    time.sleep(0.25)
bar = tqdm(range(3), desc="brief", mininterval=0)
for i in bar:
    pass
progress.note("  tasks: arm with_bcd finished (1 of 2)")
"""


@pytest.fixture
def fast(monkeypatch):
    monkeypatch.setattr(progress, "PUBLISH_S", 0.2)


def test_a_childs_bar_and_note_reach_the_watcher(tmp_path):
    out = io.StringIO()
    env = {**os.environ, progress.VARIABLE: str(tmp_path)}
    with progress.Watcher(tmp_path, out=out, live=False, poll_s=0.05):
        subprocess.run([sys.executable, "-c", CHILD], env=env, check=True, capture_output=True)
    lines = out.getvalue().splitlines()
    assert "  tasks: arm with_bcd finished (1 of 2)" in lines
    done = [line for line in lines if line.startswith("  done: AIRL inverted_pendulum: 6/6 it in 0:0")]
    assert len(done) == 1, lines
    assert not any("brief" in line for line in lines), "a bar shorter than PUBLISH_S stays quiet"
    assert not list(tmp_path.iterdir()), "read files are removed"


def test_a_live_bar_shows_the_publishers_progress_and_time_left(tmp_path, fast):
    out = io.StringIO()
    with progress.Watcher(tmp_path, out=out, live=True, poll_s=60) as w, \
            _published(tmp_path):
        bar = progress.tqdm(total=100, desc="MSRD", mininterval=0, file=io.StringIO())
        bar.update(10)
        time.sleep(0.25)
        bar.update(10)  # 20 of 100 after about 0.25 s: about 1 s left
        w.poll()
        shown = out.getvalue()
        assert "MSRD:  20%" in shown and "20/100" in shown
        state = json.loads(next(tmp_path.glob("bar-*.json")).read_text())
        assert state["n"] == 20 and state["total"] == 100 and not state["closed"]
        bar.close()
        w.poll()
    assert "  done: MSRD: 20/100 it in 0:00" in out.getvalue()


def test_without_a_folder_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.delenv(progress.VARIABLE, raising=False)
    monkeypatch.chdir(tmp_path)
    for _ in progress.tqdm(range(3), file=io.StringIO()):
        pass
    progress.note("nobody listens")
    assert not list(tmp_path.iterdir())


def test_an_unwritable_folder_stops_publishing_not_the_work(tmp_path, monkeypatch, fast):
    monkeypatch.setenv(progress.VARIABLE, str(tmp_path / "gone"))
    bar = progress.tqdm(total=3, file=io.StringIO(), mininterval=0)
    time.sleep(0.25)
    bar.update(3)
    bar.close()
    progress.note("lost")
    assert bar.n == 3 and not (tmp_path / "gone").exists()


class _published:
    """FLAIR_PROGRESS set to ``folder`` in this process for the block."""

    def __init__(self, folder):
        self.folder = folder

    def __enter__(self):
        self.old = os.environ.get(progress.VARIABLE)
        os.environ[progress.VARIABLE] = str(self.folder)

    def __exit__(self, *exc):
        if self.old is None:
            os.environ.pop(progress.VARIABLE, None)
        else:
            os.environ[progress.VARIABLE] = self.old


def test_a_notebooks_training_bar_reaches_the_terminal_of_flair_notebooks_run(tmp_path, capsys):
    import nbformat

    from flair_lib.artifact.publish.notebooks import run_notebooks

    (tmp_path / "book").mkdir()
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "book" / "_toc.yml").write_text("format: jb-book\nroot: intro\nchapters:\n  - file: notebooks/long\n")
    params = nbformat.v4.new_code_cell('profile = "quick"')
    params.metadata["tags"] = ["parameters"]
    work = nbformat.v4.new_code_cell(
        "import time\nfrom flair_lib.base import progress\nfrom flair_lib.base.progress import tqdm\n"
        "for i in tqdm(range(8), desc='AIRL demo 3', mininterval=0):\n    time.sleep(0.25)\n"
        "progress.note('  tasks: demo 3 finished (1 of 1)')")
    nb = nbformat.v4.new_notebook(cells=[params, work])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, tmp_path / "notebooks" / "long.ipynb")
    run_notebooks("smoke", root=tmp_path)
    shown = capsys.readouterr().out
    assert "  done: AIRL demo 3: 8/8 it in 0:0" in shown and "  tasks: demo 3 finished (1 of 1)" in shown


def test_lines_come_in_the_order_they_were_published(tmp_path, monkeypatch):
    monkeypatch.setenv(progress.VARIABLE, str(tmp_path))
    monkeypatch.setattr(progress, "PUBLISH_S", 0.0)
    bar = progress.tqdm(total=2, desc="tasks", unit="task", file=io.StringIO(), mininterval=0)
    bar.update(2)
    progress.note("  tasks: b finished (2 of 2)")
    time.sleep(0.01)  # a later write has a later mtime
    bar.close()
    out = io.StringIO()
    progress.Watcher(tmp_path, out=out, live=False).poll()
    assert out.getvalue().splitlines() == ["  tasks: b finished (2 of 2)", "  done: tasks: 2/2 task in 0:00"]
