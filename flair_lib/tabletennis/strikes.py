"""Prototypical table-tennis strikes as "kinesthetic" demonstrations (supplementary §1.3).

A strike is a paddle path and a blade orientation around the ball's predicted interception point:
the paddle passes through that point at the predicted time, moving in the strike's direction with
its face tilted the strike's way. Inverse kinematics (damped least squares on MuJoCo's site Jacobian,
with a null-space pull towards the ready pose) turns the path into joint positions at 100 Hz, which is
what a person guiding the arm by hand would have recorded. Five noisy demonstrations of each strike,
each on its own ball, are replayed on the simulated robot and the best is kept, as the paper did.

One demonstration meets new balls with a fixed swing, so it lands less often on them than on its
own ball; the ``table_tennis_strikes`` notebook measures both (its "demo replay" rows). Measured
while building this: with the earlier re-plan schedule (steps 15 and 30, inside the tracker's
bounce transient) a push demonstration replayed on 20 new launches landed 8 times, with
``REPLAN_STEPS`` 18. Before the swing was planned as key poses joined in joint space, and before
the position loop interpolated its targets, the paddle lagged its plan by 4-8 cm.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from flair_lib.base.seeding import rng
from flair_lib.tabletennis.environment import HOME, SCENE, TableTennisEnv, arm_addresses
from flair_lib.tabletennis.vision import BallEKF

HIT_X = -1.45  # the plane in which the paddle meets the ball
# when the demonstrator re-plans (policy steps): around the bounce (step ~28) the EKF's prediction is
# off by ~5 cm, so no re-plan falls inside it (book/settings.md)
REPLAN_STEPS = (15, 25, 40)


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

    @property
    def unit(self) -> np.ndarray:
        """The direction of travel as a unit 3-vector (x, 0, z)."""
        d = np.array([self.direction[0], 0.0, self.direction[1]])
        return d / np.linalg.norm(d)


# the slice's 0.3 m path and topspin's 0.3 rad tilt are the values that land (book/settings.md)
STRIKES = {
    "push": Strike("push", (1.0, 0.1), 0.7, 0.35, length=0.35),
    "slice": Strike("slice", (1.0, -0.8), 1.8, 0.5, length=0.3),
    "topspin": Strike("topspin", (0.6, 1.0), 1.8, 0.3, length=0.2),
    "lob": Strike("lob", (0.3, 1.0), 1.6, 0.65, length=0.4),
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


def prediction_error(env: TableTennisEnv, launches: list[int], steps: tuple[int, ...]) -> np.ndarray:
    """How far ``interception``'s prediction, made after each of ``steps`` policy steps, is from the
    ball's true crossing of the hitting plane: ``(len(launches), len(steps), 3)`` errors in (y m, z m,
    t s); NaN where the tracker had no estimate. The arm holds its ready pose and the paddle's
    collisions are off during these episodes (restored afterwards), so the ball flies through."""
    g = env.model.geom("paddle").id
    saved = env.model.geom_contype[g], env.model.geom_conaffinity[g]
    env.model.geom_contype[g] = env.model.geom_conaffinity[g] = 0
    out = np.full((len(launches), len(steps), 3), np.nan)
    try:
        for i, launch in enumerate(launches):
            env.reset(seed=launch)
            preds = {}
            for s in range(max(steps) + 1):
                if s in steps and env.ekf.x is not None:
                    p, t = interception(env.ekf, env.t)
                    preds[s] = (p[1], p[2], t - env.t0)
                env.step(np.zeros(7))
            while env.ball[0] > HIT_X:  # fly on to the plane (at 100 Hz, then interpolate)
                env.step(np.zeros(7))
            tr = np.array(env.truth)
            j = int(np.argmax(tr[:, 1] <= HIT_X))
            a = (tr[j - 1, 1] - HIT_X) / (tr[j - 1, 1] - tr[j, 1])
            c = tr[j - 1] + a * (tr[j] - tr[j - 1])
            truth = np.array([c[2], c[3], c[0] - env.t0])
            for k, s in enumerate(steps):
                if s in preds:
                    out[i, k] = np.array(preds[s]) - truth
    finally:
        env.model.geom_contype[g], env.model.geom_conaffinity[g] = saved
    return out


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

    def joint_velocity(self, q: np.ndarray, v: np.ndarray, damping: float = 0.05) -> np.ndarray:
        """Joint velocity (7,) that moves the paddle centre at ``v`` (3,) without turning the blade:
        the damped pseudo-inverse of the site Jacobian at ``q``."""
        jp, jr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        self.frame(q)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_jacSite(self.model, self.data, jp, jr, self.site)
        j = np.vstack([jp[:, self.vadr], jr[:, self.vadr]])
        return j.T @ np.linalg.solve(j @ j.T + damping**2 * np.eye(6), np.concatenate([v, np.zeros(3)]))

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
            c = np.cross(r.T, r_des.T)  # the three columns' cross products in one call (np.cross is slow on 3-vectors)
            e_rot = 0.5 * (c[0] + c[1] + c[2])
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


def hermite(q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray, tau: np.ndarray,
            duration: float) -> np.ndarray:
    """Cubic Hermite segment in joint space: positions at ``tau`` in [0, 1] (T,) -> (T, 7), from
    (``q0``, ``v0``) to (``q1``, ``v1``), velocities in rad/s over ``duration`` s."""
    t = np.clip(tau, 0.0, 1.0)[:, None]
    h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
    return h00 * q0 + h10 * duration * v0 + h01 * q1 + h11 * duration * v1


@dataclass
class Demonstration:
    """One kinesthetic demonstration: joint positions at 100 Hz along the episode, ``q`` (T + 1, 7)."""

    strike: str
    q: np.ndarray
    ik_error: float  # worst paddle-position error of the IK at the key poses (m)
    t_hit: float = float("nan")  # planned contact, seconds after the episode's start


def ik_restarts(ik: IK, n: int, r: np.random.Generator) -> list[np.ndarray]:
    """``n`` random joint configurations inside 80% of the limits (IK starting points)."""
    return [r.uniform(0.8 * ik.lo, 0.8 * ik.hi) for _ in range(n)]


def _key_poses(ik: IK, strike: Strike, p_hit: np.ndarray, normal: np.ndarray, q_near: np.ndarray,
               r: np.random.Generator) -> tuple[np.ndarray, ...]:
    """IK at the backswing, contact and follow-through points: ``(q_back, q_hit, qd_hit, q_end, err)``."""
    before, after = strike.length * strike.backswing, strike.length * (1 - strike.backswing)
    sols = [ik.solve(p_hit, normal, q0) for q0 in (q_near, HOME, *ik_restarts(ik, 6, r))]
    good = [x for x in sols if x[1] < 0.005]  # of the accurate ones, the nearest to where the arm is
    q_hit, err = min(good, key=lambda x: np.abs(x[0] - q_near).max()) if good else min(sols, key=lambda x: x[1])
    q_back, e_back = ik.solve(p_hit - before * strike.unit, normal, q_hit)
    q_end, e_end = ik.solve(p_hit + after * strike.unit, normal, q_hit)
    return q_back, q_hit, ik.joint_velocity(q_hit, strike.speed * strike.unit), q_end, max(err, e_back, e_end)


def _swing(times: np.ndarray, knots: list[tuple[float, np.ndarray, np.ndarray]]) -> np.ndarray:
    """Joint positions at ``times`` through ``knots`` = [(t, q, qd), ...], Hermite between them and
    held after the last."""
    qs = np.tile(knots[0][1], (len(times), 1)).astype(float)
    for (ta, qa, va), (tb, qb, vb) in zip(knots[:-1], knots[1:], strict=True):
        sel = (times >= ta) & (times <= tb)
        qs[sel] = hermite(qa, va, qb, vb, (times[sel] - ta) / (tb - ta), tb - ta)
    qs[times > knots[-1][0]] = knots[-1][1]
    return qs


def plan(env: TableTennisEnv, strike: Strike, r: np.random.Generator | None = None, ik: IK | None = None,
         noise: tuple[float, float, float] = (0.0, 0.0, 0.0), replan_steps: tuple[int, ...] = REPLAN_STEPS,
         earliest_backswing: float = 0.25) -> Demonstration:
    """The joint trajectory of ``strike`` for the ball of the current episode (call right after
    ``reset``; the episode is used up).

    The swing is three key poses from IK (backswing, contact, follow-through) joined by cubic
    Hermite segments in joint space: at rest at the backswing, at the contact pose at the predicted
    time with the joint velocity J^+ v that moves the paddle at the strike's speed and direction, at
    rest again at the end. Three IK solves instead of one per waypoint: a Cartesian path solved
    point by point jumped IK branches after contact (0.25 rad in one 10 ms step) and needed more
    torque than the arm has. The demonstrator starts towards the backswing at once, aiming at the
    feeder's line (y = 0: the EKF's first lateral prediction is off by up to 0.95 m), and re-plans
    from the current pose and velocity after each of ``replan_steps`` (``REPLAN_STEPS``: outside
    the filter's bounce transient); the backswing is reached no earlier than ``earliest_backswing`` s (waiting for
    the settled prediction left 0.1 s to get there, and the shoulder saturated).
    ``noise`` = (timing s, position m, tilt rad) standard deviations of a human demonstrator."""
    ik = ik or IK()
    r = r or rng(0, "strike-plan")
    dt = 1.0 / env.robot.policy_hz
    times = dt * np.arange(env.robot.horizon + 1)  # seconds since the episode's start
    d_time, d_pos, d_tilt = r.normal(0, noise[0]), r.normal(0, noise[1], 3), r.normal(0, noise[2])
    normal = blade_normal(strike.tilt + d_tilt)
    before, after = strike.length * strike.backswing, strike.length * (1 - strike.backswing)
    start, zero = env.q, np.zeros(7)

    def knots(q_near, lateral=True):
        p_hit, t_hit = interception(env.ekf, env.t)
        p_hit[1] *= lateral
        t_hit = t_hit - env.t0 + d_time
        p_hit = p_hit + d_pos - 0.02 * strike.unit  # meet it 2 cm early: a hit, not a graze
        q_back, q_hit, qd_hit, q_end, err = _key_poses(ik, strike, p_hit, normal, q_near, r)
        t_back = max(t_hit - 2 * before / strike.speed, earliest_backswing)  # rest -> v covers length at v / 2
        return [(t_back, q_back, zero), (t_hit, q_hit, qd_hit), (t_hit + 2 * after / strike.speed, q_end, zero)], \
            err, t_hit

    done = 0
    while env.ekf.x is None:  # the tracker has not started yet: hold still
        env.step(zero)
        done += 1
    plan_knots, err, t_hit = knots(start, lateral=False)
    qs = _swing(times, [(times[done], start, zero), *plan_knots])
    for step in (s for s in replan_steps if s > done):
        for k in range(done, step):
            env.step(qs[k + 1] - env.q)
        done = step
        if env.ekf.x is None:  # the tracker is restarting: keep the plan
            continue
        t_p, v_p = times[step], (qs[step + 1] - qs[step - 1]) / (2 * dt)
        plan_knots, err, t_hit = knots(plan_knots[1][1])
        later = times >= t_p
        qs[later] = _swing(times[later], [(t_p, qs[step], v_p), *[k for k in plan_knots if k[0] > t_p + dt]])
    return Demonstration(strike.name, np.clip(qs, ik.lo, ik.hi), err, t_hit)


def play(env: TableTennisEnv, act: Callable[[np.ndarray], np.ndarray] | None, launch: int,
         demo: Demonstration | None = None, beta: float = 0.0, noise: float = 0.0,
         r: np.random.Generator | None = None) -> dict:
    """One episode on feeder launch ``launch``: observations (T, 17), joint positions (T + 1, 7),
    executed actions (T, 7), the Equation 1 labels (T, 7) if ``demo`` is given, the paddle path
    (T + 1, 3), the blade's normal (T + 1, 3) and the strike's outcome. The executed action is
    ``beta * label + (1 - beta) * act(obs)`` plus Gaussian ``noise`` (rad, from ``r``): ``beta = 1``
    replays the demonstration, ``beta = 0`` is the policy alone, in between DAgger's mixture of the two."""
    obs, _ = env.reset(seed=launch)
    site = env.model.site("paddle_centre").id
    o, q, a, lab, paddle = [obs], [env.q], [], [], [env.data.site_xpos[site].copy()]
    normal = [env.data.site_xmat[site].reshape(3, 3)[:, 2].copy()]  # the blade's normal: the paddle's z axis
    for t in range(env.robot.horizon):
        label = demo.q[t + 1] - env.q if demo is not None else None
        step = (beta * label if beta else 0.0) + ((1 - beta) * act(obs) if beta < 1 else 0.0)
        if noise:
            step = step + r.normal(0.0, noise, 7)
        a.append(step), lab.append(label)
        obs, *_ = env.step(step)
        o.append(obs), q.append(env.q), paddle.append(env.data.site_xpos[site].copy())
        normal.append(env.data.site_xmat[site].reshape(3, 3)[:, 2].copy())
    ep = {"obs": np.array(o[:-1]), "q": np.array(q), "actions": np.array(a), "paddle": np.array(paddle),
          "blade_normal": np.array(normal), "outcome": env.outcome()}
    if demo is not None:  # labels beyond the action bound cannot be executed: taught as the bound
        ep["labels"] = np.clip(np.array(lab), -env.robot.max_delta, env.robot.max_delta)
    return ep


