"""The metrics of the supplementary's §3.5 (and NOTES.md), for FLAIR and its baselines.

Per demonstration, with the policy a method uses for it (a strategy, or a mixture of strategies):

- ``log_likelihood``: the demonstration's actions under the moment-matched mixture Gaussian with
  every strategy's std fixed (``policies.mixture_log_likelihood``), summed over all its steps;
- ``return_and_kl``: the policy's mean environment return and ``kl_knn(demonstration || policy)``;
- ``predicted_weights`` / ``strategy_cosine_distances``: Equation 3, per *strategy*: strategy i's
  normalised reward on every demonstration (C_i) against its weight in every demonstration, from
  r_S (as the supplementary writes it) or r_T + r_S (``combined``, the authors' ablation script).

Per method: ``task_reward_correlation``, Pearson's r between a learned reward summed over each test
trajectory and the trajectory's ground-truth return.

``EVALUATIONS`` names the ways the return/KL/log-likelihood rows are computed: ours (one for every method),
and the authors' three IP paths, which differed by script: their baselines' (``tests/test_airl_single.py``:
their KL form on the first recording, ten rollouts scored one by one, the fixed-std likelihood), their FLAIR
test's (``tests/test_dmsrd.py``: 100-step chunks, the 13th neighbour) and their Table 6 script's
(``scripts/inverted_pendulum_dmsrd_ablation.py``: the learned-std density mixture over 3 x 1000 steps).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from flair_lib.base.seeding import int_seed, seed_sequence
from flair_lib.flair.divergence import AUTHORS_FLAIR_EVAL, AUTHORS_IP, OURS, KLEstimator, kl_knn
from flair_lib.rl.policies import (
    GaussianMLPPolicy,
    MixturePolicy,
    density_mixture_log_likelihood,
    mixture_log_likelihood,
)
from flair_lib.sim.rollout import rollout

LIKELIHOODS = ("moment_matched", "density_mixture")


@dataclass(frozen=True)
class Evaluation:
    """How a policy is scored on a demonstration: the KL estimate, the log-likelihood's form (``moment_matched``,
    ours, fixed std; ``density_mixture``, the authors' Table 6 script, learned std) and the demonstration steps
    it sums over: the first ``recordings`` recordings (0: all), the first ``steps`` steps of each (0: all)."""

    kl: KLEstimator = OURS
    likelihood: str = "moment_matched"
    recordings: int = 0
    steps: int = 0

    def __post_init__(self):
        if self.likelihood not in LIKELIHOODS:
            raise ValueError(f"Evaluation.likelihood: expected one of {', '.join(LIKELIHOODS)}, got "
                             f"{self.likelihood!r}")
        if self.recordings < 0 or self.steps < 0:
            raise ValueError(f"Evaluation: recordings and steps must be >= 0, got {self.recordings}, {self.steps}")


EVALUATIONS = {
    "ours": Evaluation(),
    # tests/test_airl_single.py: their KL form on the first recording, ten rollouts one by one; fixed std
    "authors_baselines": Evaluation(kl=AUTHORS_IP),
    # tests/test_dmsrd.py: three 100-step chunks of one recording (line 41), the KL on the first chunk with the
    # 13th neighbour (393), the fixed-std moment-matched likelihood over the three chunks (231)
    "authors_flair": Evaluation(kl=AUTHORS_FLAIR_EVAL, recordings=1, steps=300),
    # scripts/inverted_pendulum_dmsrd_ablation.py, the Table 6 script: three 1000-step chunks (347), the
    # learned-std density mixture over all of them (327-337), their KL form by get_rewdiv (utils/eval_utils.py)
    "authors_table6": Evaluation(kl=AUTHORS_IP, likelihood="density_mixture"),
}


def evaluations_for(domain: str) -> dict[str, Evaluation]:
    """The evaluations a domain's results are scored under: all of ``EVALUATIONS`` on Inverted Pendulum, ours
    alone elsewhere (the authors' Lunar Lander and Bipedal Walker code estimates forward, as ours:
    ``Garage_implementation/src/airl/dmsrd.py`` 66-81)."""
    return dict(EVALUATIONS) if domain == "inverted_pendulum" else {"ours": EVALUATIONS["ours"]}


def log_likelihood(policies: Sequence[GaussianMLPPolicy], weights: np.ndarray, states: np.ndarray,
                   actions: np.ndarray, form: str = "moment_matched") -> float:
    """Log-likelihood of a demonstration, ``states`` (N, H + 1, d) and ``actions`` (N, H, a), under
    the mixture ``weights`` (K,) of ``policies``; summed over its N * H steps. ``form``: ours
    (``moment_matched``) or the authors' Table 6 (``density_mixture``)."""
    if form not in LIKELIHOODS:
        raise ValueError(f"form: expected one of {', '.join(LIKELIHOODS)}, got {form!r}")
    obs = states[:, :actions.shape[1]].reshape(-1, states.shape[-1])
    fn = mixture_log_likelihood if form == "moment_matched" else density_mixture_log_likelihood
    return fn(policies, weights, obs, actions.reshape(-1, actions.shape[-1]))


