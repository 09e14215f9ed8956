"""Read the built book as a reader would: every page in headless Chromium, with the network off.

A page fails on a request that fails (a missing file, or any request leaving the machine: the book
must read offline), on a script error, on math MathJax left untypeset (raw ``\\(...\\)`` in the
page's prose, sidebar included), and on what a reader should never see (``_READER``): an absolute path
of a machine, a Python repr, ``NaN``/``None``/``True``/``False`` in a table cell, a table wider than
the column it sits in, or a page wider than the window. Chromium is Debian's (``/usr/bin/chromium``), driven by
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
# What the page shows a reader (code inputs, hidden or not, left out): the first raw output of each kind.
_READER = r"""() => {
  const body = document.body.cloneNode(true);
  body.querySelectorAll('.cell_input, script, style, textarea, .bd-sidebar-primary, .bd-header')
      .forEach(e => e.remove());
  const text = body.textContent.replace(/\s+/g, ' ');
  const out = [];
  const rules = [
    ['an absolute path', /(?:^|[\s'"(=])((?:\/(?:work|home|tmp|root|usr|opt|mnt|Users|var))\/[\w.+-]+(?:\/[\w.+-]*)*)/],
    ['a Python repr', new RegExp(String.raw`\b(?:PosixPath|WindowsPath|array|Timestamp|np\.float64|dict_keys)\(` +
                               String.raw`|\b[A-Z][A-Za-z]+\([a-z_]+=|<[\w.]+ object at 0x[0-9a-f]+>|\{'[\w.]+': `)],
    ['NaN', /\bNaN\b|\bnan\b/],
  ];
  for (const [what, re] of rules) {
    const m = text.match(re);
    if (m) out.push(what + ': ...' + text.slice(Math.max(0, m.index - 30), m.index + m[0].length + 30) + '...');
  }
  const cells = [...document.querySelectorAll('td, th')].map(c => c.textContent.trim())
      .filter(t => ['None', 'True', 'False', 'NaN', 'nan'].includes(t));
  if (cells.length) out.push(`a table cell reading ${cells[0]} (${cells.length} such cells)`);
  document.querySelectorAll('table').forEach((t, i) => {
    const box = t.parentElement.closest('.cell_output, section, article') || t.parentElement;
    const wide = Math.max(t.scrollWidth, t.getBoundingClientRect().width);
    if (wide > box.clientWidth + 2 || t.scrollWidth > t.clientWidth + 2)
      out.push(`table ${i + 1} is ${Math.round(wide)} px wide in a ${box.clientWidth} px column`);
  });
  const page = document.documentElement;
  if (page.scrollWidth > page.clientWidth + 2)
    out.push(`the page scrolls sideways: ${page.scrollWidth} px in a ${page.clientWidth} px window`);
  return out;
}"""
WIDTH = 1400  # the window a reader's laptop gives the book, px
SHOT_PAGES = ("intro.html", "claims.html")  # the pages a reader opens first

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


def check_pages(pages: list[Path], timeout_ms: int = 30_000, reader: bool = True,
                shots: Path | None = None) -> dict[str, list[str]]:
    """``{page: [problems]}`` for every page with a failed request, a script error or raw math, and
    (``reader``) with raw output or a table too wide for its column at ``WIDTH`` px. ``shots``: a folder for
    a full-page screenshot of the front page and the claims page, as a reader at ``WIDTH`` px sees them."""
    from playwright.sync_api import sync_playwright

    out: dict[str, list[str]] = {}
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium_path(), args=_ARGS)
        context = browser.new_context(viewport={"width": WIDTH, "height": 900})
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
            if reader:
                problems += page.evaluate(_READER)
            problems += [f"request to the network: {u}" for u in blocked]
            if shots is not None and path.name in SHOT_PAGES:
                shots.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(shots / f"{path.stem}.png"), full_page=True)
            page.close()
            if problems:
                out[str(path)] = sorted(set(problems))
        browser.close()
    return out


def check_book(html_dir: Path, shots: Path | None = None) -> dict[str, list[str]]:
    pages = book_pages(html_dir)
    if not pages:
        raise SystemExit(f"error: {html_dir}: no pages; build the book first (make book)")
    return check_pages(pages, shots=shots)
