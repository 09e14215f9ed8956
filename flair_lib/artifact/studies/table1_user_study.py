"""``table1_user_study``: Table 1 from simulated participants (supplementary §1.4's design and analysis),
and a sensitivity table of variants of the participants and the respondent, fixed before it was run."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result, Study
from flair_lib.base.progress import tqdm
from flair_lib.base.seeding import int_seed, rng
from flair_lib.flair.divergence import kl_knn
from flair_lib.flair.mixture import RandomSearch, to_simplex
from flair_lib.tabletennis import mixing, stats
from flair_lib.tabletennis import user_study as us
from flair_lib.tabletennis.environment import TableTennisEnv
from flair_lib.tabletennis.robot_airl import ScratchAIRL, airl_from_scratch
from flair_lib.tabletennis.strike_policies import launch_seed, mixture, play, train_strikes
from flair_lib.tabletennis.strikes import DEMO_NOISE, IK

POLICIES = {"best": "FLAIR's best mixture", "worst": "FLAIR's worst mixture", "scratch": "learning-from-scratch"}
PAIRS = [("best", "scratch"), ("best", "worst"), ("scratch", "worst")]
# 2: the prototypes' mixing phase, the method's own candidate mixtures (one-hot first), the sensitivity table
STUDY = Study(reads=("table_tennis", "user_study"), version=2)
PAPER_ORDERINGS = [("task", "best", "scratch"), ("task", "best", "worst"), ("strategy", "best", "scratch"),
                   ("strategy", "best", "worst"), ("strategy", "scratch", "worst")]




@dataclass(frozen=True)
class Variant:
    """One row of the sensitivity table: who the participants are and how they judge a strike."""

    practised: bool = False  # keep a personal strike only if more than half of its demonstrations land
    demo_noise: tuple[float, float, float] = DEMO_NOISE  # the demonstrator's timing (s), position (m), tilt (rad)
    respondent: str = "path"  # "path" (the default respondent) or "descriptors" (user_study.Respondent)


# The sensitivity table, written down before any variant was run (book: the Table 1 page); every one
# is reported, none is dropped or retuned after its result. "default" is Table 1.
VARIANTS = {
    "default": Variant(),
    # practised users: a personal strike they cannot land is not one they would keep (UserStudy.practised_draws)
    "practised": Variant(practised=True),
    # novices: twice the default demonstrator's timing, position and tilt spread
    "novice": Variant(demo_noise=tuple(2 * x for x in DEMO_NOISE)),
    # a respondent who judges the intended strike from its descriptors and perceives jerk
    "descriptor respondent": Variant(respondent="descriptors"),
}


def shared_mixtures(k: int, m: int, seed: int) -> np.ndarray:
    """FLAIR's own candidates, ``(m, k)``: its random search's one-hot weights first, then uniform
    draws mapped to the simplex (``flair_lib.flair.mixture``)."""
    return to_simplex(RandomSearch(k, int_seed(seed, "mixtures")).ask(m))


def _participants(P: Profile, v: Variant, env, ik, n: int) -> tuple[list, dict, list[int]]:
    """The variant's ``n`` participants, their demonstrations and how many strikes each tried."""
    U = P.user_study
    launches = {i: [launch_seed(P.seed, "participant", i, k) for k in range(U.demos_per_participant)]
                for i in range(n)}
    if v.practised:
        people, demos, draws = [], {}, []
        for i in tqdm(range(n), desc="practised participants demonstrate"):
            p, eps, n = us.practised_participant(i, lambda k, i=i: rng(P.seed, "practised", i, k), env, launches[i],
                                                 ik, rng(P.seed, "participant-noise", i), v.demo_noise,
                                                 max_draws=U.practised_draws)
            people.append(p)
            demos[i], draws = eps, [*draws, n]
        return people, demos, draws
    people = us.participants(n, rng(P.seed, "participants"))
    demos = {p.index: us.demonstrate(env, p, launches[p.index], ik, rng(P.seed, "participant-noise", p.index),
                                     v.demo_noise)
             for p in tqdm(people, desc="participants demonstrate")}
    return people, demos, [1] * len(people)


