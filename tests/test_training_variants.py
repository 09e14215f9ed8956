"""MSRD, BCD and AIRL as the authors trained them (issue 42, items 1-4): each a named option whose default is ours
and leaves every existing cache key as it was; each test shows the behaviour the option names."""

from __future__ import annotations

import dataclasses
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from flair_lib.base.cache import artefact_key, keyed_asdict
from flair_lib.irl.airl import AIRL, AIRLConfig, FusionBuffer, policy_logp
from flair_lib.irl.msrd import MSRD, OPTIONS, MSRDConfig
from flair_lib.rl.policies import GaussianMLPPolicy
from flair_lib.rl.trpo import TRPOConfig

H, D = 20, 4


def _policy(k: int) -> GaussianMLPPolicy:
    return GaussianMLPPolicy(D, 1, init_log_std=-1, generator=torch.Generator().manual_seed(k))


def _demo(k: int, n: int = 2) -> tuple[np.ndarray, np.ndarray]:
    g = np.random.default_rng(k)
    return (g.normal(k, 1, size=(n, H + 1, D)).astype(np.float32), g.normal(size=(n, H, 1)).astype(np.float32))


def _traj(k: int) -> SimpleNamespace:
    states, actions = _demo(100 + k, n=3)
    return SimpleNamespace(states=states, actions=actions, n=3)


def _msrd(cfg: MSRDConfig, k: int = 3) -> MSRD:
    m = MSRD("inverted_pendulum", D, 1, cfg, seed=0)
    for j in range(k):
        m.add_strategy(_policy(j))
    m.set_demonstrations([_demo(j) for j in range(k)], np.eye(k), list(range(k)))
    return m


def _params(net) -> list[torch.Tensor]:
    return [p.detach().clone() for p in net.parameters()]


def test_defaults_are_ours_and_keep_their_keys_and_the_presets_are_theirs():
    for cfg, names in ((MSRDConfig(), [n for n in OPTIONS if n != "l2"]), (AIRLConfig(), ["logp", "fusion_eviction"])):
        plain = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name not in names}
        assert not set(names) & set(keyed_asdict(cfg))
        assert artefact_key("x", 1, cfg) == artefact_key("x", 1, plain)
    m = MSRDConfig.authors()
    assert (m.bcd_optimiser, m.adam_state, m.bcd_others, m.bcd_loss, m.logp, m.fusion_eviction) == (
        "shared", "per_round", "one", "strategy", "behaviour", "keep_old")
    assert m.trpo == TRPOConfig.authors() and (m.strategy_lr, m.bcd_lr) == (1e-3, 1e-4)  # theirs: lr and lr / 10
    a = AIRLConfig.authors()
    assert (a.disc_lr, a.logp, a.fusion_eviction, a.trpo) == (1e-3, "behaviour", "keep_old", TRPOConfig.authors())
    assert artefact_key("x", 1, m) != artefact_key("x", 1, MSRDConfig())
    for name in OPTIONS:
        with pytest.raises(ValueError, match=name):
            MSRDConfig(**{name: "other"})
    with pytest.raises(ValueError, match="logp"):
        AIRLConfig(logp="stale")
    with pytest.raises(ValueError, match="fusion_eviction"):
        AIRLConfig(fusion_eviction="lifo")


def _bcd_step_sizes(optimiser: str) -> tuple[np.ndarray, MSRD]:
    """|change| / bcd_lr of strategy 0's reward weights over one BCD step after 10 discriminator steps."""
    m = _msrd(MSRDConfig(bcd_optimiser=optimiser, bcd_steps=1, fusion_size=4, fusion_steps=5))
    r = np.random.default_rng(0)
    for _ in range(10):
        m._disc_step(0, _traj(0), r)
    before = _params(m.strategy[0])
    m._bcd(0, r)
    moved = [(a.detach() - b).abs() for a, b in zip(m.strategy[0].parameters(), before, strict=True)]
    return torch.cat([x.flatten() for x in moved]).numpy() / m.cfg.bcd_lr, m


