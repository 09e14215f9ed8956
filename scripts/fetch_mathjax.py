"""Fetch MathJax 3 from the npm registry for the offline book, checked against its published integrity.

    python scripts/fetch_mathjax.py --version 3.2.2 --out .cache/mathjax-3.2.2
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

# sha512 integrity the npm registry publishes for each tarball (`npm view mathjax@V dist.integrity`).
INTEGRITY = {
    "3.2.2": "sha512-Bt+SSVU8eBG27zChVewOicYs7Xsdt40qm4+UpHyX7k0/O9NliPc+x77k1/FEsPsjKPZGJvtRZM1vO+geW0OhGw==",
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--version", required=True, choices=sorted(INTEGRITY))
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args()
    if shutil.which("npm") is None:
        print("error: npm is needed to fetch MathJax for the offline book (apt-get install npm)", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["npm", "pack", f"mathjax@{args.version}", "--pack-destination", tmp, "--silent"],
                       check=True, stdout=subprocess.DEVNULL)
        tgz = next(Path(tmp).glob("mathjax-*.tgz"))
        got = "sha512-" + base64.b64encode(hashlib.sha512(tgz.read_bytes()).digest()).decode()
        if got != INTEGRITY[args.version]:
            print(f"error: {tgz.name}: integrity {got} does not match the pinned {INTEGRITY[args.version]}",
                  file=sys.stderr)
            return 1
        staging = Path(tmp) / "x"
        with tarfile.open(tgz) as tf:
            members = [m for m in tf.getmembers() if m.name.startswith("package/es5/")]
            tf.extractall(staging, members=members, filter="data")
        shutil.rmtree(args.out, ignore_errors=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(staging / "package"), args.out)
    print(f"MathJax {args.version} in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
