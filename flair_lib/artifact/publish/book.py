"""Build the Jupyter Book (1.x, Sphinx) from the executed notebooks, fully offline.

Staging folder ``build/<profile>/book`` = the sources in ``book/`` + the executed notebooks +
the generated claims ledger + the results files and clean notebook sources (served as plain files,
so that every figure links to what made it) + MathJax from a local copy. Jupyter Book is told not
to execute anything; the HTML lands in ``book/_build/html``. Afterwards every page is checked for
assets loaded from another host, which would break reading offline.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

from flair_lib.artifact.claims import ledger
from flair_lib.artifact.publish import committed
from flair_lib.artifact.publish.ledger_pages import render_claims, render_front, render_page_claims, verdict_figure
from flair_lib.artifact.publish.notebooks import executed_dir, toc_notebooks
from flair_lib.base.paths import repo_root, results_dir

# An asset the browser fetches by itself: <script src>, <link href>, <img src>, <iframe src>, CSS url().
_EXTERNAL = re.compile(
    r"""<(?:script|img|iframe|source|audio|video)\b[^>]*\bsrc\s*=\s*["'](?:https?:)?//[^"']+"""
    r"""|<link\b[^>]*\bhref\s*=\s*["'](?:https?:)?//[^"']+"""
    r"""|url\(\s*["']?(?:https?:)?//[^)]+\)""",
    re.IGNORECASE,
)


def external_assets(html_dir: Path) -> list[str]:
    """Every reference to an asset on another host in the built HTML and CSS (should be none)."""
    hits = []
    for path in sorted(html_dir.rglob("*")):
        if path.suffix not in (".html", ".css") or not path.is_file():
            continue
        for m in _EXTERNAL.finditer(path.read_text(errors="replace")):
            hits.append(f"{path.relative_to(html_dir)}: {m.group(0)[:120]}")
    return hits


def reader_first(src: Path, dst: Path, claims: str | None = None) -> None:
    """Copy an executed notebook for the book so that a reader sees prose, figures and tables first:
    every code cell's input is collapsed behind a toggle, and the parameters cells (the source's
    and papermill's injected one) are left out of the page. ``claims`` (Markdown: the ledger's verdicts
    on the page's claims) goes after the page's first cell, its title and introduction."""
    nb = json.loads(src.read_text())
    if claims:
        nb["cells"].insert(1, {"cell_type": "markdown", "id": "flair-ledger-claims", "metadata": {}, "source": claims})
    for cell in nb["cells"]:
        if cell.get("cell_type") != "code":
            continue
        tags = cell.setdefault("metadata", {}).setdefault("tags", [])
        if {"parameters", "injected-parameters"} & set(tags):
            tags.append("remove-cell")
        elif "hide-input" not in tags:
            tags.append("hide-input")
    dst.write_text(json.dumps(nb, indent=1, ensure_ascii=False))


# task workers came from a forkserver from this commit's time on, and until results recorded
# ``cpu_time_counts_task_workers`` their CPU time was not counted (not the kernel's children)
WORKERS_MISSED_SINCE = "2026-12-21T01:59:16+00:00"


def _cpu_cells(doc: dict) -> tuple[str, str]:
    """A results document's CPU hours and the wall time they imply on 2 / 16 / 64 cores."""
    cpu = doc.get("cpu_time_s")
    if not isinstance(cpu, (int, float)):
        return "not recorded", "—"
    if not doc.get("cpu_time_counts_task_workers") and str(doc.get("started", "")) >= WORKERS_MISSED_SINCE:
        return f"{cpu / 3600:.2f}, its task workers not counted", "—"
    return f"{cpu / 3600:.2f}", " / ".join(f"{cpu / 60 / n:.1f} min" for n in (2, 16, 64))


