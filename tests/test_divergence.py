"""kl_knn against closed-form Gaussian KLs, its invariances, and its input checks."""

from __future__ import annotations

import numpy as np
import pytest

from flair_lib.flair.divergence import KnnKL, gaussian_kl, kl_knn


def _gauss(r, n, d, shift=0.0, scale=1.0):
    return shift + scale * r.normal(size=(n, d))


@pytest.mark.parametrize("d", [2, 4])
def test_matches_closed_form_and_error_shrinks(d):
    truth = gaussian_kl(np.zeros(d), np.eye(d), np.full(d, 0.5), 1.69 * np.eye(d))
    errors = {}
    for n in (200, 5000):
        est = [kl_knn(_gauss(r, n, d), _gauss(r, n, d, 0.5, 1.3))
               for r in (np.random.default_rng([d, n, s]) for s in range(8))]
        errors[n] = abs(np.mean(est) - truth) + np.std(est)
    assert errors[5000] < errors[200]
    assert errors[5000] < 0.1 * truth + 0.05


def test_same_distribution_is_near_zero():
    r = np.random.default_rng(1)
    assert abs(kl_knn(_gauss(r, 4000, 3), _gauss(r, 4000, 3))) < 0.05


def test_self_divergence_is_about_log_ratio():
    # q = p exactly: each nu_k equals the (k-1)-th other neighbour, so the estimate is finite and small
    r = np.random.default_rng(2)
    p = _gauss(r, 3000, 2)
    assert np.isfinite(kl_knn(p, p)) and abs(kl_knn(p, p)) < 0.5


def test_permutation_invariance():
    r = np.random.default_rng(3)
    p, q = _gauss(r, 500, 4), _gauss(r, 700, 4, 0.3)
    base = kl_knn(p, q)
    assert kl_knn(p[r.permutation(500)], q[r.permutation(700)]) == pytest.approx(base, rel=1e-12)


def test_duplicates_stay_finite():
    r = np.random.default_rng(4)
    p = _gauss(r, 1000, 3)
    p[:300] = p[0]
    q = _gauss(r, 1000, 3)
    q[:10] = p[0]  # also exact matches between the samples
    v = kl_knn(p, q)
    assert np.isfinite(v)
    # all points identical on both sides: still a number
    assert np.isfinite(kl_knn(np.zeros((50, 2)), np.zeros((50, 2))))


def test_precomputed_equals_one_shot():
    r = np.random.default_rng(5)
    p, q = _gauss(r, 400, 5), _gauss(r, 300, 5, 1.0)
    assert KnnKL(p).divergence(q) == kl_knn(p, q)


@pytest.mark.parametrize(
    "p, q, match",
    [
        (np.zeros((0, 2)), np.zeros((10, 2)), "p: expected at least 4 samples"),
        (np.ones((10, 2)), np.zeros((0, 2)), "q: expected at least 3 samples"),
        (np.ones((10, 2)), np.ones((10, 3)), "q: expected 2 dimensions like p"),
        (np.full((10, 2), np.nan), np.ones((10, 2)), "p: contains NaN"),
        (np.ones((10, 2)), np.array([[np.inf, 0]] * 10), "q: contains NaN or inf"),
        (np.ones(10), np.ones((10, 1)), "p: expected a 2-D array"),
    ],
)
def test_bad_input_is_a_clear_error(p, q, match):
    with pytest.raises(ValueError, match=match):
        kl_knn(p, q)


def test_kl_matrix_and_near_duplicates():
    import numpy as np

    from flair_lib.data import DemoSet
    from flair_lib.flair.divergence import kl_knn, kl_matrix, near_duplicates

    r = np.random.default_rng(0)
    obs = np.concatenate([r.normal(size=(2, 200, 4)), r.normal(size=(2, 200, 4)), r.normal(3, 1, size=(2, 200, 4))])
    ds = DemoSet(name="t", domain="inverted_pendulum", observations=np.pad(obs, ((0, 0), (0, 800), (0, 0))),
                 actions=np.zeros((6, 1000, 1)), demo_index=np.repeat(np.arange(3), 2), provenance={"source": "test"})
    m = kl_matrix(ds)
    assert m.shape == (3, 3) and np.isnan(np.diag(m)).all()
    assert m[0, 2] == kl_knn(ds.pooled_states(0), ds.pooled_states(2))
    assert near_duplicates(m, 0.5) == [(0, 1)]  # 0 and 1 are one distribution; 2 lies far from both
    one_way = np.array([[np.nan, 0.1], [5.0, np.nan]])
    assert near_duplicates(one_way, 1.0) == []  # below epsilon in one direction only


