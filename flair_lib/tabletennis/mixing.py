"""Strike policies trained to be mixed: a fourth phase after the warm start, shared by every user.

FLAIR's premise is that a strategy stays usable inside a policy mixture. A warm-started strike
policy has only seen states near its own swing; in a mixture ``sum_k w_k pi_k(s)`` it meets
states between the prototypes' swings, where it never learned Equation 1. If every prototype
returned its own corrector ``q_k[t + 1] - q_t`` everywhere, the mixture's step would be
``sum_k w_k q_k[t + 1] - q_t``: it would track the joint-space blend of the demonstrations.

So the mixing phase is DAgger on mixtures: each round rolls out ``rollouts`` mixtures on fresh
launches (every prototype alone first, as FLAIR's random search tries the one-hot weights first,
then Dirichlet weights), labels every visited state with *each* prototype's own Equation 1 target
(clipped to the action bound, as the warm start's labels are), adds the pairs to that prototype's
warm-start pairs and refits all prototypes.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from flair_lib.base.cache import declare_kind
from flair_lib.base.progress import tqdm
from flair_lib.base.seeding import rng, torch_generator
from flair_lib.tabletennis.environment import TableTennisEnv
from flair_lib.tabletennis.strike_policies import StrikePolicy, WarmStart, fit_policy, launch_seed, mixture, play
from flair_lib.tabletennis.strikes import Demonstration

# Bump when the same strikes, configs and seed would make other mixable policies; tests/test_fingerprints.py
# fails until it is bumped.
MIXING_VERSION = declare_kind("strike_mix", 1)


@dataclass(frozen=True)
class Mixing:
    """The mixing phase's budget (the profile's ``TableTennis`` chooses it)."""

    rounds: int = 3
    rollouts: int = 24  # mixture episodes per round, each on a fresh launch (the K one-hot weights among them)
    concentration: float = 1.0  # of the Dirichlet over the prototypes' weights (1: uniform on the simplex)
    eval_episodes: int = 4  # each prototype alone after each refit: it must still strike
    epochs: int = 1500  # full-batch Adam steps per refit (the data grow to several times the warm start's)


def blend(demos: Sequence[Demonstration], weights: np.ndarray) -> np.ndarray:
    """The joint-space blend ``sum_k w_k q_k`` of the demonstrations, ``(T + 1, 7)``."""
    return np.tensordot(np.asarray(weights, dtype=float), np.stack([d.q for d in demos]), axes=1)


def stray(ep: dict, target: np.ndarray) -> float:
    """RMS over time of the joint-space distance (rad) between an episode's joints and ``target``."""
    return float(np.sqrt(((ep["q"] - target) ** 2).sum(axis=1).mean()))


def blend_tracking(env: TableTennisEnv, policies: Sequence[StrikePolicy], demos: Sequence[Demonstration],
                   weights: np.ndarray, launches: Sequence[int]) -> list[dict]:
    """Each mixture of ``weights`` (M, K) on every launch: how far it strays from the blend of the
    demonstrations (``stray_rad``) and whether it landed. One row per (mixture, launch)."""
    rows = []
    for m, w in enumerate(np.atleast_2d(weights)):
        target = blend(demos, w)
        for launch in launches:
            ep = play(env, mixture(policies, w), int(launch))
            rows.append({"mixture": m, "launch": int(launch), "stray_rad": stray(ep, target),
                         "landed": bool(ep["outcome"]["landed"])})
    return rows


def relabel(ep: dict, demos: Sequence[Demonstration], max_delta: float) -> list[np.ndarray]:
    """Every prototype's Equation 1 labels ``q_k[t + 1] - q_t`` at an episode's states, ``K x (T, 7)``."""
    q = ep["q"][:-1]
    return [np.clip(d.q[1: len(q) + 1] - q, -max_delta, max_delta) for d in demos]


def train_for_mixing(env: TableTennisEnv, policies: Sequence[StrikePolicy], demos: Sequence[Demonstration],
                     data: Sequence[tuple[np.ndarray, np.ndarray]], fit: WarmStart, cfg: Mixing, seed: int,
                     progress: bool = True) -> tuple[list[StrikePolicy], list[dict]]:
    """The mixing phase from warm-started ``policies`` (copied, not changed), their demonstrations and
    the pairs they were fitted on. Returns the refitted policies and one history row per round: the
    round's mixtures' stray from their blends and landing share (policies before the refit), pairs
    per prototype, and each prototype's own landing share after the refit."""
    out = [copy.deepcopy(p) for p in policies]
    obs, lab = [[o] for o, _ in data], [[a] for _, a in data]
    r, history = rng(seed, "strike-mixing"), []
    for rnd in tqdm(range(cfg.rounds), desc="mixing phase", disable=not progress):
        n = len(out)
        weights = np.concatenate([np.eye(n), r.dirichlet(np.full(n, cfg.concentration), max(cfg.rollouts - n, 0))])
        strays, landed = [], []
        for i, w in enumerate(weights):
            ep = play(env, mixture(out, w), launch_seed(seed, "mixing", rnd, i))
            strays.append(stray(ep, blend(demos, w)))
            landed.append(ep["outcome"]["landed"])
            for k, labels in enumerate(relabel(ep, demos, env.robot.max_delta)):
                obs[k].append(ep["obs"])
                lab[k].append(labels)
        own = []
        for k, p in enumerate(out):
            fit_policy(p, np.concatenate(obs[k]), np.concatenate(lab[k]), replace(fit, epochs=cfg.epochs), seed)
            eps = [play(env, p.act, launch_seed(seed, "mixing-eval", rnd, k, j)) for j in range(cfg.eval_episodes)]
            own.append(float(np.mean([e["outcome"]["landed"] for e in eps])) if eps else float("nan"))
        history.append({"round": rnd, "stray_rad": float(np.mean(strays)), "landed": float(np.mean(landed)),
                        "pairs": [int(sum(len(o) for o in ob)) for ob in obs], "own_landed": own})
    return out, history


def mixing_key(strike_keys: Sequence[str], fit: WarmStart, cfg: Mixing, seed: int) -> str:
    """The cache key of the mixable policies: the warm-started strikes' keys, both configs and the seed."""
    from flair_lib.base import cache
    from flair_lib.tabletennis import environment

    return cache.artefact_key("strike_mix", MIXING_VERSION,
                              {"strikes": list(strike_keys), "warm_start": fit, "mixing": cfg, "seed": seed},
                              [environment.scene_sha256()])


def mixable_strikes(trained: dict, fit: WarmStart, cfg: Mixing, seed: int, progress: bool = True
                    ) -> tuple[dict[str, StrikePolicy], list[dict]]:
    """``train_for_mixing`` on ``train_strikes``' output, cached; ``(name -> policy, history)``."""
    from flair_lib.base import cache

    names = list(trained)
    entry = cache.Entry("strike_mix", mixing_key([trained[n]["key"] for n in names], fit, cfg, seed))

    def build(work):
        env = TableTennisEnv()
        try:
            pols, hist = train_for_mixing(env, *([trained[n][f] for n in names] for f in ("policy", "demo", "data")),
                                          fit, cfg, seed, progress)
        finally:
            env.close()
        return {n: p.state_dict() for n, p in zip(names, pols, strict=True)}, {"history": hist, "names": names}

    tensors, meta, _ = cache.load_or_build(entry, build)
    out = {}
    for n in names:
        out[n] = StrikePolicy(fit.hidden, torch_generator(seed, "strike-policy", n))
        out[n].load_state_dict(tensors[n])
    return out, meta["history"]
