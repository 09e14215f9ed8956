"""The simulated participants and their questionnaire."""

import numpy as np
import pytest

from flair_lib.base.seeding import rng
from flair_lib.tabletennis import user_study as us


def test_items_are_the_papers_ten_with_the_negative_ones_reverse_coded():
    assert len(us.ITEMS) == 10
    assert [i + 1 for i, (_, _, neg) in enumerate(us.ITEMS) if neg] == [4, 5, 6, 9, 10]
    assert [c for _, c, _ in us.ITEMS] == ["strategy"] * 6 + ["task"] * 4
    best = np.array([5, 5, 5, 1, 1, 1, 5, 5, 1, 1])  # full agreement with every positive item
    assert us.score(best) == (30, 20) and us.score(6 - best) == (6, 4)
    with pytest.raises(ValueError, match="1-5"):
        us.score(np.zeros(10, int))


def test_respondent_answers_follow_what_they_see():
    r = rng(0, "t")
    good = np.mean([us.score(us.respond(1.0, 1.0, 0.0, r)) for _ in range(200)], axis=0)
    bad = np.mean([us.score(us.respond(0.0, 0.0, 0.0, r)) for _ in range(200)], axis=0)
    assert good[0] > 27 and good[1] > 18 and bad[0] < 9 and bad[1] < 6
    style_only = np.mean([us.score(us.respond(0.0, 1.0, 0.0, r)) for _ in range(200)], axis=0)
    assert style_only[0] > 27 and style_only[1] < 6  # the two components are answered separately


def test_participants_are_seeded_blends():
    a, b = us.participants(5, rng(1, "p")), us.participants(5, rng(1, "p"))
    assert a == b
    for p in a:
        assert np.isclose(sum(p.weights), 1.0) and p.strike.speed > 0 and p.strike.length > 0
        assert np.isclose(np.hypot(*p.strike.direction), 1.0)


def test_observed_style_is_one_for_ones_own_path_and_falls_with_distance():
    path = np.zeros((101, 3))
    ep = {"outcome": {"contact": True, "over_net": True, "landed": True, "target_distance": 0.0},
          "paddle": path}
    assert us.observe(ep, [ep])["u_style"] == pytest.approx(1.0) and us.observe(ep, [ep])["u_task"] == 1.0
    far = us.observe({**ep, "paddle": path + 0.1}, [ep])
    assert far["u_style"] == pytest.approx(np.exp(-np.sqrt(3)), rel=1e-6)


def _swing(speed: float = 2.0, tilt: float = 0.2, wobble: float = 0.0, rise: float = 0.0, spin: float = 10.0,
           apex: float = 0.3) -> dict:
    """A straight paddle swing along (1, 0, ``rise``) peaking at ``speed`` m/s, the blade tilted by
    ``tilt``, with an optional 25 Hz ``wobble`` (m) across it (jerk)."""
    t = np.arange(101) * us.DT
    s = speed * 0.5 * (t - np.sin(2 * np.pi * t) / (2 * np.pi))  # speed * sin^2(pi t) along the line
    u = np.array([1.0, 0.0, rise]) / np.hypot(1.0, rise)
    path = s[:, None] * u + np.outer(wobble * np.sin(2 * np.pi * 25 * t), [0.0, 1.0, 0.0])
    normal = np.tile([np.cos(tilt), 0.0, np.sin(tilt)], (101, 1))
    return {"paddle": path, "blade_normal": normal,
            "outcome": {"contact": True, "over_net": True, "landed": True, "target_distance": 0.0, "spin": spin,
                        "apex": apex}}


def test_the_descriptor_respondent_reads_speed_tilt_and_jerk():
    own = _swing()
    d = us.descriptors(own)
    assert d["speed"] == pytest.approx(2.0, rel=1e-2) and d["tilt"] == pytest.approx(0.2)
    np.testing.assert_allclose(d["direction"], [1, 0, 0], atol=1e-6)
    # spread of the two prototypes: speed 1 m/s, tilt 0.2 rad, spin 5 rad/s, apex 0.1 m
    scales = us.descriptor_scales([_swing(1.0, 0.0, rise=-0.2, spin=5.0, apex=0.2),
                                   _swing(3.0, 0.4, rise=0.2, spin=15.0, apex=0.4)])
    assert dict(scales)["speed"] == pytest.approx(1.0, rel=1e-2) and dict(scales)["tilt"] == pytest.approx(0.2)
    resp = us.Respondent(style="descriptors", descriptor_scales=scales)
    assert us.observe(own, [own], resp)["u_style"] == pytest.approx(1.0)
    # one prototype-spread faster: of five descriptors (spin and apex equal), D = sqrt(1/5)
    assert us.observe(_swing(3.0), [own], resp)["u_style"] == pytest.approx(np.exp(-np.sqrt(0.2)), rel=2e-2)
    jerky = us.observe(_swing(wobble=0.002), [own], resp)["u_style"]
    assert jerky < 0.5 * us.observe(own, [own], resp)["u_style"]
    with pytest.raises(ValueError, match="descriptor_scales"):
        us.Respondent(style="descriptors")


