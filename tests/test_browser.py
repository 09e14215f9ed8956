"""The book's browser check: it must catch what a reader would see broken."""

from __future__ import annotations

import shutil

import pytest

from flair_lib.artifact.publish.browser import book_pages, check_pages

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


READER = {
    "clean.html": "<html><body><p>Results: results/quick/x.json, 3 strategies.</p>"
                  "<table><tr><td>—</td><td>yes</td><td>1.5</td></tr></table></body></html>",
    "path.html": "<html><body><div class='cell_output'><pre>PosixPath('/work/main/results/quick/x.json')</pre>"
                 "</div></body></html>",
    "nan.html": "<html><body><table><tr><th>KL</th><td>NaN</td></tr></table></body></html>",
    "bool.html": "<html><body><table><tr><th>ok</th><td>True</td><td>False</td></tr></table></body></html>",
    "repr.html": "<html><body><pre>Lifelong(airl_iterations={'inverted_pendulum': 2})</pre></body></html>",
    "wide.html": "<html><body><div style='width:600px'><div class='cell_output'><table style='display:block;"
                 "max-width:100%;overflow-x:auto'><tr>" + "<td>column&nbsp;of&nbsp;numbers</td>" * 30
                 + "</tr></table></div></div></body></html>",
    "page.html": "<html><body><div style='width:3000px'>a page wider than the window</div></body></html>",
    "hidden.html": "<html><body><div class='cell_input'><pre>path = Path('/work/main/x')</pre></div>"
                   "<p>fine</p></body></html>",
}


def test_what_a_reader_should_never_see_is_caught(tmp_path):
    for name, html in READER.items():
        (tmp_path / name).write_text(html)
    problems = {k.rsplit("/", 1)[-1]: " ".join(v) for k, v in check_pages(book_pages(tmp_path)).items()}
    assert "clean.html" not in problems and "hidden.html" not in problems  # code inputs are not output
    assert "an absolute path" in problems["path.html"] and "a Python repr" in problems["path.html"]
    assert "NaN" in problems["nan.html"] and "a table cell reading NaN" in problems["nan.html"]
    assert "a table cell reading True (2 such cells)" in problems["bool.html"]
    assert "a Python repr" in problems["repr.html"]
    assert "table 1 is" in problems["wide.html"] and "px column" in problems["wide.html"]
    assert "the page scrolls sideways" in problems["page.html"]


def test_the_first_pages_are_photographed_at_a_readers_width(tmp_path):
    from flair_lib.artifact.publish.browser import SHOT_PAGES, WIDTH

    for name in SHOT_PAGES:
        (tmp_path / name).write_text(READER["clean.html"])
    shots = tmp_path / "shots"
    assert check_pages(book_pages(tmp_path), shots=shots) == {}
    from PIL import Image

    for name in SHOT_PAGES:
        with Image.open(shots / name.replace(".html", ".png")) as im:
            assert im.width == WIDTH
