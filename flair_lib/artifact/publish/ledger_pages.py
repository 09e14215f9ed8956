"""The book's pages made from the claims ledger: the claims page and the front page's verdict.

Both are generated when the book is built (``book.stage``) from ``claims.ledger``'s assessments; nothing
on them is typed in. Numbers are shown to three significant figures in one format (``display.sig``).
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from flair_lib.artifact.claims import CAUSES, VERDICTS, Assessment, _fmt, assess
from flair_lib.base.paths import repo_root

HEADLINE = ("ABS.returns", "ABS.episodes")  # the abstract's two numbers


def notebook_title(name: str, root: Path | None = None) -> str:
    """The first ``# `` heading of ``notebooks/<name>.ipynb`` (the page's title), or the name."""
    path = (root or repo_root()) / "notebooks" / f"{name}.ipynb"
    try:
        cells = json.loads(path.read_text())["cells"]
    except (OSError, ValueError, KeyError):
        return name
    for c in cells:
        if c.get("cell_type") == "markdown":
            for line in "".join(c.get("source", "")).splitlines():
                if line.startswith("# "):
                    return line[2:].strip()
    return name


def short_title(name: str, root: Path | None = None) -> str:
    """The page title's part before its colon or parenthesis: "Table 2", "Scalability", "InfoGAIL against FLAIR"."""
    return notebook_title(name, root).split(":")[0].split(" (")[0].strip()


def _ordered(names) -> list[str]:
    """``names`` once each, in the book's order (``book/_toc.yml``; a notebook not listed goes last): the
    claims page's sections and the verdict figure's bars follow the pages a reader turns."""
    from flair_lib.artifact.publish.notebooks import toc_notebooks

    order = {n: i for i, n in enumerate(toc_notebooks())}
    return sorted(dict.fromkeys(names), key=lambda n: order.get(n, len(order)))


COLOURS = {"reproduced": "#2a9d55", "same direction": "#e9c46a", "not reproduced": "#d1495b",
           "never reached": "#8ab6d6", "underpowered": "#9d8ec7", "not yet run": "#c8c8c8"}