def _participant_demos(n: int = 2) -> tuple:
    """The robot and one simulated participant's ``n`` replayed demonstrations."""
    from flair_lib.tabletennis import strikes
    from flair_lib.tabletennis.environment import TableTennisEnv

    env, ik = TableTennisEnv(), strikes.IK()
    person = us.participants(1, rng(0, "test-person"))[0]
    return env, us.demonstrate(env, person, list(range(n)), ik, rng(0, "test-demos"))


def test_participant_policies_are_cached_by_their_demonstrations(tmp_path, monkeypatch):
    from flair_lib.tabletennis.robot_airl import ScratchAIRL, airl_from_scratch, episode_arrays
    from flair_lib.tabletennis.strike_policies import WarmStart

    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))
    env, eps = _participant_demos()
    states, actions = episode_arrays(eps)
    assert states.shape == (2, 101, 17) and actions.shape == (2, 100, 7)
    assert np.array_equal(states[:, -1], states[:, -2])  # the last next-state is the last state repeated
    cfg = WarmStart(epochs=20, augment_episodes=1, dagger_iterations=1, dagger_episodes=1, eval_episodes=1)
    p1, h1 = us.learn_from_scratch(env, eps, 0, cfg, seed=5)
    from flair_lib.tabletennis import robot_airl, strike_policies

    def no_training(*args, **kwargs):
        raise AssertionError("trained again: the cache entry was not used")

    monkeypatch.setattr(strike_policies, "warm_start", no_training)
    p2, h2 = us.learn_from_scratch(env, eps, 0, cfg, seed=5)  # from the cache
    assert h1 == h2 and h1[-1]["episodes"] == 5  # 1 + 1 + 1 + 1 + 1: evaluations, replay, DAgger
    np.testing.assert_array_equal(p1.act(states[0, :5]), p2.act(states[0, :5]))
    assert len(list((tmp_path / "cache" / "scratch").iterdir())) >= 1
    budget = ScratchAIRL(episodes=2, episodes_per_iteration=1)
    a1, g1 = airl_from_scratch(env, eps, 0, budget, seed=5)
    monkeypatch.setattr(robot_airl.TableTennisAIRL, "fit", no_training)
    a2, g2 = airl_from_scratch(env, eps, 0, budget, seed=5)  # from the cache
    assert len(g1) == 2 and g1[-1]["episodes"] == 2 and g1 == g2
    assert a1(states[0, 0]).shape == (7,)
    np.testing.assert_array_equal(a1(states[0, :5]), a2(states[0, :5]))
    monkeypatch.undo()
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))
    eps[0]["demo"].q[50, 0] += 0.01  # other demonstrations: another entry, trained anew
    us.learn_from_scratch(env, eps, 0, cfg, seed=5)
    assert len(list((tmp_path / "cache" / "scratch").glob("*.lock"))) == 2


def test_airl_from_scratch_on_the_robot_is_deterministic():
    from flair_lib.tabletennis.robot_airl import ScratchAIRL, TableTennisAIRL

    env, eps = _participant_demos()
    cfg = ScratchAIRL(episodes=2, episodes_per_iteration=1).config()
    runs = []
    for _ in range(2):
        model = TableTennisAIRL(env, eps, lambda k: 100 + k, cfg, seed=3)
        hist = model.fit()
        runs.append(model.reward(eps[0]["obs"]))
    assert len(hist) == 2 and model.k == 2
    np.testing.assert_array_equal(runs[0], runs[1])
    with pytest.raises(ValueError, match="episodes"):
        ScratchAIRL(episodes=1, episodes_per_iteration=5)


def test_the_shared_mixtures_are_flairs_own_candidates_one_hot_first():
    from flair_lib.artifact.studies.table1_user_study import shared_mixtures

    w = shared_mixtures(4, 7, seed=3)
    np.testing.assert_array_equal(w[:4], np.eye(4))
    assert w.shape == (7, 4) and np.allclose(w.sum(1), 1.0) and (w >= 0).all() and (w[4:].max(1) < 1).all()
    np.testing.assert_array_equal(w, shared_mixtures(4, 7, seed=3))


def test_a_practised_participant_keeps_a_strike_only_if_most_demonstrations_land():
    from flair_lib.tabletennis import strikes
    from flair_lib.tabletennis.environment import TableTennisEnv

    env, ik = TableTennisEnv(), strikes.IK()
    person, eps, tried = us.practised_participant(0, lambda k: rng(0, "practised-test", k), env, [0, 1], ik,
                                                  rng(0, "practised-demos"), max_draws=3)
    landed = sum(e["outcome"]["landed"] for e in eps)
    assert 1 <= tried <= 3 and len(eps) == 2 and (landed > 1 or tried == 3)
    assert person.index == 0 and np.isclose(sum(person.weights), 1.0)


def test_a_user_study_needs_three_participants_for_its_anova():
    from flair_lib.artifact.profiles import UserStudy

    with pytest.raises(ValueError, match="variant_participants: expected at least 3"):
        UserStudy(variant_participants=2)
