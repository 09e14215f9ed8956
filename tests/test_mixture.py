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


def test_a_named_search_shows_its_candidates_and_best_kl_in_a_bar(monkeypatch):
    from flair_lib.base import progress

    bars = []

    class Recording(progress.tqdm):
        def close(self):
            if not self.disable:
                bars.append((self.desc, self.n, self.total, self.postfix))
            return super().close()

    monkeypatch.setattr(progress, "tqdm", Recording)
    obj = Quadratic([0.2, 0.8])
    res = search(obj, make_optimiser("random", 2, seed=0, batch=4), SearchConfig(batch=4, cap=12, epsilon=-1.0),
                 desc="mixtures for demo 3")
    search(obj, make_optimiser("random", 2, seed=0, batch=4), SearchConfig(batch=4, cap=12, epsilon=-1.0))
    assert bars == [("mixtures for demo 3", 12, 12, f"best KL={res.best_kl:.3g}")]  # and none without a name


def test_one_strategy_has_only_the_trivial_mixture():
    obj = Quadratic([1.0])
    res = search(obj, make_optimiser("random", 1, seed=0), SearchConfig(batch=4, cap=40, epsilon=0.5))
    assert res.weights.tolist() == [[1.0]] and obj.calls == 1


def test_unknown_optimiser_is_a_clear_error():
    with pytest.raises(ValueError, match="expected one of"):
        make_optimiser("adam", 3, 0)


def test_fast_benchmark_counts_the_episodes_of_both_sides():
    from flair_lib.artifact.bench.throughput import mixture_step_vs_new_strategy

    out = mixture_step_vs_new_strategy(0, candidates=5, batch=2, k=2, airl_iterations=2, episodes=1)
    assert out["mixture_step_episodes"] == 5 and out["new_strategy_episodes"] == 2
    assert out["mixture_step_s"] > 0 and out["new_strategy_s"] > 0


def test_gpo_keeps_its_length_scale_through_a_batch_and_its_batch_beats_random_search():
    # a smooth objective on the simplex (K = 5) seen at 300 points, noise included; the GP's length scale is fitted
    # once and every lie of the batch is conditioned on with it kept (the refit-every GPO, fed the lies, fell to
    # the lower bound of 1e-5 within a batch: issue 43)
    from flair_lib.flair.mixture import GPO

    r = np.random.default_rng(3)
    target = to_simplex(r.uniform(size=(1, 5)))[0]

    def f(x):
        return 10 * ((to_simplex(x) - target) ** 2).sum(1)

    x = r.uniform(size=(300, 5))
    gpo = GPO(5, seed=0, n_random=2000)
    gpo.tell(x, f(x) + r.normal(0, 0.05, 300))
    kept = []
    fit = gpo._fit

    def spy(*a):  # each GP the batch builds
        gp = fit(*a)
        kept.append(gp.kernel_.length_scale)
        return gp

    gpo._fit = spy
    batch = gpo.ask(30)
    assert len(gpo.length_scales) == 1 and 1e-2 < gpo.length_scales[0] < 1e2  # far from its bounds 1e-5, 1e5
    assert len(kept) == 30 and np.allclose(kept, gpo.length_scales[0])
    assert batch.shape == (30, 5) and (batch >= 0).all() and (batch <= 1).all()
    uniform = [f(np.random.default_rng(100 + s).uniform(size=(30, 5))) for s in range(10)]  # random search's batches
    assert f(batch).min() < min(u.min() for u in uniform) and f(batch).mean() < min(u.mean() for u in uniform)


def test_gpo_is_reproducible_from_its_seed_and_its_first_batch_is_uniform():
    from flair_lib.flair.mixture import GPO

    a, b = GPO(3, seed=7, n_random=500), GPO(3, seed=7, n_random=500)
    first = a.ask(4)
    np.testing.assert_array_equal(first, b.ask(4))
    for g in (a, b):
        g.tell(first, ((first - 0.5) ** 2).sum(1))
    np.testing.assert_array_equal(a.ask(3), b.ask(3))


