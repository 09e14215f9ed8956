"""Frames of a policy in a domain, for the book (gymnasium's ``rgb_array`` rendering).

MuJoCo renders headless with ``MUJOCO_GL=egl`` (set here if unset); Box2D draws with pygame.
Rendering steps a single gymnasium environment, so it is for pictures only, never for data.
"""

from __future__ import annotations

import os

import numpy as np
import torch

from flair_lib.sim import envs


def frames(domain: str, policy, seed: int, times: list[int], deterministic: bool = True) -> list[np.ndarray]:
    """RGB frames ``(height, width, 3)`` of one episode of ``policy`` at the given steps."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    env = envs.make(domain, render_mode="rgb_array")
    g = torch.Generator().manual_seed(seed)
    out, wanted = [], set(times)
    try:
        obs, _ = env.reset(seed=seed)
        for t in range(max(times) + 1):
            if t in wanted:
                out.append(env.render())
            a = policy.act(np.asarray(obs, np.float32)[None], g, deterministic=deterministic)[0]
            obs, *_ = env.step(a)
    finally:
        env.close()
    return out


def strip(images: list[np.ndarray], crop: tuple[slice, slice] | None = None) -> np.ndarray:
    """Frames side by side (optionally cropped), one image."""
    if crop is not None:
        images = [im[crop] for im in images]
    return np.concatenate(images, axis=1)