def numerics_markdown(names: list[str], results_root: Path) -> str:
    """The Reproducing page's numerics section: how many results files were made with the pinned kernels
    (and which were not), and what pinning cost in the last ``make bench`` (generated at build)."""
    from flair_lib.artifact.results import ResultsFormatError, doc_numerics, load_results

    modes: dict[str, list[str]] = {}
    recorded = 0
    for prof in ("quick", "paper"):
        for name in names:
            try:
                doc = load_results(name, prof, root=results_root / prof)
            except ResultsFormatError:
                continue
            if doc is not None:
                modes.setdefault(doc_numerics(doc), []).append(f"`{prof}/{name}`")
                recorded += bool((doc.get("environment") or {}).get("numerics"))
    total = sum(len(v) for v in modes.values())
    lines = ["", "## The numeric kernels of the committed results", "",
             f"Of the {total} committed results files (quick and paper), {len(modes.get('pinned', []))} were made "
             f"with the pinned AVX2 kernels ({recorded} record their kernels; the others predate the record and "
             "were made with the same AVX2 kernels on the machines of that time)."]
    for m in ("native", "custom"):
        if modes.get(m):
            lines.append(f" Made with {m} numerics: {', '.join(modes[m])}.")
    doc = _bench(results_root)
    r, v = doc.get("ratios", {}), doc.get("values", {})
    if "numerics_native_over_pinned" in r:
        def arm(mode: str, part: str) -> str:
            best, slow = v[f"numerics_{mode}_{part}"], v.get(f"numerics_{mode}_{part}_slowest")
            return f"{best:.2f} s" + (f" (slowest run {slow:.2f} s)" if slow is not None else "")

        runs = doc.get("settings", {}).get("numerics_repeats", 2)
        lines += ["", f"Pinning's cost, from the last `make bench` ({doc.get('created', '')[:10]}, best of {runs} "
                  "alternating runs of each arm, each in a process of its own): one IP AIRL iteration "
                  f"{arm('pinned', 'airl_iteration_s')} pinned against {arm('native', 'airl_iteration_s')} "
                  f"native, one mixture step of 30 candidates {arm('pinned', 'mixture_step_s')} against "
                  f"{arm('native', 'mixture_step_s')}; the libraries' own kernels ran "
                  f"{r['numerics_native_over_pinned']:.2f} times as fast as the pinned ones. Where an arm's "
                  "slowest run is further from its best than the two arms' best runs are from each other, the "
                  "ratio is inside this machine's drift and does not measure pinning (the story above)."]
    else:
        lines += ["", "Pinning's cost has not been measured by `make bench` yet."]
    return "\n".join(lines) + "\n"


def _bench(results_root: Path) -> dict:
    """The last ``make bench`` (``results/bench.json``), or {} when there is none or it does not parse."""
    bench = results_root / "bench.json"
    try:
        return json.loads(bench.read_text()) if bench.exists() else {}
    except ValueError:
        return {}


def gpo_markdown(results_root: Path) -> str:
    """The Reproducing page's GPO table, from the last ``make bench`` (``gpo_*`` values): CPU seconds per batch
    of 30 suggestions, ours against the refit-every GPO, and 40 searches to the paper's cap."""
    doc = _bench(results_root)
    v, st = doc.get("values", {}), doc.get("settings", {})
    points = [int(k.split("_")[1]) for k in v if k.startswith("gpo_") and k.endswith("_ours_batch_cpu_s")]
    if not points:
        return "GPO's cost per batch has not been measured by `make bench` yet.\n"
    points, searches = sorted(points), st.get("gpo_searches", 40)
    lines = [f"Measured by the last `make bench` ({doc.get('created', '')[:10]}), CPU seconds of a batch of "
             f"{st.get('gpo_batch', 30)} suggestions for {st.get('gpo_strategies', 5)} weights:", "",
             "| points seen | GPO now | the refit-every GPO | ratio |", "|---|---|---|---|"]
    for n in points:
        ours, old = v[f"gpo_{n}_ours_batch_cpu_s"], v[f"gpo_{n}_refit_every_batch_cpu_s"]
        lines.append(f"| {n:,} | {ours:.1f} s | {old:.1f} s | {old / ours:.1f} |")
    ours_h, old_h = (v.get(f"gpo_{searches}_searches_{k}_cpu_h") for k in ("ours", "refit_every"))
    if ours_h is not None and old_h is not None:
        lines.append(f"| {searches} searches to {points[-1]:,} | {ours_h:.1f} CPU-h | {old_h:.1f} CPU-h | |")
    return "\n".join(lines) + "\n"


