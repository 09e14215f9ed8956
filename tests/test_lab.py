"""``make lab``: the server answers on localhost, lists the notebooks, and runs one smoke notebook on
the venv's kernel, marking its results as made interactively; nothing is left running."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
import uuid

import pytest

from flair_lib.artifact.publish.lab import lab_command, lab_environment
from flair_lib.artifact.publish.notebooks import toc_notebooks
from flair_lib.base.paths import repo_root

NOTEBOOK = "kl_estimator_validation"  # seconds at smoke


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url: str):
    with urllib.request.urlopen(url, timeout=5) as r:
        return json.loads(r.read())


def _post(url: str, body: dict):
    req = urllib.request.Request(url, json.dumps(body).encode(), {"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


def _execute(ws, code: str, timeout: float = 300.0) -> tuple[str, str]:
    """Run ``code`` on the kernel behind ``ws``: (status, stdout text)."""
    msg_id = uuid.uuid4().hex
    ws.send(json.dumps({"header": {"msg_id": msg_id, "username": "test", "session": uuid.uuid4().hex,
                                   "msg_type": "execute_request", "version": "5.3"},
                        "parent_header": {}, "metadata": {}, "channel": "shell",
                        "content": {"code": code, "silent": False, "store_history": False,
                                    "user_expressions": {}, "allow_stdin": False}}))
    out, status, idle, deadline = [], None, False, time.monotonic() + timeout
    while time.monotonic() < deadline and not (status and idle):  # the reply and the output come on two channels
        m = json.loads(ws.recv())
        if m.get("parent_header", {}).get("msg_id") != msg_id:
            continue
        if m["msg_type"] == "stream":
            out.append(m["content"]["text"])
        elif m["msg_type"] == "error":
            out.append("\n".join(m["content"]["traceback"]))
        elif m["msg_type"] == "execute_reply":
            status = m["content"]["status"]
        elif m["msg_type"] == "status" and m["content"]["execution_state"] == "idle":
            idle = True
    if status and idle:
        return status, "".join(out)
    raise TimeoutError(code[:60])


def test_lab_serves_the_notebooks_and_runs_a_smoke_notebook_on_the_venv_kernel(tmp_path):
    websocket = pytest.importorskip("websocket")
    port, token = _free_port(), uuid.uuid4().hex
    env = lab_environment("smoke")
    env["FLAIR_RESULTS"] = str(tmp_path / "results")  # the kernel writes here, not into the checkout
    log = open(tmp_path / "server.log", "w")  # noqa: SIM115 (closed below, after the server has stopped)
    proc = subprocess.Popen(lab_command(port, token), env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    base, q = f"http://127.0.0.1:{port}", f"token={token}"
    try:
        for _ in range(120):
            try:
                _get(f"{base}/api/status?{q}")
                break
            except OSError:
                assert proc.poll() is None, "the server exited"
                time.sleep(0.5)
        else:
            pytest.fail("the server did not answer within 60 s")
        listed = {c["name"] for c in _get(f"{base}/api/contents/?{q}")["content"]}
        assert {f"{n}.ipynb" for n in toc_notebooks()} <= listed
        with pytest.raises(urllib.error.HTTPError):  # the token is required
            _get(f"{base}/api/contents/")
        sess = _post(f"{base}/api/sessions?{q}", {"path": f"{NOTEBOOK}.ipynb", "type": "notebook",
                                                  "kernel": {"name": "python3"}})
        ws = websocket.create_connection(f"ws://127.0.0.1:{port}/api/kernels/{sess['kernel']['id']}/channels?{q}",
                                         timeout=300)
        try:
            status, out = _execute(ws, "import os, sys; print(sys.executable); print(os.getcwd()); print(os.getpid())")
            assert status == "ok"
            exe, cwd, kernel_pid = out.split()
            assert os.path.realpath(exe) == os.path.realpath(sys.executable)
            assert os.path.realpath(cwd) == os.path.realpath(repo_root() / "notebooks")
            cells = json.loads((repo_root() / "notebooks" / f"{NOTEBOOK}.ipynb").read_text())["cells"]
            for c in cells:
                if c["cell_type"] == "code":
                    status, out = _execute(ws, "".join(c["source"]))
                    assert status == "ok", out
        finally:
            ws.close()
        doc = json.loads((tmp_path / "results" / "smoke" / f"{NOTEBOOK}.json").read_text())
        assert doc["profile"] == "smoke" and doc["execution"] == "interactive"
    finally:
        os.killpg(proc.pid, signal.SIGTERM)  # the server and its kernels
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    log.close()
    # the kernel ran over IPC: no port opened for it, so ipykernel has no unencrypted-TCP warning to print
    text = (tmp_path / "server.log").read_text()
    assert "without encryption" not in text and "Kernel started" in text
    with socket.socket() as s:  # nothing listens any more
        assert s.connect_ex(("127.0.0.1", port)) != 0
    for _ in range(40):  # the kernel runs in a session of its own; the server shuts it down on SIGTERM
        try:
            os.kill(int(kernel_pid), 0)
        except ProcessLookupError:
            break
        time.sleep(0.25)
    else:
        os.kill(int(kernel_pid), signal.SIGKILL)
        pytest.fail(f"the kernel {kernel_pid} outlived the server")
