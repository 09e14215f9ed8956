"""Speed measurements of the rollout engine and its baselines (used by ``make bench`` and the
``rollout_throughput`` notebook). Every function returns environment (control) steps per second.

Baselines are measured in the same process as the engine, so that ratios compare like with like.
"""

from __future__ import annotations

import time

import gymnasium as gym
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from flair_lib.base.seeding import rng, torch_generator
from flair_lib.data.domains import get_domain
from flair_lib.rl.policies import GaussianMLPPolicy, MixturePolicy
from flair_lib.sim import box2d_batch
from flair_lib.sim.envs import make
from flair_lib.sim.mujoco_batch import InvertedPendulumBatch
from flair_lib.sim.rollout import Trajectories, episode_seeds, rollout


def strategies(domain: str, k: int, hidden=(64, 64), seed: int = 0) -> list[GaussianMLPPolicy]:
    """K randomly initialised strategy policies (speed does not depend on the weights)."""
    s = get_domain(domain)
    return [GaussianMLPPolicy(s.obs_dim, s.act_dim, hidden, generator=torch_generator(seed, "bench", domain, i))
            for i in range(k)]


def random_mixture(domain: str, n: int, k: int = 5, seed: int = 0) -> MixturePolicy:
    """n candidate mixtures of k strategies, weights drawn as FLAIR's random search draws them."""
    w = rng(seed, "bench-weights", domain).uniform(size=(n, k))
    return MixturePolicy(strategies(domain, k, seed=seed), w / w.sum(axis=1, keepdims=True))


def one_hot_act(candidates: int, repeats: int, steps: int, seed: int = 0,
                hidden=(32, 32)) -> tuple[float, float]:
    """Policy calls per second of snapshot selection's layout (``candidates`` IP networks, each
    acting for its own ``repeats`` copies): the one-hot path, and the dense path (every network on
    every copy) that it replaced."""
    pols = strategies("inverted_pendulum", candidates, hidden, seed)
    mix = MixturePolicy.for_candidates(pols, np.eye(candidates), repeats=repeats)
    dense = MixturePolicy.for_candidates(pols, np.eye(candidates), repeats=repeats)
    dense._groups = None
    obs = rng(seed, "bench-obs").normal(size=(candidates * repeats, 4)).astype(np.float32)
    rates = []
    for m in (mix, dense):
        g = torch_generator(seed, "bench-act")
        t = time.perf_counter()
        for _ in range(steps):
            m.act(obs, g)
        rates.append(steps / (time.perf_counter() - t))
    return rates[0], rates[1]


def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def engine(domain: str, policy, n: int, seed: int, horizon: int | None = None, workers: int = 2):
    """The engine's rollout: (steps per second, trajectories)."""
    h = horizon or get_domain(domain).horizon
    traj, dt = timed(rollout, domain, policy, n, seed, horizon=h, workers=workers)
    return n * h / dt, traj


def ip_physics_limit(traj: Trajectories, seed: int, threads: int = 2) -> float:
    """Open-loop ``mujoco.rollout`` of the same initial states and the same controls as ``traj``
    (the same physics work, with no policy and no Python per step): control steps per second."""
    n, h = traj.actions.shape[:2]
    env = InvertedPendulumBatch(n, threads=1)
    env.reset(episode_seeds(seed, n)[0])
    m, spec = env.model, mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty((n, mujoco.mj_stateSize(m, spec)))
    data = mujoco.MjData(m)
    for i in range(n):  # load row i of the batch into an MjData and read its full physics state
        data.qpos[:], data.qvel[:] = env.qpos[i], env.qvel[i]
        mujoco.mj_getState(m, data, state0[i], spec)
    ctrl = np.repeat(traj.actions.astype(np.float64), env.frame_skip, axis=1)  # (n, h * frame_skip, 1)
    with mj_rollout.Rollout(nthread=threads) as ro:
        datas = [mujoco.MjData(m) for _ in range(threads)]
        _, dt = timed(ro.rollout, [m] * n, datas, state0, ctrl)
    return n * h / dt


