"""Executed notebooks kept beside their results, and a book built from them without re-running
(``flair_lib.artifact.publish.committed``, ``flair notebooks run --reuse``, ``make reproduce``'s emptied cache)."""

from __future__ import annotations

import json

import pytest

from flair_lib.artifact.profiles import get_profile
from flair_lib.artifact.publish import committed
from flair_lib.artifact.publish.notebooks import REPRODUCE_MARK, _empty_cache, reuse_committed
from flair_lib.artifact.results import Run

NB = "reference_demonstrations"  # any notebook of the book's table of contents


@pytest.fixture
def results(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_RESULTS", str(tmp_path / "results"))
    run = Run(NB, get_profile("smoke"))
    run.log_values({"x": 1.5})
    run.save()
    executed = tmp_path / "build" / f"{NB}.ipynb"
    executed.parent.mkdir()
    nb = committed._source(NB)  # as papermill leaves it: outputs, and the injected parameters after "parameters"
    at = next(i for i, c in enumerate(nb["cells"]) if "parameters" in (c.get("metadata", {}).get("tags") or []))
    nb["cells"].insert(at + 1, {"cell_type": "code", "metadata": {"tags": ["injected-parameters"]},
                                "source": 'profile = "smoke"\n', "outputs": [], "execution_count": 2})
    for c in nb["cells"]:
        if c["cell_type"] == "code":
            c["outputs"] = [{"output_type": "stream", "name": "stdout", "text": "ran\n"}]
    executed.write_text(json.dumps(nb))
    return tmp_path, executed


def test_a_kept_copy_stands_for_its_run_until_its_results_change(results, monkeypatch):
    tmp, executed = results
    kept = committed.keep(NB, "smoke", executed)
    assert kept == tmp / "results" / "smoke" / f"{NB}.ipynb"
    assert json.loads(executed.read_text())["metadata"]["flair"]["origin"]["kind"] == "computed"
    doc, why = committed.reusable(NB, "smoke")
    assert doc is not None and why == "" and doc["values"] == {"x": 1.5}
    # placed in a build folder, it says it came committed, with the commit and time of its run
    out = committed.place(NB, "smoke", doc, tmp / "other")
    origin = json.loads(out.read_text())["metadata"]["flair"]["origin"]
    assert origin["kind"] == "committed" and origin["started"] == doc["started"]
    assert origin["results"] == f"results/smoke/{NB}.json"
    table = committed.origins_markdown(committed.origins([NB], tmp / "other"))
    assert f"| {NB} | results/smoke/{NB}.json | committed, {doc['started']}" in table
    # stale results: run it again
    monkeypatch.setattr(committed, "stale_reasons", lambda d: ["the code declares version 3"])
    assert committed.reusable(NB, "smoke") == (None, "stale: the code declares version 3")
    monkeypatch.undo()
    monkeypatch.setenv("FLAIR_RESULTS", str(tmp / "results"))
    # results rewritten by another run: the kept copy no longer shows them
    res = tmp / "results" / "smoke" / f"{NB}.json"
    res.write_text(res.read_text().replace('"x": 1.5', '"x": 2.5'))
    assert committed.reusable(NB, "smoke") == (None, "its results file is not the one it was executed with")


def test_an_edited_explanation_shows_without_a_run_an_edited_code_cell_runs_again(results, monkeypatch):
    _, executed = results
    committed.keep(NB, "smoke", executed)
    source = committed._source(NB)
    md = next(i for i, c in enumerate(source["cells"]) if c["cell_type"] == "markdown")
    source["cells"][md]["source"] = "# A better explanation\n"
    monkeypatch.setattr(committed, "_source", lambda name: source)
    doc, why = committed.reusable(NB, "smoke")
    assert why == ""
    placed = json.loads(committed.place(NB, "smoke", doc, executed.parent / "placed").read_text())
    assert "# A better explanation\n" in ["".join(c["source"]) for c in placed["cells"]]
    code = [c for c in placed["cells"] if c["cell_type"] == "code"]
    assert all(c["outputs"] for c in code) and "injected-parameters" in code[1]["metadata"]["tags"]
    first = next(i for i, c in enumerate(source["cells"]) if c["cell_type"] == "code")
    source["cells"][first]["source"] = "profile = 'quick'  # changed\n"
    assert committed.reusable(NB, "smoke") == (None, "its code cells changed since it ran")


def test_reuse_places_the_current_copies_and_returns_the_rest(results, monkeypatch):
    tmp, executed = results
    monkeypatch.setattr("flair_lib.artifact.publish.notebooks.executed_dir",
                        lambda profile, root=None: tmp / "b" / profile)
    assert reuse_committed("smoke", [NB, "demonstrations"]) == [NB, "demonstrations"]  # nothing kept yet
    committed.keep(NB, "smoke", executed)
    assert reuse_committed("smoke", [NB, "demonstrations"]) == ["demonstrations"]
    assert (tmp / "b" / "smoke" / f"{NB}.ipynb").exists()
    # an unreadable kept copy is run again, not built from
    (tmp / "results" / "smoke" / f"{NB}.ipynb").write_text("{not json")
    assert reuse_committed("smoke", [NB]) == [NB]


def test_an_emptied_cache_is_never_the_one_in_use_nor_a_folder_we_did_not_make(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))
    (tmp_path / "cache").mkdir()
    with pytest.raises(SystemExit, match="that is the cache in use"):
        _empty_cache(tmp_path / "cache")
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    with pytest.raises(SystemExit, match="not made by `flair results verify`"):
        _empty_cache(other)
    assert (other / "notes.txt").read_text() == "keep me"
    fresh = tmp_path / "reproduce"
    _empty_cache(fresh)
    (fresh / "expert").mkdir()
    _empty_cache(fresh)  # made by us: emptied again
    assert sorted(p.name for p in fresh.iterdir()) == [REPRODUCE_MARK]


def test_results_of_an_older_study_version_are_stale(results, monkeypatch):
    from flair_lib.artifact.catalogue import studies
    from flair_lib.artifact.catalogue.inventory import stale_reasons
    from flair_lib.artifact.results import load_results

    doc = load_results(NB, "smoke")
    assert doc["study_version"] == 1 and not any("study" in r for r in stale_reasons(doc))
    from dataclasses import replace

    monkeypatch.setattr(studies.study(NB), "STUDY", replace(studies.declared(NB), version=2))  # computes otherwise
    assert f"study {NB}: made at version 1, the code declares 2" in stale_reasons(doc)
    del doc["study_version"]  # a file from before study versions counts as version 1
    assert f"study {NB}: made at version 1, the code declares 2" in stale_reasons(doc)
