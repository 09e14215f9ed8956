"""Prototypical table-tennis strikes as "kinesthetic" demonstrations (supplementary §1.3).

A strike is a paddle path and a blade orientation around the ball's predicted interception point:
the paddle passes through that point at the predicted time, moving in the strike's direction with
its face tilted the strike's way. Inverse kinematics (damped least squares on MuJoCo's site Jacobian,
with a null-space pull towards the ready pose) turns the path into joint positions at 100 Hz, which is
what a person guiding the arm by hand would have recorded. Five noisy versions of each strike are
replayed on the simulated robot and the best is kept, as the paper did.

Status (issue 7, in progress). Five noisy demonstrations per strike (``DEMO_NOISE``) replayed on
three feeder launches (seeds 0-2), landed on the far side: push 15 of 15 (best of five: 3 of 3
launches), lob 3 of 15 (2 of 3), slice 1 of 15 (1 of 3), topspin 0 of 15. All but push are fragile:
a change of which camera frames fall in which physics step (same noise model) moved lob from 6 to 3,
topspin from 2 to 0 and slice from 0 to 1 landings. The arm is short for the hitting plane: 0.9 m
from the shoulder the blade can face the far side only in a small region, so the swings travel up and
across more than forward, and the EKF's interception (about 3 cm, 10 ms off when the swing is
planned) plus the PD loop's lag decide contact. Next: shape slice and topspin within the reachable
region, time-parametrise swings under joint-velocity limits, then the warm-start training of the
strike policies.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from .envs.table_tennis import HOME, SCENE, TableTennisEnv, arm_addresses
from .seeding import rng
from .vision import BallEKF

HIT_X = -1.45  # the plane in which the paddle meets the ball


@dataclass(frozen=True)
class Strike:
    """Paddle motion through the interception point: ``direction`` (x, z) of travel in the x-z plane,
    ``speed`` at contact (m/s), ``tilt`` of the blade normal above horizontal (rad; > 0 an open face),
    ``length`` of the path (m) split ``backswing`` before contact."""

    name: str
    direction: tuple[float, float]
    speed: float
    tilt: float
    length: float = 0.5
    backswing: float = 0.6


STRIKES = {
    "push": Strike("push", (1.0, 0.1), 0.7, 0.35, length=0.35),
    "slice": Strike("slice", (1.0, -0.4), 1.2, 0.6, length=0.4),
    "topspin": Strike("topspin", (0.6, 1.0), 1.3, 0.1, length=0.2),
    "lob": Strike("lob", (0.5, 1.0), 1.0, 0.9, length=0.4),
}


def interception(ekf: BallEKF, t0: float, horizon: float = 1.0, x_hit: float = HIT_X) -> tuple[np.ndarray, float]:
    """Where and when the EKF predicts the ball to cross ``x_hit`` (after its bounce): ``(p (3,), t)``."""
    f = copy.deepcopy(ekf)  # predict on a copy: the tracker itself goes on
    f.predict(t0)
    while f.t < t0 + horizon:
        prev = f.x.copy()
        f.predict(f.t + 0.002)
        if prev[0] > x_hit >= f.x[0]:
            a = (prev[0] - x_hit) / (prev[0] - f.x[0])
            return prev[:3] + a * (f.x[:3] - prev[:3]), f.t - 0.002 * (1 - a)
    raise ValueError("the ball does not reach the hitting plane within the horizon")


class IK:
    """Damped least-squares IK for the paddle's full pose: the centre's position and the blade's
    orientation (normal, and handle direction as close to ``handle`` as the normal allows); the one
    redundant degree of freedom is pulled towards ``HOME``. Steps are clamped so that consecutive
    waypoints stay on one branch of the solution (no joint-space jumps)."""

    def __init__(self, damping: float = 0.02, iterations: int = 100, null_gain: float = 0.05,
                 max_step: float = 0.05, handle: tuple[float, float, float] = (0.0, 0.0, -1.0)):
        self.model = mujoco.MjModel.from_xml_path(str(SCENE))
        self.data = mujoco.MjData(self.model)
        self.site = self.model.site("paddle_centre").id
        self.qadr, self.vadr, self.lo, self.hi = arm_addresses(self.model)
        self.damping, self.iterations, self.null_gain, self.max_step = damping, iterations, null_gain, max_step
        self.handle = np.asarray(handle, dtype=float)

    def frame(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Paddle centre (3,) and orientation (3, 3: columns handle, side, normal) at joints ``q``."""
        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site].copy(), self.data.site_xmat[self.site].reshape(3, 3).copy()

    def target_rotation(self, normal: np.ndarray) -> np.ndarray:
        n = normal / np.linalg.norm(normal)
        h = self.handle - (self.handle @ n) * n
        h /= np.linalg.norm(h)
        return np.stack([h, np.cross(n, h), n], axis=1)

    def solve(self, pos: np.ndarray, normal: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, float]:
        """Joint positions reaching ``pos`` with blade normal ``normal``; and the position error (m)."""
        q = np.array(q0, dtype=float)
        jp, jr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        r_des = self.target_rotation(normal)
        best = (np.inf, q.copy())  # joint limits can break the null-space motion: keep the best iterate
        for _ in range(self.iterations):
            p, r = self.frame(q)
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_jacSite(self.model, self.data, jp, jr, self.site)
            e_rot = 0.5 * sum(np.cross(r[:, i], r_des[:, i]) for i in range(3))
            e = np.concatenate([pos - p, e_rot])
            score = np.linalg.norm(e[:3]) + 0.1 * np.linalg.norm(e[3:])
            if score < best[0]:
                best = (score, q.copy())
            if np.linalg.norm(e[:3]) < 1e-4 and np.linalg.norm(e[3:]) < 1e-3:
                break
            j = np.vstack([jp[:, self.vadr], jr[:, self.vadr]])
            jjt = j @ j.T + self.damping**2 * np.eye(6)
            dq = j.T @ np.linalg.solve(jjt, e)
            dq += (np.eye(7) - j.T @ np.linalg.solve(jjt, j)) @ (self.null_gain * (HOME - q))
            q = np.clip(q + np.clip(dq, -self.max_step, self.max_step), self.lo, self.hi)
        q = best[1]
        return q, float(np.linalg.norm(pos - self.frame(q)[0]))


