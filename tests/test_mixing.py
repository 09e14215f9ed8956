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


def test_the_mixing_phase_fits_each_prototype_to_its_labels_on_a_mixtures_states(prototypes):
    """What the mixing phase does (DAgger on Equation 1's labels at the states mixtures visit), as an effect
    with a margin over two training seeds: on the states a 50/50 mixture of the original prototypes visits
    (6 balls), each refitted prototype's mean absolute error to its own labels falls below two thirds of the
    original's. Measured (ratios, seeds 5 and 6): 0.49 / 0.38 and 0.27 / 0.23 with pinned kernels, 0.38 / 0.42
    and 0.30 / 0.27 with AVX-512 ones.

    Not the end-to-end claim at this budget: the 50/50 blend's tracking error after the phase is not
    reliably lower (pinned, 12 balls: 0.269 before, 0.207 to 0.474 after over six seeds, median ratio 1.00;
    with AVX-512 kernels the one seed the old test used came out worse, 0.550 against 0.471). Table 1's
    notebook measures that effect at the study's budget."""
    env, protos = prototypes
    policies, demos, data = ([p[i] for p in protos] for i in range(3))
    obs = np.random.default_rng(0).normal(size=(3, 17))
    original = policies[0].act(obs)
    eps = [strikes.play(env, mixing.mixture(policies, np.array([0.5, 0.5])), b) for b in range(300, 306)]
    states = np.concatenate([e["obs"] for e in eps])
    labels = [np.concatenate([mixing.relabel(e, demos, env.robot.max_delta)[k] for e in eps]) for k in range(2)]

    def error(pols):
        return np.array([np.mean(np.abs(p.act(states) - labels[k])) for k, p in enumerate(pols)])

    before = error(policies)
    for seed in (5, 6):
        mixed, hist = mixing.train_for_mixing(env, policies, demos, data, FIT,
                                              mixing.Mixing(rounds=2, rollouts=6, eval_episodes=0, epochs=600),
                                              seed=seed, progress=False)
        assert [h["round"] for h in hist] == [0, 1] and hist[1]["pairs"][0] > hist[0]["pairs"][0] > len(data[0][0])
        assert np.all(error(mixed) < 2 / 3 * before), (seed, error(mixed) / before)
        assert not np.allclose(mixed[0].act(obs), original)
    np.testing.assert_array_equal(policies[0].act(obs), original)  # copies were refitted, not the originals
