"""``table6_bcd_ablation``: FLAIR's lifelong loop with and without Between-Class Discrimination."""

from __future__ import annotations

import copy
import time
from dataclasses import replace

import numpy as np
import pandas as pd

from flair_lib.artifact import demo_sets, experiments
from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result
from flair_lib.base.seeding import int_seed
from flair_lib.data.domains import get_domain
from flair_lib.flair import metrics
from flair_lib.irl.msrd import MSRD

TIMING = ("*.wall_s", "known_weights.*.wall_s")  # wall-clock values: they differ from run to run

# (domain, demonstrations, short name): ours in every domain, and the authors' Lunar Lander set
RUNS = [("inverted_pendulum", "diayn", "ip"), ("lunar_lander", "diayn", "ll"), ("bipedal_walker", "diayn", "bw"),
        ("lunar_lander", "reference", "ll_reference")]
ARMS = {True: "with_bcd", False: "without_bcd"}
PER_DEMO = ["run", "arm", "position", "demo", "pure", "weights", "return", "log_likelihood", "kl"]
METRICS = ["return", "log_likelihood", "kl", "cosine_distance", "cosine_distance_combined", "task_reward_correlation"]


def known_weights_check(P: Profile, domain: str = "inverted_pendulum") -> tuple[pd.DataFrame, dict]:
    """MSRD with and without BCD where the mixture weights are *known*: the scalability set's base
    skills as the strategies (fresh strategy nets: no AIRL ran), their pure demonstrations and the
    first ``Lifelong.check_mixtures`` mixtures with their true weights, ``check_iterations`` MSRD
    iterations per arm. Rows: arm (``untrained``: before any MSRD step), Equation 3's cosine
    distance per strategy from r_S and from r_T + r_S, and the wall time."""
    L, profile = P.lifelong, P.name
    ds = demo_sets.load(domain, "scalability", profile)
    base = ds.mixture_weights.shape[1]
    skills = demo_sets.skills(domain, profile, progress=False).policies[:base]
    which = list(range(base)) + list(range(base, base + L.check_mixtures))
    demos = [ds.transitions([i]) for i in which]
    w = np.asarray(ds.mixture_weights, dtype=np.float64)[which]
    cfg = experiments.config_from_profile(domain, profile).msrd
    rows, d = [], get_domain(domain)
    for arm, bcd, its in (("untrained", True, 0), ("without_bcd", False, L.check_iterations),
                          ("with_bcd", True, L.check_iterations)):
        m = MSRD(domain, d.obs_dim, d.act_dim, replace(cfg, bcd=bcd), int_seed(P.seed, "table6-known-weights"))
        for pol in skills:
            m.add_strategy(copy.deepcopy(pol))
        m.set_demonstrations(demos, w, list(range(base)))
        t0 = time.perf_counter()
        m.train(its)
        row = {"arm": arm, "iterations": its, "wall s": time.perf_counter() - t0}
        for name, combined in (("r_S", False), ("r_T + r_S", True)):
            means = np.stack([m.strategy_rewards(s[:, :-1], combined).mean(axis=(1, 2)) for s, _ in demos], 1)
            per = metrics.strategy_cosine_distances(w, metrics.predicted_weights(means))
            row[f"cosine distance ({name})"] = float(per.mean())
            row[f"per strategy ({name})"] = np.round(per, 3).tolist()
        rows.append(row)
    info = {"domain": domain, "strategies": base, "mixtures": L.check_mixtures, "iterations": L.check_iterations}
    return pd.DataFrame(rows).set_index("arm"), info


