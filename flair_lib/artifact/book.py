"""Build the Jupyter Book (1.x, Sphinx) from the executed notebooks, fully offline.

Staging folder ``build/<profile>/book`` = the sources in ``book/`` + the executed notebooks +
the generated claims ledger + the results files and clean notebook sources (served as plain files,
so that every figure links to what made it) + MathJax from a local copy. Jupyter Book is told not
to execute anything; the HTML lands in ``book/_build/html``. Afterwards every page is checked for
assets loaded from another host, which would break reading offline.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

from flair_lib.artifact.claims import ledger, render_markdown
from flair_lib.artifact.notebooks import executed_dir, toc_notebooks
from flair_lib.base.paths import repo_root, results_dir

# An asset the browser fetches by itself: <script src>, <link href>, <img src>, <iframe src>, CSS url().
_EXTERNAL = re.compile(
    r"""<(?:script|img|iframe|source|audio|video)\b[^>]*\bsrc\s*=\s*["'](?:https?:)?//[^"']+"""
    r"""|<link\b[^>]*\bhref\s*=\s*["'](?:https?:)?//[^"']+"""
    r"""|url\(\s*["']?(?:https?:)?//[^)]+\)""",
    re.IGNORECASE,
)


def external_assets(html_dir: Path) -> list[str]:
    """Every reference to an asset on another host in the built HTML and CSS (should be none)."""
    hits = []
    for path in sorted(html_dir.rglob("*")):
        if path.suffix not in (".html", ".css") or not path.is_file():
            continue
        for m in _EXTERNAL.finditer(path.read_text(errors="replace")):
            hits.append(f"{path.relative_to(html_dir)}: {m.group(0)[:120]}")
    return hits


def stage(profile: str, mathjax: Path, root: Path | None = None) -> Path:
    root = root or repo_root()
    st = root / "build" / profile / "book"
    shutil.rmtree(st, ignore_errors=True)
    shutil.copytree(root / "book", st, ignore=shutil.ignore_patterns("_build"))
    nb_out = st / "notebooks"
    nb_out.mkdir(exist_ok=True)
    missing = []
    for name in toc_notebooks(root):
        src = executed_dir(profile, root) / f"{name}.ipynb"
        if not src.exists():
            missing.append(name)
            continue
        shutil.copy2(src, nb_out / src.name)
        extra_src = st / "_extra" / "sources"
        extra_src.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / "notebooks" / src.name, extra_src / src.name)
    if missing:
        raise SystemExit(f"error: notebooks not executed at profile {profile!r}: {missing}; "
                         f"run `make notebooks PROFILE={profile}` first")
    # Results of every profile that has them: the ledger may cite any of them.
    res = results_dir()
    if res.exists():
        shutil.copytree(res, st / "_extra" / "results", dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("*.tmp", ".*"))
    (st / "claims.md").write_text(render_markdown(ledger(results_root=res)))
    if not (mathjax / "es5" / "tex-mml-chtml.js").exists():
        raise SystemExit(f"error: {mathjax}/es5/tex-mml-chtml.js missing; run `make book` (it fetches MathJax)")
    # Not under _static: Jupyter Book would add every .js file found there to every page.
    shutil.copytree(mathjax / "es5", st / "_extra" / "mathjax" / "es5")
    return st


def build(profile: str, mathjax: Path, root: Path | None = None) -> Path:
    """Stage and build the book; returns the HTML folder. Exits non-zero on a build error or on
    any asset that would be fetched from the network."""
    root = root or repo_root()
    st = stage(profile, Path(mathjax), root)
    out = root / "book"
    jb = Path(sys.executable).with_name("jupyter-book")
    cmd = [str(jb), "build", str(st), "--path-output", str(out), "--all",
           "--keep-going"]
    proc = subprocess.run(cmd, cwd=root)
    html = out / "_build" / "html"
    if proc.returncode != 0 or not (html / "index.html").exists():
        raise SystemExit(f"error: jupyter-book build failed (exit {proc.returncode})")
    hits = external_assets(html)
    if hits:
        raise SystemExit("error: the book loads assets from the network, it would not read offline:\n  "
                         + "\n  ".join(hits[:20]))
    (html / ".profile").write_text(profile + "\n")
    return html
