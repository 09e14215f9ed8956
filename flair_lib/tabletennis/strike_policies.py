"""Strike policies for the simulated table-tennis robot: the paper's three warm-start phases
(supplementary §1.3.1), read top to bottom.

A strike policy is an MLP 17 -> 64 -> 64 -> 7 (ReLU) from the observation (joint positions and
velocities, the EKF's ball position) to the action (the change of the desired joint positions).
Every phase fits it by regression on (observation, action) pairs whose action is the corrective
label of Equation 1, ``a* = q_demo[t + 1] - q_t``: the step that brings the arm back onto the
kinesthetic demonstration from wherever it is at time t.

1. **Behaviour cloning**: the pairs of the demonstration's own replay.
2. **Data-augmented behaviour cloning**: plus the pairs of ``augment_episodes`` replays of the
   demonstration on the robot, on new feeder launches.
3. **DAgger**: the policy itself plays new launches; every state it visits is labelled with a*
   and added; refit; until the labels' mean error on the new rollouts is below ``tolerance`` or
   ``dagger_iterations`` have run.

The labels are indexed by time, not by the ball, so a policy learns the demonstration's swing and
the feedback that holds the arm on it; it does not learn to move its contact point to the ball.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from flair_lib.base.cache import declare_kind
from flair_lib.base.progress import tqdm
from flair_lib.base.seeding import int_seed, rng, torch_generator
from flair_lib.rl.policies import mlp
from flair_lib.tabletennis.environment import TableTennisEnv
from flair_lib.tabletennis.strikes import Demonstration, play

# Bump when the same config and seed would train other strike policies (strikes, vision, IK,
# Equation 1, the warm-start phases); tests/test_fingerprints.py fails until it is bumped.
# 2: the artefact keeps the warm start's pairs (the mixing phase refits on them)
STRIKE_VERSION = declare_kind("strike", 2)


@dataclass(frozen=True)
class WarmStart:
    """The three phases' settings (the profile's ``TableTennis`` chooses the budgets)."""

    hidden: tuple[int, ...] = (64, 64)
    epochs: int = 500  # full-batch Adam steps per fit (the data are a few thousand pairs)
    lr: float = 3e-3
    augment_episodes: int = 10  # phase 2: replays of the demonstration (the paper's 10)
    dagger_iterations: int = 8  # phase 3: at most
    dagger_episodes: int = 4  # rollouts per DAgger iteration
    # DAgger's executed action is beta**i * label + (1 - beta**i) * policy at iteration i (Ross et al.
    # 2011): early iterations stay near the swing instead of collecting states 2 rad away from it
    dagger_beta: float = 0.5
    augment_noise: float = 0.03  # rad per step, on phase 2's replays
    eval_episodes: int = 4  # policy-only rollouts after each fit (the learning curve)
    tolerance: float = 0.005  # rad: DAgger has converged when mean |a* - pi(s)| falls below


class StrikePolicy(nn.Module):
    """Deterministic MLP policy: ``(N, 17) -> (N, 7)``, inputs standardised by fixed statistics."""

    def __init__(self, hidden: Sequence[int], generator: torch.Generator):
        super().__init__()
        self.net = mlp((17, *hidden, 7), "relu", generator)
        self.register_buffer("obs_mean", torch.zeros(17, dtype=torch.float64))
        self.register_buffer("obs_std", torch.ones(17, dtype=torch.float64))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(((obs - self.obs_mean) / self.obs_std).float())

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """``(17,) -> (7,)`` or ``(N, 17) -> (N, 7)``."""
        return self(torch.as_tensor(obs, dtype=torch.float64)).double().numpy()


def mixture(policies: Sequence[StrikePolicy], weights: Sequence[float]) -> Callable[[np.ndarray], np.ndarray]:
    """A policy mixture: the weighted sum of the strategies' actions (as everywhere in FLAIR)."""
    w = np.asarray(weights, dtype=float)
    if w.shape != (len(policies),) or (w < 0).any() or not np.isclose(w.sum(), 1.0):
        raise ValueError(f"weights: expected {len(policies)} non-negative numbers summing to 1, got {weights!r}")

    def act(obs: np.ndarray) -> np.ndarray:
        return sum(wk * p.act(obs) for wk, p in zip(w, policies, strict=True))

    return act