def evaluation_log_likelihood(policies: Sequence[GaussianMLPPolicy], weights: np.ndarray, states: np.ndarray,
                              actions: np.ndarray, how: Evaluation) -> float:
    """``log_likelihood`` as ``how`` computes it (its form, and its steps)."""
    actions = actions[: how.recordings or None, : how.steps or None]
    states = states[: how.recordings or None, : actions.shape[1] + 1]
    return log_likelihood(policies, weights, states, actions, how.likelihood)


def return_and_kl(domain: str, policies: Sequence[GaussianMLPPolicy], weights: np.ndarray, states: np.ndarray,
                  episodes: int, seed: int, estimator: KLEstimator = OURS) -> tuple[float, float]:
    """Mean environment return of ``episodes`` rollouts of the mixture and the KL (``estimator``) of the
    demonstration's visited states (``states`` (N, H + 1, d)) against the rollouts'."""
    return policy_return_and_kl(domain, MixturePolicy(policies, np.asarray(weights, dtype=np.float64)), states,
                                episodes, seed, estimator)


def policy_return_and_kl(domain: str, policy, states: np.ndarray, episodes: int, seed: int,
                         estimator: KLEstimator = OURS) -> tuple[float, float]:
    """``return_and_kl`` of any policy the rollout engine takes (``act``/``select``), from the same
    rollout stream: the same seed gives every method the same episode starts."""
    traj = rollout(domain, policy, episodes, seed_sequence(seed, "metrics-rollout"))
    return float(traj.returns.mean()), estimator.evaluate(states, traj)


def task_reward_correlation(reward: Callable[[np.ndarray], np.ndarray], observations: np.ndarray,
                            returns: np.ndarray) -> float:
    """Pearson's r between ``reward`` summed over each trajectory, ``observations`` (N, H, d) ->
    (N, H), and the ground-truth ``returns`` (N,). The horizon is fixed, so the sum and the per-step
    mean give the same r."""
    obs, ret = np.asarray(observations), np.asarray(returns, dtype=np.float64)
    if obs.ndim != 3 or ret.shape != obs.shape[:1]:
        raise ValueError(f"expected observations (N, H, d) and returns (N,), got {obs.shape} and {ret.shape}")
    learned = np.asarray(reward(obs), dtype=np.float64).sum(axis=1)
    if np.ptp(learned) == 0 or np.ptp(ret) == 0:
        return float("nan")  # r is undefined for a constant
    return float(stats.pearsonr(learned, ret).statistic)


def predicted_weights(strategy_rewards: np.ndarray) -> np.ndarray:
    """Supplementary Equation 3's C: ``C[i, j] = exp(R_i(tau_j)) / max_k exp(R_i(tau_k))`` from
    ``strategy_rewards[i, j]``, strategy i's reward on demonstration j *averaged over steps* (as BCD
    trains ``exp(mean_t r_S)`` to match the weights, and as the authors' ablation script does).
    Returned transposed, ``(demonstrations, strategies)``: the paper's heatmaps (Figures 3-5)."""
    r = np.asarray(strategy_rewards, dtype=np.float64)
    c = np.exp(r - r.max(axis=1, keepdims=True))  # the max over k, in log space for stability
    return c.T


