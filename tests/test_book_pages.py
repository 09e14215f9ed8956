"""The generated parts of the book's pages: where they go and what they say."""

import json

from flair_lib.artifact.profiles import get_profile
from flair_lib.artifact.publish.book import place, summary_markdown
from flair_lib.artifact.results import Run


def test_place_puts_text_on_its_marker_or_at_the_end():
    text = "# Page\n\nintro\n\n% GENERATED here\n\n## Appendix\nlog\n"
    out = place(text, "% GENERATED", "SUMMARY")
    assert out.splitlines()[4] == "SUMMARY" and "% GENERATED" not in out
    out = place(text, "## Appendix", "DETAIL", keep=True)
    assert out.index("DETAIL") < out.index("## Appendix")
    assert place("no marker", "% GENERATED", "X").endswith("\n\nX")


def test_the_reproducing_summary_counts_results_and_bench_targets(tmp_path):
    run = Run("demo_nb", get_profile("quick"), root=tmp_path / "quick")
    run.log("v", 1.0)
    run.save()
    md = summary_markdown(["demo_nb", "other_nb"], tmp_path)
    # (its stale count is left out: under xdist a worker's other tests' artefacts enter the file)
    assert "| `quick` | 1 of 2 |" in md and "`make bench` has not been run here yet" in md
    (tmp_path / "bench.json").write_text(json.dumps({
        "created": "2026-12-21T10:00:00+00:00", "ratios": {"a_over_b": 1.234, "c_over_d": 0.5},
        "targets": {"a_over_b": [">=", 1.2], "c_over_d": ["<=", 0.4]}, "met": {"a_over_b": True, "c_over_d": False}}))
    md = summary_markdown(["demo_nb"], tmp_path)
    assert "(2026-12-21): 1 of 2 speed targets met" in md
    assert "| a over b | 1.23 | ≥ 1.2 | yes |" in md and "| c over d | 0.50 | ≤ 0.4 | no |" in md
