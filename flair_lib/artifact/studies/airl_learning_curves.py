"""``airl_learning_curves``: TRPO experts on the true reward, and AIRL Single and Batch from their
demonstrations; on Inverted Pendulum, a KL yardstick and a seed table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import torch

from flair_lib.artifact import demo_sets
from flair_lib.artifact.pipeline import costs
from flair_lib.artifact.pipeline import tasks as pipeline_tasks
from flair_lib.artifact.profiles import Profile, get_profile
from flair_lib.artifact.studies import CONTROL_READS, Artefact, Result, Study, Task
from flair_lib.base.cache import Entry
from flair_lib.base.seeding import int_seed, seed_sequence
from flair_lib.data.domains import DOMAINS
from flair_lib.flair.divergence import kl_knn
from flair_lib.flair.metrics import policy_kl, task_reward_correlation, untrained_reward_correlations
from flair_lib.irl.airl import expert_transitions
from flair_lib.irl.train import airl_key, train_airl
from flair_lib.rl.experts import expert_demonstrations, expert_key, normalised, reference_returns, train_expert
from flair_lib.rl.policies import UniformRandomPolicy
from flair_lib.sim.envs import make_base
from flair_lib.sim.rollout import rollout

STUDY = Study(reads=CONTROL_READS)

BACKBONE_DOMAINS = ["inverted_pendulum", "lunar_lander", "bipedal_walker"]
IP_STATE = ["cart position", "pole angle", "cart velocity", "pole angular velocity"]  # gymnasium's order
RETURN_BAR = 0.9  # the bar on normalised return: random 0, expert 1


def sign_flips(actions: np.ndarray) -> float:
    """Share of consecutive steps whose action changes sign, ``actions`` (N, H, 1): 1 is a pure
    period-2 chatter (push left, right, left, ...), 0 a controller that never reverses."""
    a = np.sign(actions[..., 0])
    return float((a[:, 1:] != a[:, :-1]).mean())


def expert_saturation(model, states, actions) -> tuple[float, float]:
    """(median log pi(a_E|s_E) under the final policy, share of demonstration steps whose
    discriminator logit f - log pi exceeds log 999, i.e. scored expert with > 99.9 % confidence)."""
    s, a, s2 = (torch.as_tensor(x) for x in expert_transitions(states, actions))
    with torch.no_grad():
        logp = model.policy.log_prob(s, a)
        logit = model.disc.logit(s, a, s2, model.policy)
    return float(logp.median()), float((logit > np.log(999)).float().mean())


def _which(P: Profile, variant: str) -> list[int]:
    """The expert demonstrations AIRL ``variant`` learns from: Single the first, Batch all."""
    return [0] if variant == "single" else list(range(P.learning.demos))


def _expert_demos(P: Profile, domain: str, expert=None):
    """The demonstrations of ``domain``'s expert (loaded from the cache when not given)."""
    if expert is None:
        expert, _, _ = train_expert(domain, demo_sets.expert_config(domain, P), seed=P.seed, progress=False)
    return expert_demonstrations(domain, expert, P.learning.demos, P.learning.trajectories_per_demo, P.seed,
                                 f"{domain}_expert")


def _train_task(profile: str, domain: str, variant: str, k: int) -> None:
    """One training of the study (cached): AIRL ``variant`` at seed + ``k``, or the second expert."""
    P = get_profile(profile)
    if variant == "second expert":
        train_expert(domain, demo_sets.expert_config(domain, P), seed=P.seed + 1, progress=False)
        return
    states, actions = _expert_demos(P, domain).transitions(_which(P, variant))
    train_airl(domain, states, actions, P.learning.airl_config(domain), seed=P.seed + k, progress=False,
               label=f"AIRL {variant}, seed + {k}")