def cosine_distance(w: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Row by row: ``1 - w . c / (|w| |c|)``."""
    w, c = np.atleast_2d(w), np.atleast_2d(c)
    return 1 - (w * c).sum(1) / (np.linalg.norm(w, axis=1) * np.linalg.norm(c, axis=1))


def strategy_cosine_distances(weights: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Equation 3 per strategy: for every strategy i, the cosine distance between its column of the
    mixture ``weights`` (demonstrations, strategies) and its column of ``c`` (the same shape,
    ``predicted_weights``); ``(strategies,)``."""
    w, c = np.asarray(weights, dtype=np.float64), np.asarray(c, dtype=np.float64)
    if w.shape != c.shape or w.ndim != 2:
        raise ValueError(f"expected weights and C of one shape (demonstrations, strategies), got {w.shape} and "
                         f"{c.shape}")
    return cosine_distance(w.T, c.T)


def normalised_strategy_rewards(learner, combined: bool = False) -> np.ndarray | None:
    """Figures 3-5's matrix for a finished ``flair.Flair``: ``predicted_weights`` of every strategy's
    per-step mean reward (r_S, or with ``combined`` r_T + r_S) on every demonstration (averaged over
    its trajectories), ``(demonstrations, strategies)``; None before MSRD has run."""
    if not learner.distilled:
        return None
    means = np.stack([learner.msrd.strategy_rewards(s[:, :-1], combined).mean(axis=(1, 2)) for s, _ in learner.demos],
                     1)
    return predicted_weights(means)


def score(domain: str, policies: Sequence[GaussianMLPPolicy], weights: np.ndarray, states: np.ndarray,
          actions: np.ndarray, episodes: int, seed: int, evaluations: Mapping[str, Evaluation]
          ) -> dict[str, dict[str, float]]:
    """The mixture ``weights`` (K,) of ``policies`` on one demonstration (``states`` (N, H + 1, d), ``actions``
    (N, H, a)) under every one of ``evaluations``: ``{name: {"return", "log_likelihood", "kl"}}``. One rollout
    stream (``return_and_kl``'s, from ``seed``) serves them all, so they differ only in how they score it."""
    traj = rollout(domain, MixturePolicy(policies, np.asarray(weights, dtype=np.float64)), episodes,
                   seed_sequence(seed, "metrics-rollout"))
    ret = float(traj.returns.mean())
    return {name: {"return": ret, "log_likelihood": evaluation_log_likelihood(policies, weights, states, actions, how),
                   "kl": how.kl.evaluate(states, traj)} for name, how in evaluations.items()}


def evaluate_learner(learner, episodes: int, seed: int, test=None, how: Evaluation | None = None,
                     evaluations: Mapping[str, Evaluation] | None = None) -> tuple[pd.DataFrame, dict]:
    """Every metric of a finished ``flair.Flair``: a tidy frame with one row per demonstration (its
    position in arrival order, id, weights, return, log-likelihood, KL) and the per-method scalars
    (the number of strategies; once MSRD has run, Equation 3's cosine distance averaged over the
    strategies, from r_S and from r_T + r_S, and the task-reward correlation on ``test``, a
    ``DemoSet`` with returns). ``how``: the evaluation (default: ours, with the KL the learner decided by);
    ``evaluations`` (name -> ``Evaluation``), instead: one row per demonstration and evaluation, named in an
    ``evaluation`` column, all from the same rollouts."""
    hows = dict(evaluations) if evaluations else {None: how if how is not None else Evaluation(kl=learner.cfg.kl)}
    rows, strat = [], learner.strategies
    for pos, ((states, actions), w) in enumerate(zip(learner.demos, learner.weights, strict=True)):
        scored = score(learner.domain, strat, w, states, actions, episodes, int_seed(seed, "evaluate", pos), hows)
        for name, m in scored.items():
            rows.append({"position": pos, "demo": learner.demo_ids[pos], "weights": np.round(w, 3).tolist(),
                         "pure": pos in learner.pure, **m, **({"evaluation": name} if evaluations else {})})
    scalars = {"strategies": len(strat), "task_reward_correlation": np.nan, "cosine_distance": np.nan,
               "cosine_distance_combined": np.nan, "cosine_distance_per_strategy": []}
    if learner.distilled:
        w = np.stack(learner.weights)
        per = strategy_cosine_distances(w, normalised_strategy_rewards(learner))
        scalars.update(cosine_distance=float(per.mean()), cosine_distance_per_strategy=per.tolist(),
                       cosine_distance_combined=float(
                           strategy_cosine_distances(w, normalised_strategy_rewards(learner, True)).mean()))
    if learner.distilled and test is not None:
        scalars["task_reward_correlation"] = task_reward_correlation(learner.msrd.rewards, test.observations,
                                                                     test.returns)
    return pd.DataFrame(rows), scalars


def policy_kl(domain: str, policy, demo_states: np.ndarray, episodes: int, seed: int) -> float:
    """kl_knn(demonstration states || policy rollout states)."""
    tr = rollout(domain, policy, episodes, seed_sequence(seed, "kl-eval"))
    return kl_knn(demo_states.reshape(-1, demo_states.shape[-1]), tr.state_samples())


def untrained_reward_correlations(test, n: int, seed: int, hidden: tuple[int, ...] = (32, 32)) -> np.ndarray:
    """``task_reward_correlation`` of ``n`` *untrained* reward nets (seeded, as a learned reward starts)
    on the test set ``test`` (a ``DemoSet`` with returns): the floor a learned reward's correlation
    must rise above, ``(n,)``. On a test set without spread in return, these are already large."""
    import torch

    from flair_lib.base.seeding import torch_generator
    from flair_lib.irl.airl import StateReward

    d = test.observations.shape[-1]
    out = []
    for k in range(n):
        net = StateReward(d, hidden, torch_generator(seed, "untrained-reward", k))

        def reward(obs, net=net):
            with torch.no_grad():
                return net(torch.as_tensor(obs, dtype=torch.float32).reshape(-1, d)).reshape(obs.shape[:-1]).numpy()

        out.append(task_reward_correlation(reward, test.observations, test.returns))
    return np.asarray(out)