def test_a_shared_bcd_step_is_sized_by_the_discriminators_adam_moments():
    own, m_own = _bcd_step_sizes("own")
    shared, m_shared = _bcd_step_sizes("shared")
    # BCD's own, fresh Adam: a first step moves every weight with a gradient by the step size (Adam's sign step)
    np.testing.assert_allclose(own[own > 1e-3], 1.0, rtol=1e-2)
    # on the discriminator's Adam the step is lr * m/sqrt(v) of the moments that ten discriminator steps built
    assert abs(np.median(shared[shared > 0]) - 1.0) > 0.1
    assert not m_shared.bcd_opt[0].state and m_own.bcd_opt[0].state
    steps = {int(s["step"]) for p in m_shared.strategy[0].parameters() for s in [m_shared.strategy_opt[0].state[p]]}
    assert steps == {11}  # ten discriminator steps and the BCD step on one Adam


def test_bcd_others_one_takes_one_random_other_demonstration_per_step():
    for others, per_step in (("all", 2), ("one", 1)):
        m = _msrd(MSRDConfig(bcd_others=others, bcd_steps=4))
        calls = []
        real = m._mean_rewards
        # True: a term of the loss; False: the anchor, computed without gradients
        m._mean_rewards = lambda j, tau, calls=calls, real=real: (calls.append(torch.is_grad_enabled()),
                                                                  real(j, tau))[1]
        m._bcd(0, np.random.default_rng(0))
        assert calls.count(True) == 4 * per_step and calls.count(False) == 4  # one anchor each step


def test_the_table6_bcd_loss_adds_the_stopped_task_reward():
    m = _msrd(MSRDConfig(bcd_loss="with_task"))
    tau = torch.as_tensor(_demo(1)[0][0])
    with torch.no_grad():
        want = m.strategy[0](tau).mean() + m.task(tau).mean()
    torch.testing.assert_close(m._mean_rewards(0, tau), want)
    m.task.zero_grad()
    m._bcd(0, np.random.default_rng(0))
    assert all(p.grad is None or not p.grad.any() for p in m.task.parameters())  # r_T is not trained by BCD
    ours = _msrd(MSRDConfig())
    with torch.no_grad():
        torch.testing.assert_close(ours._mean_rewards(0, tau), ours.strategy[0](tau).mean())


def test_behaviour_logp_keeps_a_buffered_samples_log_probability_when_the_policy_changes():
    pol, states, actions = _policy(0), *_demo(3, n=2)
    buf = FusionBuffer(4, 5, D, 1, logp=True)
    with pytest.raises(ValueError, match="policy"):
        buf.add(states, actions, np.random.default_rng(0))
    buf.add(states, actions, np.random.default_rng(0), pol)
    s, a, _, stored = buf.sample(6, np.random.default_rng(1))
    s_t, a_t = torch.as_tensor(s), torch.as_tensor(a)
    with torch.no_grad():
        np.testing.assert_allclose(stored, pol.log_prob(s_t, a_t).numpy(), rtol=1e-6)
        for p in pol.parameters():
            p.add_(0.5)  # the policy moves on
        now = pol.log_prob(s_t, a_t).numpy()
    assert not np.allclose(stored, now)
    lp = policy_logp(pol, s_t, a_t, 2, stored[2:]).numpy()  # two rows scored now, four from the buffer
    np.testing.assert_allclose(lp[:2], now[:2], rtol=1e-6)
    np.testing.assert_array_equal(lp[2:], stored[2:])
    plain = FusionBuffer(4, 5, D, 1)
    plain.add(states, actions, np.random.default_rng(0))
    assert plain.sample(2, np.random.default_rng(0))[3] is None and "lp" not in plain.state()
    keeps = FusionBuffer(4, 5, D, 1, logp=True)
    with pytest.raises(ValueError, match="log-probabilities"):
        keeps.load_state(plain.state())
    keeps.load_state(buf.state())
    np.testing.assert_array_equal(keeps.lp[: keeps.size], buf.lp[: buf.size])


