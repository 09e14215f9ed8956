"""Read the built book as a reader would: every page in headless Chromium, with the network off.

A page fails on a request that fails (a missing file, or any request leaving the machine: the book
must read offline), on a script error, or on math MathJax left untypeset (raw ``\\(...\\)`` in the
page's prose, sidebar included). Chromium is Debian's (``/usr/bin/chromium``), driven by
Playwright; no browser is downloaded.
"""

from __future__ import annotations

import shutil
from pathlib import Path

# Chromium as root in a container, with nothing that phones home (this machine has no network).
_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage"]
_SKIP = ("_static", "_sources", "_images", "sources", "results", "mathjax")

# The page's prose with code, outputs and typeset math removed; what is left must hold no TeX.
_RAW_MATH = r"""() => {
  const body = document.body.cloneNode(true);
  body.querySelectorAll('pre, code, script, style, mjx-container, .cell_output, .output, textarea')
      .forEach(e => e.remove());
  const text = body.textContent;
  const m = text.match(/\\\(|\\\)|\\\[|\\\]|\$\$|\$\\[A-Za-z]+/);
  return m ? text.slice(Math.max(0, m.index - 40), m.index + 40).replace(/\s+/g, ' ') : null;
}"""
_MATHJAX_DONE = """() => (window.MathJax && MathJax.startup && MathJax.startup.promise)
    ? MathJax.startup.promise.then(() => 'typeset') : 'no mathjax'"""


def book_pages(html_dir: Path) -> list[Path]:
    """The book's pages (not its static files, copied sources, results or search pages)."""
    return sorted(p for p in html_dir.rglob("*.html")
                  if not set(p.relative_to(html_dir).parts[:-1]) & set(_SKIP)
                  and p.name not in ("genindex.html", "search.html") and not _redirect(p))


def _redirect(page: Path) -> bool:
    """A stub that only forwards to another page (Jupyter Book's index.html): that page is read."""
    head = page.read_text(errors="replace")[:2000].lower()
    return 'http-equiv="refresh"' in head and "<body" not in head.split('http-equiv="refresh"')[0][-200:]


def chromium_path() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        raise SystemExit("error: no chromium on PATH; install Debian's package (apt-get install chromium)")
    return path


def check_pages(pages: list[Path], timeout_ms: int = 30_000) -> dict[str, list[str]]:
    """``{page: [problems]}`` for every page with a failed request, a script error or raw math."""
    from playwright.sync_api import sync_playwright

    out: dict[str, list[str]] = {}
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium_path(), args=_ARGS)
        context = browser.new_context()
        blocked: list[str] = []

        def no_network(route):
            blocked.append(route.request.url)
            route.abort()

        context.route("http://**/*", no_network)
        context.route("https://**/*", no_network)
        for path in pages:
            problems: list[str] = []
            blocked.clear()
            page = context.new_page()
            page.on("pageerror", lambda e, p=problems: p.append(f"script error: {e}"))
            page.on("requestfailed", lambda r, p=problems: p.append(f"failed request: {r.url} ({r.failure})"))
            page.on("console", lambda m, p=problems: p.append(f"console error: {m.text}") if m.type == "error"
                    else None)
            page.goto(path.resolve().as_uri(), wait_until="load", timeout=timeout_ms)
            page.evaluate(_MATHJAX_DONE)
            if raw := page.evaluate(_RAW_MATH):
                problems.append(f"untypeset math: ...{raw}...")
            problems += [f"request to the network: {u}" for u in blocked]
            page.close()
            if problems:
                out[str(path)] = sorted(set(problems))
        browser.close()
    return out


def check_book(html_dir: Path) -> dict[str, list[str]]:
    pages = book_pages(html_dir)
    if not pages:
        raise SystemExit(f"error: {html_dir}: no pages; build the book first (make book)")
    return check_pages(pages)
