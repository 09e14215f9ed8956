"""``table6_bcd_ablation``: FLAIR's lifelong loop with and without Between-Class Discrimination."""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
import torch

from flair_lib.artifact import demo_sets, experiments
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.pipeline import tasks as pipeline_tasks
from flair_lib.artifact.profiles import Profile, get_profile
from flair_lib.artifact.studies import CONTROL_READS, Artefact, Result, Study, Task
from flair_lib.base.cache import (
    Entry,
    artefact_key,
    declare_kind,
    load_or_build,
)
from flair_lib.base.resume import Checkpoint
from flair_lib.base.seeding import int_seed
from flair_lib.data import DataFormatError
from flair_lib.data.domains import get_domain
from flair_lib.flair import metrics
from flair_lib.irl.msrd import MSRD, MSRD_VERSION

# Table 6's runs and its known-weights check live in ``lifelong`` beside Figure 9's pools: only it reads them
STUDY = Study(reads=CONTROL_READS, timing=("*.wall_s", "known_weights.*.wall_s"), lifelong=True,
              owns=(("lifelong", "table6_runs"), ("lifelong", "check_mixtures"), ("lifelong", "check_iterations")))

@dataclass(frozen=True)
class Run:
    """One lifelong run Table 6 scores in both arms: its domain, demonstrations, short name, the KL its
    decisions use (``divergence.ESTIMATORS``) and how it trains (``experiments.TRAININGS``)."""

    domain: str
    demos: str
    short: str
    kl: str = "ours"
    training: str = "ours"

    def spec(self, bcd: bool) -> experiments.LifelongSpec:
        """The run in the arm with BCD or without."""
        return experiments.LifelongSpec(self.domain, self.demos, bcd=bcd, kl=self.kl, training=self.training)

    @property
    def title(self) -> str:
        """For a reader: "Lunar Lander, the authors' demonstrations"."""
        from flair_lib.artifact.pipeline.names import title

        extra = [x for x, on in (("the authors' demonstrations", self.demos == "reference"),
                                 ("deciding by the authors' KL", self.kl != "ours"),
                                 ("trained as the authors' Table 6 script", self.training == "authors_table6")) if on]
        return ", ".join([title(self.domain), *extra])


# ours in every domain, the IP loop deciding by the authors' IP KL, and the authors' Lunar Lander set
RUNS = [Run("inverted_pendulum", "diayn", "ip"), Run("lunar_lander", "diayn", "ll"),
        Run("bipedal_walker", "diayn", "bw"), Run("lunar_lander", "reference", "ll_reference"),
        Run("inverted_pendulum", "diayn", "ip_kl_authors", kl="authors_ip"),
        Run("inverted_pendulum", "diayn", "ip_training_authors", training="authors_table6")]
ARMS = {True: "with_bcd", False: "without_bcd"}
IP = "inverted_pendulum"  # the known-weights check's domain
PER_DEMO = ["run", "arm", "position", "demo", "pure", "weights", "return", "log_likelihood", "kl"]
SCORED = ["return", "log_likelihood", "kl"]  # the per-demonstration metrics each evaluation computes
METRICS = ["return", "log_likelihood", "kl", "cosine_distance", "cosine_distance_combined", "task_reward_correlation"]


# the known-weights check's trained arms (kind table6_known_weights): bump when their numbers change
KNOWN_WEIGHTS_VERSION = declare_kind("table6_known_weights", 1)
CHECK_EVERY = 25  # MSRD iterations between a check arm's checkpoints


def check_inputs(P: Profile, domain: str):
    """The check's strategies (the scalability set's base skills), demonstrations (their pure ones,
    then ``Lifelong.check_mixtures`` mixtures) as ``(states, actions)``, and their weights (n, K)."""
    ds = demo_sets.load(domain, "scalability", P)
    base = ds.mixture_weights.shape[1]
    skills = demo_sets.train_or_load_skills(domain, P, progress=False).policies[:base]
    which = list(range(base)) + list(range(base, base + P.lifelong.check_mixtures))
    return skills, [ds.transitions([i]) for i in which], np.asarray(ds.mixture_weights, dtype=np.float64)[which]


def _check_cfg(P: Profile, domain: str, bcd: bool):
    return replace(experiments.config_from_profile(domain, P).msrd, bcd=bcd)


def check_input_keys(P: Profile, domain: str) -> list[str]:
    """The keys of what the check is made from (``check_inputs``): the skills and their selection, and the
    scalability set; computed without loading them."""
    return [demo_sets.selection_key(domain, P), demo_sets.set_key(domain, "scalability", P)]


