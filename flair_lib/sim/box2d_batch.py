"""Lunar Lander and Bipedal Walker rollouts on both cores.

A Box2D step is cheap Python, too cheap to ship across processes one step at a time (gymnasium's
AsyncVectorEnv is slower than one process here). So each worker process rolls out whole episodes of a
*group* of environments with its own copy of the policy, one batched policy call per step per group.
Groups depend only on the number of episodes, never on the number of workers, so one core and two
cores give identical trajectories.

The environments are ``box2d_fast``'s subclasses of gymnasium's (engine ``"fast"``), which step bit
for bit as gymnasium's own (``"reference"``, kept for the tests and as ``make bench``'s baseline) with
less Python per step.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor

import numpy as np

N_GROUPS = 4  # groups per rollout (at most); 2 per core keeps both cores busy to the end

ENGINES = ("fast", "reference")  # see sim.rollout.ENGINE
_POOL: ProcessPoolExecutor | None = None
_POOL_WORKERS = 0


def make_env(domain: str, engine: str = "fast"):
    """A fresh unwrapped environment of ``domain``: ``box2d_fast``'s (``"fast"``) or gymnasium's own
    (``"reference"``)."""
    from flair_lib.sim import box2d_fast
    from flair_lib.sim.envs import GYM, make_base

    if engine not in ENGINES:
        raise ValueError(f"engine: expected one of {ENGINES}, got {engine!r}")
    if engine == "reference":
        return make_base(domain).unwrapped
    fast = {"bipedal_walker": box2d_fast.FastBipedalWalker, "lunar_lander": box2d_fast.FastLunarLander}
    return fast[domain](**GYM[domain].kwargs)


def rollout_group(domain: str, policy, seeds: np.ndarray, horizon: int, noise_seed: int,
                  deterministic: bool, engine: str = "fast") -> dict[str, np.ndarray]:
    """Roll out ``len(seeds)`` episodes of ``horizon`` steps; arrays are (G, H + 1, obs_dim) states,
    (G, H, act_dim) actions, (G, H) rewards and env_terminated flags."""
    import torch

    # Fresh environments for every episode: a reused Box2D world carries state across reset(seed)
    # (Bipedal Walker's trajectories then depend on what ran before). No wrappers: the horizon is ours.
    envs = [make_env(domain, engine) for _ in seeds]
    g = torch.Generator()
    g.manual_seed(int(noise_seed))
    first = [e.reset(seed=int(s))[0] for e, s in zip(envs, seeds, strict=True)]
    obs_dim = first[0].shape[0]
    act_dim = envs[0].action_space.shape[0]
    states = np.zeros((len(envs), horizon + 1, obs_dim), np.float32)
    actions = np.zeros((len(envs), horizon, act_dim), np.float32)
    rewards = np.zeros((len(envs), horizon), np.float32)
    term = np.zeros((len(envs), horizon), bool)
    states[:, 0] = np.stack(first)
    for t in range(horizon):
        a = policy.act(states[:, t], g, deterministic=deterministic)
        actions[:, t] = a
        for i, e in enumerate(envs):
            o, r, te, _, _ = e.step(a[i])
            states[i, t + 1], rewards[i, t], term[i, t] = o, r, te
    for e in envs:
        e.close()
    return {"states": states, "actions": actions, "rewards": rewards, "env_terminated": term}


def _init_worker() -> None:
    import signal

    import torch

    torch.set_num_threads(1)  # one core per worker; torch's own threads would oversubscribe
    # Ctrl-C (or Jupyter interrupting its kernel) is the parent's to handle; the parent shuts us down
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool(workers: int) -> ProcessPoolExecutor:
    global _POOL, _POOL_WORKERS
    if _POOL is None or _POOL_WORKERS != workers:
        if _POOL is not None:
            _POOL.shutdown()
        # spawn, not fork: the parent may hold torch and MuJoCo threads
        _POOL = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker)
        _POOL_WORKERS = workers
    return _POOL


@atexit.register
def _shutdown() -> None:
    if _POOL is not None:
        _POOL.shutdown(cancel_futures=True)


def rollout(domain: str, policy, seeds: np.ndarray, noise_seeds: np.ndarray, horizon: int,
            deterministic: bool, workers: int, engine: str = "fast") -> dict[str, np.ndarray]:
    """All episodes, split into at most ``N_GROUPS`` groups; ``workers == 1`` runs in this process."""
    n = len(seeds)
    bounds = np.linspace(0, n, min(N_GROUPS, n) + 1).astype(int)
    jobs = [(policy.select(lo, hi), seeds[lo:hi], noise_seeds[j])
            for j, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:], strict=True))]
    if workers <= 1:
        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # one core means one core, as in a worker
        try:
            parts = [rollout_group(domain, p, s, horizon, ns, deterministic, engine) for p, s, ns in jobs]
        finally:
            torch.set_num_threads(threads)
    else:
        pool = _pool(workers)
        futs = [pool.submit(rollout_group, domain, p, s, horizon, ns, deterministic, engine)
                for p, s, ns in jobs]
        parts = [f.result() for f in futs]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