def costs_markdown(names: list[str], results_root: Path) -> str:
    """The Reproducing page's cost table: per notebook and profile, what its last run recorded (wall
    time and CPU time: the kernel's, its finished worker processes' and its tasks'), and the wall time that CPU time
    implies on 2, 16 and 64 cores when its trainings spread perfectly (a lower bound)."""
    from flair_lib.artifact.results import load_results

    lines = ["", "## What each notebook costs", "",
             "Measured by each notebook's last run at each profile, as its results file records them (generated "
             "when the book is built). CPU hours are the kernel's, its finished worker processes' and those of "
             "the tasks it ran on other workers; a run recorded before CPU time was recorded shows its wall "
             "time only, and one recorded from 2026-12-21 until task workers' CPU time was counted says so. "
             "*On n cores* divides the CPU hours by n: a lower bound, reached only when the notebook's "
             "trainings spread evenly over the cores. A run whose trainings came from the cache cost only what it "
             "computed itself; the cold cost, training included, is what `make reproduce` measures. Where a "
             "profile has no row, the notebook has not been run at it here yet.", "",
             "| notebook | profile | wall | CPU hours | on 2 / 16 / 64 cores (at least) | run |",
             "|---|---|---|---|---|---|"]
    for name in names:
        for prof in ("smoke", "quick", "paper"):
            try:
                doc = load_results(name, prof, root=results_root / prof)
            except ValueError:
                doc = None
            if doc is None or not isinstance(doc.get("wall_time_s"), (int, float)):
                continue
            cpu_h, spread = _cpu_cells(doc)
            lines.append(f"| {name} | {prof} | {doc['wall_time_s'] / 60:.1f} min | {cpu_h} | {spread} | "
                         f"{doc.get('started', '?')} |")
    return "\n".join(lines) + "\n"


def estimates_markdown(names: list[str], results_root: Path) -> str:
    """The Reproducing page's estimated costs: per notebook with a cost model (its study's ``cost``) and
    profile, the CPU hours of its trainings from an empty cache, extrapolated from the units the last
    ``rollout_throughput`` run measured, and the least wall time that implies at ``paper``."""
    from flair_lib.artifact.catalogue.studies import cost_models, declared
    from flair_lib.artifact.pipeline import costs
    from flair_lib.artifact.profiles import ABBREVIATION, PROFILE_NAMES, get_profile
    from flair_lib.artifact.results import load_results

    head = ["", "## What each notebook would cost, estimated", ""]
    for prof in ("quick", "paper", "smoke"):  # the first rollout_throughput run that measured the units
        doc = load_results("rollout_throughput", prof, root=results_root / prof)
        try:
            units = costs.units_from(doc.get("values", {})) if doc is not None else None
        except ValueError:  # made before the units were measured
            units = None
        if units:
            break
    else:
        return "\n".join(head + ["No `rollout_throughput` results with cost units yet: they are what these "
                                 "estimates are extrapolated from.", ""])
    commit = str(doc.get("environment", {}).get("git", {}).get("commit", "?"))[:8]
    lines = head + [
        "**Extrapolated, not measured**: the AIRL iterations and mixture candidates each notebook's settings ask "
        "for (each study's `cost`, built with `flair_lib/artifact/pipeline/costs.py`, which says what it counts "
        "and leaves out), priced with the per-domain "
        f"units {{doc}}`notebooks/rollout_throughput` measured at `{doc.get('profile')}` on "
        f"{str(doc.get('started', '?'))[:10]} (commit `{commit}`): an AIRL "
        "iteration " + ", ".join(f"{ABBREVIATION[d]} {units['airl', d]:.2f} s" for d in costs.CONTROL)
        + "; a mixture candidate " + ", ".join(f"{ABBREVIATION[d]} {units['candidate', d] * 1000:.0f} ms"
                                              for d in costs.CONTROL) + ". "
        "Where FLAIR decides, the count is an upper bound: every arrival trains a new strategy; a row marked "
        "expected counts only the new strategies a FLAIR that works as the paper says would train. Each notebook is "
        "counted from an empty cache, so notebooks that share runs (the comparison's, the experts) are charged "
        "for them each, and the total overstates. The wall times are lower bounds: per stage, the longer of its "
        "CPU time over the cores and its longest training, which one core runs alone.", "",
        "| notebook | " + " | ".join(f"{p} CPU hours" for p in PROFILE_NAMES) + " | paper on 2 / 16 / 64 cores |",
        "|---|" + "---|" * (len(PROFILE_NAMES) + 1)]
    total = dict.fromkeys(PROFILE_NAMES, 0.0)

    def row(label: str, est: dict) -> str:
        cpu = " | ".join(f"{est[p]['cpu_s'] / 3600:.2f}" for p in PROFILE_NAMES)
        walls = " / ".join(f"{est['paper'][f'wall_s_{n}'] / 3600:.1f} h" for n in (2, 16, 64))
        return f"| {label} | {cpu} | {walls} |"
    models = cost_models()
    for name in names:
        if name not in models:
            continue
        est = {p: costs.estimate(models[name](get_profile(p)), units) for p in PROFILE_NAMES}
        for p in PROFILE_NAMES:
            total[p] += est[p]["cpu_s"]
        leaves_out = declared(name).cost_leaves_out
        lines.append(row(f"{name} (leaving out {leaves_out})" if leaves_out else name, est))
        if what := declared(name).expected_cost:  # the same notebook when FLAIR decides as the paper expects
            lines.append(row(f"… expected ({what})", {p: costs.estimate(models[name](get_profile(p), expected=True),
                                                                        units) for p in PROFILE_NAMES}))
    sums = " | ".join(f"{total[p] / 3600:.1f}" for p in PROFILE_NAMES)
    lines.append(f"| all of the above (upper bounds) | {sums} | |")
    rest = [n for n in names if n not in models]
    lines += ["", "Not modelled (their cost is not AIRL iterations or mixture candidates; the measured table above "
              "has them): " + ", ".join(rest) + ".", ""]
    return "\n".join(lines)


