"""How heterogeneous a domain's DIAYN demonstrations get as the diversity weight rises (book/settings.md).

For each weight, the profile's skills are trained with that weight (everything else the profile's), their
snapshots selected and the demonstration set recorded, exactly as ``make data`` does, under a profile
named ``<profile>-div<weight>`` (the cache keys hold the weight, so each is trained once; the expert is
the profile's own). Prints, per weight, the pairs of the ten demonstrations whose KL exceeds FLAIR's
epsilon in at least one direction (the demonstrations notebook's computation: ``divergence.kl_matrix``),
the KL range, the trajectories that still fail after the recording's re-rolls, the normalised returns
and the skill iterations the selection kept; ``--json`` writes the same rows.

    python scripts/diversity_sweep.py --domain bipedal_walker --weights 0.5 1 2 --profile quick
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np


def sweep_row(domain: str, profile: str, weight: float) -> dict:
    from flair_lib.artifact import demo_sets, profiles
    from flair_lib.data.domains import EPSILON
    from flair_lib.demos.selection import failed_trajectories
    from flair_lib.flair.divergence import kl_matrix, near_duplicates
    from flair_lib.rl.experts import normalised

    base = profiles.get_profile(profile)
    name = f"{profile}-div{weight:g}"
    weights = profiles.PerDomain({**base.demos.diversity_weight, domain: float(weight)})
    P = profiles.PROFILES[name] = replace(base, name=name, demos=replace(base.demos, diversity_weight=weights))
    ds = demo_sets.load(domain, "diayn", P, make=True)
    _, rnd, exp_ret = demo_sets.expert_and_reference_returns(domain, P)
    m = kl_matrix(ds)
    n = ds.n_demonstrations
    off = m[~np.isnan(m)]
    ret = np.array([ds.returns[ds.demo_index == i].mean() for i in range(n)])
    weak = failed_trajectories(ds, rnd, exp_ret, base.demos.success_threshold[domain])
    return {"domain": domain, "profile": profile, "diversity_weight": float(weight),
            "pairs_exceeding_epsilon": n * (n - 1) // 2 - len(near_duplicates(m, EPSILON[domain])),
            "pairs": n * (n - 1) // 2, "epsilon": EPSILON[domain], "kl_min": float(off.min()),
            "kl_median": float(np.median(off)), "kl_max": float(off.max()),
            "trajectories_failed": int(sum(w["trajectories below threshold"] for w in weak)),
            "replaced_failures": ds.provenance.get("replaced_failures"),
            "normalised_return_min": float(normalised(ret, rnd, exp_ret).min()),
            "skill_iteration": ds.provenance.get("skill_iteration")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", required=True)
    ap.add_argument("--weights", type=float, nargs="+", required=True)
    ap.add_argument("--profile", default="quick")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    args = ap.parse_args(argv)
    rows = []
    for w in args.weights:
        rows.append(r := sweep_row(args.domain, args.profile, w))
        print(f"lambda {w:g}: {r['pairs_exceeding_epsilon']} of {r['pairs']} pairs above epsilon {r['epsilon']:g}; "
              f"KL {r['kl_min']:.2f}-{r['kl_max']:.2f} (median {r['kl_median']:.2f}); "
              f"{r['trajectories_failed']} trajectories failed after {r['replaced_failures']} re-rolls; "
              f"lowest normalised return {r['normalised_return_min']:.2f}; skill iterations {r['skill_iteration']}",
              flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