def test_the_authors_random_search_puts_the_diagonal_last_so_strategy_one_is_never_pure():
    from flair_lib.flair.mixture import make_optimiser

    obj = Quadratic([0.2, 0.3, 0.5])
    res = search(obj, make_optimiser("random_authors", 3, seed=0, cap=10), SearchConfig(batch=4, cap=10, epsilon=-1))
    assert len(res.kl) == 10 and res.reported == res.best_kl
    np.testing.assert_allclose(res.weights[-3:], [[1 / 3] * 3, [0, 1, 0], [0, 0, 1]])  # diag(0, 1, 2), normalised
    assert not any(np.allclose(w, [1, 0, 0]) for w in res.weights)


def test_the_authors_cmaes_is_told_normalised_points_and_reports_its_last_generation(monkeypatch):
    from flair_lib.flair.mixture import CMAESAuthors

    opt = CMAESAuthors(5, seed=0)
    assert opt.batch == 4 + int(3 * np.log(5)) and opt.es.sigma == 1.0
    told, tell = [], opt.es.tell
    monkeypatch.setattr(opt.es, "tell", lambda sols, f: told.append((np.array(sols), opt.x.copy())) or tell(sols, f))
    res = search(Quadratic([0.1, 0.2, 0.3, 0.2, 0.2]), opt, SearchConfig(batch=30, cap=50, epsilon=-1))
    assert len(res.kl) == 48 and len(told) == 6  # whole generations of 8 only: 50 // 8
    sols, asked = told[0]
    np.testing.assert_allclose(sols.sum(1), 1)
    assert (asked >= 0).all()  # bounds [0, inf]
    assert not np.allclose(sols, asked)  # the model is fed other points than it sampled (their line 172)
    assert res.reported == res.kl[-8:].min() and res.reported >= res.best_kl


def test_the_authors_pso_broadcasts_the_first_personal_best_and_keeps_numpys_global_state(tmp_path, monkeypatch):
    import logging

    from flair_lib.flair.mixture import PSOAuthors

    monkeypatch.chdir(tmp_path)
    root = (logging.getLogger().level, list(logging.getLogger().handlers))
    before = np.random.get_state()[1].copy()
    a, b = PSOAuthors(3, seed=4), PSOAuthors(3, seed=4)
    # pyswarms' reporters left the root logger alone and wrote no report.log here
    assert (logging.getLogger().level, list(logging.getLogger().handlers)) == root and not list(tmp_path.iterdir())
    x = a.ask(40)
    np.testing.assert_array_equal(x, b.ask(40))
    assert x.shape == (40, 3) and np.array_equal(x[:20], x[20:])  # positions, then personal bests (the same at first)
    kl = np.r_[np.full(20, 5.0), 1.0, np.full(19, 100.0)]
    a.tell(x, kl)
    # every personal best takes the first one's re-evaluated cost (1.0); no position beat it, so none moved
    np.testing.assert_array_equal(a.swarm.pbest_cost, np.ones(20))
    np.testing.assert_array_equal(a.swarm.pbest_pos, x[20:])
    assert a.swarm.best_cost == 1.0 and np.allclose(a.swarm.position.sum(1), 1)  # re-normalised positions
    np.testing.assert_array_equal(np.random.get_state()[1], before)


def test_the_authors_pso_runs_whole_iterations_and_reports_the_swarms_best():
    from flair_lib.flair.mixture import make_optimiser

    res = search(Quadratic([0.6, 0.3, 0.1]), make_optimiser("pso_authors", 3, seed=1),
                 SearchConfig(batch=30, cap=100, epsilon=-1))
    assert len(res.kl) == 80  # two iterations of 40
    per_iteration = res.kl.reshape(2, 40)
    assert res.reported == per_iteration[:, :21].min()  # the positions and the first personal best's value