def known_weights_key(P: Profile, domain: str, bcd: bool) -> str:
    """The key of one trained arm of the check: MSRD's settings and iterations, the seed, the mixtures used
    and the keys of its inputs (``check_input_keys``)."""
    return artefact_key("table6_known_weights", KNOWN_WEIGHTS_VERSION,
                        {"domain": domain, "msrd": _check_cfg(P, domain, bcd), "mixtures": P.lifelong.check_mixtures,
                         "iterations": P.lifelong.check_iterations, "seed": P.seed, "msrd_version": MSRD_VERSION},
                        check_input_keys(P, domain))


def tasks(P: Profile, runs: list[str] | None = None) -> list[Task]:
    """Every training of Table 6: each of ``runs`` (short names; default the profile's ``table6_runs``) with
    BCD, then each without, then the known-weights check's two arms. Runs before arms: a run's two arms share
    their AIRL strategies up to the first MSRD, so side by side one would wait on the other's cache lock."""
    runs, out = P.lifelong.table6_runs if runs is None else runs, []
    for bcd, arm in ARMS.items():
        for r in (r for r in RUNS if r.short in runs):
            name, job = f"Table 6: {r.short}, {arm}", {"profile": P.name, "bcd": bcd, "run": r.short}
            try:
                key = experiments.lifelong_checkpoint(P, r.spec(bcd))[0]
            except DataFormatError:  # StaleDataset too: the run raises it, naming the file
                out.append(Task(Artefact("lifelong", name, waits=f"its demonstrations (make data PROFILE={P.name})",
                                         cost=_run_cost(P, r)), _task, job))
                continue
            out.append(Task(Artefact("lifelong", name, key, cost=_run_cost(P, r)), _task, job,
                            done=experiments.lifelong_finished(P, r.spec(bcd))))
    for bcd, arm in ARMS.items():
        name = f"Table 6's known-weights check (IP), {arm}"
        key = known_weights_key(P, IP, bcd)
        out.append(Task(Artefact("table6_known_weights", name, key, cost=_check_cost(P)), _task,
                        {"profile": P.name, "bcd": bcd, "run": None}, done=Entry("table6_known_weights", key).exists()))
    return out


def artefacts(P: Profile) -> list[Artefact]:
    """The profile's runs in both arms and the known-weights check's two arms (``tasks``)."""
    return pipeline_tasks.artefacts(tasks(P))


def known_weights_arm(domain: str, cfg, skills, demos, w: np.ndarray, iterations: int, seed: int,
                      checkpoint=None) -> dict:
    """MSRD (``cfg``) for ``iterations`` on fresh strategy nets over copies of ``skills`` (K), with
    ``demos`` (n) of known weights ``w`` (n, K), the first K pure; resumes from ``checkpoint`` (saved
    every ``CHECK_EVERY`` iterations). Returns Equation 3's cosine distance per strategy from r_S
    (``r_S``, K) and from r_T + r_S (``r_T + r_S``, K), ``wall_s`` and the trained ``policies``."""
    d, base = get_domain(domain), len(skills)
    pols = [copy.deepcopy(p) for p in skills]
    m = MSRD(domain, d.obs_dim, d.act_dim, replace(cfg, iterations=iterations), seed)  # the check's own budget
    done, wall = 0, 0.0
    ck = Checkpoint(checkpoint, {"iterations": iterations, "cfg": repr(cfg), "seed": seed},
                    f"known-weights MSRD ({domain})")
    if (saved := ck.load()) is not None:
        for p, sd in zip(pols, saved["policies"], strict=True):
            p.load_state_dict(sd)
        m.load_state(saved["msrd"], pols)
        done, wall = int(saved["done"]), float(saved["wall_s"])
    else:
        for p in pols:
            m.add_strategy(p)
    m.set_demonstrations(demos, w, list(range(base)))
    t0 = time.perf_counter() - wall

    def save(d: int) -> None:
        ck.save({"done": d, "wall_s": time.perf_counter() - t0, "msrd": m.state(),
                 "policies": [p.state_dict() for p in pols]})

    m.train(start=done, after=save, every=CHECK_EVERY,
            desc=f"known-weights MSRD ({domain}, {'with' if cfg.bcd else 'without'} BCD)")
    out = {"wall_s": time.perf_counter() - t0, "policies": pols}
    for name, combined in (("r_S", False), ("r_T + r_S", True)):
        means = np.stack([m.strategy_rewards(s[:, :-1], combined).mean(axis=(1, 2)) for s, _ in demos], 1)
        out[name] = metrics.strategy_cosine_distances(w, metrics.predicted_weights(means))
    return out


