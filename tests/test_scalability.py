"""Figure 8's scoring of a lifelong run against the scalability set's true weights."""

from types import SimpleNamespace

import numpy as np
import pytest

from flair_lib.artifact import experiments
from flair_lib.artifact.studies import figure8_scalability as f8

# three base skills, then two mixtures of them
TRUTH = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0], [0.2, 0.3, 0.5]], float)


def _learner(order, pure, weights, decisions, new_kl=None):
    new_kl = new_kl or [None] * len(decisions)
    return SimpleNamespace(demo_ids=order, pure=pure, weights=[np.asarray(w, float) for w in weights],
                           records=[{"decision": d, "new_kl": k} for d, k in zip(decisions, new_kl, strict=True)])


def test_recovered_weights_map_each_strategy_to_its_source_demonstration():
    # arrivals: mixture 3 (a new strategy), base 0 (new), then mixture 4 explained by the two
    lr = _learner([3, 0, 4], pure=[0, 1], weights=[[1, 0], [0, 1], [0.4, 0.6]],
                  decisions=["new strategy", "new strategy", "mixture"])
    got = f8.recovered_weights(lr, TRUTH)
    np.testing.assert_allclose(got[0], TRUTH[3])
    np.testing.assert_allclose(got[1], TRUTH[0])
    np.testing.assert_allclose(got[2], 0.4 * TRUTH[3] + 0.6 * TRUTH[0])


def test_closest_mixture_is_exact_inside_the_hull_and_positive_outside():
    assert f8.closest_mixture_l1(TRUTH[3], TRUTH[:2]) == pytest.approx(0, abs=1e-6)
    assert f8.closest_mixture_l1(TRUTH[2], TRUTH[:2]) == pytest.approx(2, abs=1e-6)  # skill 2 is unknown
    assert f8.closest_mixture_l1(TRUTH[4], TRUTH[:2]) > 0.9
    assert f8.closest_mixture_l1(TRUTH[0], np.zeros((0, 3))) == np.inf


def test_a_decision_is_right_when_it_matches_what_the_known_strategies_can_explain():
    # bases 0 and 1 arrive, then mixture 3 (explainable: a mixture is right), then base 2 wrongly
    # taken as a mixture, then mixture 4 as a new strategy (skill 2 still unknown: right)
    lr = _learner([0, 1, 3, 2, 4], pure=[0, 1, 4], weights=[[1, 0, 0]] * 5,
                  decisions=["new strategy", "new strategy", "mixture", "mixture", "new strategy"],
                  new_kl=[None, 3.0, None, 9.0, 2.0])  # arrival 3 trained a strategy and kept the mixture
    d = f8.decisions(lr, TRUTH, tol=0.1)
    assert d["trained"].tolist() == [False, True, False, True, True]
    assert d["right decision"].tolist() == ["new strategy", "new strategy", "mixture", "new strategy", "new strategy"]
    assert d["correct"].tolist() == [True, True, True, False, True]
    assert d["base"].tolist() == [True, True, False, True, False]


def test_the_scalability_runs_have_their_own_tag_and_arrival_count(monkeypatch):
    assert experiments.run_tag("inverted_pendulum", demos="scalability") == "inverted_pendulum_scalability"
    assert experiments.run_tag("inverted_pendulum", demos="diayn") == "inverted_pendulum"
    with pytest.raises(ValueError, match="'scalability'"):
        experiments.load_demos("inverted_pendulum", "other", "smoke")
    # the profile's arrivals: Scalability.max_demos for that set (None: all), Lifelong.max_demos otherwise
    sets = {"scalability": SimpleNamespace(n_demonstrations=7), "diayn": SimpleNamespace(n_demonstrations=10)}
    monkeypatch.setattr(experiments, "load_demos", lambda domain, demos, profile: sets[demos])
    monkeypatch.setattr(experiments, "lifelong_key", lambda *a: "k")
    from flair_lib.artifact.profiles import get_profile

    smoke = get_profile("smoke")
    arrivals = {demos: len(experiments._lifelong_run(smoke, experiments.LifelongSpec("inverted_pendulum", demos))[1])
                for demos in sets}
    assert arrivals == {"scalability": 7, "diayn": 3}  # smoke's Lifelong.max_demos: 3
