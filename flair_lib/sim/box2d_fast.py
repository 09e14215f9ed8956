"""gymnasium's Lunar Lander and Bipedal Walker with less Python around the Box2D step, bit for bit.

A Box2D step of these domains is mostly Python, not physics (issue 47: in Bipedal Walker, numpy's
scalar ``np.clip`` took 13.5% of a step and the Python lidar callback 13%). These subclasses keep
gymnasium's models, physics, random streams and arithmetic, and change only how the step is computed:

- actions are clipped, signed and priced in one numpy call per step instead of one per component;
  the arithmetic is the same, with NumPy's own dtype rules (a float32 action prices its motors in
  float32, as gymnasium's scalar calls do);
- Bipedal Walker's ten lidar rays are intersected with the terrain's edges in a compiled float32 loop
  (numba) with Box2D's own formula (``b2EdgeShape::RayCast``, Box2D 2.3), not by ten ``world.RayCast``
  calls each calling back into Python for every fixture they pass. The nearest terrain hit is what
  Box2D's clipped ray search reports, so the fractions are the same floats;
- Lunar Lander draws the engines' two dispersion numbers in one call (the same stream) and takes
  scalar clips and square roots with Python's math (both correctly rounded in double).

``tests/test_box2d_fast.py`` compares every observation, reward and termination flag with gymnasium's
own ``step`` to the last bit; ``make bench`` measures the gain against gymnasium's step.
"""

from __future__ import annotations

import bisect
import math

import numba
import numpy as np
from gymnasium.envs.box2d import bipedal_walker as bw
from gymnasium.envs.box2d import lunar_lander as ll

# Box2D's ray ends for the ten lidar rays, as gymnasium computes them (in double, then cast to float32)
_LIDAR_SIN = np.array([math.sin(1.5 * i / 10.0) * bw.LIDAR_RANGE for i in range(10)])
_LIDAR_COS = np.array([math.cos(1.5 * i / 10.0) * bw.LIDAR_RANGE for i in range(10)])
_RAY_END = np.stack([_LIDAR_SIN, -_LIDAR_COS])  # (2, 10): p2 = p1 + this, in double
_F32 = np.float32
_SPEEDS = (bw.SPEED_HIP, bw.SPEED_KNEE, bw.SPEED_HIP, bw.SPEED_KNEE)  # the four joints' motor speeds


@numba.njit(cache=True, nogil=True)
def _lidar_kernel(px: float, py: float, edges: np.ndarray, lo: int, hi: int, ray_end: np.ndarray,
                  out: np.ndarray) -> None:
    """Box2D 2.3's ``b2EdgeShape::RayCast`` of each ray against edges lo..hi-1, in float32, keeping the
    nearest hit as ``b2World::RayCast`` does when the callback returns the fraction (1.0: no hit).

    Written as a compiled loop because the ten rays by a dozen edges are some 30 numpy calls a step,
    which cost as much as the ``world.RayCast`` calls they replace. Plain IEEE float32 arithmetic in
    Box2D's order, no fast-math: the same floats on any x86-64 processor."""
    p1x, p1y = np.float32(px), np.float32(py)
    for i in range(out.shape[0]):
        # p2 = p1 + ray in double, as gymnasium computes it, then cast to Box2D's float32
        dx = np.float32(px + ray_end[0, i]) - p1x
        dy = np.float32(py + ray_end[1, i]) - p1y
        best = np.float32(1.0)  # input.maxFraction, clipped to every hit reported
        for e in range(lo, hi):
            x1, y1, nx, ny = edges[0, e], edges[1, e], edges[2, e], edges[3, e]
            numerator = nx * (x1 - p1x) + ny * (y1 - p1y)
            denominator = nx * dx + ny * dy
            if denominator == 0:
                continue
            t = numerator / denominator
            if t < 0 or best < t:
                continue
            s = ((p1x + t * dx - x1) * edges[4, e] + (p1y + t * dy - y1) * edges[5, e]) / edges[6, e]
            if s < 0 or 1 < s:
                continue
            best = t
        out[i] = best


