"""The notebooks' one call (``notebook.open_study``) and the claims tables they show beside the paper."""

import json
from pathlib import Path

import pandas as pd
import pytest

from flair_lib.artifact import notebook
from flair_lib.artifact.claims import ledger, load_claims
from flair_lib.artifact.profiles import get_profile
from flair_lib.artifact.results import Run, load_results

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def _dotted(values: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in values.items():
        if isinstance(v, dict):
            out.update(_dotted(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _committed_run(name: str, profile: str, tmp_path) -> Run:
    doc = load_results(name, profile)
    run = Run(name, get_profile(profile), root=tmp_path)
    run.log_values(_dotted(doc["values"]))
    return run


def test_start_names_a_parameter_the_study_does_not_take():
    assert notebook.parameters_of("table4_policy_metrics") == ["domains"]
    with pytest.raises(notebook.UnknownParameter, match="seeds: table4_policy_metrics takes no such parameter "
                                                         r"\(it takes: domains\)"):
        notebook.start("table4_policy_metrics", get_profile("smoke"), {"seeds": 3})


def test_a_notebooks_claims_table_is_the_claims_pages_judgement(tmp_path):
    """On the committed values the notebook's table and the ledger give each claim the same verdict and cause."""
    name = "table2_mixture_optimisers"
    table = notebook.claims_table(_committed_run(name, "quick", tmp_path))
    ids = [c.id for c in load_claims() if c.notebook == name]
    assert list(table.index) == ids and list(table.columns) == ["text", "paper", "ours", "verdict", "cause", "why"]
    page = {a.claim.id: a for a in ledger() if a.claim.notebook == name and a.profile == "quick"}
    assert page, "the ledger judges some Table 2 claims at quick"
    for cid, a in page.items():
        assert (table.loc[cid, "verdict"], table.loc[cid, "cause"]) == (a.verdict, a.cause), cid
        assert table.loc[cid, "ours"] == pytest.approx(a.ours)


def test_beside_paper_replaces_the_claim_column_by_the_papers_value_and_verdict(tmp_path):
    run = _committed_run("task_reward_correlation", "quick", tmp_path)
    claims = {c.key: c for c in load_claims() if c.notebook == "task_reward_correlation"}
    key = next(iter(claims))
    frame = pd.DataFrame({"ours": [1.0, 2.0], "claim": [key, "no.such.claim"]})
    out = notebook.beside_paper(frame, run)
    assert list(out.columns) == ["ours", "paper", "verdict"]
    assert out["paper"].iloc[0] == claims[key].paper and pd.isna(out["paper"].iloc[1])
    assert out["verdict"].iloc[0] in {"reproduced", "same direction", "not reproduced", "underpowered",
                                      "never reached"} and out["verdict"].iloc[1] == ""
    bare = notebook.beside_paper(frame, run, column="paper r", verdict=False)
    assert list(bare.columns) == ["ours", "paper r"]


def test_table4s_shown_tables_hold_every_value_and_its_claim(tmp_path):
    from flair_lib.artifact.studies import table4_policy_metrics as t4

    doc = load_results("table4_policy_metrics", "quick")
    values = _dotted(doc["values"])
    domains = [d for d, s in t4.SHORT.items() if s in doc["values"]]
    shown = t4.shown_tables(values, domains)
    rows = shown["rows"]
    assert len(rows) == len(domains) * len(t4.METRICS) * len(t4.METHODS)
    for (d, metric, method), r in rows.iterrows():
        key = f"{t4.SHORT[d]}.{method}.{metric}"
        assert r["ours"] == values[key] and r["claim"] == key
    assert len(shown["tests"]) == len(domains) * len(t4.METRICS)
    against = shown["against"]
    assert len(against) == 2 * len(domains) * len(t4.METRICS)
    held = against["FLAIR better (seed 0)"]
    assert held.dtype == bool and 0 < held.sum() < len(held)  # the committed quick run: some orderings hold
    keys = {c.key for c in load_claims() if c.notebook == "table4_policy_metrics"}
    assert set(rows["claim"]) & keys and set(shown["tests"]["claim Q"]) & keys  # the claim keys are the ledger's


def test_every_notebook_that_opens_a_study_opens_its_own():
    import re

    opened = 0
    for path in sorted(NOTEBOOKS.glob("*.ipynb")):
        src = "\n".join("".join(c["source"]) for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code")
        for name in re.findall(r'open_study\("([a-z0-9_]+)"', src):
            assert name == path.stem, path.name
            opened += 1
    assert opened >= 5