def place(text: str, mark: str, insert: str, keep: bool = False) -> str:
    """``text`` with ``insert`` on the line that starts with ``mark`` (before it, with ``keep``); appended
    when no line does."""
    lines = text.splitlines()
    at = next((i for i, line in enumerate(lines) if line.startswith(mark)), None)
    if at is None:
        return text.rstrip("\n") + "\n\n" + insert
    return "\n".join(lines[:at] + [insert] + lines[at + (0 if keep else 1):]) + "\n"


def summary_markdown(names: list[str], results_root: Path) -> str:
    """The Reproducing page's summary, generated: per profile, the notebooks with results, how many are stale
    and what their last runs cost; then the last ``make bench``'s speed targets."""
    from flair_lib.artifact.catalogue.inventory import stale_reasons
    from flair_lib.artifact.results import ResultsFormatError, load_results

    lines = ["## At a glance", "", "Generated when the book is built, from the results files (each records its own "
             "run) and `results/bench.json`.", "",
             "| profile | notebooks with results | stale | their last runs' wall time | CPU hours (where recorded) "
             "| runs made |",
             "|---|---|---|---|---|---|"]
    for prof in ("quick", "paper", "smoke"):
        docs = []
        for name in names:
            try:
                doc = load_results(name, prof, root=results_root / prof)
            except ResultsFormatError:
                doc = None
            if doc is not None:
                docs.append(doc)
        if not docs:
            continue
        wall = sum(d.get("wall_time_s") or 0 for d in docs) / 3600
        cpu = sum(d.get("cpu_time_s") or 0 for d in docs) / 3600
        days = sorted(str(d.get("started", ""))[:10] for d in docs if d.get("started"))
        lines.append(f"| `{prof}` | {len(docs)} of {len(names)} | {sum(bool(stale_reasons(d)) for d in docs)} | "
                     f"{wall:.1f} h | {cpu:.1f} | {days[0]} to {days[-1]} |" if days else "| — | — |")
    lines += ["", "A run that found its trainings in the cache cost only what it computed itself: the cold costs are "
              "in the appendix and in the estimates at the end of this page.", ""]
    doc = _bench(results_root)
    if not isinstance(doc.get("targets"), dict):
        return "\n".join(lines + ["`make bench` has not been run here yet.", ""])
    met = doc.get("met", {})
    lines += [f"The last `make bench` ({str(doc.get('created', ''))[:10]}): {sum(bool(v) for v in met.values())} of "
              f"{len(doc['targets'])} speed targets met, each a ratio measured in one process.", "",
              "| ratio | measured | target | met |", "|---|---|---|---|"]
    for key, (op, target) in doc["targets"].items():
        value = doc.get("ratios", {}).get(key)
        shown = f"{value:.2f}" if isinstance(value, (int, float)) else "—"
        op = {"<=": "≤", ">=": "≥"}.get(op, op)
        lines.append(f"| {key.replace('_', ' ')} | {shown} | {op} {target:g} | {'yes' if met.get(key) else 'no'} |")
    return "\n".join(lines) + "\n"