def _entropy(cov: np.ndarray) -> float:
    d = cov.shape[0]
    return 0.5 * float(np.linalg.slogdet(2 * np.pi * np.e * cov)[1]) if d else 0.0


def _authors_expected(mu_p, cov_p, mu_q, cov_q, n, m, k=3, k_rho=3) -> float:
    """What the authors' IP form tends to: log(m/n) + psi(k) - psi(k_rho) + KL(Q||P) + H(Q) - H(P)."""
    from scipy.special import digamma

    return (np.log(m / n) + digamma(k) - digamma(k_rho) + gaussian_kl(mu_q, cov_q, mu_p, cov_p)
            + _entropy(cov_q) - _entropy(cov_p))


@pytest.mark.parametrize("scale_q, shift", [(1.0, 0.5), (0.3, 0.0), (0.6, 0.2)])
def test_the_authors_ip_form_estimates_the_reverse_kl_plus_an_entropy_difference(scale_q, shift):
    r = np.random.default_rng(3)
    d, n = 2, 4000
    cov_p, cov_q, mu_q = np.eye(d), scale_q ** 2 * np.eye(d), np.full(d, shift)
    est = [kl_knn(r.normal(size=(n, d)), mu_q + scale_q * r.normal(size=(n, d)), form="authors_ip") for _ in range(5)]
    want = _authors_expected(np.zeros(d), cov_p, mu_q, cov_q, n, n)
    assert abs(np.mean(est) - want) < 0.1, (np.mean(est), want)
    if scale_q >= 1:  # ours is close where Q covers P; where Q is narrow, its k-NN tail bias is large (below)
        fwd = np.mean([kl_knn(r.normal(size=(n, d)), mu_q + scale_q * r.normal(size=(n, d))) for _ in range(5)])
        assert abs(fwd - gaussian_kl(np.zeros(d), cov_p, mu_q, cov_q)) < 0.1


def test_a_narrow_rollout_inside_the_demonstration_is_far_by_ours_and_near_by_theirs():
    # the failure mode the authors' IP form forgives: a smooth policy inside a chattering demonstrator's cloud.
    # True values: KL(P || Q) 15.4 (ours reads 2.5: its k-NN tail bias), theirs' limit 3.0 - 4.8 = -1.8
    r = np.random.default_rng(4)
    p, q = r.normal(size=(3000, 4)), 0.3 * r.normal(size=(3000, 4))
    assert kl_knn(p, q) > 2 and kl_knn(p, q, form="authors_ip") < -1


def test_their_flair_evaluations_13th_neighbour_shifts_by_the_digamma_difference():
    from scipy.special import digamma

    r = np.random.default_rng(5)
    d, n = 2, 3000
    p, q = r.normal(size=(n, d)), 0.5 + r.normal(size=(n, d))
    three = KnnKL(p, form="authors_ip").divergence(q)
    thirteen = KnnKL(p, form="authors_ip", k_rho=13).divergence(q)
    assert abs((thirteen - three) - (digamma(3) - digamma(13))) < 0.1


def test_an_estimator_names_its_data_and_scores_episodes_pooled_or_one_by_one():
    from flair_lib.flair.divergence import AUTHORS_FLAIR_EVAL, AUTHORS_IP, OURS, KLEstimator
    from flair_lib.sim.rollout import Trajectories

    r = np.random.default_rng(6)
    states = r.normal(size=(3, 301, 4))  # three recordings of 300 steps (and a final state)
    assert OURS.sample(states).shape == (900, 4) and AUTHORS_IP.sample(states).shape == (300, 4)
    assert AUTHORS_FLAIR_EVAL.sample(states).shape == (100, 4)
    np.testing.assert_array_equal(AUTHORS_FLAIR_EVAL.sample(states), states[0, :100])
    roll = r.normal(size=(4, 301, 4))
    traj = Trajectories("inverted_pendulum", roll, np.zeros((4, 300, 1)), np.zeros((4, 300)),
                        np.zeros((4, 300), dtype=bool))
    assert OURS.evaluate(states, traj) == kl_knn(states[:, :-1].reshape(-1, 4), roll[:, :-1].reshape(-1, 4))
    per = [kl_knn(states[0, :-1], roll[e, :-1], form="authors_ip") for e in range(4)]
    assert AUTHORS_IP.evaluate(states, traj) == pytest.approx(np.mean(per))
    with pytest.raises(ValueError, match="KLEstimator.form: expected one of forward, authors_ip, got 'reverse'"):
        KLEstimator(form="reverse")