def test_airl_and_msrd_buffers_follow_logp_and_must_agree():
    states, actions = _demo(0)
    behaviour = AIRL("inverted_pendulum", states, actions, AIRLConfig(logp="behaviour", fusion_size=4), 0)
    assert behaviour.fusion.lp is not None
    current = AIRL("inverted_pendulum", states, actions, AIRLConfig(fusion_size=4), 0)
    assert current.fusion.lp is None
    m = MSRD("inverted_pendulum", D, 1, MSRDConfig(logp="behaviour"), seed=0)
    with pytest.raises(ValueError, match="logp"):
        m.add_strategy(current.policy, current)
    m.add_strategy(_policy(1))
    assert m.fusion[0].lp is not None


def _filled(eviction: str, adds: int, seed: int = 0) -> FusionBuffer:
    """A 5-trajectory buffer (2 steps each) after ``adds`` adds of 3 trajectories; each trajectory's states all
    equal its number (1, 2, ...), so a stored row says which trajectory it came from."""
    buf, r = FusionBuffer(5, 2, 1, 1, eviction=eviction), np.random.default_rng(seed)
    for i in range(adds):
        ids = np.arange(3 * i + 1, 3 * i + 4, dtype=np.float32)
        buf.add(np.broadcast_to(ids[:, None, None], (3, 5, 1)).copy(), np.zeros((3, 4, 1), np.float32), r)
    return buf


def _kept(buf: FusionBuffer) -> list[int]:
    rows = buf.s[: buf.size, 0].reshape(-1, 2)
    assert (rows[:, 0] == rows[:, 1]).all()  # a slot holds one trajectory's steps
    return sorted(int(x) for x in rows[:, 0])


def test_keep_old_eviction_drops_newer_trajectories_and_keeps_old_ones():
    assert _kept(_filled("fifo", 4)) == [8, 9, 10, 11, 12]  # the newest five
    assert _kept(_filled("keep_old", 1)) == [1, 2, 3] and _kept(_filled("fifo", 1)) == [1, 2, 3]
    survived = np.zeros(13)
    for seed in range(200):
        kept = _kept(_filled("keep_old", 4, seed))
        assert len(kept) == 5
        survived[kept] += 1
    # the authors' drop probability grows with the position in the list: of one add, the first trajectory stays
    # most often, and it outlives the newest add's (about 75% against 43% over 4,000 seeds; 5 s.d. margins at 200
    # seeds); with FIFO the first would never be kept
    assert survived[1] > survived[2] > survived[3] and survived[1] > 120 and survived[1] > survived[12] + 30
    # under capacity both keep everything in the same rows, so a run that never fills its buffer is the same
    a, b = _filled("keep_old", 1), _filled("fifo", 1)
    np.testing.assert_array_equal(a.s[: a.size], b.s[: b.size])


def test_keep_old_buffers_round_trip_and_must_agree_with_msrd():
    buf = _filled("keep_old", 3)
    back = FusionBuffer(5, 2, 1, 1, eviction="keep_old")
    back.load_state(buf.state())
    np.testing.assert_array_equal(back.order, buf.order)
    r1, r2 = np.random.default_rng(1), np.random.default_rng(1)
    ids = np.full((3, 5, 1), 99, np.float32)
    for b, r in ((buf, r1), (back, r2)):
        b.add(ids, np.zeros((3, 4, 1), np.float32), r)
    np.testing.assert_array_equal(back.s[: back.size], buf.s[: buf.size])
    with pytest.raises(ValueError, match="slot order"):
        FusionBuffer(5, 2, 1, 1, eviction="keep_old").load_state(_filled("fifo", 1).state())
    states, actions = _demo(0)
    fifo = AIRL("inverted_pendulum", states, actions, AIRLConfig(fusion_size=4), 0)
    with pytest.raises(ValueError, match="fusion_eviction"):
        MSRD("inverted_pendulum", D, 1, MSRDConfig(fusion_eviction="keep_old"), seed=0).add_strategy(fifo.policy, fifo)


