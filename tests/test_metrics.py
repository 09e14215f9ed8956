"""flair_lib.flair.metrics against independent computations."""

import numpy as np
import pandas as pd
import pytest
import torch
from scipy import stats

from flair_lib import flair
from flair_lib.flair import metrics
from flair_lib.rl.policies import LIKELIHOOD_LOG_STD, GaussianMLPPolicy
from tests.test_flair import _cfg, _demos


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))


def test_log_likelihood_of_one_strategy_is_a_gaussian_with_the_fixed_std():
    pol = GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(0))
    r = np.random.default_rng(0)
    states, actions = r.normal(size=(2, 6, 4)), r.normal(size=(2, 5, 1))
    with torch.no_grad():
        mu = pol(torch.as_tensor(states[:, :5], dtype=torch.float32)).numpy()
    expected = stats.norm.logpdf(actions, mu, np.exp(LIKELIHOOD_LOG_STD)).sum()
    assert metrics.log_likelihood([pol], np.array([1.0]), states, actions) == pytest.approx(expected, rel=1e-5)


def test_mixture_of_two_identical_strategies_has_their_likelihood():
    pol = GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(0))
    r = np.random.default_rng(1)
    states, actions = r.normal(size=(1, 4, 4)), r.normal(size=(1, 3, 1))
    one = metrics.log_likelihood([pol], np.array([1.0]), states, actions)
    assert metrics.log_likelihood([pol, pol], np.array([0.3, 0.7]), states, actions) == pytest.approx(one, rel=1e-6)


def test_task_reward_correlation_signs_and_shape_checks():
    r = np.random.default_rng(2)
    obs = r.normal(size=(20, 7, 3))
    true = obs[..., 0].sum(1)
    assert metrics.task_reward_correlation(lambda o: o[..., 0], obs, true) == pytest.approx(1.0)
    assert metrics.task_reward_correlation(lambda o: -2 * o[..., 0], obs, true) == pytest.approx(-1.0)
    assert np.isnan(metrics.task_reward_correlation(lambda o: np.zeros(o.shape[:2]), obs, true))
    with pytest.raises(ValueError, match="returns"):
        metrics.task_reward_correlation(lambda o: o[..., 0], obs, true[:5])


def test_evaluate_learner_gives_one_row_per_demonstration():
    ds = _demos()
    learner = flair.run("inverted_pendulum", ds, [2, 0, 1], _cfg(start_msrd=1), seed=1, progress=False)
    assert learner.distilled  # MSRD ran, so every metric is defined
    test = type("T", (), {"observations": ds.observations, "returns": ds.rewards.sum(1) if ds.rewards is not None
                          else -np.abs(ds.observations[..., 1]).sum(1)})
    df, scalars = metrics.evaluate_learner(learner, episodes=2, seed=0, test=test)
    assert list(df["demo"]) == [2, 0, 1] and df["pure"].sum() == len(learner.strategies)
    assert np.isfinite(df[["return", "log_likelihood", "kl"]].to_numpy()).all()
    assert scalars["strategies"] == len(learner.strategies)
    assert 0 <= scalars["cosine_distance"] <= 1 and 0 <= scalars["cosine_distance_combined"] <= 1
    assert len(scalars["cosine_distance_per_strategy"]) == len(learner.strategies)
    assert -1 <= scalars["task_reward_correlation"] <= 1
    again, _ = metrics.evaluate_learner(learner, episodes=2, seed=0, test=test)
    np.testing.assert_array_equal(df["return"], again["return"])  # seeded


def test_the_authors_density_mixture_uses_each_strategys_learned_std():
    a = GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(0), init_log_std=-1.0)
    b = GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(1), init_log_std=0.5)
    r = np.random.default_rng(2)
    states, actions = r.normal(size=(2, 6, 4)), r.normal(size=(2, 5, 1))
    obs = torch.as_tensor(states[:, :5].reshape(-1, 4), dtype=torch.float32)
    with torch.no_grad():
        mu = [p(obs).numpy().ravel() for p in (a, b)]
    dens = 0.3 * stats.norm.pdf(actions.ravel(), mu[0], np.exp(-1.0)) + 0.7 * stats.norm.pdf(actions.ravel(), mu[1],
                                                                                             np.exp(0.5))
    got = metrics.log_likelihood([a, b], np.array([0.3, 0.7]), states, actions, form="density_mixture")
    assert got == pytest.approx(np.log(dens).sum(), rel=1e-6)
    ours = metrics.log_likelihood([a, b], np.array([0.3, 0.7]), states, actions)
    assert ours != pytest.approx(got)  # fixed std and a moment-matched Gaussian: another number
    with pytest.raises(ValueError, match="form: expected one of moment_matched, density_mixture"):
        metrics.log_likelihood([a], np.array([1.0]), states, actions, form="mixture")


