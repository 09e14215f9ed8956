"""Artefact identity: every kind of trained or recorded artefact, built at a tiny budget, must make
exactly what its fingerprint below records, at the version its producer declares.

Keys are made of declared versions, never of source text (``flair_lib.base.cache.artefact_key``), so a
change of behaviour that forgets its version bump would silently reuse stale cache entries. These
tests catch that: the recorded sha256 no longer matches and the message names the constant to bump.
After bumping it, record the new sha256 the failure prints. A fingerprint that moves only because
an upstream artefact changed (its key is one of the inputs, so the cache cannot mix them up) is
re-recorded at the same version. Fingerprints are exact float hashes of the pinned numerics
(``flair_lib.base.numerics``: AVX2 kernels, one torch thread), the same on any x86-64 machine; under
``FLAIR_NUMERICS=native`` or another pin they are not defined, and these tests skip.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from flair_lib import flair
from flair_lib.base import cache, numerics
from flair_lib.demos import diayn, selection
from flair_lib.flair.mixture import SearchConfig
from flair_lib.irl import train as airl_train
from flair_lib.irl.airl import AIRLConfig
from flair_lib.irl.msrd import MSRD, MSRD_VERSION, MSRDConfig
from flair_lib.rl import experts
from flair_lib.rl.experts import ExpertConfig
from flair_lib.rl.policies import GaussianMLPPolicy
from flair_lib.tabletennis import mixing, robot_airl, strike_policies, strikes, user_study

pytestmark = pytest.mark.skipif(numerics.mode() != "pinned",
                                reason=f"fingerprints are of the pinned numerics; this run's are {numerics.mode()}")

# kind -> (version constant, the version the fingerprint was recorded at, sha256)
FINGERPRINTS = {
    "expert/inverted_pendulum": ("flair_lib.rl.experts.EXPERT_VERSION", 2,
        "73dddeea9b945230e312f944cc642d2e6464949ce44a5f3124f91f6c26afe31b"),
    "expert/lunar_lander": ("flair_lib.rl.experts.EXPERT_VERSION", 2,
        "0fbb5ea3e9b427c8c100ed754a92bc5a7eb9d0c10ed3bd4bb0f5989cfb82a381"),
    "expert/bipedal_walker": ("flair_lib.rl.experts.EXPERT_VERSION", 2,
        "fe5c53ff0a00e111bab72f7f9625869465838378e9a59b2152baeb74ccbf49bd"),
    "skills": ("flair_lib.demos.diayn.SKILLS_VERSION", 1,
        "e4f3f62bff33383ef4fa47c2b45783508f491ed3e7eeffe94d6816b65987665e"),
    "set-diayn": ("flair_lib.demos.diayn.SET_VERSIONS['diayn']", 3,
        "eead4681df2dba9ba3cb3be3f7796fec28597295663ec055b2a648c4691553d7"),
    "set-test_set": ("flair_lib.demos.diayn.SET_VERSIONS['test_set']", 2,
        "32a27dbc2d30c8beacef7845680c45c7c290e16b705e4449205541e969254a2a"),
    "set-scalability": ("flair_lib.demos.diayn.SET_VERSIONS['scalability']", 2,
        "29d3c9482f4d3c9309ca6fe8dd01e0dc30577a81d2f39ae4e6f65e9f40ff0263"),
    "selection": ("flair_lib.demos.selection.SELECTION_VERSION", 1,
        "0e76ee08235c9003f904cae51e1f133c9cda2b19ad067ac47324294417858b23"),
    "airl": ("flair_lib.irl.train.AIRL_VERSION", 2,
        "d52f87bcf8cfd946c1b55a9128c7f1575fb480e374e8f60c5416043dcee8e8f3"),
    "msrd": ("flair_lib.irl.msrd.MSRD_VERSION", 2,
        "23fb2093304322ef072e7c115195b8436a87d19da3d2f6610a1c1ad61c390281"),
    "lifelong": ("flair_lib.flair.LIFELONG_VERSION", 2,
        "da72ea9113d0254f6aaa13b4c64b75e8ad517f55190ea3461c56578bef11b8e4"),
    "strike": ("flair_lib.tabletennis.strike_policies.STRIKE_VERSION", 2,
        "bb71e739999a565768f99abced8435d6297525bacd16c6f45fae9f5f343dc8a7"),
    "strike_mix": ("flair_lib.tabletennis.mixing.MIXING_VERSION", 1,
        "c203de73e2f676e84164983413180209d6a5b44266b5e77c596d347e41fafe2b"),
    "scratch": ("flair_lib.tabletennis.user_study.SCRATCH_VERSION", 1,
        "b0d31a18afa6d88ff5d6073554d27711d4134eb909aef2016afb26f0571c1984"),
    "baseline": ("flair_lib.flair.baselines.BASELINE_VERSION", 1,
        "0eb652862f2112f6f433c46a2fa276b126e6df36289f48cbbca4d39d8988d985"),
    "infogail": ("flair_lib.irl.infogail.INFOGAIL_VERSION", 1,
        "494f186e50bdb590fd68dfce4637e3cd23a8c7ed6d9fd83fe1a7dbeb85dfeb25"),
    "figure9_cases": ("flair_lib.artifact.studies.figure9_threshold_roc.CASES_VERSION", 1,
        "1f3630968cf90ea723867a34c2f9e9bc5d56ab07a70d1e957669035342f6bb76"),
    "table6_known_weights": ("flair_lib.artifact.studies.table6_bcd_ablation.KNOWN_WEIGHTS_VERSION", 1,
        "8e90c8369fa8b6184a0c0e47590115776a042449a02c9097fa75be51d41e4a3c"),
    "table6_fall": ("flair_lib.artifact.studies.table6_bcd_fall.FALL_VERSION", 1,
        "0edb0822d899c7ebd23558e7c3147abe95dda703f6a7be659462bd96152326b2"),
    "table2_search": ("flair_lib.artifact.studies.table2_mixture_optimisers.SEARCH_VERSION", 2,
        "982e91ac2f8b27cae33ce07e22fc02cff305ae4693c0f78c0852a7081d1eff48"),
    "tt_airl": ("flair_lib.tabletennis.robot_airl.TT_AIRL_VERSION", 1,
        "2e17f4b4b9df392465ea10d0cd7b07d6dd3adb0c06eac94bcce3baa1f6990323"),
}


def check(kind: str, version: int, digest: str) -> None:
    constant, recorded_version, recorded = FINGERPRINTS[kind]
    if version != recorded_version or not recorded:
        pytest.fail(f"{kind}: {constant} is {version}; record its fingerprint in tests/test_fingerprints.py: "
                    f'"{kind}": ("{constant}", {version}, "{digest}")')
    assert digest == recorded, (
        f"{kind}: the artefact changed (sha256 {digest}, recorded {recorded}) while {constant} stayed {version}: "
        f"bump {constant} (so that cached artefacts are remade) and record the new fingerprint")


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAIR_CACHE", str(tmp_path / "cache"))


TINY_EXPERT = ExpertConfig(iterations=2, episodes_per_iteration=2)
TINY_AIRL = AIRLConfig(iterations=2, episodes_per_iteration=2, fusion_size=20, fusion_steps=10)
TINY_SKILLS = diayn.SkillConfig(iterations=2, skills=2, episodes_per_skill=1, value_warmup=1, snapshot_every=1,
                                horizon=50)


def _ip_expert():
    return experts.train_expert("inverted_pendulum", TINY_EXPERT, seed=0, progress=False)[0]


def _skills():
    return diayn.train_skills("inverted_pendulum", TINY_SKILLS, seed=0, init=_ip_expert(), progress=False)


def _set_digest(ds) -> str:
    arrays = ds._arrays()
    return cache.arrays_sha256(*(arrays[k] for k in sorted(arrays)))


@pytest.mark.parametrize("domain", ["inverted_pendulum", "lunar_lander", "bipedal_walker"])
def test_expert(domain):
    policy, _, _ = experts.train_expert(domain, TINY_EXPERT, seed=0, progress=False)
    check(f"expert/{domain}", experts.EXPERT_VERSION, cache.tensors_sha256(policy.state_dict()))


def test_skills_and_the_sets_recorded_from_them():
    sk = _skills()
    tensors = {"skills": {str(k): p.state_dict() for k, p in enumerate(sk.policies)},
               "snapshots": {str(j): p.state_dict() for j, p in enumerate(sk.snapshots)}}
    check("skills", diayn.SKILLS_VERSION, cache.tensors_sha256(tensors))
    sets = {"diayn": diayn.record_demonstrations(sk, 2, seed=0, name="d", horizon=50,
                                                 succeeded=lambda r: r.sum(1) >= r.sum(1).mean(), retry_rounds=2),
            "test_set": diayn.record_test_set(sk, 1, seed=0, name="t", horizon=50),
            "scalability": diayn.record_scalability_set(sk, 2, 2, 1, seed=0, name="s", horizon=50)}
    for which, ds in sets.items():
        check(f"set-{which}", diayn.SET_VERSIONS[which], _set_digest(ds))
    rnd, exp_ret = experts.reference_returns("inverted_pendulum", _ip_expert(), 2, 0)
    chosen = selection.select_successful(sk, rnd, exp_ret, 0.5, 2, seed=0)
    check("selection", selection.SELECTION_VERSION, cache.arrays_sha256(np.array(chosen)))


def _ip_demos():
    return experts.expert_demonstrations("inverted_pendulum", _ip_expert(), 2, 1, seed=0, name="tiny")


def test_airl():
    states, actions = _ip_demos().transitions([0])
    model, _, _ = airl_train.train_airl("inverted_pendulum", states, actions, TINY_AIRL, seed=0, progress=False)
    tensors = {"policy": model.policy.state_dict(), "reward": model.disc.reward.state_dict(),
               "shaping": model.disc.shaping.state_dict(), "value": model.trpo.value.state_dict(),
               "fusion": model.fusion.tensors()[0]}
    check("airl", airl_train.AIRL_VERSION, cache.tensors_sha256(tensors))


def test_figure9_cases():
    from flair_lib.artifact.studies import figure9_threshold_roc as f9
    from flair_lib.flair.threshold import threshold_cases

    ds = experts.expert_demonstrations("inverted_pendulum", _ip_expert(), 3, 1, seed=0, name="tiny")
    demos = [ds.transitions([i]) for i in range(3)]
    pols = [GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(k)) for k in range(3)]
    cfg = flair.FlairConfig(airl=TINY_AIRL, msrd=MSRDConfig(), search=SearchConfig(batch=2, cap=4, epsilon=1.0))
    rows = threshold_cases("inverted_pendulum", demos, pols, cfg, pools=2, max_pool=2, seed=0)
    flat = [[r["demo"], *r["pool"], r["best mixture KL"], r["new strategy KL"], r["new is better"], r["episodes"]]
            for r in rows]
    check("figure9_cases", f9.CASES_VERSION, cache.arrays_sha256(np.array(sum(flat, []), dtype=np.float64)))


def test_table6_known_weights():
    from flair_lib.artifact.studies import table6_bcd_ablation as t6

    ds = _ip_demos()
    pols = [GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(k)) for k in range(2)]
    cfg = MSRDConfig(episodes_per_iteration=1, fusion_size=20, fusion_steps=10)
    demos = [ds.transitions([i]) for i in range(2)]
    out = t6.known_weights_arm("inverted_pendulum", cfg, pols, demos, np.eye(2), 2, seed=0)
    check("table6_known_weights", t6.KNOWN_WEIGHTS_VERSION, cache.arrays_sha256(out["r_S"], out["r_T + r_S"]))


def test_table6_fall():
    from dataclasses import replace

    from flair_lib.artifact.profiles import get_profile
    from flair_lib.artifact.studies import table6_bcd_fall as fall

    ds = _ip_demos()
    pols = [GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(k)) for k in range(2)]
    P = get_profile("smoke")
    P = replace(P, lifelong=replace(P.lifelong, eval_episodes=1))
    inputs = (pols, [ds.transitions([i]) for i in range(2)], np.eye(2))
    df = fall.fall_arm(P, "authors_table6", 1, inputs)
    check("table6_fall", fall.FALL_VERSION, cache.arrays_sha256(df[["return", "kl", "log_likelihood",
                                                                  "cosine_distance"]].to_numpy()))


def test_table2_search(monkeypatch):
    from dataclasses import replace

    from flair_lib.artifact.profiles import MixtureOptimisers, get_profile
    from flair_lib.artifact.studies import table2_mixture_optimisers as t2

    P = replace(get_profile("smoke"), mixture_optimisers=MixtureOptimisers(cap=6, seeds=1, batch=3))
    pols = [GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(k)) for k in range(2)]
    states = np.random.default_rng(0).normal(size=(50, 4))
    monkeypatch.setattr(t2, "inputs", lambda P: (pols, [("mixture 1", states, None)]))
    outs = [t2._search(P, name, 0, 0) for name in t2.SEARCHED]
    check("table2_search", t2.SEARCH_VERSION, cache.arrays_sha256(*[a for o in outs for a in (o.weights, o.kl)]))


def test_msrd():
    ds = _ip_demos()
    pols = [GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(k)) for k in range(2)]
    m = MSRD("inverted_pendulum", 4, 1, MSRDConfig(iterations=2, episodes_per_iteration=1, fusion_size=20,
                                                   fusion_steps=10), seed=0)
    for p in pols:
        m.add_strategy(p)
    m.set_demonstrations([ds.transitions([i]) for i in range(2)], np.eye(2), [0, 1])
    m.train()
    tensors = {"task": m.task.state_dict(), "strategy": m.strategy.state_dict(), "shaping": m.shaping.state_dict(),
               "policies": {str(j): p.state_dict() for j, p in enumerate(pols)}}
    check("msrd", MSRD_VERSION, cache.tensors_sha256(tensors))


def test_lifelong():
    cfg = flair.FlairConfig(airl=AIRLConfig(iterations=1, episodes_per_iteration=1, fusion_size=4, reward_l2=0.01),
                            msrd=MSRDConfig(iterations=1, episodes_per_iteration=1),
                            search=SearchConfig(batch=2, cap=4, epsilon=-1e9), start_msrd=2)
    learner = flair.run("inverted_pendulum", _ip_demos(), [1, 0], cfg, seed=0, progress=False)
    st = learner.state()
    tensors = {"strategies": {str(j): s for j, s in enumerate(st["strategies"])},
               "msrd": {"task": st["msrd"]["task"], **{f"s{j}": s for j, s in enumerate(st["msrd"]["strategy"])}},
               "weights": {str(j): torch.tensor(w) for j, w in enumerate(st["weights"])},
               "kl": {str(j): torch.tensor(r["kl"]) for j, r in enumerate(st["records"])}}
    check("lifelong", flair.LIFELONG_VERSION, cache.tensors_sha256(tensors))


TINY_WARM = strike_policies.WarmStart(epochs=20, augment_episodes=1, dagger_iterations=1, dagger_episodes=1,
                                      eval_episodes=1, tolerance=0.0)


def test_strike(monkeypatch):
    monkeypatch.setattr(strikes, "STRIKES", {"push": strikes.STRIKES["push"]})
    out = strike_policies.train_strikes(TINY_WARM, seed=0, demos_per_strike=1, max_launches=1, progress=False)
    check("strike", strike_policies.STRIKE_VERSION,
          cache.tensors_sha256({"policy": out["push"]["policy"].state_dict(),
                                "demo": {"q": torch.as_tensor(out["push"]["demo"].q)}}))


def test_strike_mix(monkeypatch):
    monkeypatch.setattr(strikes, "STRIKES", {n: strikes.STRIKES[n] for n in ("push", "slice")})
    trained = strike_policies.train_strikes(TINY_WARM, seed=0, demos_per_strike=1, max_launches=1, progress=False)
    mixed, _ = mixing.mixable_strikes(trained, TINY_WARM, mixing.Mixing(rounds=1, rollouts=3, eval_episodes=0,
                                                                        epochs=20), seed=0, progress=False)
    check("strike_mix", mixing.MIXING_VERSION, cache.tensors_sha256({n: p.state_dict() for n, p in mixed.items()}))


def _participant():
    from flair_lib.base.seeding import rng
    from flair_lib.tabletennis.environment import TableTennisEnv

    env, ik = TableTennisEnv(), strikes.IK()
    person = user_study.participants(1, rng(0, "fingerprint-person"))[0]
    return env, user_study.demonstrate(env, person, [0, 1], ik, rng(0, "fingerprint-demos"))


def test_participant_policies():
    env, eps = _participant()
    policy, _ = user_study.learn_from_scratch(env, eps, 0, TINY_WARM, seed=0)
    check("scratch", user_study.SCRATCH_VERSION, cache.tensors_sha256(policy.state_dict()))
    act, _ = robot_airl.airl_from_scratch(env, eps, 0, robot_airl.ScratchAIRL(episodes=2,
                                                                                            episodes_per_iteration=1),
                                                 seed=0)
    obs = np.stack([e["obs"][:10] for e in eps]).reshape(-1, 17)
    check("tt_airl", robot_airl.TT_AIRL_VERSION, cache.arrays_sha256(np.asarray(act(obs), dtype=np.float64)))


def test_baselines():
    from flair_lib.flair import baselines

    ds = _ip_demos()
    states, actions = ds.transitions([0])
    a = baselines.train_airl_baseline("inverted_pendulum", states, actions, TINY_AIRL, seed=0, progress=False)
    m, hist = baselines.train_msrd_baseline("inverted_pendulum", [ds.transitions([i]) for i in range(2)],
                                            MSRDConfig(iterations=2, episodes_per_iteration=1, fusion_size=20,
                                                       fusion_steps=10, bcd=False), TINY_AIRL, seed=0, progress=False)
    tensors = {"airl": {"policy": a.policy.state_dict(), "reward": a.reward_net.state_dict()},
               "msrd": {"task": m.task.state_dict(), "strategy": m.strategy.state_dict(),
                        "policies": {str(j): p.state_dict() for j, p in enumerate(m.policies)}},
               "likelihoods": {"airl": torch.tensor([h["log_likelihood"] for h in a.history]),
                               "msrd": torch.tensor([h["log_likelihoods"] for h in hist])}}
    check("baseline", baselines.BASELINE_VERSION, cache.tensors_sha256(tensors))


def test_infogail():
    from flair_lib.irl import infogail

    ds = _ip_demos()
    cfg = infogail.InfoGAILConfig(codes=2, iterations=2, episodes_per_iteration=2, disc_updates=2, posterior_updates=2,
                                  horizon=30)
    model, hist = infogail.train_infogail("inverted_pendulum", [ds.transitions([i]) for i in range(2)], cfg, seed=0,
                                          progress=False)
    tensors = {"policy": model.policy.state_dict(), "posterior": model.posterior.state_dict(),
               "returns": torch.tensor([h["return"] for h in hist])}
    check("infogail", infogail.INFOGAIL_VERSION, cache.tensors_sha256(tensors))