def tasks(P: Profile, domains: list[str] = BACKBONE_DOMAINS) -> list[Task]:
    """Every AIRL training of the study (longest domains first) and the second expert. Their keys hold the
    expert's demonstrations, which are recorded (the expert loaded and rolled out) to make them, so the study
    lists no artefacts for ``flair cache keys``: listing would run policies (its results name them)."""
    out = []
    for domain in sorted(domains, key=BACKBONE_DOMAINS.index, reverse=True):
        demos = _expert_demos(P, domain)
        for variant in ("batch", "single"):
            states, actions = demos.transitions(_which(P, variant))
            for k in range(P.learning.seeds if domain == "inverted_pendulum" else 1):
                key = airl_key(domain, states, actions, P.learning.airl_config(domain), P.seed + k)
                out.append(Task(Artefact("airl", f"AIRL {variant} {domain} seed + {k}", key), _train_task,
                                {"profile": P.name, "domain": domain, "variant": variant, "k": k},
                                done=Entry("airl", key).exists()))
    ip = "inverted_pendulum"
    key = expert_key(ip, demo_sets.expert_config(ip, P), P.seed + 1)
    out.append(Task(Artefact("expert", "second expert", key), _train_task,
                    {"profile": P.name, "domain": ip, "variant": "second expert", "k": 1},
                    done=Entry("expert", key).exists()))
    return out


def prepare(P: Profile, domains: list[str] = BACKBONE_DOMAINS) -> None:
    """Every AIRL training of the study, and the second expert, that is not cached yet, side by side
    (``Comparison.parallel``; each in its own process, longest domains first); ``compute`` then loads
    them. The first experts come from ``make data``'s cache (the demonstrations start from them)."""
    pipeline_tasks.run(tasks(P, domains), "AIRL trainings", P.comparison.parallel)


def cost(P: Profile) -> costs.Work:
    """AIRL Single and Batch per domain (IP's per seed), and IP's second expert."""
    L = P.learning
    tasks = [costs.airl(d, L.airl_iterations[d]) for d in costs.CONTROL
             for _ in range(2 * (L.seeds if d == costs.IP else 1))]
    return [tasks + [costs.airl(costs.IP, L.expert_iterations[costs.IP])]]


