"""Strike policies: the warm-start phases, the mixture and the episode player."""

import numpy as np
import pytest
import torch

from flair_lib.base.seeding import torch_generator
from flair_lib.tabletennis import strikes
from flair_lib.tabletennis.environment import TableTennisEnv
from flair_lib.tabletennis.strike_policies import StrikePolicy, WarmStart, mixture, play, warm_start

TINY = WarmStart(epochs=20, augment_episodes=1, dagger_iterations=1, dagger_episodes=1, eval_episodes=1,
                 tolerance=0.0)


@pytest.fixture(scope="module")
def push():
    env = TableTennisEnv()
    env.reset(seed=0)
    return env, strikes.plan(env, strikes.STRIKES["push"])


def test_policy_shapes():
    p = StrikePolicy((64, 64), torch_generator(0, "t"))
    assert p.act(np.zeros(17)).shape == (7,) and p.act(np.zeros((5, 17))).shape == (5, 7)
    assert [m.out_features for m in p.net if isinstance(m, torch.nn.Linear)] == [64, 64, 7]


def test_mixture_is_the_weighted_sum_of_actions_and_checks_its_weights():
    a, b = (StrikePolicy((8,), torch_generator(0, k)) for k in "ab")
    obs = np.random.default_rng(0).normal(size=(3, 17))
    np.testing.assert_allclose(mixture([a, b], [0.9, 0.1])(obs), 0.9 * a.act(obs) + 0.1 * b.act(obs))
    with pytest.raises(ValueError, match="weights"):
        mixture([a, b], [0.5, 0.6])


def test_replay_through_play_is_the_demonstration(push):
    env, demo = push
    ep = play(env, None, 0, demo, beta=1.0)
    out, pairs = strikes.replay(env, demo, seed=0)
    assert ep["outcome"]["landed"] == out["landed"]
    np.testing.assert_allclose(ep["obs"], np.array([o for o, _ in pairs]))
    # Equation 1: the executed action is the label (where it is inside the action bound)
    inside = np.abs(ep["actions"]) < env.robot.max_delta
    np.testing.assert_allclose(ep["actions"][inside], ep["labels"][inside])


def test_warm_start_runs_the_three_phases_and_is_deterministic(push):
    env, demo = push
    launches = lambda k: 100 + k  # noqa: E731
    p1, h1, (obs, lab) = warm_start(env, demo, 0, launches, TINY, seed=3, progress=False)
    p2, h2, _ = warm_start(env, demo, 0, launches, TINY, seed=3, progress=False)
    assert [h["phase"] for h in h1] == ["bc", "augmented bc", "dagger"]
    assert sum(h["kept"] for h in h1) == 1
    assert h1[0]["pairs"] == env.robot.horizon and h1[-1]["pairs"] == 3 * env.robot.horizon
    assert h1[-1]["episodes"] == 3 * TINY.eval_episodes + TINY.augment_episodes + TINY.dagger_episodes
    assert h1 == h2
    assert obs.shape == (h1[-1]["pairs"], 17) and lab.shape == (h1[-1]["pairs"], 7)
    obs = np.random.default_rng(1).normal(size=(4, 17))
    np.testing.assert_array_equal(p1.act(obs), p2.act(obs))
