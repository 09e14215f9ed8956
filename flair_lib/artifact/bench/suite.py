"""``make bench``: speed benchmarks, each reported as a ratio to a baseline measured in the same run.

Writes ``results/bench.json`` (values, ratios, targets, provenance) and prints a table. Not a test:
timings depend on the machine and its load; the ratios are what we compare against the targets.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from flair_lib.artifact.bench import throughput as tp
from flair_lib.base.files import write_json_atomic
from flair_lib.base.provenance import environment

ENGINE_DOMAINS = {"bipedal_walker": "bw", "lunar_lander": "ll", "inverted_pendulum": "ip"}
IMITATION_AIRL_STEPS_PER_S = 1700.0  # reference figure quoted by issue 4, measured outside this project


@dataclass(frozen=True)
class BenchSettings:
    ip_candidates: int = 2000  # mixture candidates rolled out together (one episode each)
    ip_horizon: int = 1000
    strategies: int = 5  # K, 64 x 64 MLPs
    naive_episodes: int = 5
    box2d_episodes: int = 32
    airl_iterations: int = 20  # timed AIRL iterations on IP (10 episodes x 1000 steps each)
    flair_candidates: int = 2000  # one mixture-optimisation step at the paper's IP cap ...
    flair_airl_iterations: int = 600  # ... against one new AIRL strategy at the paper's IP budget
    sweep_tasks: int = 4  # independent trainings (IP TRPO experts) on 2 local task workers against 1 ...
    sweep_iterations: int = 15  # ... of this many iterations each
    sweep_repeats: int = 2  # runs of each arm, alternating; the faster counts
    selection_candidates: int = 256  # snapshot selection's chunk: this many one-hot candidates ...
    selection_repeats: int = 20  # ... of this many rollouts each
    selection_steps: int = 10  # timed policy calls (the dense path takes about 1 s each)
    numerics_airl_iterations: int = 5  # IP AIRL iterations timed with pinned kernels, then native ones ...
    numerics_batches: int = 4  # ... and mixture steps of 30 candidates; each arm in its own process
    numerics_repeats: int = 4  # runs of each arm, alternating; the fastest counts, the slowest is kept (spread)
    engine_airl_iterations: int = 3  # AIRL iterations per domain timed with the fast engine, then the reference ...
    engine_repeats: int = 2  # ... this many times each, alternating, on one core; the fastest counts
    gpo_points: tuple[int, ...] = (300, 1200, 2000)  # GPO's cost per batch after this many points seen ...
    gpo_batch: int = 30  # ... for a batch of this many (ours in full) ...
    gpo_baseline_suggestions: int = 3  # ... from this many of the refit-every baseline's, scaled to the batch
    gpo_strategies: int = 5  # K
    gpo_searches: int = 40  # the paper profile's GPO searches (5 seeds x 8 tests), each to gpo_points[-1]
    seed: int = 0


def _sweep_task(seed: int, iterations: int) -> None:
    """One training of the sweep benchmark: an IP TRPO expert from scratch, into the task's cache."""
    from flair_lib.rl.experts import ExpertConfig, train_expert

    train_expert("inverted_pendulum", ExpertConfig(iterations=iterations), seed=seed, progress=False)


def sweep_seconds(workers: int, tasks: int, iterations: int, seed: int) -> float:
    """Wall seconds of ``tasks`` trainings through ``parallel.run_tasks`` on ``workers`` local
    processes (process start included), each run in an empty cache of its own."""
    import tempfile
    import time

    from flair_lib.artifact.pipeline import parallel
    from flair_lib.base.paths import environ
    from flair_lib.sim import rollout

    cores = rollout.DEFAULT_WORKERS
    rollout.DEFAULT_WORKERS = 1  # one core per training, as in a task worker
    with tempfile.TemporaryDirectory(prefix="flair-sweep-") as tmp, \
            environ(FLAIR_CACHE=tmp, **{parallel.VARIABLE: str(workers), parallel.RAY_VARIABLE: None}):
        try:
            t0 = time.perf_counter()
            parallel.run_tasks(_sweep_task, {f"expert {k}": {"seed": seed + k, "iterations": iterations}
                                             for k in range(tasks)}, "sweep")
            return time.perf_counter() - t0
        finally:
            rollout.DEFAULT_WORKERS = cores


