"""The experiment protocols that used to live in notebook cells, run outside any notebook."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from flair_lib.base.seeding import rng


def test_reference_returns_are_the_random_and_expert_means_of_their_own_streams():
    from flair_lib.rl.experts import random_return, reference_returns
    from flair_lib.rl.policies import GaussianMLPPolicy

    pol = GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(0))
    rnd, exp = reference_returns("inverted_pendulum", pol, 2, seed=3)
    assert rnd == random_return("inverted_pendulum", 2, 3)
    assert (rnd, exp) == reference_returns("inverted_pendulum", pol, 2, seed=3)
    assert exp != rnd


def test_threshold_cases_search_every_pool_of_the_other_strategies(tmp_path, monkeypatch):
    from flair_lib.data import DemoSet
    from flair_lib.flair import FlairConfig
    from flair_lib.flair.mixture import SearchConfig
    from flair_lib.flair.threshold import threshold_cases
    from flair_lib.irl.airl import AIRLConfig
    from flair_lib.irl.msrd import MSRDConfig
    from flair_lib.rl.policies import GaussianMLPPolicy, MixturePolicy
    from flair_lib.sim.rollout import rollout

    pols = [GaussianMLPPolicy(4, 1, init_log_std=-2, generator=torch.Generator().manual_seed(k)) for k in range(3)]
    tr = rollout("inverted_pendulum", MixturePolicy.for_candidates(pols, np.eye(3)), 3, 0)
    ds = DemoSet(name="t", domain="inverted_pendulum", observations=tr.observations,
                 next_observations=tr.next_observations, actions=tr.actions, demo_index=np.arange(3),
                 provenance={"source": "tests"})
    cfg = FlairConfig(airl=AIRLConfig(), msrd=MSRDConfig(), search=SearchConfig(batch=2, cap=4, epsilon=1.0))
    rows = threshold_cases("inverted_pendulum", [ds.transitions(i) for i in range(3)], pols, cfg, pools=2,
                           max_pool=2, seed=0)
    assert len(rows) == 3 * 2
    for r in rows:
        assert r["demo"] not in r["pool"] and 1 <= len(r["pool"]) <= 2
        assert r["episodes"] == (4 if len(r["pool"]) > 1 else 1) * cfg.rollouts  # no early stop: the cap
        assert r["new is better"] == (r["new strategy KL"] < r["best mixture KL"])
    assert rows == threshold_cases("inverted_pendulum", [ds.transitions(i) for i in range(3)], pols, cfg, 2, 2, 0)
    with pytest.raises(ValueError, match="one per demonstration"):
        threshold_cases("inverted_pendulum", [ds.transitions(0)], pols, cfg, 1, 1, 0)
    # interrupted in its fourth search, then resumed: the three cases saved are not searched again
    from flair_lib.flair import threshold

    real, calls, dying = threshold.search, [], [True]

    def dies_on_fourth(*a, **k):
        calls.append(1)
        if dying[0] and len(calls) == 4:
            raise KeyboardInterrupt
        return real(*a, **k)

    ck = tmp_path / "cases.pt"
    monkeypatch.setattr(threshold, "search", dies_on_fourth)
    with pytest.raises(KeyboardInterrupt):
        threshold_cases("inverted_pendulum", [ds.transitions(i) for i in range(3)], pols, cfg, 2, 2, 0, checkpoint=ck)
    calls.clear()
    dying[0] = False
    assert threshold_cases("inverted_pendulum", [ds.transitions(i) for i in range(3)], pols, cfg, 2, 2, 0,
                           checkpoint=ck) == rows
    assert len(calls) == 3  # only the three cases after the saved ones were searched


def test_the_questionnaire_rates_every_policy_repeats_times_in_a_shuffled_order():
    from flair_lib.tabletennis import strikes
    from flair_lib.tabletennis import user_study as us
    from flair_lib.tabletennis.environment import TableTennisEnv

    env = TableTennisEnv()
    person = us.participants(1, rng(0, "test-person"))[0]
    demos = us.demonstrate(env, person, [0], strikes.IK(), rng(0, "test-demos"))
    still = lambda obs: np.zeros(7)  # noqa: E731
    acts = {"a": still, "b": still}
    answers, seen = us.administer(env, person, acts, [demos[0]], 2, lambda j: 100 + j, rng(0, "q"))
    assert sorted(r["policy"] for r in answers) == ["a", "a", "b", "b"]
    assert [r["order"] for r in seen] == [0, 1, 2, 3]
    for r in answers:
        assert 6 <= r["strategy"] <= 30 and 4 <= r["task"] <= 20
        assert r["strategy"] + r["task"] == sum(
            (6 - r[f"item {i + 1}"]) if neg else r[f"item {i + 1}"] for i, (_, _, neg) in enumerate(us.ITEMS))
    again, _ = us.administer(env, person, acts, [demos[0]], 2, lambda j: 100 + j, rng(0, "q"))
    assert again == answers


def test_the_vision_protocol_measures_every_estimate_in_both_conditions():
    from flair_lib.tabletennis.tracking import ESTIMATES, error_table, tracking_study

    errors, ekf, examples = tracking_study([0])
    assert set(errors.condition) == {"without_outliers", "with_outliers"} == set(examples)
    assert set(errors.estimate) == set(ESTIMATES) and (errors.error_mm >= 0).all()
    assert len(ekf) == 2 and (ekf.detections > 0).all()
    table = error_table(errors)
    assert table.loc[("without_outliers", "ekf"), "rmse"] < table.loc[("without_outliers", "single"), "rmse"]
