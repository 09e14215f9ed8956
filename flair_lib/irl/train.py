"""AIRL trained from demonstrations and cached (Single: one demonstration; Batch: several pooled).

The model is named by ``AIRL_VERSION``, its configuration, seed and the demonstrations' content;
training checkpoints and resumes (``flair_lib.rl.training``).
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from flair_lib.base import cache
from flair_lib.base.cache import declare_kind
from flair_lib.data.domains import get_domain
from flair_lib.irl.airl import AIRL, AIRLConfig
from flair_lib.rl import training

# Bump when the same config, seed and demonstrations would train another model (AIRL, TRPO, the
# rollouts included); tests/test_fingerprints.py fails until it is bumped.
AIRL_VERSION = declare_kind("airl", 2)  # 2: the model keeps its value baseline and fusion buffer
CHECKPOINT_EVERY = 10  # iterations between training checkpoints


def airl_key(domain: str, states: np.ndarray, actions: np.ndarray, cfg: AIRLConfig, seed: int) -> str:
    """The cache key of an AIRL model: its version, configuration, seed and demonstrations' content."""
    return cache.artefact_key("airl", AIRL_VERSION, {"domain": get_domain(domain), "config": cfg, "seed": seed},
                              [cache.arrays_sha256(states, actions)])


def train_airl(domain: str, states: np.ndarray, actions: np.ndarray, cfg: AIRLConfig, seed: int,
               progress: bool = True, label: str = "airl"):
    """``(model, history, built)``: AIRL on the given demonstration trajectories; cached with what
    FLAIR carries into MSRD (reward, shaping and value nets, fusion buffer)."""
    entry = cache.Entry("airl", airl_key(domain, states, actions, cfg, seed))
    model = AIRL(domain, states, actions, cfg, seed)

    def build(work):
        hist = training.run(model, cfg.iterations, work / "checkpoint.pt", every=CHECKPOINT_EVERY,
                            desc=f"{label} {domain}", progress=progress)
        fusion, cursor = model.fusion.tensors()
        return ({"policy": model.policy.state_dict(), "reward": model.disc.reward.state_dict(),
                 "shaping": model.disc.shaping.state_dict(), "value": model.trpo.value.state_dict(),
                 "fusion": fusion},
                {"history": hist, "config": asdict(cfg), "domain": domain, "fusion_cursor": cursor})

    tensors, meta, built = cache.load_or_build(entry, build)
    model.policy.load_state_dict(tensors["policy"])
    model.disc.reward.load_state_dict(tensors["reward"])
    model.disc.shaping.load_state_dict(tensors["shaping"])
    model.trpo.value.load_state_dict(tensors["value"])
    model.fusion.load_state({**tensors["fusion"], "cursor": meta["fusion_cursor"]})
    return model, meta["history"], built