def _known_weights(P: Profile, domain: str, bcd: bool, inputs) -> dict:
    """One trained arm of the check at the profile's settings on ``inputs`` (``check_inputs(P, domain)``, which
    its key names), cached (checkpointed while it trains)."""
    def build(work):
        out = known_weights_arm(domain, _check_cfg(P, domain, bcd), *inputs, P.lifelong.check_iterations,
                                int_seed(P.seed, "table6-known-weights"), checkpoint=work / "msrd.pt")
        return ({"cosine": {k: torch.as_tensor(out[k], dtype=torch.float64) for k in ("r_S", "r_T + r_S")}},
                {"wall_s": out["wall_s"]})

    tensors, meta, _ = load_or_build(Entry("table6_known_weights", known_weights_key(P, domain, bcd)), build)
    return {"r_S": tensors["cosine"]["r_S"].numpy(), "r_T + r_S": tensors["cosine"]["r_T + r_S"].numpy(),
            "wall_s": float(meta["wall_s"])}


def known_weights_check(P: Profile, domain: str = IP) -> tuple[pd.DataFrame, dict]:
    """MSRD with and without BCD where the mixture weights are *known*: the scalability set's base
    skills as the strategies (fresh strategy nets: no AIRL ran), their pure demonstrations and the
    first ``Lifelong.check_mixtures`` mixtures with their true weights, ``check_iterations`` MSRD
    iterations per arm (cached). Rows: arm (``untrained``: before any MSRD step), Equation 3's cosine
    distance per strategy from r_S and from r_T + r_S, and the wall time of the training."""
    L = P.lifelong
    inputs = check_inputs(P, domain)
    arms = {"untrained": known_weights_arm(domain, _check_cfg(P, domain, True), *inputs, 0,
                                           int_seed(P.seed, "table6-known-weights")),
            **{ARMS[bcd]: _known_weights(P, domain, bcd, inputs) for bcd in (False, True)}}
    rows = []
    for arm, out in arms.items():
        row = {"arm": arm, "iterations": 0 if arm == "untrained" else L.check_iterations, "wall s": out["wall_s"]}
        for name in ("r_S", "r_T + r_S"):
            row[f"cosine distance ({name})"] = float(np.mean(out[name]))
            row[f"per strategy ({name})"] = np.round(out[name], 3).tolist()
        rows.append(row)
    info = {"domain": domain, "strategies": len(inputs[0]), "mixtures": L.check_mixtures,
            "iterations": L.check_iterations}
    return pd.DataFrame(rows).set_index("arm"), info


def _task(profile: str, bcd: bool, run: str | None) -> None:
    """One of Table 6's trainings: the lifelong run ``run`` (a short name of ``RUNS``) in one arm, or
    (``run`` None) the known-weights check's arm."""
    P = get_profile(profile)
    if run is None:
        _known_weights(P, IP, bcd, check_inputs(P, IP))
        return
    r = next(r for r in RUNS if r.short == run)
    experiments.lifelong(P, r.spec(bcd), progress=False)


def prepare(P: Profile, runs: list[str]) -> None:
    """Every training of Table 6 (``tasks``) not cached yet, side by side (``Comparison.parallel``)."""
    pipeline_tasks.run(tasks(P, runs), "Table 6 trainings", P.comparison.parallel)


def _run_cost(P: Profile, r: Run) -> costs.Task:
    return costs.lifelong_run(P.lifelong, r.domain, P.lifelong.max_demos or costs.SET_SIZE)


def _check_cost(P: Profile) -> costs.Task:  # an MSRD iteration over k strategies counts as k AIRL iterations
    return costs.airl(IP, P.lifelong.check_iterations * P.demos.scalability_base)


def cost(P: Profile) -> costs.Work:
    """The profile's runs in both arms, and the known-weights check's MSRD once per arm (the costs ``tasks``
    gives each, without reading the cache)."""
    runs = [_run_cost(P, r) for r in RUNS if r.short in P.lifelong.table6_runs]
    return [runs * 2 + [_check_cost(P)] * 2]


