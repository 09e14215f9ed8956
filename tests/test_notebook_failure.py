"""A notebook that fails stops the run and names the notebook and the cell."""

from __future__ import annotations

import nbformat
import pytest

from flair_lib.artifact.publish.notebooks import check_sources, run_notebooks


def _project(tmp_path, cells):
    (tmp_path / "book").mkdir()
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "book" / "_toc.yml").write_text("format: jb-book\nroot: intro\nchapters:\n  - file: notebooks/broken\n")
    nb = nbformat.v4.new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, tmp_path / "notebooks" / "broken.ipynb")
    return tmp_path


def test_failing_cell_is_named(tmp_path, capsys):
    params = nbformat.v4.new_code_cell('profile = "quick"')
    params.metadata["tags"] = ["parameters"]
    root = _project(tmp_path, [nbformat.v4.new_markdown_cell("# t"), params, nbformat.v4.new_code_cell("x = 1"),
                               nbformat.v4.new_code_cell("1 / 0")])
    with pytest.raises(SystemExit) as e:
        run_notebooks("smoke", root=root)
    assert e.value.code == 1
    err = capsys.readouterr().err
    # the source's cell 3 (papermill's injected cell is not counted)
    assert "notebooks/broken.ipynb failed in cell 3 " in err and "ZeroDivisionError" in err
    assert "the cell begins: 1 / 0" in err
    assert (root / "build" / "smoke" / "notebooks" / "broken.ipynb").exists()


def test_source_checks_catch_outputs_and_missing_parameters(tmp_path):
    cell = nbformat.v4.new_code_cell("print(1)")
    cell.outputs = [nbformat.v4.new_output("stream", text="1\n")]
    root = _project(tmp_path, [cell])
    problems = check_sources(root)
    assert any("no cell tagged 'parameters'" in p for p in problems)
    assert any("has outputs" in p for p in problems)


def test_extra_parameters_reach_the_notebook(tmp_path):
    params = nbformat.v4.new_code_cell('profile = "quick"\ndomains = ["a", "b"]')
    params.metadata["tags"] = ["parameters"]
    check = nbformat.v4.new_code_cell('assert profile == "smoke" and domains == ["a"], (profile, domains)')
    root = _project(tmp_path, [params, check])
    run_notebooks("smoke", root=root, parameters={"domains": ["a"]})  # raises SystemExit if the assert fails


@pytest.mark.parametrize("item, message", [("domains", "expected NAME=JSON"), ("domains=[1", "is not JSON"),
                                           ("profile=\"paper\"", "set by --profile")])
def test_bad_set_parameter_is_named(item, message):
    from flair_lib.artifact.cli import main

    with pytest.raises(SystemExit, match=message):
        main(["notebooks", "run", "--profile", "smoke", "--set", item])


def test_flair_run_writes_a_notebooks_results_without_the_notebook(tmp_path, monkeypatch, capsys):
    import json

    from flair_lib.artifact.catalogue.studies import study
    from flair_lib.artifact.cli import main
    from flair_lib.artifact.studies import Result

    monkeypatch.setenv("FLAIR_RESULTS", str(tmp_path))
    assert main(["run", "reference_demonstrations", "--profile", "smoke"]) == 0
    doc = json.loads((tmp_path / "smoke" / "reference_demonstrations.json").read_text())
    assert doc["values"]["n_strategies"] == 10 and doc["profile"] == "smoke"
    assert main(["run", "reference_demonstrations", "--profile", "smoke", "--compare"]) == 0
    assert "0 values differ" in capsys.readouterr().out
    doc["values"]["n_strategies"] = 9  # as if the notebook had computed another number
    (tmp_path / "smoke" / "reference_demonstrations.json").write_text(json.dumps(doc))
    assert main(["run", "reference_demonstrations", "--profile", "smoke", "--compare"]) == 1
    assert "n_strategies" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="unknown notebook 'no_such_notebook'"):
        study("no_such_notebook")
    with pytest.raises(SystemExit, match="did you mean reference_demonstrations"):
        study("reference_demonstration")
    with pytest.raises(SystemExit, match="takes no such parameter"):
        main(["run", "reference_demonstrations", "--profile", "smoke", "--set", "domains=[1]"])
    assert Result(timing=("*.ms_per_call",)).is_timing("gaussian.d2.n100.ms_per_call")


def test_results_verify_reruns_a_notebook_and_compares_value_by_value(tmp_path, monkeypatch):
    import json

    from flair_lib.artifact.cli import main
    from flair_lib.artifact.publish.notebooks import verify

    monkeypatch.setenv("FLAIR_RESULTS", str(tmp_path))
    assert main(["run", "reference_demonstrations", "--profile", "smoke"]) == 0  # the "committed" file
    assert verify(["reference_demonstrations"], "smoke") == {"reference_demonstrations": []}
    path = tmp_path / "smoke" / "reference_demonstrations.json"
    doc = json.loads(path.read_text())
    doc["values"]["horizon"] = 499
    path.write_text(json.dumps(doc))
    assert verify(["reference_demonstrations"], "smoke") == {
        "reference_demonstrations": [{"key": "horizon", "old": 499, "new": 500}]}
    assert json.loads(path.read_text())["values"]["horizon"] == 499  # the committed file is left as it was
