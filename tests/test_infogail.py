"""InfoGAIL's mutual-information term: on two well-separated modes the posterior recovers them and the
generator reproduces both, one per code; without the term the codes collapse onto one behaviour."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from flair_lib.irl.infogail import InfoGAIL, InfoGAILConfig, LatentPolicy, with_code
from flair_lib.rl.policies import GaussianMLPPolicy
from flair_lib.sim.rollout import rollout

H = 60  # short episodes: the modes separate within them
MODES = (0.8, -0.8)  # a constant push right, a constant push left


def _constant(action: float) -> GaussianMLPPolicy:
    p = GaussianMLPPolicy(4, 1, init_log_std=-2.0)
    with torch.no_grad():
        for m in p.mean_net:
            if isinstance(m, torch.nn.Linear):
                m.weight.zero_()
                m.bias.zero_()
        p.mean_net[-1].bias.fill_(action)
    return p


@pytest.fixture(scope="module")
def two_modes():
    out = []
    for j, a in enumerate(MODES):
        t = rollout("inverted_pendulum", _constant(a), 4, np.random.SeedSequence([9, j]), horizon=H)
        out.append((t.states, t.actions))
    assert out[0][0][:, -1, 0].mean() > 0.5 > -0.5 > out[1][0][:, -1, 0].mean()  # the carts end far apart
    return out


def _mean_action_per_code(model: InfoGAIL) -> list[float]:
    return [float(rollout("inverted_pendulum", LatentPolicy(model.policy, np.full(4, c), 2), 4,
                          np.random.SeedSequence(5), horizon=H, deterministic=True).actions.mean()) for c in (0, 1)]


def _train(demos, info_weight: float) -> InfoGAIL:
    cfg = InfoGAILConfig(codes=2, iterations=40, episodes_per_iteration=6, horizon=H, info_weight=info_weight)
    m = InfoGAIL("inverted_pendulum", demos, cfg, seed=2)
    m.train()
    return m


def test_the_information_term_recovers_both_modes(two_modes):
    m = _train(two_modes, info_weight=1.0)
    codes = [m.assign(s, a) for s, a in two_modes]
    assert codes[0] != codes[1]
    acts = _mean_action_per_code(m)
    for code, mode in zip(codes, MODES, strict=True):
        assert np.sign(acts[code]) == np.sign(mode), (codes, acts)


def test_without_it_the_codes_collapse(two_modes):
    acts = _mean_action_per_code(_train(two_modes, info_weight=0.0))
    assert np.sign(acts[0]) == np.sign(acts[1]), acts  # one behaviour whatever the code


def test_codes_are_appended_per_environment_copy():
    obs = np.zeros((3, 5, 4), np.float32)
    out = with_code(obs, np.array([0, 2, 1]), 3)
    assert out.shape == (3, 5, 7) and (out[1, :, 4:] == [0, 0, 1]).all()
    pol = LatentPolicy(GaussianMLPPolicy(7, 1), np.array([0, 1]), 3)
    with pytest.raises(ValueError, match="codes are for 2"):
        pol.act(np.zeros((3, 4), np.float32))
