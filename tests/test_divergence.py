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
