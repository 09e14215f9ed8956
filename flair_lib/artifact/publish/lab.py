"""``make lab``: JupyterLab on the notebooks folder, with the project's venv as the kernel.

The server listens on localhost only and prints its URL with a fresh token. Kernels start in
``notebooks/`` (as papermill runs them) from the server's own Python, so the kernel is the venv's;
kernel specs installed in the user's home are hidden (``JUPYTER_DATA_DIR`` points into the cache),
so a ``python3`` kernel from another environment cannot take its place.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from flair_lib.base.paths import repo_root


def lab_command(port: int, token: str | None = None, root: Path | None = None) -> list[str]:
    """The argv that starts JupyterLab on ``root/notebooks`` at ``127.0.0.1:port`` (``token``: None
    lets the server draw one and print it in its URL)."""
    root = root or repo_root()
    argv = [sys.executable, "-m", "jupyterlab", "--no-browser", "--ServerApp.ip=127.0.0.1",
            f"--ServerApp.port={port}", "--ServerApp.port_retries=0",
            f"--ServerApp.root_dir={root / 'notebooks'}", "--MultiKernelManager.default_kernel_name=python3",
            # kernels over Unix sockets: on this machine only, no port, no unencrypted-TCP warning
            "--KernelManager.transport=ipc"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:  # containers and CI machines run as root
        argv.append("--allow-root")
    if token is not None:
        argv.append(f"--IdentityProvider.token={token}")
    return argv


def write_kernel_spec(data: Path) -> Path:
    """The ``python3`` kernel of ``data/kernels``: this venv's Python with the numeric pin in the spec's
    ``env`` (base.numerics), so a kernel computes with the pinned kernels even if the server's environment
    were to lack them."""
    import json

    from flair_lib.base import numerics

    spec = data / "kernels" / "python3"
    spec.mkdir(parents=True, exist_ok=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (flair_lib, pinned numerics)", "language": "python",
        "env": numerics.pinned_env(), "metadata": {"debugger": True}}, indent=1))
    return spec


def lab_environment(profile: str | None = None) -> dict[str, str]:
    """The server's environment (its kernels inherit it): ``FLAIR_PROFILE`` when given, no runner
    mark (so results say "interactive"), and a project-local Jupyter data folder."""
    env = {k: v for k, v in os.environ.items() if k != "FLAIR_EXECUTION"}
    data = repo_root() / ".cache" / "jupyter"
    write_kernel_spec(data)
    env["JUPYTER_DATA_DIR"] = str(data)
    env["JUPYTER_PREFER_ENV_PATH"] = "0"  # else, in a venv, the venv's own python3 spec comes before ours
    env.setdefault("MUJOCO_GL", "egl")
    if profile is not None:
        env["FLAIR_PROFILE"] = profile
    return env


def run_lab(port: int, profile: str | None = None) -> int:
    """Start the server in the foreground (Ctrl-C stops it and its kernels)."""
    import subprocess

    if profile is not None:
        from flair_lib.artifact.profiles import get_profile

        get_profile(profile)  # fail early on a bad name
    env = lab_environment(profile)
    print(f"JupyterLab on notebooks/ at http://127.0.0.1:{port}/ (profile {env.get('FLAIR_PROFILE', 'quick')}); "
          "open the URL with the token it prints below", flush=True)
    return subprocess.call(lab_command(port), env=env)