def _per_call_mixture_action(policies, weights, obs: np.ndarray, g) -> np.ndarray:
    """The mixture action for one observation with one torch call per strategy (the baselines' way)."""
    o = obs.astype(np.float32)[None]
    return sum(w * p.act(o, g)[0] for w, p in zip(weights, policies, strict=True))


def naive_loop(domain: str, policies: list[GaussianMLPPolicy], weights: np.ndarray, episodes: int,
               seed: int, horizon: int | None = None) -> float:
    """One gymnasium environment, one torch call per strategy per step (how a straightforward
    implementation rolls out a mixture)."""
    env = make(domain)
    h = horizon or get_domain(domain).horizon
    g = torch_generator(seed, "naive")
    t0 = time.perf_counter()
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        for _ in range(h):
            obs, *_ = env.step(_per_call_mixture_action(policies, weights, obs, g))
    return episodes * h / (time.perf_counter() - t0)


def sync_vector_env(domain: str, policies: list[GaussianMLPPolicy], weights: np.ndarray, n: int, seed: int,
                    horizon: int | None = None) -> float:
    """gymnasium's SyncVectorEnv of n copies, one torch call per strategy per environment per step."""
    h = horizon or get_domain(domain).horizon
    venv = gym.vector.SyncVectorEnv([lambda: make(domain) for _ in range(n)])
    g = torch_generator(seed, "sync")
    obs, _ = venv.reset(seed=seed)
    t0 = time.perf_counter()
    for _ in range(h):
        obs, *_ = venv.step(np.stack([_per_call_mixture_action(policies, weights, o, g) for o in obs]))
    dt = time.perf_counter() - t0
    venv.close()
    return n * h / dt


def warm_box2d_pool(domain: str, workers: int = 2) -> None:
    """Start the worker processes and import the domain there: paid once per session, not per rollout."""
    if workers > 1:
        box2d_batch._pool(workers)
        rollout(domain, strategies(domain, 1)[0], 2 * box2d_batch.N_GROUPS, 0, horizon=5, workers=workers)


def _demo(domain: str, seed: int) -> Trajectories:
    """Three rollouts of the first of ``strategies(domain, k, (32, 32), seed)``: the demonstration each
    timing below learns or scores against (speed does not depend on what it shows)."""
    return rollout(domain, strategies(domain, 1, hidden=(32, 32), seed=seed)[0], 3, seed)


def _timed_airl(domain: str, demo: Trajectories, iterations: int, seed: int, episodes: int, warm_up: bool):
    """AIRL on ``demo`` and the wall seconds of ``iterations`` of its iterations (after one untimed
    iteration when ``warm_up``)."""
    from flair_lib.irl.airl import AIRL, AIRLConfig

    first = int(warm_up)
    cfg = AIRLConfig(iterations=first + iterations, episodes_per_iteration=episodes)
    model = AIRL(domain, demo.states, demo.actions, cfg, seed)
    if warm_up:
        model.iteration(0)
    t0 = time.perf_counter()
    for i in range(first, first + iterations):
        model.iteration(i)
    return model, time.perf_counter() - t0


def _objective(domain: str, k: int, rollouts: int, seed: int, demo: Trajectories):
    from flair_lib.flair.mixture import MixtureObjective

    pols = strategies(domain, k, hidden=(32, 32), seed=seed)
    return MixtureObjective(domain, pols, demo.state_samples(), rollouts=rollouts, seed=seed)


def airl_training(iterations: int, seed: int, episodes: int = 10) -> tuple[float, float]:
    """Inverted Pendulum AIRL training throughput (rollouts, discriminator and TRPO updates, in
    environment steps per second) and the bare engine rollout of the same batches."""
    ip = "inverted_pendulum"
    model, dt = _timed_airl(ip, _demo(ip, seed), iterations, seed, episodes, warm_up=True)
    h = get_domain(ip).horizon
    train = iterations * episodes * h / dt
    t0 = time.perf_counter()
    for i in range(1, iterations + 1):
        rollout(ip, model.policy, episodes, seed + i)
    bare = iterations * episodes * h / (time.perf_counter() - t0)
    return train, bare