def compute(P: Profile, domains: list[str] = BACKBONE_DOMAINS) -> Result:
    """Per domain the expert, AIRL Single (demonstration 0) and Batch (all), their returns, KLs and
    last-iteration statistics; on Inverted Pendulum the KL yardstick (which policies count as close
    to demonstration 0), per-variable KLs and sign flips, and AIRL across ``Learning.seeds`` seeds.
    Tables: ``table``, ``curves``, ``yardstick``, ``per_dim``, ``sweep``, ``bar`` (the second
    expert's KL, the yardstick's bar)."""
    if "inverted_pendulum" not in domains or not set(domains) <= set(BACKBONE_DOMAINS):
        raise ValueError(f"parameter domains: expected a subset of {BACKBONE_DOMAINS} holding 'inverted_pendulum', "
                         f"got {domains!r}")
    prepare(P, domains)
    L, res = P.learning, Result()
    res.log("domains", list(domains))
    curves, rows, models, demosets, experts = {}, [], {}, {}, {}
    for domain in domains:
        expert, expert_hist, _ = train_expert(domain, demo_sets.expert_config(domain, P), seed=P.seed)
        rnd, exp_ret = reference_returns(domain, expert, L.eval_episodes, P.seed)
        demos = _expert_demos(P, domain, expert)
        acfg = L.airl_config(domain)
        test = demo_sets.load(domain, "test_set", P)
        floor = untrained_reward_correlations(test, P.lifelong.floor_nets, int_seed(P.seed, "floor", domain))
        res.log(f"{domain}.task_reward_floor.first", float(floor[0]))
        res.log(f"{domain}.task_reward_floor.mean_abs", float(np.abs(floor).mean()))
        curves[domain] = {"expert": expert_hist}
        demosets[domain], experts[domain] = demos, expert
        for variant in ("single", "batch"):
            states, actions = demos.transitions(_which(P, variant))
            model, hist, _ = train_airl(domain, states, actions, acfg, seed=P.seed, label=f"AIRL {variant}")
            ret = float(rollout(domain, model.policy, L.eval_episodes,
                                seed_sequence(P.seed, "eval-airl", domain, variant)).returns.mean())
            kl = policy_kl(domain, model.policy, states[:, :-1], L.eval_episodes, P.seed)
            curves[domain][variant] = hist
            models[domain, variant] = model
            row = {"domain": domain, "AIRL": variant, "random return": rnd, "expert return": exp_ret,
                   "AIRL return": ret, "normalised return": normalised(ret, rnd, exp_ret), "KL(demo ‖ AIRL)": kl,
                   "task-reward corr (test set)": task_reward_correlation(model.reward, test.observations,
                                                                         test.returns),
                   "untrained nets' mean |r|": float(np.abs(floor).mean()),
                   "per-step reward corr (last it.)": hist[-1]["reward_corr"],
                   "disc acc (last it.)": hist[-1]["disc_acc"]}
            rows.append(row)
            for k, key in (("AIRL return", "return"), ("normalised return", "normalised_return"),
                           ("KL(demo ‖ AIRL)", "kl"), ("task-reward corr (test set)", "task_reward_correlation"),
                           ("per-step reward corr (last it.)", "per_step_reward_corr"),
                           ("disc acc (last it.)", "disc_acc")):
                res.log(f"{domain}.airl_{variant}.{key}", row[k])
        # reference: the expert's own rollouts against its demonstrations
        res.log(f"{domain}.expert_kl_to_own_demos", policy_kl(domain, expert, demos.transitions([0])[0][:, :-1],
                                                              L.eval_episodes, P.seed))
        res.log(f"{domain}.random_return", rnd)
        res.log(f"{domain}.expert_return", exp_ret)
        res.log(f"{domain}.demo_returns", demos.returns)
    table = pd.DataFrame(rows).set_index(["domain", "AIRL"])

    # Inverted Pendulum's yardstick: how close to demonstration 0 do policies that solve the task get?
    domain = "inverted_pendulum"
    second, _, _ = train_expert(domain, demo_sets.expert_config(domain, P), seed=P.seed + 1)
    space = make_base(domain).action_space
    demo0 = demosets[domain].transitions([0])[0][:, :-1].reshape(-1, DOMAINS[domain].obs_dim)
    candidates = {  # label: (results key, policy, mean actions?)
        "expert, sampled actions": ("expert", experts[domain], False),
        "expert, mean actions": ("expert_mean", experts[domain], True),
        "second expert (seed + 1)": ("second_expert", second, False),
        "uniform random actions": ("uniform_random_actions", UniformRandomPolicy(space.low, space.high), False),
        "AIRL Single": ("airl_single", models[domain, "single"].policy, False),
        "AIRL Batch": ("airl_batch", models[domain, "batch"].policy, False),
    }
    yard, per_dim = [], []
    for name, (key, pol, det) in candidates.items():
        tr = rollout(domain, pol, L.eval_episodes, seed_sequence(P.seed, "kl-yardstick"), deterministic=det)
        x = tr.state_samples()
        yard.append({"policy": name, "return": float(tr.returns.mean()), "KL(demo 0 ‖ policy)": kl_knn(demo0, x),
                     "action std": float(pol.log_std.detach().exp().mean()) if hasattr(pol, "log_std") and not det
                     else float("nan")})
        per_dim.append({"policy": name,
                        **{f"KL {n}": kl_knn(demo0[:, [j]], x[:, [j]]) for j, n in enumerate(IP_STATE)},
                        **{f"std {n}": float(x[:, j].std()) for j, n in enumerate(IP_STATE)},
                        "action sign flips": sign_flips(tr.actions)})
        res.log(f"inverted_pendulum.action_sign_flips.{key}", per_dim[-1]["action sign flips"])
        res.log(f"inverted_pendulum.kl_yardstick.{key}", yard[-1]["KL(demo 0 ‖ policy)"])
        res.log(f"inverted_pendulum.kl_per_dimension.{key}", [per_dim[-1][f"KL {n}"] for n in IP_STATE])
    yard = pd.DataFrame(yard).set_index("policy")
    demo0_flips = sign_flips(demosets[domain].transitions([0])[1])
    res.log("inverted_pendulum.action_sign_flips.demonstration_0", demo0_flips)
    per_dim = pd.DataFrame([{"policy": "demonstration 0", **{f"std {n}": float(demo0[:, j].std())
                                                             for j, n in enumerate(IP_STATE)},
                             "action sign flips": demo0_flips}] + per_dim).set_index("policy")

    ip = table.loc["inverted_pendulum"]
    best = ip["normalised return"].max()
    bar = yard.loc["second expert (seed + 1)", "KL(demo 0 ‖ policy)"]
    res.log("inverted_pendulum.best_normalised_return", best)
    res.log("inverted_pendulum.meets_0_9_bar", bool(best >= RETURN_BAR))
    for variant in ("Single", "Batch"):
        res.log(f"inverted_pendulum.kl_close.{variant.lower()}", bool(yard.loc[f"AIRL {variant}", "KL(demo 0 ‖ policy)"]
                                                                       <= bar))
    # the expert is every normalised return's 1 (its best iterate): its best training batch beside its evaluation
    for d in domains:
        r = table.loc[(d, "single")]
        best_train = max(h["return"] for h in curves[d]["expert"])
        res.log(f"{d}.expert_best_training_return", best_train)
        res.log(f"{d}.expert_share_of_best", normalised(r["expert return"], r["random return"], best_train))

    # Inverted Pendulum AIRL across seeds, with the final discriminator's confidence on the demonstration
    acfg = L.airl_config(domain)
    test_ip = demo_sets.load(domain, "test_set", P)
    rnd, exp_ret = table.loc[(domain, "single"), "random return"], table.loc[(domain, "single"), "expert return"]
    sweep = []
    for variant in ("single", "batch"):
        states_v, actions_v = demosets[domain].transitions(_which(P, variant))
        for k in range(L.seeds):
            model, hist, _ = train_airl(domain, states_v, actions_v, acfg, seed=P.seed + k,
                                        label=f"AIRL {variant}, seed + {k}")
            ret = float(rollout(domain, model.policy, L.eval_episodes,
                                seed_sequence(P.seed, "eval-airl", domain, variant)).returns.mean())
            norm = [normalised(h["return"], rnd, exp_ret) for h in hist]
            tr = rollout(domain, model.policy, L.eval_episodes, seed_sequence(P.seed, "kl-yardstick"))
            logp_e, saturated = expert_saturation(model, states_v, actions_v)
            sweep.append({"AIRL": variant, "seed": f"+ {k}", "AIRL return": ret,
                          "normalised return": normalised(ret, rnd, exp_ret),
                          "KL(demo 0 ‖ AIRL)": kl_knn(demo0, tr.state_samples()),
                          "action sign flips": sign_flips(tr.actions),
                          f"first iteration at {RETURN_BAR}": next((i for i, x in enumerate(norm) if x >= RETURN_BAR),
                                                                   -1),
                          "task-reward corr (test set)": task_reward_correlation(model.reward, test_ip.observations,
                                                                                test_ip.returns),
                          "median log π(a_E|s_E)": logp_e, "saturated demo steps": saturated})
    sweep = pd.DataFrame(sweep).set_index(["AIRL", "seed"])
    for variant in ("single", "batch"):
        s = sweep.loc[variant]
        meets = s["normalised return"] >= RETURN_BAR
        close_k = s["KL(demo 0 ‖ AIRL)"] <= bar
        res.log(f"inverted_pendulum.seeds.{variant}.normalised_return", s["normalised return"].to_numpy())
        res.log(f"inverted_pendulum.seeds.{variant}.kl", s["KL(demo 0 ‖ AIRL)"].to_numpy())
        res.log(f"inverted_pendulum.seeds.{variant}.meet_0_9", int(meets.sum()))
        res.log(f"inverted_pendulum.seeds.{variant}.close", int((meets & close_k).sum()))
        res.log(f"inverted_pendulum.seeds.{variant}.saturated_demo_steps", s["saturated demo steps"].to_numpy())
    res.tables.update(table=table, curves=curves, yardstick=yard, per_dim=per_dim, sweep=sweep, bar=bar)
    return res