def test_the_evaluation_paths_score_the_same_learner_each_its_way():
    ds = _demos()
    learner = flair.run("inverted_pendulum", ds, [2, 0, 1], _cfg(start_msrd=1), seed=1, progress=False)
    ours, _ = metrics.evaluate_learner(learner, episodes=2, seed=0)
    same, _ = metrics.evaluate_learner(learner, episodes=2, seed=0, how=metrics.EVALUATIONS["ours"])
    pd.testing.assert_frame_equal(ours, same)  # the learner decided by ours: its default evaluation is ours
    got = {name: metrics.evaluate_learner(learner, episodes=2, seed=0, how=metrics.EVALUATIONS[name])[0]
           for name in ("authors_baselines", "authors_flair", "authors_table6")}
    base, theirs, table6 = got["authors_baselines"], got["authors_flair"], got["authors_table6"]
    for df in got.values():
        np.testing.assert_array_equal(ours["return"], df["return"])  # the same rollouts, scored otherwise
    assert not np.allclose(ours["kl"], base["kl"]) and not np.allclose(base["kl"], theirs["kl"])
    np.testing.assert_array_equal(base["kl"], table6["kl"])  # the Table 6 script's KL is their baselines' form
    np.testing.assert_array_equal(ours["log_likelihood"], base["log_likelihood"])
    states, actions = learner.demos[0]
    w = learner.weights[0]
    # their FLAIR test: ours' fixed-std form over one recording's first 300 steps (three 100-step chunks)
    want = metrics.log_likelihood(learner.strategies, w, states[:1, :301], actions[:1, :300])
    assert theirs["log_likelihood"][0] == pytest.approx(want)
    # their Table 6 script: the learned-std density mixture over every step
    want = metrics.log_likelihood(learner.strategies, w, states, actions, "density_mixture")
    assert table6["log_likelihood"][0] == pytest.approx(want) and want != pytest.approx(ours["log_likelihood"][0])
    with pytest.raises(ValueError, match="recordings and steps must be >= 0"):
        metrics.Evaluation(steps=-1)


def test_every_evaluation_at_once_scores_one_rollout_stream_as_each_alone():
    ds = _demos()
    learner = flair.run("inverted_pendulum", ds, [2, 0, 1], _cfg(start_msrd=1), seed=1, progress=False)
    long, scalars = metrics.evaluate_learner(learner, episodes=2, seed=0, evaluations=metrics.EVALUATIONS)
    assert len(long) == len(learner.demos) * len(metrics.EVALUATIONS)
    for name, how in metrics.EVALUATIONS.items():
        alone, again = metrics.evaluate_learner(learner, episodes=2, seed=0, how=how)
        mine = long[long.evaluation == name].drop(columns="evaluation").reset_index(drop=True)
        pd.testing.assert_frame_equal(mine, alone)
        assert again["strategies"] == scalars["strategies"]


def test_the_decisions_estimator_is_a_variant_that_leaves_lifelong_keys_as_they_were():
    from flair_lib.base.cache import artefact_key
    from flair_lib.flair.divergence import AUTHORS_IP, OURS

    cfg = _cfg()
    assert cfg.kl == OURS
    plain = {k: getattr(cfg, k) for k in ("airl", "msrd", "search", "rollouts", "optimiser", "start_msrd")}
    assert artefact_key("lifelong", 1, cfg) == artefact_key("lifelong", 1, plain)
    import dataclasses

    assert artefact_key("lifelong", 1, dataclasses.replace(cfg, kl=AUTHORS_IP)) != artefact_key("lifelong", 1, cfg)


def test_only_inverted_pendulum_has_the_authors_evaluations():
    assert list(metrics.evaluations_for("inverted_pendulum")) == list(metrics.EVALUATIONS)
    assert list(metrics.evaluations_for("lunar_lander")) == ["ours"]  # their LL/BW code estimates as ours


def test_the_authors_paths_score_each_method_the_way_their_scripts_did():
    from flair_lib.artifact.studies.table4_policy_metrics import authors_paths

    rows = pd.DataFrame([{"method": m, "evaluation": e, "kl": float(10 * i + j)}
                         for i, m in enumerate(("airl", "msrd", "flair")) for j, e in enumerate(metrics.EVALUATIONS)])
    got = authors_paths(rows).set_index("method")
    assert set(got.evaluation) == {"authors_paths"} and sorted(got.index) == ["airl", "flair", "msrd"]
    # AIRL and MSRD by the baselines' path (the second evaluation), FLAIR by its own (the third)
    assert got.loc["airl", "kl"] == 1.0 and got.loc["msrd", "kl"] == 11.0 and got.loc["flair", "kl"] == 22.0


def test_a_displayed_table_has_no_nan():
    from flair_lib.artifact.display import filled

    df = pd.DataFrame({"kl": [np.nan, 12.534, 91788.31], "demo": [2, 6, 0], "why": [None, "x", "y"]})
    got = filled(df)
    assert got["kl"].tolist() == ["—", "12.53", "91,788"] and got["why"].tolist() == ["—", "x", "y"]
    assert got["demo"].tolist() == [2, 6, 0]
