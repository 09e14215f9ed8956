"""``table1_user_study``: Table 1 from simulated participants (supplementary §1.4's design and analysis)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result
from flair_lib.base.seeding import rng
from flair_lib.flair.divergence import kl_knn
from flair_lib.tabletennis import stats
from flair_lib.tabletennis import user_study as us
from flair_lib.tabletennis.environment import TableTennisEnv
from flair_lib.tabletennis.robot_airl import ScratchAIRL, airl_from_scratch
from flair_lib.tabletennis.strike_policies import launch_seed, mixture, play, train_strikes
from flair_lib.tabletennis.strikes import IK

POLICIES = {"best": "FLAIR's best mixture", "worst": "FLAIR's worst mixture", "scratch": "learning-from-scratch"}
PAIRS = [("best", "scratch"), ("best", "worst"), ("scratch", "worst")]
PAPER_ORDERINGS = [("task", "best", "scratch"), ("task", "best", "worst"), ("strategy", "best", "scratch"),
                   ("strategy", "best", "worst"), ("strategy", "scratch", "worst")]


def compute(P: Profile) -> Result:
    """Participants demonstrate; FLAIR's mixtures are ranked by KL to their demonstrations; each
    participant rates their best and worst mixture and their learning-from-scratch policy; the
    paper's statistics follow, and a check of them on simulated null and alternative studies.
    Tables: ``people``, ``kl``, ``best``, ``worst``, ``airl``, ``answers``, ``seen``, ``totals``,
    ``tests`` (Levene, ANOVA and post-hoc per score), ``orderings``."""
    U, T, res = P.user_study, P.table_tennis, Result()
    env, ik = TableTennisEnv(), IK()
    trained = train_strikes(T.warm_start(), P.seed, T.demos_per_strike, replays=T.demo_replays)
    policies = [trained[name]["policy"] for name in us.PROTOTYPES]
    people = us.participants(U.participants, rng(P.seed, "participants"))
    weights = rng(P.seed, "mixtures").dirichlet(np.ones(len(policies)), U.mixtures)  # (M, 4), drawn once

    demos = {}
    for p in tqdm(people, desc="participants demonstrate"):
        launches = [launch_seed(P.seed, "participant", p.index, k) for k in range(U.demos_per_participant)]
        demos[p.index] = us.demonstrate(env, p, launches, ik, rng(P.seed, "participant-noise", p.index))
    mix_states = []
    for m, w in enumerate(tqdm(weights, desc="mixture rollouts")):
        eps = [play(env, mixture(policies, w), launch_seed(P.seed, "mixture", m, k)) for k in range(U.mixture_rollouts)]
        mix_states.append(np.concatenate([e["obs"] for e in eps]))
    kl = np.array([[kl_knn(np.concatenate([e["obs"] for e in demos[p.index]]), s) for s in mix_states]
                   for p in people])
    best, worst = kl.argmin(1), kl.argmax(1)
    res.log("kl.best_median", float(np.median(kl.min(1))))
    res.log("kl.worst_median", float(np.median(kl.max(1))))
    res.log("demos.landed_share", float(np.mean([e["outcome"]["landed"] for d in demos.values() for e in d])))

    scratch_cfg = replace(T.warm_start(), augment_episodes=U.scratch_augment,
                          dagger_iterations=U.scratch_dagger_iterations, dagger_episodes=U.scratch_dagger_episodes,
                          eval_episodes=1, tolerance=0.0)
    scratch, used = {}, []
    for p in tqdm(people, desc="learning from scratch"):
        scratch[p.index], hist = us.learn_from_scratch(env, demos[p.index], p.index, scratch_cfg, P.seed)
        used.append(hist[-1]["episodes"])
    if max(used) > U.scratch_episodes:
        raise AssertionError(f"learning from scratch used {max(used)} episodes, the budget is {U.scratch_episodes}")
    res.log("scratch.episodes_used", max(used))

    budget = ScratchAIRL(episodes=U.airl_episodes, episodes_per_iteration=U.airl_episodes_per_iteration)
    airl_rows = []
    for p in tqdm(people[: U.airl_participants], desc="AIRL from scratch"):
        airl_act, hist = airl_from_scratch(env, demos[p.index], p.index, budget, P.seed)
        own = [e["paddle"] for e in demos[p.index]]
        for who, act in (("AIRL", airl_act), ("warm start", scratch[p.index].act)):
            eps = [play(env, act, launch_seed(P.seed, "airl-eval", p.index, j)) for j in range(U.repeats)]
            airl_rows.append({"participant": p.index, "policy": who,
                              "episodes": hist[-1]["episodes"] if who == "AIRL" else None,
                              "final discriminator accuracy": hist[-1]["disc_acc"] if who == "AIRL" else None,
                              "contact": np.mean([e["outcome"]["contact"] for e in eps]),
                              "landed": np.mean([e["outcome"]["landed"] for e in eps]),
                              "path distance (m)": np.mean([us.path_distance(e["paddle"], own) for e in eps])})
    airl_table = pd.DataFrame(airl_rows)
    if airl_table["episodes"].max() > U.airl_episodes:
        raise AssertionError(f"AIRL used more than its {U.airl_episodes} episodes")
    airl_summary = airl_table.groupby("policy")[["contact", "landed", "path distance (m)"]].mean()
    for who, row in airl_summary.iterrows():
        for col, v in row.items():
            res.log(f"airl_scratch.{who.replace(' ', '_')}.{col.split(' ')[0]}", float(v))
    res.log("airl_scratch.participants", int(airl_table["participant"].nunique()))
    res.log("airl_scratch.final_disc_acc_mean", float(airl_table["final discriminator accuracy"].dropna().mean()))

    answers, seen = [], []
    for p in tqdm(people, desc="questionnaires"):
        acts = {"best": mixture(policies, weights[best[p.index]]), "worst": mixture(policies, weights[worst[p.index]]),
                "scratch": scratch[p.index].act}
        rows, saw = us.administer(env, p, acts, [e["paddle"] for e in demos[p.index]], U.repeats,
                                  lambda j, i=p.index: launch_seed(P.seed, "rated", i, j),
                                  rng(P.seed, "questionnaire", p.index))
        answers += rows
        seen += saw
    answers, seen = pd.DataFrame(answers), pd.DataFrame(seen)
    totals = answers.groupby(["participant", "policy"], as_index=False)[["strategy", "task"]].sum()
    for comp in ("task", "strategy"):
        for pol in POLICIES:
            v = totals.loc[totals["policy"] == pol, comp]
            res.log(f"{comp}.{pol}.mean", float(v.mean()))
            res.log(f"{comp}.{pol}.sd", float(v.std(ddof=1)))

    tests = {}
    for comp in ("task", "strategy"):
        df = totals.rename(columns={comp: "score"})[["participant", "policy", "score"]]
        lev, aov, ph = stats.levene(df), stats.rm_anova(df), stats.posthoc(df, PAIRS)
        tests[comp] = (lev, aov, ph)
        res.log(f"levene.{comp}.W", lev["W"])
        res.log(f"levene.{comp}.p", lev["p"])
        res.log(f"anova.{comp}.F", aov["F"])
        res.log(f"anova.{comp}.p", aov["p"])
        res.log(f"anova.{comp}.df", [aov["df1"], aov["df2"]])
        for _, row in ph.iterrows():
            key = f"posthoc.{comp}.{row['a']}_vs_{row['b']}"
            res.log(f"{key}.t", row["T"])
            res.log(f"{key}.p", row["p"])
            res.log(f"{key}.p_holm", row["p_holm"])
        res.log(f"holm.{comp}.n_significant", int((ph["p_holm"] < 0.05).sum()))

    by_pair = {(comp, row["a"], row["b"]): row for comp, (_, _, ph) in tests.items() for _, row in ph.iterrows()}
    order_rows = []
    for comp, a, b in PAPER_ORDERINGS:
        row = by_pair[(comp, a, b)]
        verdict = ("holds" if row["p_holm"] < 0.05 else "same sign, not significant") if row["T"] > 0 else "reversed"
        res.log(f"orderings.{comp}.{a}_over_{b}", verdict)
        order_rows.append({"score": comp, "paper's ordering": f"{POLICIES[a]} > {POLICIES[b]}",
                           f"t({row['dof']:.0f})": row["T"], "p (Holm)": row["p_holm"], "in simulation": verdict})
    orderings = pd.DataFrame(order_rows)
    res.log("orderings.hold", int((orderings["in simulation"] == "holds").sum()))

    # the pipeline itself: statsmodels' F, and the false-positive rate and power of simulated studies
    df = totals.rename(columns={"strategy": "score"})[["participant", "policy", "score"]]
    ours, sm = stats.rm_anova(df), stats.anova_statsmodels(df)
    res.log("validation.statsmodels_F_diff", abs(ours["F"] - sm["F"]))
    wide = df.pivot(index="participant", columns="policy", values="score")
    subject_sd = float(wide.mean(1).std(ddof=1))
    resid_sd = float((wide.sub(wide.mean(1), axis=0).sub(wide.mean(0) - wide.values.mean(), axis=1)).values.std(ddof=1))
    means = {c: float(wide[c].mean()) for c in POLICIES}
    res.log("validation.false_positive_rate", stats.rejection_rate(U.validation_studies, len(people),
                                                                   {c: 0.0 for c in POLICIES}, subject_sd, resid_sd,
                                                                   rng(P.seed, "fpr")))
    res.log("validation.power_simulated", stats.rejection_rate(U.validation_studies, len(people), means, subject_sd,
                                                               resid_sd, rng(P.seed, "power")))
    res.log("validation.power_analytic", stats.analytic_power(len(people), means, resid_sd))
    env.close()
    res.tables.update(people=people, kl=kl, best=best, worst=worst, airl=airl_table, airl_summary=airl_summary,
                      answers=answers, seen=seen, totals=totals, tests=tests, orderings=orderings,
                      anova_check=(ours, sm))
    return res