def compute(P: Profile, runs: list[str] | None = None) -> Result:
    """Every run (``runs``: their short names, default the profile's ``table6_runs``) in both arms (cached lifelong
    checkpoints), scored per demonstration, and the known-weights check. Tables: ``learners``
    ((short, arm) -> learner), ``per_demo`` (our evaluation), ``scored`` (every evaluation of
    ``metrics.EVALUATIONS``, an ``evaluation`` column), ``by_evaluation`` (its means per run and arm),
    ``runs``, ``records``, ``table`` (Table 6: averages per run and arm), ``floors`` (untrained reward
    nets' correlation on each test set) and ``known_weights``."""
    res = Result(timing=STUDY.timing)
    runs = P.lifelong.table6_runs if runs is None else runs
    chosen = [r for r in RUNS if r.short in runs]
    if not chosen:
        raise ValueError(f"parameter runs: expected some of {[r.short for r in RUNS]}, got {runs!r}")
    prepare(P, [r.short for r in chosen])
    learners, frames, scalars, floors = {}, [], [], []
    for run in chosen:
        domain, short = run.domain, run.short
        test = demo_sets.load(domain, "test_set", P)
        floor = metrics.untrained_reward_correlations(test, P.lifelong.floor_nets, int_seed(P.seed, "floor", short))
        floors.append({"run": short, "untrained net 0": floor[0], "mean |r| of untrained nets": np.abs(floor).mean(),
                       "max |r|": np.abs(floor).max(), "nets": len(floor)})
        res.log(f"{short}.task_reward_floor.first", float(floor[0]))
        res.log(f"{short}.task_reward_floor.mean_abs", float(np.abs(floor).mean()))
        for bcd, arm in ARMS.items():
            lr = learners[short, arm] = experiments.lifelong(P, run.spec(bcd))
            df, sc = metrics.evaluate_learner(lr, P.lifelong.eval_episodes, int_seed(P.seed, "table6", short), test,
                                              evaluations=metrics.evaluations_for(domain))
            frames.append(df.assign(run=short, arm=arm))
            scalars.append({"run": short, "arm": arm, **sc,
                            "mixtures": sum(r["decision"] == "mixture" for r in lr.records),
                            "episodes": sum(r["mixture_episodes"] + r["airl_episodes"] + r.get("msrd_episodes", 0)
                                            for r in lr.records),
                            "wall s": sum(r["wall_s"] for r in lr.records)})
    scored, runs = pd.concat(frames, ignore_index=True), pd.DataFrame(scalars)
    per_demo = scored[scored.evaluation == "ours"].drop(columns="evaluation").reset_index(drop=True)

    records = pd.DataFrame([{"run": short, "arm": arm, "demo": r["demo"], "decision": r["decision"],
                             "best mixture KL": r["best_kl"], "new policy KL": r["new_kl"],
                             "strategies after": r["strategies_after"], "mixture episodes": r["mixture_episodes"],
                             "AIRL episodes": r["airl_episodes"], "wall s": round(r["wall_s"], 1)}
                            for (short, arm), lr in learners.items() for r in lr.records])
    for domain, short in ((r.domain, r.short) for r in chosen):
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
    # the same policies under the authors' evaluation paths: the ledger's [[variant]] rules read these
    by_evaluation = scored.groupby(["run", "arm", "evaluation"])[SCORED].mean()
    for (short, arm, ev), row in by_evaluation.iterrows():
        for key in ("log_likelihood", "kl"):  # return is the same under every evaluation (the same rollouts)
            res.log(f"variants.{ev}.{short}.{arm}.{key}", float(row[key]))
            if short == "ip":
                res.log(f"variants.{ev}.{arm}.{key}", float(row[key]))

    for short in (r.short for r in chosen):  # Figures 3-5, where both arms ran MSRD
        if learners[short, "with_bcd"].distilled and learners[short, "without_bcd"].distilled:
            for arm in ("without_bcd", "with_bcd"):
                res.log(f"{short}.{arm}.normalised_strategy_rewards",
                        metrics.normalised_strategy_rewards(learners[short, arm]))
    res.log("per_demonstration", per_demo[PER_DEMO].to_dict(orient="records"))
    res.log("per_demonstration_by_evaluation", scored[["evaluation", *PER_DEMO]].to_dict(orient="records"))

    known, info = known_weights_check(P)
    for arm, row in known.iterrows():
        res.log(f"known_weights.{arm}.cosine_distance", row["cosine distance (r_S)"])
        res.log(f"known_weights.{arm}.cosine_distance_combined", row["cosine distance (r_T + r_S)"])
        res.log(f"known_weights.{arm}.wall_s", row["wall s"])
    res.log("known_weights.bcd_lowers_distance", bool(known.loc["with_bcd", "cosine distance (r_S)"]
                                                      < known.loc["without_bcd", "cosine distance (r_S)"]))
    res.log("known_weights.setting", info)
    res.tables.update(learners=learners, per_demo=per_demo, scored=scored, by_evaluation=by_evaluation, runs=runs,
                      records=records, table=table,
                      floors=pd.DataFrame(floors).set_index("run"), known_weights=known)
    return res
