"""``table6_bcd_ablation``: FLAIR's lifelong loop with and without Between-Class Discrimination."""

from __future__ import annotations

import pandas as pd

from flair_lib.artifact import demo_sets, experiments
from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result
from flair_lib.base.seeding import int_seed
from flair_lib.flair import metrics

# (domain, demonstrations, short name): ours in every domain, and the authors' Lunar Lander set
RUNS = [("inverted_pendulum", "diayn", "ip"), ("lunar_lander", "diayn", "ll"), ("bipedal_walker", "diayn", "bw"),
        ("lunar_lander", "reference", "ll_reference")]
ARMS = {True: "with_bcd", False: "without_bcd"}
PER_DEMO = ["run", "arm", "position", "demo", "pure", "weights", "return", "log_likelihood", "kl", "cosine_distance"]


def compute(P: Profile) -> Result:
    """Every run in both arms (cached lifelong checkpoints), scored per demonstration. Tables:
    ``learners`` ((short, arm) -> learner), ``per_demo``, ``runs``, ``records`` and ``table``
    (Table 6: averages per run and arm)."""
    res, profile = Result(timing=("*.wall_s",)), P.name
    learners, frames, scalars = {}, [], []
    for domain, demos, short in RUNS:
        test = demo_sets.load(domain, "test_set", profile)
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
    for domain, _, short in RUNS:
        mine = records[(records.run == short) & (records.arm == "with_bcd")]
        n_new = int((mine.decision == "new strategy").sum())
        res.log(f"{short}.with_bcd.strategies", n_new)
        res.log(f"{short}.with_bcd.mixtures", len(mine) - n_new)
        res.log(f"{short}.epsilon", P.lifelong.epsilon[domain])

    table = (per_demo.groupby(["run", "arm"])[["return", "log_likelihood", "kl", "cosine_distance"]].mean()
             .join(runs.set_index(["run", "arm"])[["task_reward_correlation", "strategies", "mixtures", "episodes"]]))
    for (short, arm), row in table.iterrows():
        for key in ("return", "log_likelihood", "kl", "cosine_distance", "task_reward_correlation"):
            res.log(f"{short}.{arm}.{key}", float(row[key]))
            if short == "ip":
                res.log(f"{arm}.{key}", float(row[key]))  # the paper's Table 6 (claims T6.*)
        res.log(f"{short}.{arm}.episodes", int(row["episodes"]))

    for _, _, short in RUNS:  # Figures 3-5, where both arms ran MSRD
        if learners[short, "with_bcd"].msrd is not None and learners[short, "without_bcd"].msrd is not None:
            for arm in ("without_bcd", "with_bcd"):
                res.log(f"{short}.{arm}.normalised_strategy_rewards",
                        metrics.normalised_strategy_rewards(learners[short, arm]))
    res.log("per_demonstration", per_demo[PER_DEMO].to_dict(orient="records"))
    res.tables.update(learners=learners, per_demo=per_demo, runs=runs, records=records, table=table)
    return res