def engine_airl_seconds(domain: str, engine: str, iterations: int, seed: int) -> float:
    """Wall seconds of one AIRL iteration on ``domain`` (10 episodes) with ``rollout.ENGINE = engine``, on
    one core (rollouts in this process, one torch thread): the CPU cost a training pays per iteration."""
    import torch

    from flair_lib.sim import rollout

    saved = rollout.ENGINE, rollout.DEFAULT_WORKERS, torch.get_num_threads()
    rollout.ENGINE, rollout.DEFAULT_WORKERS = engine, 1
    torch.set_num_threads(1)
    try:
        return tp.airl_iteration_seconds(domain, iterations, seed)
    finally:
        rollout.ENGINE, rollout.DEFAULT_WORKERS = saved[:2]
        torch.set_num_threads(saved[2])


def gpo_batch_cpu_s(kind: str, points: int, k: int, batch: int, suggestions: int, seed: int) -> float:
    """CPU seconds for a batch of ``batch`` GPO suggestions after ``points`` points of a smooth noisy objective on
    the simplex: ``kind`` "ours" (``mixture.GPO``, timed in full) or "refit_every" (``RefitEveryGPO``: its
    optimiser's rebuild from the points, then ``suggestions`` suggestions, each a refit, scaled to ``batch``; each
    costs about the same, since a batch adds at most ``batch`` to thousands of points). CPU time of this
    process, so other jobs on the machine move it little."""
    import time

    import bayes_opt  # noqa: F401  imported here, so that neither timed arm pays for the libraries' import
    import sklearn.gaussian_process  # noqa: F401

    from flair_lib.flair.mixture import GPO, RefitEveryGPO, to_simplex

    r = np.random.default_rng(seed)
    target = to_simplex(r.uniform(size=(1, k)))[0]
    x = r.uniform(size=(points, k))
    kl = 10 * ((to_simplex(x) - target) ** 2).sum(1) + r.normal(0, 0.05, points)
    if kind == "ours":
        opt = GPO(k, seed)
        opt.tell(x, kl)
        t0 = time.process_time()
        opt.ask(batch)
        return time.process_time() - t0
    opt = RefitEveryGPO(k, seed)
    opt.tell(x, kl)
    t0 = time.process_time()
    opt._optimiser()  # the rebuild each of its batches starts with, timed alone ...
    t1 = time.process_time()
    opt.ask(suggestions)  # ... then the rebuild again and the suggestions
    build, asked = t1 - t0, time.process_time() - t1
    return build + (asked - build) * batch / suggestions


def gpo_searches_cpu_h(per_batch: dict[int, float], cap: int, batch: int, searches: int) -> float:
    """CPU-hours of ``searches`` GPO searches to ``cap`` points from the per-batch costs measured at a few
    point counts (``{points: s}``): linear between them and from 0 at 0 points."""
    n = np.arange(0, cap, batch)
    pts = np.array([0, *per_batch]), np.array([0.0, *per_batch.values()])
    return float(np.interp(n, *pts).sum() * searches / 3600)


