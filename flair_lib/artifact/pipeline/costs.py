"""Each notebook's training cost at a profile, estimated for the Reproducing page: the AIRL iterations
and mixture candidates its settings ask for, priced with the units ``rollout_throughput`` measured on
this machine (``units.<domain>.airl_iteration_s``, ``units.<domain>.candidate_s``). Each study states its
own cost, ``cost(profile) -> Work``, in its module, from the helpers here (``catalogue.studies.cost_models()``).

A notebook's work is a list of stages (a stage waits for the one before: the comparison's baselines
for FLAIR's episodes), each a list of independent tasks (one training each), so that the wall time on
n cores is at least, per stage, the longer of its CPU time over n and its longest task.

The counts are upper bounds where FLAIR decides: every arrival after the first searches to its cap and
trains a new strategy (at quick no best KL fell below epsilon), and MSRD + BCD runs over every strategy
kept after each arrival from ``start_msrd`` on: all of them on the ten distinct skills of a DIAYN set,
one per base skill on a scalability set (Figure 8's claim, which bounds the MSRD it costs). An MSRD
iteration over k strategies counts as k AIRL iterations, a skill iteration as its episodes over an AIRL
iteration's, a TRPO expert iteration as one.
Left out: scoring finished runs, recording demonstrations, the notebooks' own statistics, and the
Gaussian process's own cost in Table 2's GPO, which grows faster than the points it has seen and
at the paper's cap exceeds its rollouts by far (measured: book/reproducing.md).
"""

from __future__ import annotations

from collections import Counter

from flair_lib.artifact.profiles import Lifelong, Profile

Task = Counter  # ("airl" | "candidate", domain) -> how many
Work = list[list[Task]]  # stages of independent tasks

IP, LL, BW = "inverted_pendulum", "lunar_lander", "bipedal_walker"
CONTROL = (IP, LL, BW)
SET_SIZE = 10  # demonstrations in each domain's DIAYN set and in the authors' Lunar Lander set


def airl(domain: str, n: float) -> Task:
    """One training of ``n`` AIRL iterations (or their equivalent) on ``domain``."""
    return Counter({("airl", domain): n})


def lifelong_run(lf: Lifelong, domain: str, arrivals: int, strategies: int | None = None,
                 new: int | None = None) -> Task:
    """One lifelong run of ``arrivals`` demonstrations, of which ``new`` train a new AIRL strategy
    (default: every one, the upper bound) and at most ``strategies`` are kept (default: all) for MSRD to
    train after each arrival. Every arrival after the first is charged its search's cap."""
    keep = arrivals if strategies is None else strategies
    trained = arrivals if new is None else new
    msrd = sum(lf.msrd_iterations[domain] * min(k, keep) for k in range(max(lf.start_msrd, 1), arrivals + 1))
    return Counter({("airl", domain): trained * lf.airl_iterations[domain] + msrd,
                    ("candidate", domain): max(arrivals - 1, 0) * lf.cap[domain]})


def flair_episodes(task: Task, lf: Lifelong, domain: str, episodes: int) -> float:
    """The environment episodes of a lifelong run's ``task`` (``table4_policy_metrics.flair_episodes``)."""
    return task[("airl", domain)] * episodes + task[("candidate", domain)] * lf.rollouts[domain]


def comparison(P: Profile, domain: str, batch: bool) -> Work:
    """FLAIR, then the baselines at its episodes: an AIRL per demonstration and MSRD over all of them,
    each for episodes / (n x Learning.episodes) iterations (times n strategies for MSRD), and with
    ``batch`` AIRL on all demonstrations pooled for all of FLAIR's episodes."""
    C, lf = P.comparison, P.comparison.lifelong or P.lifelong
    n, e = C.demonstrations or SET_SIZE, P.learning.episodes
    seeds = C.seeds if domain in C.seed_domains else 1
    flair = lifelong_run(lf, domain, n)
    episodes = round(flair_episodes(flair, lf, domain, e))
    per_seed = [baseline(domain, f"airl_{i}", episodes, n, e) for i in range(n)] + [baseline(domain, "msrd",
                                                                                            episodes, n, e)]
    return [[flair] * seeds, per_seed * seeds + ([baseline(domain, "airl_batch", episodes, n, e)] if batch else [])]


def baseline(domain: str, which: str, episodes: int, n: int, episodes_per_iteration: int) -> Task:
    """One comparison baseline at FLAIR's ``episodes`` over ``n`` demonstrations: ``airl_<i>`` (its share),
    ``msrd`` (the same iterations over n strategies, each counted as n AIRL ones) or ``airl_batch`` (all of
    them, pooled)."""
    from flair_lib.flair.baselines import matched_iterations

    if which == "airl_batch":
        return airl(domain, matched_iterations(episodes, 1, episodes_per_iteration))
    its = matched_iterations(episodes, n, episodes_per_iteration)
    return airl(domain, its * (n if which == "msrd" else 1))


def merge(works: list[Work]) -> Work:
    """Works that run side by side: their k-th stages together."""
    depth = max((len(w) for w in works), default=0)
    return [[t for w in works if k < len(w) for t in w[k]] for k in range(depth)]


def units_from(values: dict) -> dict:
    """The unit prices (("airl" | "candidate", domain) -> seconds) in ``rollout_throughput``'s values."""
    u = values.get("units", {})
    try:
        return {(kind, d): float(u[d][f"{'airl_iteration' if kind == 'airl' else 'candidate'}_s"])
                for kind in ("airl", "candidate") for d in CONTROL}
    except (KeyError, TypeError, ValueError):
        raise ValueError("rollout_throughput's results: field 'units': expected <domain>.airl_iteration_s and "
                         f"<domain>.candidate_s for {list(CONTROL)}; run the notebook again") from None


def estimate(work: Work, units: dict, cores: tuple[int, ...] = (2, 16, 64)) -> dict:
    """CPU seconds of ``work`` at ``units`` prices, and the least wall seconds on each of ``cores``."""
    stages = [[sum(n * units[k] for k, n in t.items()) for t in stage] for stage in work]
    out = {"cpu_s": sum(sum(s) for s in stages)}
    for n in cores:
        out[f"wall_s_{n}"] = sum(max(sum(s) / n, max(s)) for s in stages if s)
    return out