class FastBipedalWalker(bw.BipedalWalker):
    """``BipedalWalker-v3`` with the step of this module; same trajectories. The hardcore terrain (stumps,
    stairs and pits are polygons, not edges) takes gymnasium's own step."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._edges = None  # the new terrain's edges, read at the reset's own first step
        self._fractions = np.ones(10, _F32)
        return super().reset(seed=seed, options=options)

    def _terrain_edges(self) -> tuple[list[float], np.ndarray]:
        """The terrain's edges, left to right: their left x (a list, for bisect) and a (7, E) float32
        array of x1, y1, Box2D's unit normal nx, ny, the edge vector rx, ry and its squared length.
        Static bodies sit at the origin, unrotated, so local coordinates are world ones."""
        v = np.array([f.shape.vertices for body in self.terrain for f in body.fixtures], _F32)  # (E, 2, 2)
        v = v[np.argsort(v[:, :, 0].min(axis=1), kind="stable")]  # gymnasium lists them right to left
        x1, y1, x2, y2 = v[:, 0, 0], v[:, 0, 1], v[:, 1, 0], v[:, 1, 1]
        rx, ry = x2 - x1, y2 - y1
        nx, ny = ry, -rx  # b2Vec2 normal(e.y, -e.x); normal.Normalize()
        inv = _F32(1.0) / np.sqrt(nx * nx + ny * ny)
        return x1.tolist(), np.stack([x1, y1, nx * inv, ny * inv, rx, ry, rx * rx + ry * ry])

    def _lidar(self, px: float, py: float) -> list[float]:
        """The ten lidar fractions from the hull at (px, py), as Box2D's ray search reports them."""
        if self._edges is None:
            self._edges = self._terrain_edges()
        left, edges = self._edges
        # a ray reaches at most LIDAR_RANGE ahead: only edges near the hull can be hit (spares each side)
        lo = max(bisect.bisect_left(left, px) - 2, 0)
        hi = min(bisect.bisect_right(left, px + bw.LIDAR_RANGE) + 1, len(left))
        _lidar_kernel(px, py, edges, lo, hi, _RAY_END, self._fractions)
        return self._fractions.tolist()

    def step(self, action: np.ndarray):
        if self.hardcore:
            return super().step(action)
        assert self.hull is not None
        a = np.asarray(action)
        sign = np.sign(a).tolist()
        mag = np.minimum(np.abs(a), 1)  # np.clip(|a|, 0, 1) without np.clip's Python wrappers
        torque = (bw.MOTORS_TORQUE * mag).tolist()
        for j, joint in enumerate(self.joints):
            joint.motorSpeed = float(_SPEEDS[j] * sign[j])
            joint.maxMotorTorque = float(torque[j])

        self.world.Step(1.0 / bw.FPS, 6 * 30, 2 * 30)

        pos = self.hull.position
        vel = self.hull.linearVelocity
        px, py = pos[0], pos[1]
        fractions = self._lidar(px, py)
        if self.render_mode is not None:  # what gymnasium's callbacks hold after the rays, for render()
            for cb, f, sx, cy in zip(self.lidar, fractions, _LIDAR_SIN, _LIDAR_COS, strict=True):
                cb.fraction, cb.p1, cb.p2 = f, pos, (px + f * sx, py - f * cy)
        j0, j1, j2, j3 = self.joints
        state = [
            self.hull.angle,
            2.0 * self.hull.angularVelocity / bw.FPS,
            0.3 * vel.x * (bw.VIEWPORT_W / bw.SCALE) / bw.FPS,
            0.3 * vel.y * (bw.VIEWPORT_H / bw.SCALE) / bw.FPS,
            j0.angle,
            j0.speed / bw.SPEED_HIP,
            j1.angle + 1.0,
            j1.speed / bw.SPEED_KNEE,
            1.0 if self.legs[1].ground_contact else 0.0,
            j2.angle,
            j2.speed / bw.SPEED_HIP,
            j3.angle + 1.0,
            j3.speed / bw.SPEED_KNEE,
            1.0 if self.legs[3].ground_contact else 0.0,
            *fractions,
        ]
        self.scroll = pos.x - bw.VIEWPORT_W / bw.SCALE / 5
        shaping = 130 * px / bw.SCALE
        shaping -= 5.0 * abs(state[0])
        reward = 0
        if self.prev_shaping is not None:
            reward = shaping - self.prev_shaping
        self.prev_shaping = shaping
        for c in 0.00035 * bw.MOTORS_TORQUE * mag:  # numpy scalars, subtracted in turn as gymnasium does
            reward -= c
        terminated = False
        if self.game_over or px < 0:
            reward = -100
            terminated = True
        if px > (bw.TERRAIN_LENGTH - bw.TERRAIN_GRASS) * bw.TERRAIN_STEP:
            terminated = True
        if self.render_mode == "human":
            self.render()
        return np.array(state, dtype=np.float32), reward, terminated, False, {}