def _study(P: Profile, v: Variant, env, ik, policies: list, weights: np.ndarray, mix_states: list[np.ndarray],
           respondent: us.Respondent, res: Result, prefix: str) -> dict:
    """One whole study under variant ``v``: participants demonstrate, the KL picks each one's best and
    worst mixture, learning from scratch, the questionnaires and the paper's statistics. Values go to
    ``res`` under ``prefix`` (empty for Table 1 itself)."""
    U, T = P.user_study, P.table_tennis
    n = U.participants if v == VARIANTS["default"] else U.variant_participants or U.participants
    people, demos, draws = _participants(P, v, env, ik, n)
    kl = np.array([[kl_knn(np.concatenate([e["obs"] for e in demos[p.index]]), s) for s in mix_states]
                   for p in people])
    best, worst = kl.argmin(1), kl.argmax(1)
    res.log(f"{prefix}kl.best_median", float(np.median(kl.min(1))))
    res.log(f"{prefix}kl.worst_median", float(np.median(kl.max(1))))
    res.log(f"{prefix}demos.landed_share", float(np.mean([e["outcome"]["landed"] for d in demos.values() for e in d])))
    res.log(f"{prefix}mixtures.best_is_one_hot_share", float(np.mean(weights[best].max(1) == 1.0)))
    if v.practised:
        res.log(f"{prefix}demos.strikes_tried_mean", float(np.mean(draws)))

    scratch_cfg = replace(T.warm_start(), augment_episodes=U.scratch_augment,
                          dagger_iterations=U.scratch_dagger_iterations, dagger_episodes=U.scratch_dagger_episodes,
                          eval_episodes=1, tolerance=0.0)
    scratch, used = {}, []
    for p in tqdm(people, desc="learning from scratch"):
        scratch[p.index], hist = us.learn_from_scratch(env, demos[p.index], p.index, scratch_cfg, P.seed)
        used.append(hist[-1]["episodes"])
    if max(used) > U.scratch_episodes:
        raise AssertionError(f"learning from scratch used {max(used)} episodes, the budget is {U.scratch_episodes}")
    res.log(f"{prefix}scratch.episodes_used", max(used))

    answers, seen = [], []
    for p in tqdm(people, desc="questionnaires"):
        acts = {"best": mixture(policies, weights[best[p.index]]), "worst": mixture(policies, weights[worst[p.index]]),
                "scratch": scratch[p.index].act}
        rows, saw = us.administer(env, p, acts, demos[p.index], U.repeats,
                                  lambda j, i=p.index: launch_seed(P.seed, "rated", i, j),
                                  rng(P.seed, "questionnaire", p.index), respondent)
        answers += rows
        seen += saw
    answers, seen = pd.DataFrame(answers), pd.DataFrame(seen)
    totals = answers.groupby(["participant", "policy"], as_index=False)[["strategy", "task"]].sum()
    for comp in ("task", "strategy"):
        for pol in POLICIES:
            v_ = totals.loc[totals["policy"] == pol, comp]
            res.log(f"{prefix}{comp}.{pol}.mean", float(v_.mean()))
            res.log(f"{prefix}{comp}.{pol}.sd", float(v_.std(ddof=1)))

    tests = {}
    for comp in ("task", "strategy"):
        df = totals.rename(columns={comp: "score"})[["participant", "policy", "score"]]
        lev, aov, ph = stats.levene(df), stats.rm_anova(df), stats.posthoc(df, PAIRS)
        tests[comp] = (lev, aov, ph)
        res.log(f"{prefix}levene.{comp}.W", lev["W"])
        res.log(f"{prefix}levene.{comp}.p", lev["p"])
        res.log(f"{prefix}anova.{comp}.F", aov["F"])
        res.log(f"{prefix}anova.{comp}.p", aov["p"])
        res.log(f"{prefix}anova.{comp}.df", [aov["df1"], aov["df2"]])
        for _, row in ph.iterrows():
            key = f"{prefix}posthoc.{comp}.{row['a']}_vs_{row['b']}"
            res.log(f"{key}.t", row["T"])
            res.log(f"{key}.p", row["p"])
            res.log(f"{key}.p_holm", row["p_holm"])
        res.log(f"{prefix}holm.{comp}.n_significant", int((ph["p_holm"] < 0.05).sum()))

    by_pair = {(comp, row["a"], row["b"]): row for comp, (_, _, ph) in tests.items() for _, row in ph.iterrows()}
    order_rows = []
    for comp, a, b in PAPER_ORDERINGS:
        row = by_pair[(comp, a, b)]
        verdict = ("holds" if row["p_holm"] < 0.05 else "same sign, not significant") if row["T"] > 0 else "reversed"
        res.log(f"{prefix}orderings.{comp}.{a}_over_{b}", verdict)
        order_rows.append({"score": comp, "paper's ordering": f"{POLICIES[a]} > {POLICIES[b]}",
                           f"t({row['dof']:.0f})": row["T"], "p (Holm)": row["p_holm"], "in simulation": verdict})
    orderings = pd.DataFrame(order_rows)
    res.log(f"{prefix}orderings.hold", int((orderings["in simulation"] == "holds").sum()))
    return {"people": people, "demos": demos, "kl": kl, "best": best, "worst": worst, "scratch": scratch,
            "answers": answers, "seen": seen, "totals": totals, "tests": tests, "orderings": orderings}