def airl_iteration_seconds(domain: str, iterations: int, seed: int, episodes: int = 10) -> float:
    """Wall seconds of one AIRL iteration on ``domain`` (``episodes`` rollouts, discriminator and TRPO
    updates), averaged over ``iterations`` after a warm-up: the unit ``flair_lib.artifact.pipeline.costs``
    counts trainings in."""
    _, dt = _timed_airl(domain, _demo(domain, seed), iterations, seed, episodes, warm_up=True)
    return dt / iterations


def candidate_seconds(domain: str, batch: int, rollouts: int, batches: int, seed: int, k: int = 3) -> float:
    """Wall seconds per mixture candidate of FLAIR's random search on ``domain`` (``batch`` candidates
    rolled out ``rollouts`` times each per batch, k-NN KL included), over ``batches`` batches: the other
    unit of ``flair_lib.artifact.pipeline.costs``."""
    from flair_lib.flair.mixture import RandomSearch, SearchConfig, search

    obj = _objective(domain, k, rollouts, seed, _demo(domain, seed))
    obj(np.full((1, k), 1 / k))  # warm-up
    res = search(obj, RandomSearch(k, seed), SearchConfig(batch=batch, cap=batch * batches, epsilon=float("-inf")))
    return res.wall_s / (batch * batches)


def mixture_step_vs_new_strategy(seed: int, candidates: int = 2000, batch: int = 30, k: int = 3,
                                 airl_iterations: int = 600, episodes: int = 10) -> dict[str, float]:
    """FLAIR's 'fast' on Inverted Pendulum: one mixture-optimisation step at the paper's settings
    (random search over ``k`` strategies, batches of ``batch`` candidates, one rollout each, run to
    the cap of ``candidates`` with no early stop: the worst case) against training one new AIRL
    strategy for ``airl_iterations`` (``episodes`` each). Wall seconds and episodes of both; both
    are measured in full, not extrapolated."""
    from flair_lib.flair.mixture import RandomSearch, SearchConfig, search

    ip = "inverted_pendulum"
    demo = _demo(ip, seed)
    obj = _objective(ip, k, 1, seed, demo)
    res = search(obj, RandomSearch(k, seed), SearchConfig(batch=batch, cap=candidates, epsilon=float("-inf")))
    _, airl_s = _timed_airl(ip, demo, airl_iterations, seed, episodes, warm_up=False)
    return {"mixture_step_s": res.wall_s, "mixture_step_episodes": float(res.episodes),
            "new_strategy_s": airl_s, "new_strategy_episodes": float(airl_iterations * episodes)}


def numerics_timing(iterations: int = 5, batches: int = 4, seed: int = 0) -> dict[str, float]:
    """Wall seconds of one IP AIRL iteration and of one IP mixture step (a batch of 30 candidates, one
    rollout each, k-NN KL included) with this process's numerics: ``numerics_seconds`` runs it under the
    pinned kernels and under native ones, each in a process of its own (kernels are chosen at load)."""
    return {"airl_iteration_s": airl_iteration_seconds("inverted_pendulum", iterations, seed),
            "mixture_step_s": 30 * candidate_seconds("inverted_pendulum", 30, 1, batches, seed)}


def numerics_seconds(mode: str, iterations: int = 5, batches: int = 4, seed: int = 0) -> dict[str, float]:
    """``numerics_timing`` in a fresh process whose numerics are ``mode`` (``pinned`` or ``native``)."""
    import json
    import os
    import subprocess
    import sys

    from flair_lib.base import numerics

    env = {k: v for k, v in os.environ.items() if k not in numerics.PIN}
    env[numerics.VARIABLE] = mode
    code = ("import json; from flair_lib.artifact.bench.throughput import numerics_timing; "
            f"print(json.dumps(numerics_timing({iterations}, {batches}, {seed})))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])