def verdict_figure(assessments: list[Assessment], path: Path, root: Path | None = None) -> None:
    """A stacked bar per table or figure of the paper: how many of its claims have each verdict."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd
    import seaborn as sns

    from flair_lib.artifact.display import book_theme

    book_theme()
    pages = _ordered(a.claim.notebook for a in assessments)
    label = {n: short_title(n, root) for n in pages}
    df = pd.DataFrame({"page": [label[a.claim.notebook] for a in assessments],
                       "verdict": [a.verdict for a in assessments]})
    df["page"] = pd.Categorical(df["page"], categories=list(dict.fromkeys(label[n] for n in pages)))
    used = [v for v in VERDICTS if v in set(df["verdict"])]
    fig, ax = plt.subplots(figsize=(8, 0.32 * len(pages) + 1.4))
    sns.histplot(df, y="page", hue="verdict", hue_order=used, multiple="stack", discrete=True, shrink=0.8,
                 palette=COLOURS, edgecolor="white", linewidth=0.5, alpha=1, ax=ax)
    ax.set(xlabel="claims", ylabel="")
    ax.xaxis.get_major_locator().set_params(integer=True)
    sns.move_legend(ax, "lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(used), title=None, frameon=False)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _page(notebook: str) -> str:
    return f"notebooks/{notebook}.ipynb"


def _results_link(a: Assessment) -> str:
    # raw HTML: a Markdown link to a file outside the book's sources is a broken MyST xref
    return f'<a href="results/{a.profile}/{a.claim.notebook}.json">{a.profile}</a>'


def _ours(a: Assessment, link: bool = True) -> str:
    if a.ours is None:
        return "—"
    prof = _results_link(a) if link else a.profile
    if a.execution == "interactive":
        prof += ", interactive"
    covers = f", {a.covers}" if a.covers else ""
    return f"{'> ' if a.bound else ''}{_fmt(a.ours)} <small>({prof}{covers})</small>"


def _paper(a: Assessment) -> str:
    c = a.claim
    tol = f"±{_fmt(c.abs_tol)}" if c.abs_tol is not None else f"±{c.tol:.0%}"
    return f"{_fmt(c.paper)} <small>{tol}</small>"


def _verdict(a: Assessment) -> str:
    v = f"**{a.verdict}**" if a.verdict == "reproduced" else a.verdict
    notes = []
    if a.claim.direction and a.direction_holds is not None and a.verdict != "underpowered":
        notes.append("direction holds" if a.direction_holds else "direction fails")
    if a.stale:
        notes.append("**stale**")
    if a.numerics != "pinned":
        notes.append(f"{a.numerics} numerics")
    return v + (f" <small>({', '.join(notes)})</small>" if notes else "")


def _why(a: Assessment) -> str:
    if a.cause is None:
        return "—"
    why = f"[{a.cause}]({_page(a.evidence)})" if a.evidence else a.cause
    return why + (": " + a.why.replace("|", "\\|") if a.why else "")


def _row(a: Assessment, link: bool = True) -> str:
    c = a.claim
    text = c.text.replace("|", "\\|") + (" ¹" if c.origin != "supplementary" else "")
    return f"| {text} <br><small>`{c.id}`</small> | {_paper(a)} | {_ours(a, link)} | {_verdict(a)} | {_why(a)} |"


_HEAD = ["| claim | paper | ours | verdict | why |", "|---|---|---|---|---|"]


def _claims(n: int) -> str:
    return f"{n} claim" + ("" if n == 1 else "s")


def _counts(assessments: list[Assessment]) -> str:
    counts = Counter(a.verdict for a in assessments)
    return ", ".join(f"{counts[v]} {v}" for v in VERDICTS if counts[v])


def render_claims(assessments: list[Assessment], link_results: bool = True, figure: str | None = None,
                  root: Path | None = None) -> str:
    """The claims page (MyST): the counts and ``figure``, the abstract's claims, then one section per table or
    figure of the paper (its notebook page's title, linked), a row per claim."""
    causes = Counter(a.cause for a in assessments if a.cause)
    lines = [
        "# Reproduction status: the claims ledger",
        "",
        "Every quantitative claim of the supplementary (and the abstract's two headline numbers), the "
        "paper's value beside ours, the profile ours came from, a verdict and, for every verdict short of "
        "*reproduced*, why. This page is generated by `flair_lib.artifact.claims` from "
        "`flair_lib/artifact/claims.toml` and the results files; nothing on it is typed in.",
        "",
        f"**{len(assessments)} claims**: {_counts(assessments)}.",
        "",
        "Verdicts: **reproduced** (within the claim's tolerance, shown beside the paper's value, and its "
        "qualitative direction holds), *same direction* (the number differs but the qualitative claim holds), "
        "*not reproduced*, *never reached* (the method never reached the target within its budget: ours is a "
        "lower bound, shown as > x), *underpowered* (at this profile the learners do not reach the competence the "
        "claim needs, so the value is evidence neither way: judged by the policies' returns, normalised from the "
        "random policy's, 0, to the weakest demonstration's, 1, or for Figure 8's strategy counts by the share of "
        "new strategies the loop trained and then dropped for a mixture), *not yet run*.",
        "",
        "Causes (the *why* column, from `claims.toml`'s `[[competence]]`, `[[variant]]` and `[[cause]]` rules): "
        + ", ".join(f"{causes[c]} {c}" for c in CAUSES if causes[c]) + ". *Unexplained*: no measurement says "
        "why yet. Where the claim's results file also holds the value an authors' computation gives on the same "
        f"policies, the why column shows it ({sum(bool(a.variants) for a in assessments)} claims); it is the "
        "cause where it reproduces the paper and ours does not.",
        "",
        "A value that averages fewer domains than the paper's (the abstract's two numbers at a profile that ran "
        "only some) says which it covers beside its profile, for example *Inverted Pendulum only*: it is the "
        "paper's claim for those domains, not for all of them.",
        "",
    ]
    if figure:
        lines += [f"```{{figure}} {figure}", ":alt: verdicts per table or figure", "",
                  "Verdicts per table or figure, counted from the rows below.", "```", ""]
    lines += _warnings(assessments)
    head = [a for a in assessments if a.claim.id in HEADLINE]
    if head:
        lines += ["## The abstract's headline results", "", *_HEAD, *(_row(a, link_results) for a in head), ""]
    groups: dict[str, list[Assessment]] = {}
    for a in assessments:
        if a.claim.id not in HEADLINE:
            groups.setdefault(a.claim.notebook, []).append(a)
    for notebook in _ordered(groups):
        rows = groups[notebook]
        lines += [f"## {notebook_title(notebook, root)}", "",
                  f"{_claims(len(rows))} ({', '.join(sorted({a.claim.source for a in rows}))}): {_counts(rows)}. "
                  f"Its page: [{short_title(notebook, root)}]({_page(notebook)}).", "",
                  *_HEAD, *(_row(a, link_results) for a in rows), ""]
    lines += ["", "¹ Not from the supplementary's text: the abstract, or values NOTES.md reads from the authors' "
              "scripts (the claim's `origin` field in `claims.toml` says which).", ""]
    return "\n".join(lines)


def _warnings(assessments: list[Assessment]) -> list[str]:
    lines = []
    by_hand = sorted({(a.claim.notebook, a.profile) for a in assessments if a.execution == "interactive"})
    if by_hand:
        lines += ["Made interactively (in JupyterLab, not by `make book` or `flair run`), possibly with edited "
                  "cells: " + ", ".join(f"`results/{p}/{nb}.json`" for nb, p in by_hand) + ".", ""]
    unpinned = sorted({(a.claim.notebook, a.profile, a.numerics) for a in assessments if a.numerics != "pinned"})
    if unpinned:
        lines += ["```{note}",
                  "Made with numeric kernels other than the pinned AVX2 ones (`FLAIR_NUMERICS=native` or another "
                  "pin), so their values need not match another machine's to the last bit: "
                  + ", ".join(f"`results/{p}/{nb}.json` ({m})" for nb, p, m in unpinned) + ".", "```", ""]
    stale = sorted({(a.claim.notebook, a.profile, a.stale) for a in assessments if a.stale})
    if stale:
        lines += ["```{warning}",
                  f"{sum(bool(a.stale) for a in assessments)} values come from results files that no longer match "
                  "what the code makes (marked **stale** below); run their notebooks again:", ""]
        lines += [f"- `results/{p}/{nb}.json`: {'; '.join(why)}" for nb, p, why in stale]
        lines += ["```", ""]
    smoke = sum(a.profile == "smoke" for a in assessments)
    if smoke:
        lines += ["```{warning}",
                  f"{smoke} of the values come from the `smoke` profile, which only checks that the wiring works. "
                  "Their verdicts are not evidence for or against the paper; build the book at `quick` or `paper`.",
                  "```", ""]
    return lines


def _by_profile(a: Assessment, results_root: Path | None) -> str:
    """``a``'s claim assessed at every profile whose results hold its value: "quick 2.20 (underpowered)"."""
    from flair_lib.artifact.results import load_results

    out = []
    for prof in ("paper", "quick"):
        doc = load_results(a.claim.notebook, prof, root=results_root / prof if results_root else None)
        if doc is not None and (v := assess(a.claim, doc.get("values", {}), prof)).ours is not None:
            verdict = a.verdict if prof == a.profile else v.verdict  # the ledger's, competence included
            out.append(f"{_fmt(v.ours)} at {prof}{f', {v.covers}' if v.covers else ''} ({verdict})")
    return "; ".join(out) or "not yet run"


def render_front(assessments: list[Assessment], figure: str | None = None,
                 results_root: Path | None = None) -> str:
    """The front page's verdict: the counts (and ``figure``), the abstract's two results at each profile, the
    commonest causes, and which profile the ledger's values come from."""
    profiles = Counter(a.profile for a in assessments if a.profile)
    lines = ["## The verdict so far", "",
             f"Of the paper's {len(assessments)} quantitative claims, our runs give: {_counts(assessments)} "
             "({doc}`claims`). The ledger takes each value from the most faithful profile that has it: "
             + ", ".join(f"{n} from `{p}`" for p, n in profiles.most_common()) + ".", ""]
    if figure:
        lines += [f"```{{figure}} {figure}", ":alt: verdicts per table or figure", ":width: 75%", "", "```", ""]
    head = {a.claim.id: a for a in assessments}
    if all(h in head for h in HEADLINE):
        lines += ["The abstract's two headline results:", "", "| claim | paper | ours |", "|---|---|---|"]
        lines += [f"| {head[h].claim.text} | {_fmt(head[h].claim.paper)} | {_by_profile(head[h], results_root)} |"
                  for h in HEADLINE]
        lines.append("")
    why = Counter((a.cause, (a.why or "").split(":")[0]) for a in assessments if a.cause)
    if why:
        lines += ["Why the others do not reproduce, the commonest causes first:", ""]
        for (cause, text), n in why.most_common(5):
            if cause == "unexplained":
                pages = Counter(a.claim.notebook for a in assessments if a.cause == "unexplained")
                text = "no measurement says why yet (" + ", ".join(
                    f"{short_title(p)}: {k}" for p, k in pages.most_common(4)) + ")"
            lines.append(f"- **{n} {cause}**: {text}.")
        lines += ["", "Each cause links to the page whose measurement backs it on the {doc}`claims` page.", ""]
    return "\n".join(lines)


def render_page_claims(notebook: str, assessments: list[Assessment], profile: str,
                       results_root: Path | None = None) -> str | None:
    """For a notebook's page built at ``profile``: its claims with this page's value beside the one the ledger
    takes (from the most faithful profile that has it), so that a page and the ledger never disagree
    silently. None for a notebook with no claims."""
    from flair_lib.artifact.results import load_results

    rows = [a for a in assessments if a.claim.notebook == notebook]
    if not rows:
        return None
    doc = load_results(notebook, profile, root=results_root / profile if results_root else None)
    values = (doc or {}).get("values", {})
    other = sorted({a.profile for a in rows if a.profile and a.profile != profile})
    lines = [f"```{{dropdown}} The ledger's verdicts on this page's {_claims(len(rows))}: {_counts(rows)}", ""]
    if other:
        lines += [f"This page was built at `{profile}`; the ledger takes "
                  + ", ".join(f"`{p}`" for p in other) + " where that profile has the value (both are shown).", ""]
    lines += ["| claim | paper | this page | the ledger's | verdict |", "|---|---|---|---|---|"]
    for a in rows:
        here = assess(a.claim, values, profile).ours
        lines.append(f"| {a.claim.text.replace('|', chr(92) + '|')} | {_paper(a)} | "
                     f"{_fmt(here) if here is not None else '—'} <small>({profile})</small> | "
                     f"{_ours(a, link=False)} | {_verdict(a)} |")
    lines += ["", "Causes and evidence: the {doc}`../claims` page.", "```"]
    return "\n".join(lines)
