"""Progress bars that reach the person waiting, wherever the work runs.

A training runs inside a notebook's kernel or a task worker, whose output is not the user's terminal:
there a tqdm bar writes into a cell. ``tqdm`` here is tqdm.auto's bar, and when ``FLAIR_PROGRESS``
names a folder it also publishes its state there: one small JSON file per bar, replaced atomically at
most every ``PUBLISH_S`` (only once the bar has run that long, so that brief bars stay quiet); ``note``
publishes a line. ``Watcher``, in the process the person watches (``flair notebooks run``), shows those
bars as its own, prints the notes, and prints a line for every published bar that finishes.

Publishing is best effort: a folder that cannot be written (a Ray worker on another machine) stops a
bar's publishing, never its work.
"""

from __future__ import annotations

import itertools
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import IO

from tqdm.auto import tqdm as _auto_tqdm
from tqdm.std import tqdm as _std_tqdm

VARIABLE = "FLAIR_PROGRESS"
PUBLISH_S = 1.0  # at most one file write per bar per second
_serial = itertools.count()


def folder() -> Path | None:
    """The folder bars publish to (``FLAIR_PROGRESS``), or None."""
    value = os.environ.get(VARIABLE)
    return Path(value) if value else None


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)  # a reader sees the old state or the new one, never half of one


class tqdm(_auto_tqdm):  # noqa: N801  (a drop-in for tqdm.auto.tqdm, so its name)
    """tqdm.auto's bar that also publishes its state to ``folder()`` when one is set."""

    def __init__(self, *args, **kwargs):
        self._pub = None  # tqdm's own __init__ refreshes the bar before it returns
        super().__init__(*args, **kwargs)
        where = None if self.disable else folder()
        self._pub = None if where is None else where / f"bar-{os.getpid()}-{next(_serial)}.json"
        self._pub_at = time.monotonic()  # the first publication waits PUBLISH_S, the later ones as long
        self._published = False

    def _publish(self, closed: bool = False) -> None:
        if self._pub is None or (not closed and time.monotonic() - self._pub_at < PUBLISH_S):
            return
        if closed and not self._published:
            return  # a bar that never showed does not announce its end
        state = {"desc": self.desc, "n": self.n, "total": self.total, "initial": self.initial,
                 "elapsed": self._time() - self.start_t, "postfix": self.postfix or "", "unit": self.unit,
                 "closed": closed}
        try:
            _write(self._pub, json.dumps(state))
            self._published = True
        except OSError:
            self._pub = None
        self._pub_at = time.monotonic()
        if closed:
            self._pub = None  # tqdm may close a bar twice (its __del__); it ends once

    def update(self, n=1):
        shown = super().update(n)
        self._publish()
        return shown

    def refresh(self, *args, **kwargs):
        super().refresh(*args, **kwargs)
        self._publish()

    def close(self):
        if self._pub is not None:
            self._publish(closed=True)
        super().close()


def note(line: str) -> None:
    """Publish ``line`` for the watcher to print (nothing when no folder is set)."""
    if (where := folder()) is None:
        return
    try:
        _write(where / f"note-{time.time_ns():020d}-{os.getpid()}-{next(_serial)}.txt", line)
    except OSError:
        pass


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class Watcher:
    """Show the bars and notes published to ``where`` on ``out``: live bars when ``live`` (default: when
    ``out`` is a terminal), and always a line per note and per finished bar."""

    def __init__(self, where: Path, out: IO[str] | None = None, live: bool | None = None, poll_s: float = 0.5):
        self.where, self.out, self.poll_s = Path(where), out or sys.stdout, poll_s
        self.live = self.out.isatty() if live is None else live
        self._bars: dict[str, _std_tqdm] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> Watcher:
        self.where.mkdir(parents=True, exist_ok=True)
        self._thread = threading.Thread(target=self._loop, name="flair-progress", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self.poll()
        for bar in self._bars.values():
            bar.close()
        self._bars.clear()

    def _loop(self) -> None:
        while not self._stop.wait(self.poll_s):
            self.poll()

    def _say(self, line: str) -> None:
        _std_tqdm.write(line, file=self.out)

    def poll(self) -> None:
        """Read what was published since the last poll: print notes and finished bars, update live bars."""
        try:  # in the order they were written: a task's note before the bar that closes after it
            found = [(p.stat().st_mtime_ns, p.name) for p in self.where.iterdir() if not p.name.startswith(".")]
        except OSError:
            return
        for _, name in sorted(found):
            path = self.where / name
            try:
                text = path.read_text()
            except OSError:
                continue
            if name.startswith("note-"):
                self._say(text)
                path.unlink(missing_ok=True)
                continue
            try:
                state = json.loads(text)
            except ValueError:
                continue
            self._show(name, state)
            if state["closed"]:
                path.unlink(missing_ok=True)

    def _show(self, name: str, s: dict) -> None:
        if s["closed"]:
            if (bar := self._bars.pop(name, None)) is not None:
                bar.close()
            total = f"/{s['total']}" if s["total"] else ""
            self._say(f"  done: {s['desc']}: {s['n']}{total} {s['unit']} in {_clock(s['elapsed'])}")
            return
        if not self.live:
            return
        bar = self._bars.get(name)
        if bar is None:
            taken = {abs(b.pos) for b in self._bars.values()}
            bar = self._bars[name] = _std_tqdm(
                total=s["total"], initial=s["initial"], desc=s["desc"], unit=s["unit"], file=self.out,
                leave=False, smoothing=0, mininterval=0, position=next(i for i in itertools.count(1) if i not in taken))
        bar.total, bar.n, bar.initial = s["total"], s["n"], s["initial"]
        bar.start_t = bar._time() - s["elapsed"]  # the rate and time left are the publisher's, not ours
        bar.set_postfix_str(s["postfix"], refresh=False)
        bar.refresh()
