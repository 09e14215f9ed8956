"""Mixture search: the simplex map, the paper's random search and the four optimisers' contract."""

import numpy as np
import pytest

from flair_lib.flair.mixture import OPTIMISERS, RandomSearch, SearchConfig, make_optimiser, search, to_simplex


class Quadratic:
    """A stand-in objective: squared distance of w to a target on the simplex (no rollouts)."""

    def __init__(self, target):
        self.target, self.strategies, self.rollouts, self.calls = np.asarray(target), [None] * len(target), 2, 0

    def __call__(self, w):
        self.calls += 1
        assert np.allclose(w.sum(1), 1) and (w >= 0).all()
        return ((w - self.target) ** 2).sum(1)


def test_to_simplex_normalises_rows_and_maps_zero_to_uniform():
    w = to_simplex(np.array([[1.0, 3.0], [0.0, 0.0], [-1.0, 2.0]]))
    np.testing.assert_allclose(w, [[0.25, 0.75], [0.5, 0.5], [0.0, 1.0]])


def test_random_search_asks_one_hots_first():
    rs = RandomSearch(3, seed=0)
    first = rs.ask(4)
    np.testing.assert_array_equal(first[:3], np.eye(3))
    assert (0 <= first[3]).all() and (first[3] <= 1).all()


@pytest.mark.parametrize("name", OPTIMISERS)
def test_every_optimiser_respects_cap_and_improves(name):
    obj = Quadratic([0.2, 0.3, 0.5])
    res = search(obj, make_optimiser(name, 3, seed=1, batch=6), SearchConfig(batch=6, cap=30, epsilon=-1.0))
    assert len(res.kl) == 30 and res.episodes == 30 * obj.rollouts and not res.stopped_early
    assert res.best_kl == res.kl.min() and res.best_kl_by_candidate[-1] == res.best_kl
    assert res.best_kl < 0.1


def test_search_stops_at_the_first_batch_below_epsilon():
    obj = Quadratic([1.0, 0.0])
    res = search(obj, make_optimiser("random", 2, seed=0, batch=4), SearchConfig(batch=4, cap=400, epsilon=1e-9))
    assert res.stopped_early and len(res.kl) == 4  # the one-hot [1, 0] is in the first batch


def test_one_strategy_has_only_the_trivial_mixture():
    obj = Quadratic([1.0])
    res = search(obj, make_optimiser("random", 1, seed=0), SearchConfig(batch=4, cap=40, epsilon=0.5))
    assert res.weights.tolist() == [[1.0]] and obj.calls == 1


def test_unknown_optimiser_is_a_clear_error():
    with pytest.raises(ValueError, match="expected one of"):
        make_optimiser("adam", 3, 0)


def test_fast_benchmark_counts_the_episodes_of_both_sides():
    from flair_lib.artifact.throughput import mixture_step_vs_new_strategy

    out = mixture_step_vs_new_strategy(0, candidates=5, batch=2, k=2, airl_iterations=2, episodes=1)
    assert out["mixture_step_episodes"] == 5 and out["new_strategy_episodes"] == 2
    assert out["mixture_step_s"] > 0 and out["new_strategy_s"] > 0
