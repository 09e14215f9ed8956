"""The mixing phase: prototypes trained to be mixed track the joint-space blend of their demonstrations."""

import numpy as np
import pytest

from flair_lib.tabletennis import mixing, strikes
from flair_lib.tabletennis.environment import TableTennisEnv
from flair_lib.tabletennis.strike_policies import WarmStart, warm_start

FIT = WarmStart(epochs=300, augment_episodes=2, dagger_iterations=1, dagger_episodes=2, eval_episodes=1,
                tolerance=0.0)


@pytest.fixture(scope="module")
def prototypes():
    env = TableTennisEnv()
    out = []
    for k, name in enumerate(("push", "topspin")):
        env.reset(seed=k)
        demo = strikes.plan(env, strikes.STRIKES[name])
        policy, _, data = warm_start(env, demo, k, lambda j, k=k: 1000 * (k + 1) + j, FIT, seed=5, progress=False)
        out.append((policy, demo, data))
    return env, out


def test_the_blend_and_the_labels_are_each_prototypes_own_equation_1(prototypes):
    env, protos = prototypes
    demos = [d for _, d, _ in protos]
    np.testing.assert_allclose(mixing.blend(demos, np.array([0.25, 0.75])), 0.25 * demos[0].q + 0.75 * demos[1].q)
    ep = strikes.play(env, None, 7, demos[0], beta=1.0)
    own, other = mixing.relabel(ep, demos, env.robot.max_delta)
    np.testing.assert_allclose(own, ep["labels"])  # on its own replay, a prototype's labels are the replay's
    assert np.abs(other).max() <= env.robot.max_delta and not np.allclose(other, own)
    assert mixing.stray(ep, demos[0].q) < mixing.stray(ep, demos[1].q)


def test_a_50_50_mixture_tracks_the_blend_closer_after_the_mixing_phase(prototypes):
    env, protos = prototypes
    policies, demos, data = ([p[i] for p in protos] for i in range(3))
    obs = np.random.default_rng(0).normal(size=(3, 17))
    original = policies[0].act(obs)
    mixed, hist = mixing.train_for_mixing(env, policies, demos, data, FIT,
                                          mixing.Mixing(rounds=2, rollouts=6, eval_episodes=0, epochs=600), seed=5,
                                          progress=False)
    assert [h["round"] for h in hist] == [0, 1] and hist[1]["pairs"][0] > hist[0]["pairs"][0] > len(data[0][0])
    half, balls = np.array([[0.5, 0.5]]), [300, 301, 302, 303]
    before = np.mean([r["stray_rad"] for r in mixing.blend_tracking(env, policies, demos, half, balls)])
    after = np.mean([r["stray_rad"] for r in mixing.blend_tracking(env, mixed, demos, half, balls)])
    assert after < before
    np.testing.assert_array_equal(policies[0].act(obs), original)  # copies were refitted, not the originals
    assert not np.allclose(mixed[0].act(obs), original)