def replay(env: TableTennisEnv, demo: Demonstration, seed: int) -> tuple[dict, list]:
    """Run the demonstration on the robot: the action at step t is ``q_demo[t + 1] - q_t`` (the
    supplementary's Equation 1). Returns the strike's outcome and the (observation, action) pairs."""
    ep = play(env, None, seed, demo, beta=1.0)
    return ep["outcome"], list(zip(ep["obs"], ep["actions"], strict=True))


DEMO_NOISE = (0.01, 0.01, 0.03)  # a human demonstrator's timing (s), position (m) and tilt (rad) spread


def score(outcome: dict) -> tuple:
    """Order of preference for a replayed strike: landed on the far side, then over the net, then
    contact, then nearer the target spot."""
    dist = outcome["target_distance"]
    return (outcome["landed"], outcome["over_net"], outcome["contact"], -(dist if np.isfinite(dist) else 1e9))


def best_of_noisy(env: TableTennisEnv, strike: Strike, launches: Sequence[int],
                  noise: tuple[float, float, float] = DEMO_NOISE, ik: IK | None = None, replays: int = 1
                  ) -> tuple[Demonstration, int, list[dict]]:
    """One noisy kinesthetic demonstration of ``strike`` per feeder launch in ``launches`` (the paper's
    five: each meets its own ball, as a person's five demonstrations do), each replayed on the robot;
    the best is kept, as the paper did. With ``replays`` = 1 a demonstration is replayed on its own
    ball and ranked by ``score``. With more, it is also replayed on ``replays`` - 1 new balls, the
    same for every demonstration, as a replay on a real robot meets a new ball. It is then ranked by
    the share of all its replays that landed (``replays_landed``), then by its own ball's score: this
    keeps a demonstration that works for the feeder and not only for its own ball. (All five used
    to be planned for one ball; when that ball was far from the feeder's usual line, every one of
    them missed most new balls: a slice landed on 2 of 20 new balls from one such launch and on 19
    from another.) Returns the kept demonstration, its launch and each demonstration's outcome on
    its own ball."""
    ik = ik or IK()
    launches = [int(x) for x in launches]
    r = rng(launches[0], "strike-noise", strike.name)
    others = [int(x) for x in rng(launches[0], "replay-launches", strike.name).integers(0, 2**31, replays - 1)]
    demos, outcomes = [], []
    for launch in launches:
        env.reset(seed=launch)
        demos.append(plan(env, strike, r, ik, noise))
        own = replay(env, demos[-1], launch)[0]
        landed = [own["landed"], *(replay(env, demos[-1], other)[0]["landed"] for other in others)]
        outcomes.append({**own, "launch": launch, "replays_landed": float(np.mean(landed))})
    best = max(range(len(demos)), key=lambda i: (outcomes[i]["replays_landed"], score(outcomes[i])))
    return demos[best], launches[best], outcomes