def compute(P: Profile) -> Result:
    """The prototypes (warm-started, then the mixing phase) and FLAIR's shared candidate mixtures;
    Table 1 (the default variant) with AIRL from scratch and a check of the statistics on simulated
    null and alternative studies; then every other variant of ``VARIANTS``. Tables: those of Table 1
    (``people``, ``kl``, ``best``, ``worst``, ``airl``, ``answers``, ``seen``, ``totals``, ``tests``,
    ``orderings``), ``weights`` (the mixtures), ``variants`` (name -> the same for that variant) and
    ``sensitivity`` (one row per variant and ordering)."""
    U, T, res = P.user_study, P.table_tennis, Result()
    env, ik = TableTennisEnv(), IK()
    trained = train_strikes(T.warm_start(), P.seed, T.demos_per_strike, replays=T.demo_replays)
    mixed, _ = mixing.mixable_strikes(trained, T.warm_start(), T.mixing(), P.seed)
    policies = [mixed[name] for name in us.PROTOTYPES]
    weights = shared_mixtures(len(policies), U.mixtures, P.seed)  # (M, 4), drawn once, one-hot first
    mix_states = []
    for m, w in enumerate(tqdm(weights, desc="mixture rollouts")):
        eps = [play(env, mixture(policies, w), launch_seed(P.seed, "mixture", m, k)) for k in range(U.mixture_rollouts)]
        mix_states.append(np.concatenate([e["obs"] for e in eps]))
    own_replays = [play(env, None, trained[n]["demo_launch"], trained[n]["demo"], beta=1.0) for n in us.PROTOTYPES]
    scales = us.descriptor_scales(own_replays)
    respondents = {"path": us.Respondent(), "descriptors": us.Respondent(style="descriptors", descriptor_scales=scales)}

    variants = {}
    for name, v in VARIANTS.items():
        prefix = "" if name == "default" else f"sensitivity.{name.replace(' ', '_')}."
        variants[name] = _study(P, v, env, ik, policies, weights, mix_states, respondents[v.respondent], res, prefix)
    main = variants["default"]
    people, demos, scratch, totals = main["people"], main["demos"], main["scratch"], main["totals"]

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
    sensitivity = pd.concat([vt["orderings"].assign(variant=name) for name, vt in variants.items()], ignore_index=True)
    res.tables.update({k: main[k] for k in ("people", "kl", "best", "worst", "answers", "seen", "totals", "tests",
                                            "orderings")})
    res.tables.update(airl=airl_table, airl_summary=airl_summary, anova_check=(ours, sm), weights=weights,
                      variants=variants, sensitivity=sensitivity, descriptor_scales=dict(scales))
    return res