def blade_normal(tilt: float, yaw: float = 0.0) -> np.ndarray:
    """Facing the far side (+x), tilted up by ``tilt``."""
    return np.array([np.cos(tilt) * np.cos(yaw), np.cos(tilt) * np.sin(yaw), np.sin(tilt)])


def paddle_path(strike: Strike, p_hit: np.ndarray, t_hit: float, times: np.ndarray,
                offset: np.ndarray | None = None) -> np.ndarray:
    """Paddle-centre positions at ``times`` (T,) -> (T, 3): a straight segment through ``p_hit``
    (shifted by ``offset``) along the strike's direction, passed at ``speed`` around ``t_hit``,
    held at its ends."""
    d = np.array([strike.direction[0], 0.0, strike.direction[1]])
    d /= np.linalg.norm(d)
    before, after = strike.length * strike.backswing, strike.length * (1 - strike.backswing)
    s = np.clip(strike.speed * (times - t_hit), -before, after)  # arc length from the contact point
    centre = p_hit + (offset if offset is not None else 0.0)
    return centre + s[:, None] * d - 0.02 * d  # meet the ball 2 cm before the path's centre (a hit, not a graze)


@dataclass
class Demonstration:
    """One kinesthetic demonstration: joint positions at 100 Hz along the episode, ``q`` (T + 1, 7)."""

    strike: str
    q: np.ndarray
    ik_error: float  # worst paddle-position error of the IK along the path (m)


def ik_restarts(ik: IK, n: int, r: np.random.Generator) -> list[np.ndarray]:
    """``n`` random joint configurations inside 80% of the limits (IK starting points)."""
    return [r.uniform(0.8 * ik.lo, 0.8 * ik.hi) for _ in range(n)]