def compute(P: Profile, runs: list[str] | None = None) -> Result:
    """Every run (``runs``: their short names, default the profile's ``table6_runs``) in both arms (cached lifelong
    checkpoints), scored per demonstration, and the known-weights check. Tables: ``learners``
    ((short, arm) -> learner), ``per_demo``, ``runs``, ``records``, ``table`` (Table 6: averages per
    run and arm), ``floors`` (untrained reward nets' correlation on each test set) and
    ``known_weights``."""
    res, profile = Result(timing=TIMING), P.name
    runs = P.lifelong.table6_runs if runs is None else runs
    chosen = [r for r in RUNS if r[2] in runs]
    if not chosen:
        raise ValueError(f"parameter runs: expected some of {[r[2] for r in RUNS]}, got {runs!r}")
    learners, frames, scalars, floors = {}, [], [], []
    for domain, demos, short in chosen:
        test = demo_sets.load(domain, "test_set", profile)
        floor = metrics.untrained_reward_correlations(test, P.lifelong.floor_nets, int_seed(P.seed, "floor", short))
        floors.append({"run": short, "untrained net 0": floor[0], "mean |r| of untrained nets": np.abs(floor).mean(),
                       "max |r|": np.abs(floor).max(), "nets": len(floor)})
        res.log(f"{short}.task_reward_floor.first", float(floor[0]))
        res.log(f"{short}.task_reward_floor.mean_abs", float(np.abs(floor).mean()))
        for bcd, arm in ARMS.items():
            lr = learners[short, arm] = experiments.lifelong(domain, profile, bcd=bcd, demos=demos)
            df, sc = metrics.evaluate_learner(lr, P.lifelong.eval_episodes, int_seed(P.seed, "table6", short), test)
            frames.append(df.assign(run=short, arm=arm))
            scalars.append({"run": short, "arm": arm, **sc,
                            "mixtures": sum(r["decision"] == "mixture" for r in lr.records),
                            "episodes": sum(r["mixture_episodes"] + r["airl_episodes"] + r.get("msrd_episodes", 0)
                                            for r in lr.records),
                            "wall s": sum(r["wall_s"] for r in lr.records)})
    per_demo, runs = pd.concat(frames, ignore_index=True), pd.DataFrame(scalars)

    records = pd.DataFrame([{"run": short, "arm": arm, "demo": r["demo"], "decision": r["decision"],
                             "best mixture KL": r["best_kl"], "new policy KL": r["new_kl"],
                             "strategies after": r["strategies_after"], "mixture episodes": r["mixture_episodes"],
                             "AIRL episodes": r["airl_episodes"], "wall s": round(r["wall_s"], 1)}
                            for (short, arm), lr in learners.items() for r in lr.records])
    for domain, _, short in chosen:
        mine = records[(records.run == short) & (records.arm == "with_bcd")]
        n_new = int((mine.decision == "new strategy").sum())
        res.log(f"{short}.with_bcd.strategies", n_new)
        res.log(f"{short}.with_bcd.mixtures", len(mine) - n_new)
        res.log(f"{short}.epsilon", P.lifelong.epsilon[domain])

    table = (per_demo.groupby(["run", "arm"])[["return", "log_likelihood", "kl"]].mean()
             .join(runs.set_index(["run", "arm"])[["cosine_distance", "cosine_distance_combined",
                                                   "task_reward_correlation", "strategies", "mixtures", "episodes"]]))
    for (short, arm), row in table.iterrows():
        for key in METRICS:
            res.log(f"{short}.{arm}.{key}", float(row[key]))
            if short == "ip":
                res.log(f"{arm}.{key}", float(row[key]))  # the paper's Table 6 (claims T6.*)
        res.log(f"{short}.{arm}.episodes", int(row["episodes"]))

    for _, _, short in chosen:  # Figures 3-5, where both arms ran MSRD
        if learners[short, "with_bcd"].distilled and learners[short, "without_bcd"].distilled:
            for arm in ("without_bcd", "with_bcd"):
                res.log(f"{short}.{arm}.normalised_strategy_rewards",
                        metrics.normalised_strategy_rewards(learners[short, arm]))
    res.log("per_demonstration", per_demo[PER_DEMO].to_dict(orient="records"))

    known, info = known_weights_check(P)
    for arm, row in known.iterrows():
        res.log(f"known_weights.{arm}.cosine_distance", row["cosine distance (r_S)"])
        res.log(f"known_weights.{arm}.cosine_distance_combined", row["cosine distance (r_T + r_S)"])
        res.log(f"known_weights.{arm}.wall_s", row["wall s"])
    res.log("known_weights.bcd_lowers_distance", bool(known.loc["with_bcd", "cosine distance (r_S)"]
                                                      < known.loc["without_bcd", "cosine distance (r_S)"]))
    res.log("known_weights.setting", info)
    res.tables.update(learners=learners, per_demo=per_demo, runs=runs, records=records, table=table,
                      floors=pd.DataFrame(floors).set_index("run"), known_weights=known)
    return res