def fit_policy(policy: StrikePolicy, obs: np.ndarray, labels: np.ndarray, cfg: WarmStart, seed: int) -> float:
    """Full-batch regression of ``policy`` on the pairs; returns the final mean absolute error."""
    x = torch.as_tensor(obs, dtype=torch.float64)
    y = torch.as_tensor(labels, dtype=torch.float32)
    policy.obs_mean.copy_(x.mean(0))
    # a floor on the scale: a joint the demonstration barely moves would otherwise turn the small
    # deviations DAgger visits into huge inputs (rad, rad/s and m alike: 0.1 is a small move of each)
    policy.obs_std.copy_(x.std(0).clamp_min(0.1))
    opt = torch.optim.Adam(policy.net.parameters(), lr=cfg.lr)
    for _ in range(cfg.epochs):
        opt.zero_grad()
        loss = nn.functional.mse_loss(policy(x), y)
        loss.backward()
        opt.step()
    with torch.no_grad():
        return float((policy(x) - y).abs().mean())


def warm_start(env: TableTennisEnv, demo: Demonstration, demo_launch: int, launches: Callable[[int], int],
               cfg: WarmStart, seed: int, progress: bool = True
               ) -> tuple[StrikePolicy, list[dict], tuple[np.ndarray, np.ndarray]]:
    """Train one strike's policy through the three phases. ``launches(k)`` gives the k-th fresh feeder
    launch (each used once). Returns the policy, the pairs it was fitted on (observations (N, 17),
    labels (N, 7)) and one history row per fit: phase, iteration,
    pairs, training error, on that fit's own policy-only evaluation rollouts the label error and
    the share of strikes that landed on the far side, and ``episodes``, the robot episodes used so
    far (phase 2 replays, DAgger rollouts and evaluation rollouts; not the demonstration's own
    replay); ``kept`` marks the fit that is returned."""
    policy = StrikePolicy(cfg.hidden, torch_generator(seed, "strike-policy", demo.strike))
    r = rng(seed, "strike-noise-injection", demo.strike)
    own = play(env, None, demo_launch, demo, beta=1.0)
    obs, lab = [own["obs"]], [own["labels"]]
    history, k = [], 0
    best = {"score": None, "state": None, "fit": None}
    bar = tqdm(total=2 + cfg.dagger_iterations, desc=f"warm start {demo.strike}", disable=not progress)

    def fit_and_score(phase: str, it: int) -> None:
        nonlocal k
        err = fit_policy(policy, np.concatenate(obs), np.concatenate(lab), cfg, seed)
        eps = [play(env, policy.act, launches(k + i), demo) for i in range(cfg.eval_episodes)]
        k += cfg.eval_episodes
        label_err = float(np.mean([np.abs(e["actions"] - e["labels"]).mean() for e in eps]))
        landed = float(np.mean([e["outcome"]["landed"] for e in eps]))
        history.append({"phase": phase, "iteration": it, "pairs": int(sum(len(o) for o in obs)),
                        "train_error": err, "label_error": label_err, "landed": landed, "episodes": k})
        if best["score"] is None or (landed, -label_err) > best["score"]:
            best.update(score=(landed, -label_err), state=copy.deepcopy(policy.state_dict()), fit=len(history) - 1)
        bar.update(1)
        bar.set_postfix(phase=phase, landed=f"{landed:.2f}", err=f"{label_err:.4f}")

    def collect(n: int, **kw) -> None:
        nonlocal k
        for _ in range(n):
            ep = play(env, policy.act, launches(k), demo, r=r, **kw)
            k += 1
            obs.append(ep["obs"]), lab.append(ep["labels"])

    fit_and_score("bc", 0)
    # phase 2: replays of the demonstration on new launches, with small action noise so that the
    # pairs show how to get back onto the swing (a noiseless replay only repeats the same states)
    collect(cfg.augment_episodes, beta=1.0, noise=cfg.augment_noise)
    fit_and_score("augmented bc", 0)
    for it in range(1, cfg.dagger_iterations + 1):  # phase 3: the policy's own states, relabelled
        if history[-1]["label_error"] < cfg.tolerance:
            break
        collect(cfg.dagger_episodes, beta=cfg.dagger_beta**it)
        fit_and_score("dagger", it)
    bar.close()
    # late DAgger data lie far from the swing and can cost the fit its accuracy on it: keep the fit that
    # did best on its own evaluation rollouts (fresh launches score it afterwards)
    policy.load_state_dict(best["state"])
    for h in history:
        h["kept"] = h is history[best["fit"]]
    return policy, history, (np.concatenate(obs), np.concatenate(lab))


