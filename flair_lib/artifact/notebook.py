"""What a notebook calls: one call that opens its study, and the claims table each claims section shows.

A notebook's code is then its parameters, ``open_study``, and what it plots and explains; the study's
tables come from its ``Result``, never assembled again from ``run.values`` in a cell. ``flair run`` goes
through ``start`` too, so a notebook and the command line check parameters the same way and write the
same values.

    opened = open_study("table4_policy_metrics", profile, domains=domains)
    P, run, res = opened  # the profile, its results file, the study's values and tables
    claims_table(run)  # claim, text, paper, ours, verdict, cause, why
    beside_paper(res.tables["rows"], run)  # a study's table with the paper's value and the verdict
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from flair_lib.artifact.catalogue.studies import study
from flair_lib.artifact.claims import _attribute, _with_variants, assess, load_claims, load_rules
from flair_lib.artifact.display import tidy
from flair_lib.artifact.profiles import Profile, get_profile
from flair_lib.artifact.results import Run, load_results
from flair_lib.artifact.studies import Result


class UnknownParameter(ValueError):
    """A parameter the study's ``compute`` does not take."""


@dataclass
class Opened:
    """A study opened for a notebook: ``P`` its profile, ``run`` its results file (values logged),
    ``res`` its ``Result`` (``res.tables``: what the notebook shows). Unpacks as ``P, run, res``."""

    P: Profile
    run: Run
    res: Result

    def __iter__(self):
        return iter((self.P, self.run, self.res))


def parameters_of(name: str) -> list[str]:
    """The parameters study ``name``'s ``compute`` takes after the profile."""
    return list(inspect.signature(study(name).compute).parameters)[1:]


def start(name: str, P: Profile, params: dict, root: Path | None = None, execution: str | None = None):
    """``(run, result)``: study ``name`` computed at ``P`` with ``params``, its values logged into ``run``
    (not saved: the notebook's last cell, or ``flair run``, saves it). ``UnknownParameter`` names a
    parameter ``compute`` does not take, and the ones it does."""
    accepted = parameters_of(name)
    if unknown := sorted(set(params) - set(accepted)):
        raise UnknownParameter(f"{', '.join(unknown)}: {name} takes no such parameter "
                               f"(it takes: {', '.join(accepted) or 'none'})")
    run = Run(name, P, root=root, execution=execution)
    res = study(name).compute(P, **params)
    run.log_values(res.values)
    return run, res


def open_study(name: str, profile: str, **params) -> Opened:
    """Open study ``name`` for its notebook at ``profile`` (a name: papermill passes one): the book's
    display settings (``display.tidy``), the profile, the study computed with ``params`` and its values
    logged into a new results file."""
    tidy()
    P = get_profile(profile)
    run, res = start(name, P, params)
    return Opened(P, run, res)


def _judged(run: Run) -> list[tuple]:
    """``(claim, assessment)`` for each claim of ``run``'s notebook, judged on ``run``'s own values as the
    claims page judges them (``claims.ledger``: the verdict, and the cause of one short of "reproduced",
    with other notebooks' committed results where a rule reads them)."""
    name, profile = run.notebook, run.profile.name
    competence, causes, rules = load_rules()
    docs: dict[tuple[str, str], dict | None] = {}

    def doc_of(notebook: str, prof: str) -> dict | None:
        if (notebook, prof) == (name, profile):
            return {"values": run.values}
        if (notebook, prof) not in docs:
            docs[notebook, prof] = load_results(notebook, prof)
        return docs[notebook, prof]

    out = []
    for c in (c for c in load_claims() if c.notebook == name):
        a = _with_variants(assess(c, run.values, profile), rules, run.values)
        out.append((c, _attribute(dataclasses.replace(a, elsewhere=()), competence, causes, doc_of, rules)))
    return out


def claims_table(run: Run, variants: bool = False) -> pd.DataFrame:
    """The claims of ``run``'s notebook judged on its values (``_judged``): one row per claim, indexed by
    its id, columns ``text``, ``paper``, ``ours``, ``verdict``, ``cause``, ``why``; with ``variants``, each
    authors' variant's value and verdict beside ours."""
    rows = []
    for c, a in _judged(run):
        row = {"claim": c.id, "text": c.text, "paper": c.paper, "ours": a.ours, "verdict": a.verdict,
               "cause": a.cause, "why": a.why}
        if variants:
            for vname, value, verdict in a.variants:
                row[vname], row[f"{vname}: verdict"] = value, verdict
        rows.append(row)
    return pd.DataFrame(rows, columns=None if rows else ["claim"]).set_index("claim")


def beside_paper(frame: pd.DataFrame, run: Run, key: str = "claim", column: str = "paper",
                 verdict: bool = True) -> pd.DataFrame:
    """``frame`` with its ``key`` column (the results key of the claim each row holds) replaced by the
    paper's value (``column``) and, with ``verdict``, the ledger's verdict on ours: a study's table set
    beside the paper. A row whose key no claim holds gets an empty cell."""
    judged = {c.key: (c.paper, a.verdict) for c, a in _judged(run)}
    out = frame.copy()
    keys = out.pop(key)
    out[column] = [judged.get(k, (None, None))[0] for k in keys]
    if verdict:
        out["verdict"] = [judged.get(k, (None, ""))[1] or "" for k in keys]
    return out