def stage(profile: str, mathjax: Path, root: Path | None = None) -> Path:
    root = root or repo_root()
    st = root / "build" / profile / "book"
    shutil.rmtree(st, ignore_errors=True)
    shutil.copytree(root / "book", st, ignore=shutil.ignore_patterns("_build"))
    nb_out = st / "notebooks"
    nb_out.mkdir(exist_ok=True)
    missing = []
    res = results_dir()
    assessments = ledger(results_root=res)
    for name in toc_notebooks(root):
        src = executed_dir(profile, root) / f"{name}.ipynb"
        if not src.exists():
            missing.append(name)
            continue
        reader_first(src, nb_out / src.name, render_page_claims(name, assessments, profile, res))
        extra_src = st / "_extra" / "sources"
        extra_src.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / "notebooks" / src.name, extra_src / src.name)
    if missing:
        raise SystemExit(f"error: notebooks not executed at profile {profile!r}: {missing}; "
                         f"run `make notebooks PROFILE={profile}` first")
    # Results of every profile that has them: the ledger may cite any of them.
    verdict_figure(assessments, st / "claims_verdicts.png")
    # the front page, before its table of contents: the verdict, then which results were computed for this
    # build and which came committed
    intro, toc = st / "intro.md", "```{tableofcontents}"
    table = committed.origins_markdown(committed.origins(toc_notebooks(root), executed_dir(profile, root)))
    text = intro.read_text()
    text = text.replace(toc, table + "\n" + toc, 1) if toc in text else text + table
    intro.write_text(place(text, "% VERDICT", render_front(assessments, figure="claims_verdicts.png",
                                                          results_root=res)))
    if res.exists():
        shutil.copytree(res, st / "_extra" / "results", dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("*.tmp", ".*", "*.ipynb"))
    names = toc_notebooks(root)
    page = st / "reproducing.md"
    detail = numerics_markdown(names, res) + costs_markdown(names, res) + estimates_markdown(names, res)
    text = place(page.read_text(), "% GENERATED", summary_markdown(names, res))
    page.write_text(place(place(text, "% GPO", gpo_markdown(res)), "## Appendix", detail + "\n", keep=True))
    (st / "claims.md").write_text(render_claims(assessments, figure="claims_verdicts.png", root=root))
    if not (mathjax / "es5" / "tex-mml-chtml.js").exists():
        raise SystemExit(f"error: {mathjax}/es5/tex-mml-chtml.js missing; run `make book` (it fetches MathJax)")
    # Not under _static: Jupyter Book would add every .js file found there to every page.
    shutil.copytree(mathjax / "es5", st / "_extra" / "mathjax" / "es5")
    return st


def build(profile: str, mathjax: Path, root: Path | None = None) -> Path:
    """Stage and build the book; returns the HTML folder. Exits non-zero on a build error or on
    any asset that would be fetched from the network."""
    root = root or repo_root()
    st = stage(profile, Path(mathjax), root)
    out = root / "book"
    jb = Path(sys.executable).with_name("jupyter-book")
    cmd = [str(jb), "build", str(st), "--path-output", str(out), "--all",
           "--keep-going"]
    proc = subprocess.run(cmd, cwd=root)
    html = out / "_build" / "html"
    if proc.returncode != 0 or not (html / "index.html").exists():
        raise SystemExit(f"error: jupyter-book build failed (exit {proc.returncode})")
    hits = external_assets(html)
    if hits:
        raise SystemExit("error: the book loads assets from the network, it would not read offline:\n  "
                         + "\n  ".join(hits[:20]))
    (html / ".profile").write_text(profile + "\n")
    return html