def launch_seed(seed: int, *keys: object) -> int:
    """A feeder launch (the env's reset seed) drawn from the project seed's named stream."""
    return int_seed(seed, "tt-launch", *keys)


def strike_key(strike, cfg: WarmStart, seed: int, demos_per_strike: int = 5, max_launches: int = 5,
               replays: int = 1) -> str:
    """The cache key of one strike's policy (``train_strikes``), computed without training it."""
    from flair_lib.base import cache
    from flair_lib.tabletennis import environment

    return cache.artefact_key("strike", STRIKE_VERSION,
                              {"strike": strike, "warm_start": cfg, "seed": seed, "demos": demos_per_strike,
                               "launches": max_launches, "replays": replays}, [environment.scene_sha256()])


def train_strikes(cfg: WarmStart, seed: int, demos_per_strike: int = 5, max_launches: int = 5,
                  progress: bool = True, replays: int = 1) -> dict:
    """Every prototypical strike: the best of ``demos_per_strike`` noisy kinesthetic demonstrations,
    each on its own ball and replayed on it and ``replays`` - 1 new ones (``strikes.best_of_noisy``;
    if none lands, another ``demos_per_strike`` balls, up to ``max_launches`` rounds), then the three
    warm-start phases; cached by configuration, seed and code (each finished strike is kept, so an
    interrupted run keeps those and restarts the strike it was on).
    Returns ``{strike: {"policy", "demo", "history", "demo_outcomes", "demo_launch"}}``."""
    from flair_lib.base import cache
    from flair_lib.tabletennis import strikes

    env, ik = TableTennisEnv(), strikes.IK()
    out = {}
    for name, strike in strikes.STRIKES.items():
        key = strike_key(strike, cfg, seed, demos_per_strike, max_launches, replays)

        def build(work, name=name, strike=strike):
            tries = []  # if none of a round's demonstrations lands, the demonstrator tries more balls
            for j in range(max_launches):
                balls = [launch_seed(seed, name, "demo", j, i) for i in range(demos_per_strike)]
                demo, demo_launch, outcomes = strikes.best_of_noisy(env, strike, balls, ik=ik, replays=replays)
                tries.append(outcomes)
                if any(o["replays_landed"] > 0 for o in outcomes):
                    break
            policy, hist, (obs, lab) = warm_start(env, demo, demo_launch,
                                                  lambda k: launch_seed(seed, name, "train", k), cfg, seed, progress)
            return ({"policy": policy.state_dict(), "demo": {"q": torch.as_tensor(demo.q)},
                     "data": {"obs": torch.as_tensor(obs), "labels": torch.as_tensor(lab)}},
                    {"history": hist, "demo_outcomes": tries, "demo_launch": demo_launch,
                     "ik_error": demo.ik_error, "t_hit": demo.t_hit})

        tensors, meta, _ = cache.load_or_build(cache.Entry("strike", key), build)
        policy = StrikePolicy(cfg.hidden, torch_generator(seed, "strike-policy", name))
        policy.load_state_dict(tensors["policy"])
        demo = Demonstration(name, tensors["demo"]["q"].numpy().astype(float), meta["ik_error"], meta["t_hit"])
        data = (tensors["data"]["obs"].numpy(), tensors["data"]["labels"].numpy())
        out[name] = {"policy": policy, "demo": demo, "data": data, "key": key, **meta}
    return out
