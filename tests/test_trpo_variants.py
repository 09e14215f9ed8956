"""TRPO as the authors' rllab ran it (issue 42, item 5): LinearFeatureBaseline, V = 0 at the horizon, GAE
lambda 1, damping 1e-5; a named variant that leaves ours, and every existing cache key, as they were."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from flair_lib.base.cache import artefact_key, keyed_asdict
from flair_lib.rl.policies import GaussianMLPPolicy
from flair_lib.rl.trpo import TRPO, LinearBaseline, TRPOConfig, discounted_returns, fit_value, gae


def test_the_default_is_ours_and_its_key_is_unchanged():
    cfg = TRPOConfig()
    assert cfg.baseline == "mlp" and "baseline" not in keyed_asdict(cfg)
    plain = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name != "baseline"}
    assert artefact_key("x", 1, cfg) == artefact_key("x", 1, plain)
    assert artefact_key("x", 1, TRPOConfig.authors()) != artefact_key("x", 1, cfg)
    with pytest.raises(ValueError, match="baseline"):
        TRPOConfig(baseline="gp")


def test_the_authors_preset_is_rllabs_settings():
    a = TRPOConfig.authors()
    assert (a.baseline, a.gae_lambda, a.cg_damping, a.backtrack_iters) == ("linear", 1.0, 1e-5, 15)
    assert a.max_kl == TRPOConfig().max_kl and a.normalize_advantages  # step size 0.01, centred advantages
    assert TRPOConfig.authors(max_kl=0.001).max_kl == 0.001


def test_linear_baseline_features_and_fit_are_rllabs():
    obs = np.random.default_rng(0).normal(size=(2, 7, 3)) * 8  # beyond the clip of +-10 in places
    f = LinearBaseline.features(obs)
    o = np.clip(obs, -10, 10)
    assert f.shape == (2, 7, 10)
    np.testing.assert_array_equal(f[..., :3], o)
    np.testing.assert_array_equal(f[..., 3:6], o ** 2)
    np.testing.assert_allclose(f[1, :, 6], np.arange(7) / 100)
    np.testing.assert_allclose(f[1, :, 8], (np.arange(7) / 100) ** 3)
    assert (f[..., 9] == 1).all()
    b = LinearBaseline(3)
    assert (b.predict(obs) == 0).all()  # rllab predicts zeros before its first fit
    c = np.random.default_rng(1).normal(size=10)
    y = f @ c  # returns exactly linear in the features: the ridge fit (1e-5) recovers them
    b.fit(obs, y)
    np.testing.assert_allclose(b.predict(obs), y, atol=1e-3)


def test_linear_trpo_bootstraps_zero_at_the_horizon_and_fits_discounted_returns():
    r = np.random.default_rng(2)
    states, actions, rewards = r.normal(size=(3, 21, 4)), r.normal(size=(3, 20, 1)), r.normal(size=(3, 20))
    opt = TRPO(GaussianMLPPolicy(4, 1), TRPOConfig.authors())
    assert isinstance(opt.value, LinearBaseline) and "value_opt" not in opt.state_dict()
    # the discounted returns by their definition, sum_k 0.99^k r_{t+k} to the horizon
    returns = np.array([[sum(0.99 ** k * rewards[n, t + k] for k in range(20 - t)) for t in range(20)]
                        for n in range(3)])
    np.testing.assert_allclose(discounted_returns(rewards, 0.99), returns)
    adv, targets = opt._advantages(states, rewards)  # before any fit: V = 0 everywhere
    np.testing.assert_allclose(adv, returns)  # lambda 1, V = 0: the returns
    np.testing.assert_allclose(targets, returns)
    # after a fit, still V = 0 after the last step (ours bootstraps from V(s_H))
    stats = opt.update(states, actions, rewards)
    assert stats["kl"] <= opt.cfg.max_kl + 1e-6 and opt.value.coeffs.abs().sum() > 0
    v = np.concatenate([opt.value.predict(states[:, :-1]), np.zeros((3, 1))], axis=1)
    np.testing.assert_allclose(opt._advantages(states, rewards)[0], gae(rewards, v, 0.99, 1.0)[0])
    # a checkpoint round trip keeps the coefficients; the warm-start fit uses the same targets
    other = TRPO(GaussianMLPPolicy(4, 1), TRPOConfig.authors())
    other.load_state_dict(opt.state_dict())
    assert torch.equal(other.value.coeffs, opt.value.coeffs)
    fit_value(other, states, rewards, torch.Generator().manual_seed(0))
    np.testing.assert_allclose(other.value.predict(states[:, :-1]), opt.value.predict(states[:, :-1]))