def test_per_round_adam_state_starts_every_round_afresh():
    for state, want in (("kept", 2), ("per_round", 1)):
        m = _msrd(MSRDConfig(adam_state=state, bcd=False, disc_updates=1, iterations=1), k=2)
        m.iteration = lambda i, tag=0, m=m: (m.strategy_opt[0].zero_grad(),
                                             m.strategy[0](torch.ones(1, D)).sum().backward(),
                                             m.strategy_opt[0].step())
        m.train(tag=0)
        m.train(tag=1)
        first = next(iter(m.strategy[0].parameters()))
        assert int(m.strategy_opt[0].state[first]["step"]) == want


def test_policy_reward_task_pays_the_policies_the_task_reward_alone():
    for paid_by, strategy in (("combined", 0), ("task", None)):
        m = _msrd(MSRDConfig(policy_reward=paid_by, episodes_per_iteration=1, disc_updates=1, bcd_steps=1,
                             fusion_size=4, fusion_steps=5), k=2)
        seen = []  # what policy 0 was paid, and r_T (+ r_S_0) of its states at that moment
        m.trpo[0].update = lambda states, actions, rewards, generator, m=m, seen=seen, s=strategy: seen.append(
            (rewards, m.rewards(states[:, :-1], s)))
        m.trpo[1].update = lambda *a, **k: None
        m.iteration(0)
        np.testing.assert_array_equal(*seen[0])


def test_the_lifelong_trainings_change_only_what_they_name():
    from flair_lib.artifact import experiments

    ours = experiments.config_from_profile("inverted_pendulum", "quick")
    for name in experiments.TRAININGS:
        cfg = experiments.config_from_profile("inverted_pendulum", "quick", training=name)
        assert (cfg.search, cfg.rollouts, cfg.kl) == (ours.search, ours.rollouts, ours.kl)
        assert (cfg.msrd.iterations, cfg.msrd.bcd, cfg.airl.iterations, cfg.airl.reward_l2) == (
            ours.msrd.iterations, ours.msrd.bcd, ours.airl.iterations, ours.airl.reward_l2)
        assert (cfg == ours) == (name == "ours")
        assert (cfg.airl == ours.airl) == (not name.startswith("authors"))  # the other arms share AIRL strategies
    t6 = experiments.config_from_profile("inverted_pendulum", "quick", training="authors_table6")
    assert t6.msrd == replace(ours.msrd.as_authors(), bcd_loss="with_task") and t6.airl == ours.airl.as_authors()
    assert (t6.new_mixture_weights, t6.msrd_after) == ("zero_first_round", "every")  # their IP code
    ll = experiments.config_from_profile("lunar_lander", "quick", training="authors")
    assert (ll.new_mixture_weights, ll.msrd_after, ll.msrd.bcd_loss) == ("chosen", "new_or_last", "strategy")
    assert experiments.run_tag("inverted_pendulum", training="bcd_with_task") == \
        "inverted_pendulum_training_bcd_with_task"
    with pytest.raises(ValueError, match="training"):
        experiments.config_from_profile("inverted_pendulum", "quick", training="theirs")


def test_the_fall_probes_arms_are_trainings_and_only_the_controls_have_no_bcd():
    from flair_lib.artifact import experiments
    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.studies import table6_bcd_ablation as t6
    from flair_lib.artifact.studies import table6_bcd_fall as fall

    assert {training for training, _ in fall.ARMS.values()} <= set(experiments.TRAININGS)
    assert set(fall.ARM_TITLES) == {"untrained", *fall.ARMS}
    P = get_profile("quick")
    cfgs = {arm: fall.arm_config(P, arm) for arm in fall.ARMS}
    assert [arm for arm, c in cfgs.items() if not c.bcd] == ["without_bcd", "policy_on_task_no_bcd"]  # controls
    assert cfgs["with_bcd"] == t6._check_cfg(P, t6.IP, True)  # the known-weights check's own with-BCD arm
    assert len(set(cfgs.values())) == len(cfgs)  # seven different trainings
    with pytest.raises(ValueError, match="arms"):
        fall.compute(P, arms=["with_bdc"])


