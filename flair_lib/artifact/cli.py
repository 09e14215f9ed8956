"""The researcher's command line: ``python -m flair_lib ...`` (also installed as ``flair``).

    flair data check PATH                         validate a dataset folder
    flair data import-flair-pickle PKL --domain lunar_lander --out DIR
    flair data list [--json]                      every dataset the project has
    flair lifelong --domain D [--profile P] [--no-bcd] [--demos diayn|reference] [--kl ours|authors_ip]
                                                  FLAIR's lifelong loop on D's demonstrations
    flair data manifest [--check]                 sha256 sums of the committed files under data/
    flair notebooks run --profile P [--only N] [--set NAME=JSON] [--jobs 2] [--reuse] [--make-data]
                                                  execute the book's notebooks with papermill
    flair notebooks check                         committed notebooks are clean and listed
    flair book build --profile P --mathjax DIR    build the HTML book from the executed notebooks
    flair book check [--html DIR]                 every page in headless Chromium, network off
    flair claims [--json]                         the claims ledger in the terminal
    flair run NOTEBOOK... [--profile P] [--compare] [--jobs 2]
                                                  a table's results from its library function, no notebook
    flair results check                           every results file parses; list the stale ones
    flair results verify NOTEBOOK...|--all [--profile P] [--empty-cache DIR] [--jobs 2]
                                                  re-run notebooks, compare value by value with results/
    flair cache keys [--profile P] [--json]       every artefact of a profile, its key and whether it is made
    flair cache pack|unpack --profile P           carry a profile's cache so far in carry/P/ (committed)
    flair graph [--profile P] [--json]            every study: what it reads and costs, what it was made from
    flair numerics [--json]                       the numeric kernels this process runs (exit 1 if not as pinned)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# experiments.TRAININGS' names, here without importing torch for the parser (tests/test_cli.py holds them equal)
TRAINING_NAMES = ("ours", "bcd_shared_adam", "bcd_with_task", "policy_on_task", "zero_new_mixture", "authors",
                  "authors_table6")


def _cmd_data_check(args) -> int:
    from flair_lib.data import DataFormatError, load_demoset

    try:
        ds = load_demoset(args.path)
    except DataFormatError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"ok: {args.path}: {ds.domain}, {ds.n_demonstrations} demonstrations, "
          f"{len(ds.demo_index)} trajectories of {ds.horizon} steps")
    return 0


def _cmd_data_import(args) -> int:
    from flair_lib.data import DataFormatError, import_flair_pickle, save_demoset

    try:
        ds = import_flair_pickle(args.pickle, args.domain, name=args.name or Path(args.out).name)
        save_demoset(ds, args.out, overwrite=args.overwrite)
    except (DataFormatError, FileExistsError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"wrote {args.out}: {ds.n_demonstrations} demonstrations, {len(ds.demo_index)} trajectories")
    return 0


def _cmd_data_list(args) -> int:
    from flair_lib.artifact.pipeline.registry import list_datasets

    rows = list_datasets(args.profile)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        for r in rows:
            state = "present" if r["present"] else "must be generated (make data)"
            print(f"{r['name']:40s} {r['domain']:18s} {r['kind']:15s} {r['n_demonstrations']!s:>4} demos "
                  f"{r['n_trajectories']!s:>6} traj  {r['path']}  [{state}]")
    return 0


def _cmd_data_manifest(args) -> int:
    from flair_lib.artifact.pipeline.registry import check_data_manifest, write_data_manifest

    if args.check:
        problems = check_data_manifest()
        for p in problems:
            print(f"error: {p}", file=sys.stderr)
        return 1 if problems else 0
    path = write_data_manifest()
    print(f"wrote {path}")
    return 0


def _cmd_data_make(args) -> int:
    from flair_lib.artifact.pipeline.registry import make_data

    make_data(args.profile, overwrite=args.overwrite, domains=args.domain)
    return 0


def _parameters(items: list[str]) -> dict:
    """``--set NAME=JSON`` items as a dict; a clear error for a bad one."""
    params = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.isidentifier():
            raise SystemExit(f"error: --set {item!r}: expected NAME=JSON, e.g. domains='[\"inverted_pendulum\"]'")
        if name == "profile":
            raise SystemExit("error: --set profile: the profile is set by --profile")
        try:
            params[name] = json.loads(value)
        except json.JSONDecodeError as e:
            raise SystemExit(f"error: --set {name}: the value is not JSON ({e.msg}): {value!r}") from None
    return params


def _cmd_notebooks_run(args) -> int:
    from flair_lib.artifact.pipeline.names import check_names
    from flair_lib.artifact.publish.notebooks import reuse_committed, run_notebooks, toc_notebooks

    known = toc_notebooks()
    names = [n for n in known if n in check_names(args.only, known)] if args.only is not None else known
    if args.reuse:
        names = reuse_committed(args.profile, names)
        if not names:
            return 0
    if args.make_data:
        from flair_lib.artifact.pipeline.registry import make_data

        make_data(args.profile)
    if args.jobs > 1:
        from flair_lib.artifact.catalogue import lanes

        return lanes.run_notebook_lanes(args.profile, names, args.jobs, [x for v in args.set for x in ("--set", v)])
    run_notebooks(args.profile, only=names if (args.only is not None or args.reuse) else None,
                  parameters=_parameters(args.set))
    return 0


def _cmd_run(args) -> int:
    import tempfile

    from flair_lib.artifact.catalogue.studies import STUDIES
    from flair_lib.artifact.notebook import UnknownParameter, start
    from flair_lib.artifact.pipeline.names import check_names
    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.publish.notebooks import toc_notebooks
    from flair_lib.artifact.results import diff_values, load_results

    names = [n for n in toc_notebooks() if n in STUDIES] if args.all else list(args.notebook)  # book order
    if not names:
        raise SystemExit("error: name a notebook, or --all")
    check_names(names, toc_notebooks())
    params, P, failed = _parameters(args.set), get_profile(args.profile), 0
    if args.jobs > 1:
        from flair_lib.artifact.catalogue import lanes

        extra = [x for v in args.set for x in ("--set", v)] + (["--compare"] if args.compare else [])
        return lanes.run_lanes(lambda lane: [sys.executable, "-m", "flair_lib", "run", *lane, "--profile",
                                             args.profile, *extra], names, args.jobs)
    for name in names:
        with tempfile.TemporaryDirectory(prefix="flair-run-") as tmp:
            try:
                run, res = start(name, P, params, root=Path(tmp) if args.compare else None, execution="flair run")
            except UnknownParameter as e:
                raise SystemExit(f"error: --set {e}") from None
            path = run.save()
            if not args.compare:
                print(f"wrote {path}")
                continue
            notebook = load_results(name, args.profile)
            if notebook is None:
                raise SystemExit(f"error: results/{args.profile}/{name}.json: missing; run the notebook first")
            fresh = json.loads(path.read_text())["values"]
            diffs = [d for d in diff_values(notebook["values"], fresh) if not res.is_timing(d["key"])]
        for d in diffs:
            print(f"differs: {name}: {d['key']}: notebook {d['old']!r}, flair run {d['new']!r}", file=sys.stderr)
        print(f"{name}: {len(diffs)} values differ from the notebook's results (timings left out)")
        failed += bool(diffs)
    return 1 if failed else 0


def _cmd_numerics(args) -> int:
    from flair_lib.base import numerics

    rec = numerics.numerics_record()
    if args.json:
        print(json.dumps(rec, indent=1))
    else:
        k = rec["kernels"]
        print(f"numerics: {rec['mode']} on {rec['cpu']['model'] or 'an unknown processor'} ({rec['cpu']['simd']})")
        for b in k["openblas"]:
            print(f"  OpenBLAS {b['version']} ({b['library']}): {b['architecture']}")
        print(f"  torch: {k['torch_cpu_capability']}")
        print(f"  numpy {k['numpy']}: dispatches {', '.join(k['numpy_dispatch']) or 'baseline only'}")
    numerics.check()
    return 0


def _cmd_lab(args) -> int:
    from flair_lib.artifact.publish.lab import run_lab

    return run_lab(args.port, args.profile)


def _cmd_notebooks_check(args) -> int:
    from flair_lib.artifact.publish.notebooks import check_sources

    problems = check_sources()
    for p in problems:
        print(f"error: {p}", file=sys.stderr)
    return 1 if problems else 0


def _cmd_book_build(args) -> int:
    from flair_lib.artifact.publish.book import build

    html = build(args.profile, Path(args.mathjax))
    print(f"book: {html / 'index.html'}")
    return 0


def _cmd_book_check(args) -> int:
    from flair_lib.artifact.publish.browser import book_pages, check_book
    from flair_lib.base.paths import repo_root

    shots = repo_root() / "build" / "book-screenshots"
    problems = check_book(Path(args.html), shots=shots)
    for page, why in problems.items():
        for w in why:
            print(f"error: {page}: {w}", file=sys.stderr)
    print(f"book: {len(book_pages(Path(args.html)))} pages read in headless Chromium at 1,400 px, {len(problems)} with "
          f"problems; the front and claims pages as a reader sees them: build/book-screenshots/")
    return 1 if problems else 0


def _cmd_claims(args) -> int:
    from flair_lib.artifact.claims import ledger

    rows = ledger()
    if args.json:
        print(json.dumps([{"id": a.claim.id, "paper": a.claim.paper, "ours": a.ours, "profile": a.profile,
                           "verdict": a.verdict, "stale": bool(a.stale), "stale_because": list(a.stale),
                           "execution": a.execution, "numerics": a.numerics, "cause": a.cause, "why": a.why,
                           "covers": a.covers,
                           "variants": [{"name": n, "value": v, "verdict": vd} for n, v, vd in a.variants]}
                          for a in rows], indent=1))
    else:
        print(claims_table(rows))
    return 0


def claims_table(rows) -> str:
    """The ledger for a terminal: a header, a line per claim (its id, short text, the paper's value and ours
    to three significant figures, the profile, the verdict and its cause), and a summary line."""
    from collections import Counter

    from flair_lib.artifact.claims import VERDICTS, _fmt

    def cut(text: str, n: int) -> str:
        return text if len(text) <= n else text[: n - 1] + "…"

    lines = [f"{'claim':32s} {'what':44s} {'paper':>9s} {'ours':>10s} {'profile':7s} verdict [cause]"]
    for a in rows:
        verdict = a.verdict + (" (stale)" if a.stale else "") + (f" ({a.numerics} numerics)"
                                                                if a.numerics != "pinned" else "")
        ours = ("> " if a.bound else "") + _fmt(a.ours) + ("*" if a.covers else "")
        lines.append(f"{cut(a.claim.id, 32):32s} {cut(a.claim.text, 44):44s} {_fmt(a.claim.paper):>9s} {ours:>10s} "
                     f"{a.profile or '—':7s} {verdict}{f' [{a.cause}]' if a.cause else ''}")
    counts = Counter(a.verdict for a in rows)
    lines.append(f"{len(rows)} claims: " + ", ".join(f"{counts[v]} {v}" for v in VERDICTS if counts[v])
                 + f"; {sum(bool(a.stale) for a in rows)} stale")
    lines += [f"* {a.claim.id}: {a.covers}" for a in rows if a.covers]
    return "\n".join(lines)


def _cmd_lifelong(args) -> int:
    from flair_lib.artifact import experiments
    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.results import Run

    tag = experiments.run_tag(args.domain, not args.no_bcd, args.demos, args.kl, args.training)
    # provenance (profile, seed, commit, versions)
    run = Run(f"lifelong_{tag}", get_profile(args.profile), execution="flair run")
    spec = experiments.LifelongSpec(args.domain, args.demos, bcd=not args.no_bcd, kl=args.kl, training=args.training)
    learner = experiments.lifelong(get_profile(args.profile), spec)
    run.log("order", learner.demo_ids)
    run.log("strategies", len(learner.strategies))
    run.log("records", learner.records)
    out = run.save()
    decisions = [r["decision"] for r in learner.records]
    print(f"{tag}: {len(learner.strategies)} strategies; {decisions.count('mixture')} mixtures; wrote {out}")
    return 0


def _cmd_cache_keys(args) -> int:
    from flair_lib.artifact.catalogue.inventory import artefacts
    from flair_lib.artifact.profiles import get_profile

    rows = artefacts(get_profile(args.profile))
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        for r in rows:
            print(f"{r['kind']:16s} {r['name']:34s} {r['key'] or '—':24s}  {r['state']}")
    return 0


def _cmd_cache_pack(args) -> int:
    from flair_lib.artifact.catalogue.carry import carry_dir, pack
    from flair_lib.artifact.profiles import get_profile

    P = get_profile(args.profile)
    m = pack(P)
    size = sum((carry_dir(P) / f).stat().st_size for f in m["files"])
    print(f"carry/{args.profile}: {len(m['units'])} items (entries, sets, checkpoints), {len(m['files'])} files, "
          f"{size / 2**20:.1f} MiB")
    for unit, why in m["left_out"].items():
        print(f"  left out: {unit} ({why})")
    return 0


def _cmd_cache_unpack(args) -> int:
    _unpack(args.profile, quiet=False)
    return 0


def _unpack(profile: str, quiet: bool = True) -> None:
    """Restore what ``carry/<profile>/`` holds and the cache does not (a new machine's first run)."""
    from flair_lib.artifact.catalogue.carry import unpack
    from flair_lib.artifact.profiles import get_profile

    skipped: list[str] = []
    copied = unpack(get_profile(profile), skipped)
    if copied or not quiet:
        print(f"carry/{profile}: restored {len(copied)} items (entries, sets, checkpoints) into the cache",
              file=sys.stderr)
    if skipped:
        n = len(skipped)
        print(f"carry/{profile}: left {n} item{'s' * (n != 1)} whose key the code no longer makes (e.g. {skipped[0]}); "
              f"`flair cache pack --profile {profile}` writes the carry afresh", file=sys.stderr)


# commands that make a profile's artefacts start from what carry/<profile>/ holds
_RESUMING = {"lifelong", "run", "notebooks", "data"}


def _cmd_graph(args) -> int:
    from flair_lib.artifact.publish.graph import nodes, render
    from flair_lib.artifact.publish.notebooks import toc_notebooks

    rows = nodes(args.profile, toc_notebooks())
    print(json.dumps(rows, indent=1) if args.json else render(rows, args.profile))
    return 0


def _cmd_results_check(args) -> int:
    from flair_lib.artifact.results import check_all

    errors, stale = check_all()
    for s in stale:
        print(s)
    for e in errors:
        print(f"error: {e}", file=sys.stderr)
    print(f"results: {len(errors)} unreadable, {len(stale)} stale")
    return 1 if errors else 0


def _cmd_results_verify(args) -> int:
    from flair_lib.artifact.pipeline.names import check_names
    from flair_lib.artifact.publish.notebooks import toc_notebooks, verify
    from flair_lib.base.paths import results_dir

    if args.all == bool(args.notebook):
        raise SystemExit("error: name the notebooks to verify, or --all (every notebook with committed results)")
    check_names(args.notebook, toc_notebooks())
    names = args.notebook or [n for n in toc_notebooks() if (results_dir(args.profile) / f"{n}.json").exists()]
    from flair_lib.artifact.results import doc_numerics, load_results
    from flair_lib.base import numerics

    here = numerics.mode()
    made = {n: doc_numerics(load_results(n, args.profile) or {}) for n in names}
    diffs = verify(names, args.profile, empty_cache=args.empty_cache, jobs=args.jobs)
    for name, ds in diffs.items():
        if here != "pinned" or made[name] != "pinned":
            print(f"note: {name}: committed with {made[name]} numerics, re-run with {here} numerics: values can "
                  "differ in their last bits, and training grows such differences")
        for d in ds:
            print(f"differs: {name}: {d['key']}: committed {d['old']!r}, now {d['new']!r}")
        print(f"{name} at {args.profile}: {len(ds)} values differ from the committed results (timings left out)")
    return 1 if any(diffs.values()) else 0


def _cmd_bench(args) -> int:
    from flair_lib.artifact.bench.suite import main as bench_main

    return bench_main(out=Path(args.out))


def build_parser() -> argparse.ArgumentParser:
    from flair_lib.artifact.profiles import PROFILE_NAMES

    ap = argparse.ArgumentParser(prog="flair", description="FLAIR reproduction: data, notebooks, book, claims.")
    sub = ap.add_subparsers(dest="command", required=True)

    data = sub.add_parser("data", help="demonstration datasets").add_subparsers(dest="action", required=True)
    p = data.add_parser("check", help="validate a dataset folder (exit 1 with the reason if it is bad)")
    p.add_argument("path", type=Path)
    p.set_defaults(fn=_cmd_data_check)
    p = data.add_parser("import-flair-pickle", help="import an original FLAIR demonstration pickle, safely")
    p.add_argument("pickle", type=Path)
    p.add_argument("--domain", required=True)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--name", default=None)
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --out")
    p.set_defaults(fn=_cmd_data_import)
    p = data.add_parser("list", help="every dataset the project has, present or to be generated")
    p.add_argument("--json", action="store_true")
    p.add_argument("--profile", choices=PROFILE_NAMES, default="quick",
                   help="whose generated sets to list (the committed demonstrations are quick's)")
    p.set_defaults(fn=_cmd_data_list)
    p = data.add_parser("manifest", help="write (or --check) data/MANIFEST.json, the sha256 of every data file")
    p.add_argument("--check", action="store_true")
    p.set_defaults(fn=_cmd_data_manifest)
    p = data.add_parser("make", help="(re)generate the datasets of a profile")
    p.add_argument("--profile", default="quick", choices=PROFILE_NAMES)
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--domain", action="append", choices=["inverted_pendulum", "lunar_lander", "bipedal_walker"],
                   help="only this domain's DIAYN sets (repeatable; a first run on two cores: one per process)")
    p.set_defaults(fn=_cmd_data_make)

    nbs = sub.add_parser("notebooks", help="the book's notebooks").add_subparsers(dest="action", required=True)
    p = nbs.add_parser("run", help="execute the notebooks with papermill")
    p.add_argument("--profile", default="quick", choices=PROFILE_NAMES)
    p.add_argument("--only", nargs="+", default=None, metavar="NOTEBOOK", help="these notebooks only")
    p.add_argument("--set", action="append", default=[], metavar="NAME=JSON",
                   help="another papermill parameter, e.g. domains='[\"inverted_pendulum\"]' (repeatable)")
    p.add_argument("--jobs", type=int, default=1,
                   help="lanes of notebooks side by side (flair_lib/artifact/catalogue/lanes.py)")
    p.add_argument("--reuse", action="store_true",
                   help="take the executed copy kept beside a notebook's results where they are current "
                        "(flair_lib/artifact/publish/committed.py); run only the others")
    p.add_argument("--make-data", action="store_true",
                   help="make the profile's data sets first, if some notebook is to be run")
    p.add_argument("--ray", nargs="?", const="auto", default=None, metavar="ADDRESS",
                   help="independent trainings as Ray tasks: a cluster's address, auto (the running cluster) "
                        "or local (one on this machine); sets FLAIR_RAY for the kernels")
    p.set_defaults(fn=_cmd_notebooks_run)
    p = nbs.add_parser("check", help="committed notebooks have no outputs and a parameters cell")
    p.set_defaults(fn=_cmd_notebooks_check)

    book = sub.add_parser("book", help="the Jupyter Book").add_subparsers(dest="action", required=True)
    p = book.add_parser("build", help="build book/_build/html from the executed notebooks")
    p.add_argument("--profile", default="quick", choices=PROFILE_NAMES)
    p.add_argument("--mathjax", required=True, help="folder holding MathJax 3 (es5/tex-mml-chtml.js)")
    p.set_defaults(fn=_cmd_book_build)
    p = book.add_parser("check", help="read every page in headless Chromium, network off: no failed request, "
                                      "script error or untypeset math")
    p.add_argument("--html", default="book/_build/html")
    p.set_defaults(fn=_cmd_book_check)

    p = sub.add_parser("claims", help="the claims ledger")
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=_cmd_claims)

    p = sub.add_parser("lifelong", help="run FLAIR's lifelong loop on a domain's DIAYN demonstrations (resumable)")
    p.add_argument("--domain", required=True, choices=["inverted_pendulum", "lunar_lander", "bipedal_walker"])
    p.add_argument("--profile", default="quick", choices=PROFILE_NAMES)
    p.add_argument("--no-bcd", action="store_true", help="the ablation: MSRD without Between-Class Discrimination")
    p.add_argument("--demos", default="diayn", choices=["diayn", "scalability", "reference"],
                   help="ours (DIAYN), the scalability set (Figure 8) or, on lunar_lander, the original authors'")
    p.add_argument("--kl", default="ours", choices=["ours", "authors_ip"],
                   help="the decision's KL: ours (forward, every recording) or the authors' IP form")
    p.add_argument("--training", default="ours", choices=TRAINING_NAMES,
                   help="how MSRD, BCD and AIRL train: ours, one of the authors' choices, or theirs (book/settings.md)")
    p.set_defaults(fn=_cmd_lifelong)
    p = sub.add_parser("run", help="regenerate a table or figure's results without its notebook")
    p.add_argument("notebook", nargs="*", help="one or more notebooks")
    p.add_argument("--all", action="store_true", help="every notebook that has a library function")
    p.add_argument("--profile", default="quick", choices=PROFILE_NAMES)
    p.add_argument("--set", action="append", default=[], metavar="NAME=JSON", help="a parameter of the study")
    p.add_argument("--compare", action="store_true",
                   help="write nothing; compare the values with the notebook's results/<profile>/<notebook>.json")
    p.add_argument("--jobs", type=int, default=1,
                   help="lanes of notebooks side by side (flair_lib/artifact/catalogue/lanes.py)")
    p.add_argument("--ray", nargs="?", const="auto", default=None, metavar="ADDRESS",
                   help="independent trainings as Ray tasks: a cluster's address, auto (the running cluster) "
                        "or local (one on this machine); sets FLAIR_RAY for the kernels")
    p.set_defaults(fn=_cmd_run)
    res = sub.add_parser("results", help="the results files").add_subparsers(dest="action", required=True)
    p = res.add_parser("check", help="every results file parses (exit 1 if not); list the stale ones")
    p.set_defaults(fn=_cmd_results_check)
    p = res.add_parser("verify", help="re-run notebooks and compare their values with the committed ones")
    p.add_argument("notebook", nargs="*")
    p.add_argument("--all", action="store_true", help="every notebook that has committed results at the profile")
    p.add_argument("--profile", default="quick", choices=PROFILE_NAMES)
    p.add_argument("--empty-cache", type=Path, default=None, metavar="DIR",
                   help="train everything again, with DIR (emptied first) as the cache")
    p.add_argument("--jobs", type=int, default=1, help="lanes of notebooks side by side")
    p.set_defaults(fn=_cmd_results_verify)
    cache = sub.add_parser("cache", help="the artefact cache").add_subparsers(dest="action", required=True)
    p = cache.add_parser("keys", help="every artefact of a profile: its key and whether it is made")
    p.add_argument("--profile", default="quick", choices=PROFILE_NAMES)
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=_cmd_cache_keys)
    for action, fn, what in (("pack", _cmd_cache_pack, "copy the profile's cache so far into carry/<profile>/"),
                             ("unpack", _cmd_cache_unpack, "restore carry/<profile>/ into the cache where absent")):
        p = cache.add_parser(action, help=what)
        p.add_argument("--profile", default="paper", choices=PROFILE_NAMES)
        p.set_defaults(fn=fn)
    p = sub.add_parser("graph", help="every study: what it reads, what it would cost, what its last run was made "
                                     "from and how much of that is cached")
    p.add_argument("--profile", default="quick", choices=PROFILE_NAMES)
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=_cmd_graph)
    p = sub.add_parser("lab", help="JupyterLab on the notebooks, the venv as kernel (localhost; prints its URL)")
    p.add_argument("--port", type=int, default=8888)
    p.add_argument("--profile", choices=PROFILE_NAMES, default=None,
                   help="the notebooks' profile (default: FLAIR_PROFILE when set, else quick)")
    p.set_defaults(fn=_cmd_lab)
    p = sub.add_parser("numerics", help="the numeric kernels in use (exit 1 if a library runs others than pinned)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(fn=_cmd_numerics)
    p = sub.add_parser("bench", help="speed benchmarks (ratios measured in one process)")
    p.add_argument("--out", default="results/bench.json")
    p.set_defaults(fn=_cmd_bench)
    return ap


def main(argv: list[str] | None = None) -> int:
    from flair_lib.artifact.claims import ClaimsError
    from flair_lib.artifact.results import ResultsFormatError
    from flair_lib.base.numerics import NumericsError
    from flair_lib.data import DataFormatError

    args = build_parser().parse_args(argv)
    if getattr(args, "ray", None):
        from flair_lib.artifact.pipeline.parallel import RAY_VARIABLE

        os.environ[RAY_VARIABLE] = args.ray  # the notebooks' kernels and lanes inherit it
    from flair_lib.artifact.catalogue.carry import CarryError

    try:
        if args.command in _RESUMING and getattr(args, "profile", None):
            _unpack(args.profile)
        return args.fn(args)
    except (DataFormatError, ResultsFormatError, ClaimsError, NumericsError, CarryError) as e:  # one line, status 1
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
