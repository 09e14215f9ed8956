"""``table_tennis_strikes``: the four prototypical strikes, their warm-started policies and a mixture."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial.distance import cdist

from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result, Study
from flair_lib.base.seeding import rng
from flair_lib.tabletennis import mixing
from flair_lib.tabletennis.environment import TableTennisEnv
from flair_lib.tabletennis.strike_policies import launch_seed, mixture, play, train_strikes
from flair_lib.tabletennis.strikes import REPLAN_STEPS, STRIKES, Demonstration, prediction_error

# version 2: the mixing phase and how far mixtures stray from the joint-space blend
STUDY = Study(reads=("table_tennis",), version=2)

MIXTURE = "90% topspin + 10% lob"
PREDICTION_STEPS = tuple(range(10, 50, 5))


def _key(who: str) -> str:
    return who.replace(" ", "_").replace("%", "pct").replace("(", "").replace(")", "").replace("+", "plus")


def compute(P: Profile) -> Result:
    """The EKF's interception prediction over the episode, the strikes' demonstrations and
    warm-start fits, every policy (and its demonstration replayed, and the 90/10 mixture) on fresh
    launches, and whether the strikes can be told apart by their paddle paths. Tables:
    ``prediction``, ``demos``, ``trained``, ``players``, ``launches``, ``episodes``, ``rollouts``,
    ``summary``, ``styles`` (true and predicted strike per rollout), ``mixing_history``, ``blend``
    (per mixture and launch: stray from the blend and landed, before and after the mixing phase)
    and ``blend_summary``."""
    T, res, env = P.table_tennis, Result(), TableTennisEnv()
    err = prediction_error(env, [launch_seed(P.seed, "prediction", k) for k in range(T.strike_launches)],
                           PREDICTION_STEPS)
    pred = pd.DataFrame({"after step": PREDICTION_STEPS,
                         "lateral error sd (cm)": 100 * np.nanstd(err[:, :, 0], axis=0),
                         "height error sd (cm)": 100 * np.nanstd(err[:, :, 1], axis=0),
                         "height error mean (cm)": 100 * np.nanmean(err[:, :, 1], axis=0),
                         "time error sd (ms)": 1000 * np.nanstd(err[:, :, 2], axis=0),
                         "re-plan here": [s in REPLAN_STEPS for s in PREDICTION_STEPS]}).set_index("after step")
    for s, row in pred.iterrows():
        res.log(f"prediction.step_{s}.height_sd_cm", row["height error sd (cm)"])
        res.log(f"prediction.step_{s}.lateral_sd_cm", row["lateral error sd (cm)"])
    res.log("prediction.bounce_step", (env.table_contacts[0][0] - env.t0) * env.robot.policy_hz)

    trained = train_strikes(T.warm_start(), P.seed, T.demos_per_strike, replays=T.demo_replays)
    demo_rows = []
    for name, r in trained.items():
        tries = r["demo_outcomes"]
        demo_rows.append({"strike": name, "launches tried": len(tries),
                          "demonstrations replayed": sum(len(t) for t in tries),
                          "of which landed": sum(o["landed"] for t in tries for o in t),
                          "kept: share of its replays that landed": max(o["replays_landed"] for o in tries[-1])})
        res.log(f"demos.{name}.launches_tried", len(tries))
        row = demo_rows[-1]
        res.log(f"demos.{name}.landed_share", row["of which landed"] / row["demonstrations replayed"])
    for name, r in trained.items():
        h = pd.DataFrame(r["history"])
        k = int(np.flatnonzero(h["kept"])[0])
        res.log(f"warm_start.{name}.fits", len(h))
        res.log(f"warm_start.{name}.kept_fit", h["phase"][k] + (f" {h['iteration'][k]}" if h["phase"][k] == "dagger"
                                                                else ""))

    launches = [launch_seed(P.seed, "eval", k) for k in range(T.strike_launches)]
    players = {name: r["policy"].act for name, r in trained.items()}
    players[MIXTURE] = mixture([trained["topspin"]["policy"], trained["lob"]["policy"]], [0.9, 0.1])
    episodes, rows = {}, []
    for who, act in [*players.items(), *((f"{n} (demo replay)", None) for n in STRIKES)]:
        demo = trained[who.split(" ")[0]]["demo"] if act is None else None
        eps = [play(env, act, launch, demo, beta=1.0 if act is None else 0.0) for launch in launches]
        episodes[who] = eps
        for launch, e in zip(launches, eps, strict=True):
            o = e["outcome"]
            rows.append({"player": who, "launch": launch, "contact": o["contact"], "over net": o["over_net"],
                         "landed": o["landed"], "exit vx": o["exit_velocity"][0], "exit vz": o["exit_velocity"][2],
                         "spin": o["spin"], "apex": o["apex"],
                         "landing x": o["landing"][0] if o["landing"] else np.nan})
    rollouts = pd.DataFrame(rows)
    summary = rollouts.groupby("player", sort=False).agg(
        contact=("contact", "mean"), over_net=("over net", "mean"), landed=("landed", "mean"),
        exit_vx=("exit vx", "mean"), exit_vz=("exit vz", "mean"), spin=("spin", "mean"), apex=("apex", "mean"),
        landing_x=("landing x", "mean"))
    for who, row in summary.iterrows():
        for col in ("contact", "over_net", "landed", "exit_vx", "exit_vz", "spin", "apex"):
            res.log(f"eval.{_key(who)}.{col}", float(row[col]))

    # a style is the motion: can a leave-one-out 1-NN on paddle paths tell the strikes apart?
    feats = np.array([e["paddle"][::10].ravel() for name in STRIKES for e in episodes[name]])
    labs = np.array([name for name in STRIKES for _ in episodes[name]])
    d = cdist(feats, feats)
    np.fill_diagonal(d, np.inf)
    predicted = labs[d.argmin(1)]
    res.log("styles.paddle_path_1nn_accuracy", float((predicted == labs).mean()))

    # the mixing phase: do mixtures of the prototypes track the joint-space blend of their demonstrations?
    mixed, mix_hist = mixing.mixable_strikes(trained, T.warm_start(), T.mixing(), P.seed)
    names = list(STRIKES)
    demos = [trained[n]["demo"] for n in names]
    blend_w = rng(P.seed, "blend-mixtures").dirichlet(np.ones(len(names)), T.blend_mixtures)
    blend_launches = [launch_seed(P.seed, "blend", k) for k in range(T.blend_launches)]
    rows = []
    for label, pols in (("warm start", [trained[n]["policy"] for n in names]),
                        ("after the mixing phase", [mixed[n] for n in names])):
        rows += [{"policies": label, **r} for r in mixing.blend_tracking(env, pols, demos, blend_w, blend_launches)]
    for m, w in enumerate(blend_w):  # the ceiling: the blend itself replayed with Equation 1's exact corrector
        target = Demonstration("blend", mixing.blend(demos, w), 0.0, 0.0)
        for launch in blend_launches:
            ep = play(env, None, launch, target, beta=1.0)
            rows.append({"policies": "blend replayed", "mixture": m, "launch": launch,
                         "stray_rad": mixing.stray(ep, target.q), "landed": bool(ep["outcome"]["landed"])})
    blend = pd.DataFrame(rows)
    blend_summary = blend.groupby("policies", sort=False)[["stray_rad", "landed"]].mean()
    for who, key in (("warm start", "before"), ("after the mixing phase", "after"), ("blend replayed", "blend")):
        res.log(f"mixing.{key}.stray_rad", float(blend_summary.loc[who, "stray_rad"]))
        res.log(f"mixing.{key}.landed", float(blend_summary.loc[who, "landed"]))
    for n in names:  # each prototype alone after the mixing phase, on the same launches as above
        res.log(f"mixing.own_landed.{n}", float(np.mean([play(env, mixed[n].act, launch)["outcome"]["landed"]
                                                          for launch in launches])))
    env.close()
    res.tables.update(mixing_history=pd.DataFrame(mix_hist), blend=blend, blend_summary=blend_summary, mixed=mixed)
    res.tables.update(prediction=pred, demos=pd.DataFrame(demo_rows).set_index("strike"), trained=trained,
                      players=players, launches=launches, episodes=episodes, rollouts=rollouts, summary=summary,
                      styles=(labs, predicted))
    return res
