"""``rollout_throughput``: the batched engine against gymnasium's SyncVectorEnv, and the fixed horizons."""

from __future__ import annotations

import numpy as np
import pandas as pd

from flair_lib.artifact.bench import throughput as tp
from flair_lib.artifact.profiles import Profile
from flair_lib.artifact.studies import Result, Study
from flair_lib.data.domains import DOMAINS
from flair_lib.sim.rollout import rollout

STUDY = Study(reads=("throughput",), timing=("*.engine_*", "*.sync_*", "*.speedup_*", "units.*"))

DOMAIN_NAMES = ("inverted_pendulum", "lunar_lander", "bipedal_walker")


def units(P: Profile) -> pd.DataFrame:
    """Per domain, the wall seconds of one AIRL iteration (``Learning.episodes`` episodes, both updates)
    and of one mixture candidate (the domain's ``Lifelong`` batch and rollouts, k-NN KL included): the
    units of the Reproducing page's cost estimates (``flair_lib.artifact.pipeline.costs``)."""
    cfg, L = P.throughput, P.lifelong
    rows = [{"domain": d,
             "AIRL iteration (s)": tp.airl_iteration_seconds(d, cfg.cost_iterations, P.seed, P.learning.episodes),
             "mixture candidate (s)": tp.candidate_seconds(d, L.batch[d], L.rollouts[d], cfg.cost_batches, P.seed),
             "candidates per batch": L.batch[d], "rollouts per candidate": L.rollouts[d]}
            for d in DOMAIN_NAMES]
    return pd.DataFrame(rows).set_index("domain")


def compute(P: Profile) -> Result:
    """Steps per second of the engine and of the baseline, one policy and a K-strategy mixture, per
    domain; and, per domain, one untrained episode's rewards after the original environment would
    have terminated, and the cost units (``units``). Tables: ``throughput`` (per domain), ``units``,
    ``episodes`` (domain -> its rollout)."""
    cfg, res = P.throughput, Result(timing=STUDY.timing)
    k = cfg.strategies
    rows = []
    for domain in DOMAIN_NAMES:
        h = max(2, int(DOMAINS[domain].horizon * cfg.horizon_fraction))
        n = cfg.ip_episodes if domain == "inverted_pendulum" else cfg.box2d_episodes
        if domain != "inverted_pendulum":
            tp.warm_box2d_pool(domain, 2)
        mix = tp.random_mixture(domain, n, k, P.seed)
        single, w = mix.policies[0], mix.weights[0]
        r = {"domain": domain, "horizon timed": h, "copies": n}
        r["engine, one policy"], _ = tp.engine(domain, single, n, P.seed, h)
        r[f"engine, mixture K={k}"], _ = tp.engine(domain, mix, n, P.seed, h)
        r["SyncVectorEnv, one policy"] = tp.sync_vector_env(domain, [single], np.ones(1), cfg.baseline_episodes,
                                                             P.seed, h)
        r[f"SyncVectorEnv, mixture K={k}"] = tp.sync_vector_env(domain, mix.policies, w, cfg.baseline_episodes,
                                                                 P.seed, h)
        rows.append(r)
    table = pd.DataFrame(rows).set_index("domain")
    table["speed-up, one policy"] = table["engine, one policy"] / table["SyncVectorEnv, one policy"]
    table["speed-up, mixture"] = table[f"engine, mixture K={k}"] / table[f"SyncVectorEnv, mixture K={k}"]
    for domain, row in table.iterrows():
        res.log(f"{domain}.engine_single_steps_per_s", row["engine, one policy"])
        res.log(f"{domain}.engine_mixture_steps_per_s", row[f"engine, mixture K={k}"])
        res.log(f"{domain}.sync_single_steps_per_s", row["SyncVectorEnv, one policy"])
        res.log(f"{domain}.sync_mixture_steps_per_s", row[f"SyncVectorEnv, mixture K={k}"])
        res.log(f"{domain}.speedup_single", row["speed-up, one policy"])
        res.log(f"{domain}.speedup_mixture", row["speed-up, mixture"])
    res.tables["throughput"] = table
    res.tables["units"] = units(P)
    for domain, row in res.tables["units"].iterrows():
        res.log(f"units.{domain}.airl_iteration_s", row["AIRL iteration (s)"])
        res.log(f"units.{domain}.candidate_s", row["mixture candidate (s)"])

    episodes = {}
    for domain in DOMAIN_NAMES:
        tr = rollout(domain, tp.strategies(domain, 1, hidden=(32, 32), seed=P.seed)[0], 4, P.seed)
        i = int(np.argmax(tr.env_terminated.any(axis=1)))
        episodes[domain] = (tr, i)
        if tr.env_terminated[i].any():
            first = int(np.argmax(tr.env_terminated[i]))
            res.log(f"after_termination.{domain}.first_step", first)
            res.log(f"after_termination.{domain}.mean_reward_after", float(tr.rewards[i, first:].mean()))
        res.log(f"after_termination.{domain}.episode_length", int(tr.rewards.shape[1]))
    res.tables["episodes"] = episodes
    return res
