"""``table6_bcd_fall``: why BCD made an Inverted Pendulum strategy's policy fall at the paper's budget (Table 6).

At paper, with BCD, strategy 2's policy let the pendulum fall (return −105.5 on its own demonstration against −2.9
without BCD; ``book/settings.md``). The probe isolates MSRD + BCD from the lifelong loop: Table 6's known-weights
check (the scalability set's base skills as strategies, their pure demonstrations and mixtures of known weights,
fresh reward nets, no search and no AIRL), trained under each way of training it (``ARMS``: without BCD, ours, and
one of the authors' choices at a time, ``experiments.TRAININGS``; the policies paid r_T alone, with and without
BCD, as its control), then every strategy's policy scored on its own pure demonstration with the same rollout starts
in every arm.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import torch

from flair_lib.artifact import experiments
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.pipeline import tasks as pipeline_tasks
from flair_lib.artifact.profiles import Profile, get_profile
from flair_lib.artifact.studies import CONTROL_READS, Artefact, Result, Study, Task
from flair_lib.artifact.studies.table6_bcd_ablation import (
    IP,
    check_input_keys,
    check_inputs,
    known_weights_arm,
)
from flair_lib.base.cache import Entry, artefact_key, declare_kind, load_or_build
from flair_lib.base.seeding import int_seed
from flair_lib.flair import metrics
from flair_lib.irl.msrd import MSRD_VERSION

# arm -> (training of experiments.TRAININGS, BCD on?)
ARMS = {"without_bcd": ("ours", False), "with_bcd": ("ours", True), "bcd_shared_adam": ("bcd_shared_adam", True),
        "bcd_with_task": ("bcd_with_task", True), "policy_on_task": ("policy_on_task", True),
        "policy_on_task_no_bcd": ("policy_on_task", False), "authors_table6": ("authors_table6", True)}
ARM_TITLES = {"untrained": "untrained", "without_bcd": "without BCD", "with_bcd": "BCD, ours",
              "bcd_shared_adam": "BCD, shared Adam", "bcd_with_task": "BCD, Table 6 loss",
              "policy_on_task": "BCD, policies paid r_T", "policy_on_task_no_bcd": "no BCD, policies paid r_T",
              "authors_table6": "authors' Table 6 training"}
FALL_VERSION = declare_kind("table6_fall", 1)  # what an arm computes (kind table6_fall): bump when its numbers change
# an IP policy "falls" below this return (-sum |theta|): balancing policies score about -2 to -4 over the horizon
FALLS_BELOW = -50.0
STUDY = Study(reads=CONTROL_READS, timing=("*.wall_s",), lifelong=True,
              owns=(("lifelong", "check_mixtures"), ("lifelong", "check_iterations")))  # Table 6's check


def arm_config(P: Profile, arm: str):
    """The MSRD settings of ``arm``: the known-weights check's (the profile's IP MSRD) trained as ``ARMS`` says."""
    training, bcd = ARMS[arm]
    return replace(experiments.config_from_profile(IP, P, training=training).msrd, bcd=bcd)


def arm_key(P: Profile, arm: str, iterations: int) -> str:
    """The key of one arm: its MSRD settings, iterations, seed, scoring episodes, the check's mixtures and the
    keys of its inputs (``check_input_keys``)."""
    return artefact_key("table6_fall", FALL_VERSION,
                        {"msrd": arm_config(P, arm), "iterations": iterations, "seed": P.seed,
                         "episodes": P.lifelong.eval_episodes, "mixtures": P.lifelong.check_mixtures,
                         "msrd_version": MSRD_VERSION},
                        check_input_keys(P, IP))


def tasks(P: Profile, arms=None, budgets=None) -> list[Task]:
    """The skills untrained (0 iterations), then every arm of ``arms`` (default all of ``ARMS``) at every budget
    of ``budgets`` (default the profile's ``check_iterations``); listing loads nothing."""
    arms = list(ARMS) if arms is None else arms
    budgets = (P.lifelong.check_iterations,) if budgets is None else budgets
    out = []
    for arm, n, label in [("without_bcd", 0, "untrained")] + [(a, n, a) for n in budgets for a in arms]:
        name = f"Table 6's fall probe (IP): {label}, {n} iterations"
        key = arm_key(P, arm, n)
        work = costs.airl(IP, n * P.demos.scalability_base)  # an MSRD iteration over k strategies: k AIRL ones
        out.append(Task(Artefact("table6_fall", name, key, cost=work), _task,
                        {"profile": P.name, "arm": arm, "iterations": n}, done=Entry("table6_fall", key).exists()))
    return out


def artefacts(P: Profile) -> list[Artefact]:
    """Every arm at the profile's budget, and the skills untrained (``tasks``)."""
    return pipeline_tasks.artefacts(tasks(P))


def fall_arm(P: Profile, arm: str, iterations: int, inputs=None) -> pd.DataFrame:
    """One arm (cached, kind ``table6_fall``, checkpointed while it trains): MSRD for ``iterations`` on the check's
    ``inputs`` (``check_inputs``, which its key names) as ``ARMS[arm]`` trains it (0: the skills as they came),
    then each strategy's policy on its own pure demonstration. Rows: strategy; columns: return and KL
    (``eval_episodes`` rollouts, the same starts in every arm), the demonstration's log-likelihood, Equation 3's
    cosine distance from r_S, and ``arm``, ``iterations``, ``wall_s``."""
    inputs = check_inputs(P, IP) if inputs is None else inputs
    skills, demos, w = inputs

    def build(work):
        out = known_weights_arm(IP, arm_config(P, arm), *inputs, iterations, int_seed(P.seed, "table6-known-weights"),
                                checkpoint=work / "msrd.pt")
        cols = {"return": [], "kl": [], "log_likelihood": []}
        for k, pol in enumerate(out["policies"]):
            states, actions = demos[k]
            ret, kl = metrics.policy_return_and_kl(IP, pol, states, P.lifelong.eval_episodes,
                                                   int_seed(P.seed, "table6-fall", k))
            cols["return"].append(ret)
            cols["kl"].append(kl)
            cols["log_likelihood"].append(metrics.log_likelihood([pol], np.ones(1), states, actions))
        cols["cosine_distance"] = list(out["r_S"])
        tensors = {k: torch.as_tensor(v, dtype=torch.float64) for k, v in cols.items()}
        return {"fall": tensors}, {"wall_s": out["wall_s"]}

    tensors, meta, _ = load_or_build(Entry("table6_fall", arm_key(P, arm, iterations)), build)
    df = pd.DataFrame({k: v.numpy() for k, v in tensors["fall"].items()}).rename_axis("strategy")
    return df.assign(arm=arm, iterations=iterations, wall_s=float(meta["wall_s"]))


def _task(profile: str, arm: str, iterations: int) -> None:
    fall_arm(get_profile(profile), arm, iterations)


def prepare(P: Profile, arms, budgets) -> None:
    """Every arm at every budget not cached yet, and the skills untrained, side by side (``Comparison.parallel``)."""
    pipeline_tasks.run(tasks(P, arms, budgets), "fall probe arms", P.comparison.parallel)


def cost(P: Profile) -> costs.Work:
    """The known-weights check's MSRD once per arm (IP, its strategies), side by side: the costs ``tasks`` gives
    each (the untrained skills cost none)."""
    return [[t.artefact.cost for t in tasks(P)]]


def compute(P: Profile, arms=None, iterations=None) -> Result:
    """Every arm (``arms``, default all of ``ARMS``) at every budget (``iterations``, default the profile's
    ``Lifelong.check_iterations``), and the skills untrained. Tables: ``scores`` (tidy: arm, iterations, strategy
    and the four metrics) and ``summary`` (per arm and budget: the lowest and mean strategy return, how many
    strategies fall, how many of those balanced before the arm's MSRD, mean KL, log-likelihood and cosine
    distance)."""
    res = Result(timing=STUDY.timing)
    arms = list(ARMS) if arms is None else list(arms)
    unknown = sorted(set(arms) - set(ARMS))
    if unknown:
        raise ValueError(f"parameter arms: expected some of {list(ARMS)}, got {unknown}")
    budgets = (P.lifelong.check_iterations,) if iterations is None else tuple(int(n) for n in iterations)
    prepare(P, arms, budgets)
    inputs = check_inputs(P, IP)
    frames = [fall_arm(P, "without_bcd", 0, inputs).assign(arm="untrained")]
    frames += [fall_arm(P, a, n, inputs) for n in budgets for a in arms]
    scores = pd.concat(frames).reset_index()
    # a strategy fell in MSRD when it balanced as it came (untrained) and falls after the arm's training
    up = scores.loc[scores.arm == "untrained"].set_index("strategy")["return"] >= FALLS_BELOW
    scores["fell"] = (scores["return"] < FALLS_BELOW) & scores["strategy"].map(up) & (scores.arm != "untrained")
    rows = []
    for (arm, n), g in scores.groupby(["arm", "iterations"], sort=False):
        row = {"arm": arm, "iterations": int(n), "lowest return": g["return"].min(), "mean return": g["return"].mean(),
               "falling": int((g["return"] < FALLS_BELOW).sum()), "fell in MSRD": int(g["fell"].sum()),
               "mean KL": g["kl"].mean(), "mean log-likelihood": g["log_likelihood"].mean(),
               "cosine distance": g["cosine_distance"].mean()}
        rows.append(row)
        base = f"{arm}" if arm == "untrained" else f"{arm}.{int(n)}"
        for key, col in (("lowest_return", "lowest return"), ("mean_return", "mean return"), ("falling", "falling"),
                         ("fell", "fell in MSRD"), ("kl", "mean KL"), ("log_likelihood", "mean log-likelihood"),
                         ("cosine_distance", "cosine distance")):
            res.log(f"{base}.{key}", row[col] if key in ("falling", "fell") else float(row[col]))
        for k, ret in enumerate(g["return"]):
            res.log(f"{base}.strategy_{k}.return", float(ret))
        if arm != "untrained":
            res.log(f"{base}.wall_s", float(g["wall_s"].iloc[0]))
    res.log("strategies", len(inputs[0]))
    res.log("mixtures", len(inputs[1]) - len(inputs[0]))
    res.tables.update(scores=scores, summary=pd.DataFrame(rows).set_index(["arm", "iterations"]))
    return res