def _loop(monkeypatch, epsilon: float, **options):
    """A three-arrival lifelong run on IP with tiny budgets; what MSRD was given, round by round."""
    from flair_lib import flair
    from flair_lib.data import DemoSet
    from flair_lib.flair.mixture import SearchConfig
    from flair_lib.rl.policies import MixturePolicy
    from flair_lib.sim.rollout import rollout

    pols = [GaussianMLPPolicy(4, 1, init_log_std=-2, generator=torch.Generator().manual_seed(k)) for k in range(3)]
    tr = rollout("inverted_pendulum", MixturePolicy.for_candidates(pols, np.eye(3)), 3, 0)
    ds = DemoSet(name="t", domain="inverted_pendulum", observations=tr.observations,
                 next_observations=tr.next_observations, actions=tr.actions, demo_index=np.arange(3),
                 provenance={"source": "tests"})
    cfg = flair.FlairConfig(airl=AIRLConfig(iterations=1, episodes_per_iteration=1, fusion_size=4),
                            msrd=MSRDConfig(iterations=1, episodes_per_iteration=1, bcd_steps=1),
                            search=SearchConfig(batch=2, cap=2, epsilon=epsilon), start_msrd=1, **options)
    rounds = []
    real = MSRD.set_demonstrations
    monkeypatch.setattr(MSRD, "set_demonstrations", lambda self, demos, weights, pure: (
        rounds.append(np.array(weights)), real(self, demos, weights, pure)))
    monkeypatch.setattr(MSRD, "train", lambda self, tag=0, **k: rounds.append(("trained", tag)))
    learner = flair.run("inverted_pendulum", ds, [0, 1, 2], cfg, seed=0, progress=False)
    return learner, [r for r in rounds if isinstance(r, tuple)], [r for r in rounds if not isinstance(r, tuple)]


def test_msrd_after_new_or_last_skips_the_rounds_after_a_mixture_but_the_last(monkeypatch):
    from flair_lib import flair

    with pytest.raises(ValueError, match="msrd_after"):
        flair.FlairConfig(airl=AIRLConfig(), msrd=MSRDConfig(), search=None, msrd_after="sometimes")
    ours = flair.FlairConfig(airl=AIRLConfig(), msrd=MSRDConfig(), search=None)
    assert not {"msrd_after", "new_mixture_weights"} & set(keyed_asdict(ours))  # ours keeps its keys
    learner, trained, _ = _loop(monkeypatch, epsilon=1e9)  # every arrival after the first is a mixture
    assert [r["decision"] for r in learner.records] == ["new strategy", "mixture", "mixture"]
    assert [tag for _, tag in trained] == [0, 1, 2]  # ours: after every arrival
    learner, trained, _ = _loop(monkeypatch, epsilon=1e9, msrd_after="new_or_last")
    assert [tag for _, tag in trained] == [0, 2]  # the new strategy's arrival and the last one
    assert "msrd_episodes" not in learner.records[1] and "msrd_episodes" in learner.records[2]


def test_zero_first_round_gives_a_new_mixture_no_weight_in_the_round_after_it(monkeypatch):
    learner, _, ours = _loop(monkeypatch, epsilon=1e9)
    _, _, theirs = _loop(monkeypatch, epsilon=1e9, new_mixture_weights="zero_first_round")
    chosen = np.stack(learner.weights)
    assert chosen[1].sum() == pytest.approx(1.0)
    np.testing.assert_array_equal(ours[-1], chosen)
    np.testing.assert_array_equal(theirs[1], chosen[:2] * [[1], [0]])  # arrival 1's round: its row all zero
    np.testing.assert_array_equal(theirs[2][:2], chosen[:2])  # the next round has its weights
    assert not theirs[2][2].any()
