"""flair_lib.flair.metrics against independent computations."""

import numpy as np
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
