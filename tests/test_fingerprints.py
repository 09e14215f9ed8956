"""Artefact identity: every kind of trained or recorded artefact, built at a tiny budget, must make
exactly what its fingerprint below records, at the version its producer declares.

Keys are made of declared versions, never of source text (``flair_lib.base.cache.artefact_key``), so a
change of behaviour that forgets its version bump would silently reuse stale cache entries. These
tests catch that: the recorded sha256 no longer matches and the message names the constant to bump.
After bumping it, record the new sha256 the failure prints. Fingerprints are exact float hashes,
taken on this project's machines (2-core x86_64, one torch thread); another CPU may need them
recorded anew.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from flair_lib import flair
from flair_lib.base import cache
from flair_lib.demos import diayn
from flair_lib.flair.mixture import SearchConfig
from flair_lib.irl import train as airl_train
from flair_lib.irl.airl import AIRLConfig
from flair_lib.irl.msrd import MSRD, MSRD_VERSION, MSRDConfig
from flair_lib.rl import experts
from flair_lib.rl.experts import ExpertConfig
from flair_lib.rl.policies import GaussianMLPPolicy
from flair_lib.tabletennis import robot_airl, strike_policies, strikes, user_study

# kind -> (version constant, the version the fingerprint was recorded at, sha256)
FINGERPRINTS = {
    "expert/inverted_pendulum": ("flair_lib.rl.experts.EXPERT_VERSION", 1,
        "5c0a77a044b7daa832173ecf24cef5d1d6ecb362440845d5c6c577f58b65ad0c"),
    "expert/lunar_lander": ("flair_lib.rl.experts.EXPERT_VERSION", 1,
        "9b0c630b7c04ef5f29959b786726703f792ff0b2309ac2423c20bed0528d8c35"),
    "expert/bipedal_walker": ("flair_lib.rl.experts.EXPERT_VERSION", 1,
        "5183aba1a340d80d8057a07d9411f187c74f980119108798b47c32a3cea5f850"),
    "skills": ("flair_lib.demos.diayn.SKILLS_VERSION", 1,
        "a8974d2f5c1a3b2b444d919a3841cb8762c2207e6710b216b04b8ff08c9a7821"),
    "set-diayn": ("flair_lib.demos.diayn.SET_VERSIONS['diayn']", 1,
        "7a5d0da1d12237bd87e75a87a7276a8880a94c713699361a52dd74a9cefd4e5f"),
    "set-test_set": ("flair_lib.demos.diayn.SET_VERSIONS['test_set']", 1,
        "2aaf76cacc4aa5c1c8addfc76c4168c0dee582a81f57216a085854fa2bb42433"),
    "set-scalability": ("flair_lib.demos.diayn.SET_VERSIONS['scalability']", 1,
        "49385b4c97bd53efe863950d9f5e1b1c3d1bbe8bbb055793972aa2805f2304d7"),
    "airl": ("flair_lib.irl.train.AIRL_VERSION", 1,
        "354205037357a78ef7a946df04fa02691ae0ffae87cc4ca2be2fce35550dd548"),
    "msrd": ("flair_lib.irl.msrd.MSRD_VERSION", 1,
        "2b1e357b838111921a8aedfd809ddcb2861ef45339d0e8f75cb21887c370d843"),
    "lifelong": ("flair_lib.flair.LIFELONG_VERSION", 1,
        "8d9e89c87cc6ea1ac74277dd1ded19050d43d444e7e2f43a65f8a6a08fe164cf"),
    "strike": ("flair_lib.tabletennis.strike_policies.STRIKE_VERSION", 1,
        "c15d4954789816cfdffe1e1eeb73c9581a21d16831fa1900943c60eb2d56163c"),
    "scratch": ("flair_lib.tabletennis.user_study.SCRATCH_VERSION", 1,
        "8cf732a75694cce6da692d76bbbfc429bbd671d9f78396c6625f7a04feca3cd8"),
    "tt_airl": ("flair_lib.tabletennis.robot_airl.TT_AIRL_VERSION", 1,
        "a98fd463183162127537ee0b05883ceca31c13c4d2317e49079c9091fc291019"),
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
    sets = {"diayn": diayn.record_demonstrations(sk, 2, seed=0, name="d", horizon=50),
            "test_set": diayn.record_test_set(sk, 1, seed=0, name="t", horizon=50),
            "scalability": diayn.record_scalability_set(sk, 2, 2, 1, seed=0, name="s", horizon=50)}
    for which, ds in sets.items():
        check(f"set-{which}", diayn.SET_VERSIONS[which], _set_digest(ds))


def _ip_demos():
    return experts.expert_demonstrations("inverted_pendulum", _ip_expert(), 2, 1, seed=0, name="tiny")


def test_airl():
    states, actions = _ip_demos().transitions([0])
    model, _, _ = airl_train.train_airl("inverted_pendulum", states, actions, TINY_AIRL, seed=0, progress=False)
    tensors = {"policy": model.policy.state_dict(), "reward": model.disc.reward.state_dict(),
               "shaping": model.disc.shaping.state_dict()}
    check("airl", airl_train.AIRL_VERSION, cache.tensors_sha256(tensors))


def test_msrd():
    ds = _ip_demos()
    pols = [GaussianMLPPolicy(4, 1, generator=torch.Generator().manual_seed(k)) for k in range(2)]
    m = MSRD("inverted_pendulum", pols, [ds.transitions([i]) for i in range(2)], np.eye(2), [0, 1],
             MSRDConfig(iterations=2, episodes_per_iteration=1), seed=0)
    for i in range(2):
        m.iteration(i)
    tensors = {"task": m.task.state_dict(), "strategy": m.strategy.state_dict(), "shaping": m.shaping.state_dict(),
               "policies": {str(j): p.state_dict() for j, p in enumerate(pols)}}
    check("msrd", MSRD_VERSION, cache.tensors_sha256(tensors))


def test_lifelong():
    cfg = flair.FlairConfig(airl=AIRLConfig(iterations=1, episodes_per_iteration=1, fusion_size=4),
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
