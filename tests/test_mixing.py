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
    """The effect, not one seed's sign: over three training seeds the median tracking error of the 50/50
    blend (12 balls) falls by at least 20%. Measured: 0.398 -> 0.207 / 0.278 / 0.208 with pinned kernels,
    0.437 -> 0.596 / 0.227 / 0.223 with AVX-512 ones (one seed worse: a single seed's comparison flips with
    the kernels' last bits); median ratio 0.52 under both."""
    env, protos = prototypes
    policies, demos, data = ([p[i] for p in protos] for i in range(3))
    obs = np.random.default_rng(0).normal(size=(3, 17))
    original = policies[0].act(obs)
    half, balls = np.array([[0.5, 0.5]]), list(range(300, 312))
    before = np.mean([r["stray_rad"] for r in mixing.blend_tracking(env, policies, demos, half, balls)])
    after = []
    for seed in (5, 6, 7):
        mixed, hist = mixing.train_for_mixing(env, policies, demos, data, FIT,
                                              mixing.Mixing(rounds=2, rollouts=6, eval_episodes=0, epochs=600),
                                              seed=seed, progress=False)
        assert [h["round"] for h in hist] == [0, 1] and hist[1]["pairs"][0] > hist[0]["pairs"][0] > len(data[0][0])
        after.append(np.mean([r["stray_rad"] for r in mixing.blend_tracking(env, mixed, demos, half, balls)]))
        assert not np.allclose(mixed[0].act(obs), original)
    assert np.median(after) < 0.8 * before, (before, after)
    np.testing.assert_array_equal(policies[0].act(obs), original)  # copies were refitted, not the originals