def min_jerk(tau: np.ndarray) -> np.ndarray:
    tau = np.clip(tau, 0.0, 1.0)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def plan(env: TableTennisEnv, strike: Strike, r: np.random.Generator | None = None, ik: IK | None = None,
         noise: tuple[float, float, float] = (0.0, 0.0, 0.0), plan_step: int = 15, blend_steps: int = 15
         ) -> Demonstration:
    """The joint trajectory of ``strike`` for the ball of the current episode (call right after
    ``reset``; the episode is used up). The demonstrator holds the ready pose while the tracker
    settles (``plan_step`` steps: right after the cameras first see the ball its velocity is a
    finite difference of noisy detections), predicts the interception, blends to the start of the
    swing (minimum jerk, ``blend_steps``) and swings. ``noise`` = (timing s, position m, tilt rad)
    standard deviations of a human demonstrator."""
    ik = ik or IK()
    r = r or rng(0, "strike-plan")
    start = env.q
    for _ in range(plan_step):
        env.step(np.zeros(7))
    p_hit, t_hit = interception(env.ekf, env.t)
    dt = 1.0 / env.robot.policy_hz
    times = env.t0 + dt * np.arange(env.robot.horizon + 1)
    t_hit = t_hit + r.normal(0, noise[0])
    path = paddle_path(strike, p_hit, t_hit, times, offset=r.normal(0, noise[1], 3))
    normal = blade_normal(strike.tilt + r.normal(0, noise[2]))
    # the contact pose first (the best of a few starts), then the path by continuation away from it,
    # backwards to the swing's start and forwards to its end: neighbouring waypoints stay on one branch
    k_hit = int(np.clip(np.searchsorted(times, t_hit), plan_step, len(times) - 1))
    starts = [start, HOME, *ik_restarts(ik, 6, r)]
    sols = [ik.solve(path[k_hit], normal, q0) for q0 in starts]
    good = [x for x in sols if x[1] < 0.005]  # of the accurate ones, the nearest to where the arm is
    q_hit, err_hit = (min(good, key=lambda x: np.abs(x[0] - start).max()) if good else min(sols, key=lambda x: x[1]))
    qs = np.tile(start, (len(times), 1)).astype(float)
    qs[k_hit], worst = q_hit, err_hit
    for order in (range(k_hit - 1, plan_step - 1, -1), range(k_hit + 1, len(times))):
        q = q_hit
        for k in order:
            q, err = ik.solve(path[k], normal, q)
            qs[k], worst = q, max(worst, err)
    w = min_jerk((np.arange(len(qs)) - plan_step) / blend_steps)[:, None]
    qs = start + w * (qs - start)  # hold, then blend into the swing
    return Demonstration(strike.name, qs, worst)


def replay(env: TableTennisEnv, demo: Demonstration, seed: int) -> tuple[dict, list]:
    """Run the demonstration on the robot: the action at step t is ``q_demo[t + 1] - q_t`` (the
    supplementary's Equation 1). Returns the strike's outcome and the (observation, action) pairs."""
    obs, _ = env.reset(seed=seed)
    pairs = []
    for t in range(env.robot.horizon):
        a = demo.q[t + 1] - env.q
        pairs.append((obs, a))
        obs, *_ = env.step(a)
    return env.outcome(), pairs


DEMO_NOISE = (0.01, 0.01, 0.03)  # a human demonstrator's timing (s), position (m) and tilt (rad) spread


def score(outcome: dict) -> tuple:
    """Order of preference for a replayed strike: landed on the far side, then over the net, then
    contact, then nearer the target spot."""
    dist = outcome["target_distance"]
    return (outcome["landed"], outcome["over_net"], outcome["contact"], -(dist if np.isfinite(dist) else 1e9))


def best_of_noisy(env: TableTennisEnv, strike: Strike, seed: int, n: int = 5,
                  noise: tuple[float, float, float] = DEMO_NOISE, ik: IK | None = None
                  ) -> tuple[Demonstration, list[dict]]:
    """``n`` noisy kinesthetic demonstrations of ``strike`` for the feeder launch ``seed``, each
    replayed on the robot; the best (``score``) is kept, as the paper did. Returns it and every
    replay's outcome."""
    ik = ik or IK()
    r = rng(seed, "strike-noise", strike.name)
    demos, outcomes = [], []
    for _ in range(n):
        env.reset(seed=seed)
        demos.append(plan(env, strike, r, ik, noise))
        outcomes.append(replay(env, demos[-1], seed)[0])
    best = max(range(n), key=lambda i: score(outcomes[i]))
    return demos[best], outcomes
