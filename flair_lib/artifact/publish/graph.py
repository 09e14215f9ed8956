"""The book's studies as a graph over the artefacts they are made from (``flair graph --profile P``).

Each notebook is a node: the profile sections its study reads (``Study.reads``), its training's estimated
cost (``cost``, priced with the units ``rollout_throughput`` measured), its results file (current, stale or
missing), the artefacts its last run was made from (the results file records them: kind and key), each
looked up in the cache now, and, for a study that lists what it makes (its ``artefacts``: the trainings it
declares), how many of those are made, under way (a checkpoint), still to make, or waiting for inputs. A
notebook whose artefacts are all there re-runs from the cache; one with missing artefacts trains them
again, at about its cost.
"""

from __future__ import annotations

from collections import Counter

from flair_lib.artifact.catalogue.inventory import lifelong_progress
from flair_lib.artifact.catalogue.studies import STUDIES, cost_model, declared, listed_artefacts
from flair_lib.artifact.experiments import checkpoint_path
from flair_lib.artifact.profiles import get_profile
from flair_lib.base.cache import Entry

STATES = ("made", "under way", "to make", "waiting")  # of an artefact a study lists


def _present(kind: str, key: str, sets: dict[str, bool]) -> bool:
    if kind == "lifelong":  # a checkpoint, not an entry (there as soon as one arrival is)
        return checkpoint_path(key).exists()
    if kind.startswith("set-"):
        return sets.get(key, False)
    return Entry(kind, key).exists()


def state(a) -> str:
    """Where an artefact a study lists stands now (``STATES``); a lifelong run is made once every arrival is in
    its checkpoint (read, never moved: the run may be writing it)."""
    if a.key is None:
        return "waiting"
    if a.kind == "lifelong":
        if not checkpoint_path(a.key).exists():
            return "to make"
        got = lifelong_progress(checkpoint_path(a.key))
        return "made" if got is not None and got[0] == got[1] else "under way"
    e = Entry(a.kind, a.key)
    return "made" if e.exists() else "under way" if e.checkpoint_dir.exists() else "to make"


def nodes(profile: str, names: list[str]) -> list[dict]:
    """One row per notebook of ``names``: ``notebook``, ``reads``, ``cpu_h`` (estimated, None without a cost
    model or units), ``results`` (current / stale / missing), ``artefacts`` (kind -> count recorded),
    ``cached`` and ``missing`` (how many of those the cache holds now), ``now`` (state -> how many of the
    artefacts the study lists at this profile; None where it lists none), ``left_cpu_h`` (the estimated CPU
    hours of those not made, an under-way one counted whole; None without units or a list) and
    ``cost_leaves_out`` (what the estimates do not count, ``Study.cost_leaves_out``)."""
    from flair_lib.artifact import demo_sets
    from flair_lib.artifact.catalogue.inventory import stale_reasons
    from flair_lib.artifact.pipeline import costs
    from flair_lib.artifact.results import load_results

    P = get_profile(profile)
    throughput = load_results("rollout_throughput", profile) or load_results("rollout_throughput", "quick")
    try:
        units = costs.units_from((throughput or {}).get("values", {}))
    except ValueError:
        units = None
    sets = {demo_sets.set_key(d, w, P): demo_sets.set_path(d, w, P).exists()
            for d in demo_sets.CONTROL_DOMAINS for w in demo_sets.SETS}
    out = []
    for nb in names:
        study = declared(nb) if nb in STUDIES else None
        model = cost_model(nb)
        doc = load_results(nb, profile)
        used = [(a["kind"], a["key"]) for a in (doc or {}).get("artefacts", [])]
        there = sum(_present(k, key, sets) for k, key in used)
        listed = listed_artefacts(nb, P)
        states = None if listed is None else [state(a) for a in listed]
        now = None if states is None else {s: n for s in STATES if (n := states.count(s))}
        rest = None if states is None else sum((a.cost for a, s in zip(listed, states, strict=True) if s != "made"),
                                                Counter())
        left = None if rest is None or units is None else costs.estimate([[rest]], units)["cpu_s"]
        reads = "all" if study is None or study.reads is None else ", ".join(study.reads) or "none"
        out.append({"notebook": nb, "reads": reads,
                    "cpu_h": costs.estimate(model(P), units)["cpu_s"] / 3600 if model and units else None,
                    "results": "missing" if doc is None else "stale" if stale_reasons(doc) else "current",
                    "artefacts": dict(Counter(k for k, _ in used)), "cached": there, "missing": len(used) - there,
                    "now": now, "left_cpu_h": None if left is None else left / 3600,
                    "cost_leaves_out": study.cost_leaves_out if study else ""})
    return out


def render(rows: list[dict], profile: str) -> str:
    """``nodes`` as lines for a terminal."""
    lines = [f"the studies at {profile}: what each reads, what its training would cost, and what its last run "
             "was made from (cached now / recorded)", ""]
    for r in rows:
        cost = "cost not modelled" if r["cpu_h"] is None else f"about {r['cpu_h']:.1f} CPU-h from an empty cache"
        if r["cpu_h"] is not None and r.get("cost_leaves_out"):
            cost += f", leaving out {r['cost_leaves_out']}"
        made = ", ".join(f"{k} ×{n}" for k, n in sorted(r["artefacts"].items())) or "no recorded artefacts"
        lines += [f"{r['notebook']}  [results {r['results']}; {cost}]",
                  f"  reads: {r['reads']}",
                  f"  made from: {made}; {r['cached']} of {r['cached'] + r['missing']} cached"]
        if r.get("now"):
            left = ("" if r.get("left_cpu_h") is None or set(r["now"]) == {"made"}
                    else f"; the rest about {r['left_cpu_h']:.1f} CPU-h"
                    + (" and what the estimate leaves out" if r.get("cost_leaves_out") else ""))
            lines.append("  its trainings now: " + ", ".join(f"{n} {s}" for s, n in r["now"].items()) + left)
    return "\n".join(lines)