class FastLunarLander(ll.LunarLander):
    """``LunarLander-v3`` (continuous, no wind) with the step of this module; same trajectories.
    Other settings, and rendering (which adds particles), take gymnasium's own step."""

    def step(self, action: np.ndarray):
        if not self.continuous or self.enable_wind or self.render_mode is not None:
            return super().step(action)
        assert self.lander is not None, "You forgot to call reset()"
        # gymnasium's np.clip(action, -1, 1).astype(np.float64), in Python: clipping rounds nothing
        main, lateral = (min(max(x, -1.0), 1.0) for x in np.asarray(action).tolist())
        lander = self.lander
        angle = lander.angle
        tip = (math.sin(angle), math.cos(angle))
        side = (-tip[1], tip[0])
        # one call, the same two numbers as gymnasium's two calls of uniform(-1, 1)
        d0, d1 = (self.np_random.uniform(-1.0, +1.0, size=2) / ll.SCALE).tolist()

        m_power = 0.0
        if main > 0.0:
            m_power = (min(max(main, 0.0), 1.0) + 1.0) * 0.5  # np.clip of a float, in Python
            ox = tip[0] * (ll.MAIN_ENGINE_Y_LOCATION / ll.SCALE + 2 * d0) + side[0] * d1
            oy = -tip[1] * (ll.MAIN_ENGINE_Y_LOCATION / ll.SCALE + 2 * d0) - side[1] * d1
            pos = lander.position
            impulse_pos = (pos[0] + ox, pos[1] + oy)
            lander.ApplyLinearImpulse((-ox * ll.MAIN_ENGINE_POWER * m_power, -oy * ll.MAIN_ENGINE_POWER * m_power),
                                      impulse_pos, True)
        s_power = 0.0
        if abs(lateral) > 0.5:
            direction = 1.0 if lateral > 0 else -1.0
            s_power = min(max(abs(lateral), 0.5), 1.0)
            ox = tip[0] * d0 + side[0] * (3 * d1 + direction * ll.SIDE_ENGINE_AWAY / ll.SCALE)
            oy = -tip[1] * d0 - side[1] * (3 * d1 + direction * ll.SIDE_ENGINE_AWAY / ll.SCALE)
            pos = lander.position
            impulse_pos = (pos[0] + ox - tip[0] * 17 / ll.SCALE,
                           pos[1] + oy + tip[1] * ll.SIDE_ENGINE_HEIGHT / ll.SCALE)
            lander.ApplyLinearImpulse((-ox * ll.SIDE_ENGINE_POWER * s_power, -oy * ll.SIDE_ENGINE_POWER * s_power),
                                      impulse_pos, True)

        self.world.Step(1.0 / ll.FPS, 6 * 30, 2 * 30)

        pos = lander.position
        vel = lander.linearVelocity
        w, h = ll.VIEWPORT_W / ll.SCALE, ll.VIEWPORT_H / ll.SCALE
        state = [
            (pos.x - w / 2) / (w / 2),
            (pos.y - (self.helipad_y + ll.LEG_DOWN / ll.SCALE)) / (h / 2),
            vel.x * (w / 2) / ll.FPS,
            vel.y * (h / 2) / ll.FPS,
            lander.angle,
            20.0 * lander.angularVelocity / ll.FPS,
            1.0 if self.legs[0].ground_contact else 0.0,
            1.0 if self.legs[1].ground_contact else 0.0,
        ]
        reward = 0
        shaping = (
            -100 * math.sqrt(state[0] * state[0] + state[1] * state[1])
            - 100 * math.sqrt(state[2] * state[2] + state[3] * state[3])
            - 100 * abs(state[4])
            + 10 * state[6]
            + 10 * state[7]
        )
        if self.prev_shaping is not None:
            reward = shaping - self.prev_shaping
        self.prev_shaping = shaping
        reward -= m_power * 0.30
        reward -= s_power * 0.03
        terminated = False
        if self.game_over or abs(state[0]) >= 1.0:
            terminated = True
            reward = -100
        if not lander.awake:
            terminated = True
            reward = +100
        return np.array(state, dtype=np.float32), reward, terminated, False, {}
