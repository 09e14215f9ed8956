"""Put the CPU wheel of torch pinned in environment.lock into a folder, checked against the lock's hash.

    python scripts/fetch_torch.py --lock environment.lock --dir .cache/wheels

The sources, in order: a wheel already in the folder; pip's configured index (on our machines a local
wheel folder); PyTorch's own CPU wheel index, as PyTorch's install instructions use. A wheel whose
sha256 is not one of the lock's for that requirement is refused (never moved into the folder, never
installed), and the next source is tried. Run by ``make setup`` with the venv's bootstrap pip.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

PYTORCH_CPU_INDEX = "https://download.pytorch.org/whl/cpu"
REQUIREMENT = "torch==2.13.0+cpu"


class FetchError(RuntimeError):
    pass


def lock_hashes(lock: Path, requirement: str) -> set[str]:
    """The sha256 hashes ``lock`` (a ``uv pip compile --generate-hashes`` file) pins for ``requirement``."""
    text = lock.read_text()
    m = re.search(rf"^{re.escape(requirement)} \\\n((?:\s+--hash=sha256:[0-9a-f]{{64}}(?: \\)?\n)+)", text, re.M)
    if m is None:
        raise FetchError(f"{lock}: field '{requirement}': expected the requirement with its --hash lines, "
                         "found none (run make lock)")
    return set(re.findall(r"sha256:([0-9a-f]{64})", m.group(1)))


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def pip_download(requirement: str, dest: Path, index_url: str | None) -> None:
    """``pip download`` of the one wheel (no dependencies), from pip's configured index or ``index_url``."""
    cmd = [sys.executable, "-m", "pip", "download", "-q", "--disable-pip-version-check", "--no-deps",
           "--only-binary=:all:", requirement, "-d", str(dest)]
    if index_url:
        cmd += ["--index-url", index_url]
    subprocess.run(cmd, check=True)


def fetch(folder: Path, requirement: str, hashes: set[str],
          download: Callable[[str, Path, str | None], None] = pip_download,
          sources: tuple[tuple[str, str | None], ...] = (("pip's configured index", None),
                                                        ("PyTorch's CPU index", PYTORCH_CPU_INDEX))) -> Path:
    """The wheel of ``requirement`` in ``folder`` whose sha256 is in ``hashes``, downloaded from the
    first of ``sources`` (name, index URL or None) that gives one. ``FetchError`` names every file
    refused and every source that failed."""
    name = requirement.split("==")[0]
    problems = []
    for whl in sorted(folder.glob(f"{name}-*.whl")):
        if sha256(whl) in hashes:
            return whl
        problems.append(f"{whl}: sha256 {sha256(whl)} is not the lock's for {requirement}; remove the file")
    if problems:  # a wrong wheel in the folder would shadow the right one for uv's --find-links
        raise FetchError("; ".join(problems))
    folder.mkdir(parents=True, exist_ok=True)
    for label, index in sources:
        with tempfile.TemporaryDirectory(dir=folder, prefix=".fetch-") as tmp:
            try:
                download(requirement, Path(tmp), index)
            except (subprocess.CalledProcessError, OSError) as e:
                problems.append(f"{label}: {type(e).__name__}: {e}")
                continue
            got = sorted(Path(tmp).glob(f"{name}-*.whl"))
            if not got:
                problems.append(f"{label}: no wheel of {requirement}")
                continue
            if sha256(got[0]) not in hashes:
                problems.append(f"{label}: {got[0].name}: sha256 {sha256(got[0])} is not the lock's for "
                                f"{requirement}; refused")
                continue
            return got[0].replace(folder / got[0].name)
    raise FetchError(f"no CPU wheel of {requirement} with the lock's hash: " + "; ".join(problems)
                     + f". Put the wheel into {folder}/ (or set TORCH_WHEEL_DIR) and run make setup again; "
                     "see README.")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lock", type=Path, default=Path("environment.lock"))
    ap.add_argument("--dir", type=Path, required=True)
    ap.add_argument("--requirement", default=REQUIREMENT)
    args = ap.parse_args()
    try:
        whl = fetch(args.dir, args.requirement, lock_hashes(args.lock, args.requirement))
    except FetchError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"{args.requirement}: {whl}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
