"""The book's browser check: it must catch what a reader would see broken."""

from __future__ import annotations

import shutil

import pytest

from flair_lib.artifact.browser import book_pages, check_pages

pytestmark = pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed "
                                "(.ci/run installs it)")

PAGES = {
    "good.html": "<html><body><p>Fine prose, and code <code>\\(x\\)</code> is not math.</p></body></html>",
    "script.html": "<html><body><p>x</p><script>throw new Error('broken script')</script></body></html>",
    "missing.html": "<html><body><img src='no-such-figure.png'></body></html>",
    "network.html": "<html><body><img src='http://127.0.0.1:9/figure.png'></body></html>",
    "rawmath.html": "<html><body><nav>Threshold \\(\\epsilon\\) in the sidebar</nav></body></html>",
}


def test_each_kind_of_breakage_is_caught_and_a_good_page_passes(tmp_path):
    for name, html in PAGES.items():
        (tmp_path / name).write_text(html)
    (tmp_path / "_static").mkdir()
    (tmp_path / "_static" / "skipped.html").write_text(PAGES["script.html"])
    pages = book_pages(tmp_path)
    assert [p.name for p in pages] == sorted(PAGES)
    problems = {k.rsplit("/", 1)[-1]: " ".join(v) for k, v in check_pages(pages).items()}
    assert "good.html" not in problems
    assert "broken script" in problems["script.html"]
    assert "no-such-figure.png" in problems["missing.html"]
    assert "request to the network: http://127.0.0.1:9/figure.png" in problems["network.html"]
    assert "untypeset math" in problems["rawmath.html"] and "epsilon" in problems["rawmath.html"]
