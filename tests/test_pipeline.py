"""The notebook and book pipeline: sources clean and listed, data manifest current, offline HTML."""

from __future__ import annotations

from flair_lib.artifact.pipeline.registry import check_data_manifest, list_datasets
from flair_lib.artifact.publish.book import external_assets
from flair_lib.artifact.publish.notebooks import check_sources, toc_notebooks


def test_committed_notebooks_are_clean_and_in_the_book():
    assert toc_notebooks(), "the book lists no notebook"
    assert check_sources() == []


def test_data_manifest_matches_data_folder():
    assert check_data_manifest() == []


def test_data_list_reports_the_reference_set():
    rows = {r["name"]: r for r in list_datasets()}
    ref = rows["lunar_lander_flair_original"]
    assert ref["present"] and ref["n_trajectories"] == 30 and ref["kind"] == "demonstrations"


def test_offline_check_catches_cdn_assets(tmp_path):
    (tmp_path / "a.html").write_text(
        '<script src="https://cdn.example.org/mathjax.js"></script>'
        '<link rel="stylesheet" href="//fonts.example.org/x.css">'
        '<a href="https://example.org">a plain link is fine</a>'
        '<script src="_static/local.js"></script>'
    )
    (tmp_path / "b.css").write_text("body { background: url('https://example.org/bg.png') }")
    hits = external_assets(tmp_path)
    assert len(hits) == 3
    assert not any("plain link" in h or "local.js" in h for h in hits)


def test_the_readme_stays_short_for_a_user():
    from flair_lib.base.paths import repo_root

    words = len((repo_root() / "README.md").read_text().split())
    assert words < 1200, f"README.md has {words} words; the story of what was tried belongs in the book"