def run(s: BenchSettings = BenchSettings()) -> dict:
    v: dict[str, float] = {}
    mix = tp.random_mixture("inverted_pendulum", s.ip_candidates, s.strategies, s.seed)
    print(f"IP engine: {s.ip_candidates} mixture candidates x {s.ip_horizon} steps, K = {s.strategies} ...")
    v["ip_engine_mixture_steps_per_s"], traj = tp.engine("inverted_pendulum", mix, s.ip_candidates, s.seed,
                                                         s.ip_horizon)
    print("IP physics limit: mujoco.rollout open loop, same states and controls ...")
    v["ip_physics_limit_steps_per_s"] = tp.ip_physics_limit(traj, s.seed)
    del traj
    print("IP naive loop: one gymnasium env, one torch call per strategy per step ...")
    v["ip_naive_steps_per_s"] = tp.naive_loop("inverted_pendulum", mix.policies, mix.weights[0],
                                              s.naive_episodes, s.seed, s.ip_horizon)
    for domain, key in (("bipedal_walker", "box2d"), ("lunar_lander", "lunar_lander")):
        tp.warm_box2d_pool(domain, 2)
        print(f"{domain}: {s.box2d_episodes} mixture episodes on one core, then two ...")
        m = tp.random_mixture(domain, s.box2d_episodes, s.strategies, s.seed)
        v[f"{key}_one_core_steps_per_s"], _ = tp.engine(domain, m, s.box2d_episodes, s.seed, workers=1)
        v[f"{key}_two_core_steps_per_s"], _ = tp.engine(domain, m, s.box2d_episodes, s.seed, workers=2)
    print(f"IP AIRL: {s.airl_iterations} training iterations against the bare rollout of the same batches ...")
    v["ip_airl_steps_per_s"], v["ip_engine_rollout_steps_per_s"] = tp.airl_training(s.airl_iterations, s.seed)
    print(f"IP FLAIR: one mixture step ({s.flair_candidates} candidates) against one new AIRL strategy "
          f"({s.flair_airl_iterations} iterations), both in full ...")
    fast = tp.mixture_step_vs_new_strategy(s.seed, s.flair_candidates, airl_iterations=s.flair_airl_iterations)
    v.update({f"ip_flair_{k}": val for k, val in fast.items()})
    print(f"Selection's policy calls: {s.selection_candidates} one-hot candidates x {s.selection_repeats} copies, "
          "one network per copy against every network on every copy ...")
    v["selection_one_hot_calls_per_s"], v["selection_dense_calls_per_s"] = tp.one_hot_act(
        s.selection_candidates, s.selection_repeats, s.selection_steps, s.seed)
    print(f"Sweep: {s.sweep_tasks} IP expert trainings ({s.sweep_iterations} iterations) on 1 task worker, then 2, "
          f"{s.sweep_repeats} times ...")
    # each arm twice, alternating, and its faster run: single runs varied by a quarter (book/reproducing.md)
    runs = {w: [] for w in (1, 2)}
    for _ in range(s.sweep_repeats):
        for w in runs:
            runs[w].append(sweep_seconds(w, s.sweep_tasks, s.sweep_iterations, s.seed))
    v["sweep_one_worker_s"], v["sweep_two_workers_s"] = min(runs[1]), min(runs[2])
    print(f"Numerics: one IP AIRL iteration and one mixture step with pinned kernels, then native ones, "
          f"{s.numerics_repeats} times, each in a process of its own ...")
    arms: dict[str, list[dict]] = {"pinned": [], "native": []}
    for _ in range(s.numerics_repeats):
        for mode in arms:
            arms[mode].append(tp.numerics_seconds(mode, s.numerics_airl_iterations, s.numerics_batches, s.seed))
    for mode, rows in arms.items():
        for part in ("airl_iteration_s", "mixture_step_s"):
            v[f"numerics_{mode}_{part}"] = min(r[part] for r in rows)
            # this machine's speed drifts by up to 2x within minutes (measured 2026-12-21): keep the spread
            v[f"numerics_{mode}_{part}_slowest"] = max(r[part] for r in rows)
    print(f"Engines: one AIRL iteration per domain on one core with the fast engine (box2d_fast, GaussianActor), "
          f"then the reference (gymnasium's step, the policy's act), {s.engine_repeats} times ...")
    for domain, key in ENGINE_DOMAINS.items():
        arms: dict[str, list[float]] = {"fast": [], "reference": []}
        for _ in range(s.engine_repeats):
            for mode in arms:
                arms[mode].append(engine_airl_seconds(domain, mode, s.engine_airl_iterations, s.seed))
        for mode, times in arms.items():
            v[f"{key}_airl_iteration_{mode}_s"] = min(times)
    print(f"GPO: CPU seconds for a batch of {s.gpo_batch} suggestions after {', '.join(map(str, s.gpo_points))} "
          f"points, ours (fitted once a batch) against the refit-every baseline ({s.gpo_baseline_suggestions} of "
          "its suggestions, scaled) ...")
    for n in s.gpo_points:
        for kind in ("ours", "refit_every"):
            v[f"gpo_{n}_{kind}_batch_cpu_s"] = gpo_batch_cpu_s(kind, n, s.gpo_strategies, s.gpo_batch,
                                                               s.gpo_baseline_suggestions, s.seed)
    for kind in ("ours", "refit_every"):
        v[f"gpo_{s.gpo_searches}_searches_{kind}_cpu_h"] = gpo_searches_cpu_h(
            {n: v[f"gpo_{n}_{kind}_batch_cpu_s"] for n in s.gpo_points}, s.gpo_points[-1], s.gpo_batch,
            s.gpo_searches)
    ratios = {
        "ip_physics_limit_over_engine": v["ip_physics_limit_steps_per_s"] / v["ip_engine_mixture_steps_per_s"],
        "ip_engine_over_naive": v["ip_engine_mixture_steps_per_s"] / v["ip_naive_steps_per_s"],
        "box2d_two_over_one_core": v["box2d_two_core_steps_per_s"] / v["box2d_one_core_steps_per_s"],
        "lunar_lander_two_over_one_core": v["lunar_lander_two_core_steps_per_s"]
        / v["lunar_lander_one_core_steps_per_s"],
        "ip_rollout_over_airl_training": v["ip_engine_rollout_steps_per_s"] / v["ip_airl_steps_per_s"],
        # `imitation`'s AIRL (SB3 PPO generator) trained at 1,250-1,700 steps/s on this machine, as the
        # issue reports; it is not installed here, so the upper figure is the (generous) reference.
        "ip_airl_over_imitation_reference": v["ip_airl_steps_per_s"] / IMITATION_AIRL_STEPS_PER_S,
        # the "fast" in FLAIR: a new strategy's cost over a mixture step's (worst case: the cap)
        "ip_new_strategy_over_mixture_step_wall": fast["new_strategy_s"] / fast["mixture_step_s"],
        "ip_new_strategy_over_mixture_step_episodes": fast["new_strategy_episodes"] / fast["mixture_step_episodes"],
        "sweep_two_over_one_worker": v["sweep_one_worker_s"] / v["sweep_two_workers_s"],
        "selection_one_hot_over_dense_calls": v["selection_one_hot_calls_per_s"] / v["selection_dense_calls_per_s"],
        # how much faster the libraries' own kernels are than the pinned AVX2 ones (1.0: pinning is free)
        "numerics_native_over_pinned": (v["numerics_pinned_airl_iteration_s"] + v["numerics_pinned_mixture_step_s"])
        / (v["numerics_native_airl_iteration_s"] + v["numerics_native_mixture_step_s"]),
        "numerics_native_over_pinned_airl": v["numerics_pinned_airl_iteration_s"]
        / v["numerics_native_airl_iteration_s"],
        "numerics_native_over_pinned_mixture_step": v["numerics_pinned_mixture_step_s"]
        / v["numerics_native_mixture_step_s"],
        **{f"{key}_airl_fast_over_reference": v[f"{key}_airl_iteration_reference_s"] / v[f"{key}_airl_iteration_fast_s"]
           for key in ENGINE_DOMAINS.values()},
        **{f"gpo_{n}_refit_every_over_ours": v[f"gpo_{n}_refit_every_batch_cpu_s"] / v[f"gpo_{n}_ours_batch_cpu_s"]
           for n in s.gpo_points},
    }
    targets = {
        "ip_physics_limit_over_engine": ("<=", 1.5),
        "ip_engine_over_naive": (">=", 15.0),
        "box2d_two_over_one_core": (">=", 1.7),
        "ip_rollout_over_airl_training": ("<=", 2.0),
        "ip_airl_over_imitation_reference": (">=", 5.0),
        "sweep_two_over_one_worker": (">=", 1.7),
        "selection_one_hot_over_dense_calls": (">=", 20.0),
        "numerics_native_over_pinned": ("<=", 1.1),  # pinning costs at most about 10%
        "bw_airl_fast_over_reference": (">=", 1.5),  # issue 47
        "ll_airl_fast_over_reference": (">=", 1.3),
        f"gpo_{s.gpo_points[-1]}_refit_every_over_ours": (">=", 3.0),  # issue 43: 40 searches under about 40 CPU-h
    }
    met = {k: (ratios[k] <= t if op == "<=" else ratios[k] >= t) for k, (op, t) in targets.items()}
    return {"values": v, "ratios": ratios, "targets": {k: list(t) for k, t in targets.items()}, "met": met}


def main(out: Path = Path("results/bench.json"), settings: BenchSettings = BenchSettings()) -> int:
    res = run(settings)
    doc = {"format": "flair-bench", "created": datetime.now(UTC).isoformat(timespec="seconds"),
           "settings": settings.__dict__, "environment": environment(), **res}
    write_json_atomic(out, doc)
    print(f"\n{'measurement':40s} {'value':>12s}")
    for k, val in res["values"].items():
        unit = next((u for end, u in (("steps_per_s", "steps/s"), ("calls_per_s", "calls/s"), ("_s", "s"),
                                      ("_s_slowest", "s"), ("_cpu_h", "CPU-h")) if k.endswith(end)), "episodes")
        print(f"{k:40s} {val:12,.1f} {unit}")
    print(f"\n{'ratio':40s} {'value':>8s}  target")
    for k, val in res["ratios"].items():
        t = res["targets"].get(k)
        mark = "" if t is None else f"{t[0]} {t[1]}  {'met' if res['met'][k] else 'NOT met'}"
        print(f"{k:40s} {val:8.2f}  {mark}")
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    raise SystemExit(main())
