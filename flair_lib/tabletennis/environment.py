"""The simulated table-tennis robot (supplementary §1.1-1.3) as a gymnasium environment.

Everything here is a simulation standing in for the paper's real robot. The scene is our own MJCF
(``flair_lib/assets/table_tennis.xml``): a regulation table, a 7-DOF arm with Barrett-WAM-like
kinematics, a paddle at the wrist, a 40 mm / 2.7 g ball with MuJoCo's ellipsoid air-drag model and a
table bounce tuned to the ITTF rebound, and a ball feeder.

Control as on the robot: the policy acts at 100 Hz with the change of the desired joint positions
relative to the current ones; a PD position loop with gravity compensation runs at 500 Hz on 1 kHz
physics. An episode starts at the first frame a camera sees the ball and lasts 1 s (100 steps).
Observation (17): joint positions (7), joint velocities (7), the EKF's ball position (3), never the
true ball. After the episode the ball flies on (arm held) to score the strike (``outcome``).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib.resources import files

import gymnasium as gym
import mujoco
import numpy as np

from flair_lib.tabletennis.vision import BALL_RADIUS, TABLE_HALF, TABLE_Z, BallEKF, StereoCamera

SCENE = files("flair_lib") / "assets" / "table_tennis.xml"


def scene_sha256() -> str:
    """sha256 of the MJCF scene: an input of every artefact trained in it."""
    import hashlib

    return hashlib.sha256(SCENE.read_bytes()).hexdigest()

JOINTS = [f"j{i}" for i in range(1, 8)]
# the ready pose: blade facing the far side, tilted up 0.3 rad, handle down, at (-1.45, 0, 1.0) where the
# ball arrives; the IK solution farthest from every joint limit over 30 random restarts (0.85 rad)
HOME = np.array([0.27, 1.15, -0.85, 1.01, 0.13, -0.75, 0.68])
# position gains (N m / rad) and damping (N m s / rad): stiffer than the WAM's defaults so that the
# 500 Hz loop tracks a fast swing (the wrist's blade angle within a few degrees)
KP = np.array([400.0, 400.0, 200.0, 150.0, 50.0, 50.0, 20.0])
KD = np.array([20.0, 20.0, 8.0, 5.0, 1.0, 1.0, 0.3])
NET_TOP = TABLE_Z + 0.1525
# the scene's three stereo pairs and the time of each one's first frame (unsynchronised, as real cameras)
CAMERA_PHASES = {"overhead": 0.0, "left": 0.005, "right": 0.011}


def arm_addresses(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The arm joints' qpos and dof addresses and their lower and upper limits, each (7,)."""
    ids = [model.joint(j).id for j in JOINTS]
    lo, hi = model.jnt_range[ids].T
    return model.jnt_qposadr[ids], model.jnt_dofadr[ids], lo, hi


def scene_cameras(model: mujoco.MjModel) -> list[StereoCamera]:
    """The detection cameras at the poses of the scene's cameras (one source for rendering and
    detection); a MuJoCo camera looks along the negative z axis of its frame."""
    out = []
    for name, phase in CAMERA_PHASES.items():
        i = model.camera(name).id
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.cam_quat[i])
        pos = model.cam_pos[i].astype(float)
        target = pos - rot.reshape(3, 3)[:, 2]
        out.append(StereoCamera(name, tuple(pos.tolist()), tuple(target.tolist()), phase=phase))
    return out


@dataclass(frozen=True)
class FeederConfig:
    """Fixed launch from the far side (plus small noise); lands on the robot's half."""

    pos: tuple[float, float, float] = (1.6, 0.0, 1.1)
    speed: float = 6.0  # m/s
    elevation: float = 0.2  # rad above horizontal
    azimuth: float = 0.0
    speed_sigma: float = 0.1
    angle_sigma: float = 0.01
    spin_sigma: float = 5.0  # rad/s, each axis


@dataclass(frozen=True)
class RobotConfig:
    physics_hz: int = 1000
    pd_hz: int = 500
    policy_hz: int = 100
    horizon: int = 100  # 1 s
    max_delta: float = 0.2  # rad per step, bound on the action
    camera_start_x: float = 1.0  # the cameras first see the ball once it is nearer than this
    target: tuple[float, float] = (0.9, 0.0)  # the landing spot on the far side (x, y)


class TableTennisEnv(gym.Env):
    """gymnasium API: ``reset(seed=...)`` -> (obs, info); ``step(action)`` -> 5-tuple."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, feeder: FeederConfig = FeederConfig(), robot: RobotConfig = RobotConfig(),
                 cameras: list[StereoCamera] | None = None, outliers: bool = True, render_mode: str | None = None):
        self.model = mujoco.MjModel.from_xml_path(str(SCENE))
        self.data = mujoco.MjData(self.model)
        self.feeder, self.robot = feeder, robot
        self.cameras = scene_cameras(self.model) if cameras is None else cameras
        self.outliers, self.render_mode = outliers, render_mode
        self.qadr, self.vadr, self.lo, self.hi = arm_addresses(self.model)
        self.ball_geom = self.model.geom("ball").id
        self.paddle_geom = self.model.geom("paddle").id
        self.table_geom = self.model.geom("table").id
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (17,), np.float64)
        self.action_space = gym.spaces.Box(-robot.max_delta, robot.max_delta, (7,), np.float64)
        self.substeps = robot.physics_hz // robot.policy_hz
        self.pd_every = robot.physics_hz // robot.pd_hz
        self._renderer = None

    # -- simulation --
    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self.qadr].copy()

    @property
    def qd(self) -> np.ndarray:
        return self.data.qvel[self.vadr].copy()

    @property
    def ball(self) -> np.ndarray:
        return self.data.qpos[:3].copy()

    def _physics_step(self) -> None:
        if self._k % self.pd_every == 0:  # the 500 Hz position loop, gravity and Coriolis compensated
            # the 100 Hz target is interpolated over its step (position and velocity reference), as a
            # robot's trajectory controller does: a plain PD on a step target lagged a fast swing by
            # 4-8 cm on average (up to 27 cm) at the paddle, which decided whether it met the ball
            frac = (self._k - self._k_target + self.pd_every) / self.substeps
            if frac < 1.0:
                ref, vref = self._ref0 + frac * (self.q_des - self._ref0), self._vref
            else:
                ref, vref = self.q_des, 0.0
            tau = KP * (ref - self.q) + KD * (vref - self.qd) + self.data.qfrc_bias[self.vadr]
            self.data.ctrl[:] = np.clip(tau, *self.model.actuator_ctrlrange.T)
        mujoco.mj_step(self.model, self.data)
        self._k += 1
        self.t = self._k / self.robot.physics_hz
        self._contacts()
        x = self.data.qpos[0]
        if self._prev_x < 0 <= x:  # crossing the net's plane towards the far side
            self.net_crossings.append((self.t, float(self.data.qpos[2])))
        self._prev_x = x
        if self.hit_time is not None:  # the strike's signature: exit velocity and spin, 20 ms after contact
            if self.exit is None and self.t >= self.hit_time + 0.02:
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, self.data.qpos[3:7])
                # a free joint's angular velocity is in the ball's own frame: turn it into the world's
                self.exit = np.concatenate([self.data.qvel[:3], rot.reshape(3, 3) @ self.data.qvel[3:6]])
            self.apex = max(self.apex, float(self.data.qpos[2]))
        for cam_i, cam in enumerate(self.cameras):  # camera frames that fell in this physics step
            while self._next_frame[cam_i] < self.t - 1e-12:
                ft = self._next_frame[cam_i]
                self._next_frame[cam_i] += 1.0 / cam.rate_hz
                det = cam.detect(self.ball, self.rng, self.outliers)
                if det is not None:
                    self.detections.append((ft, cam_i, *det))
                    self.ekf.update(ft, det[0], det[1])

    def _contacts(self) -> None:
        for c in self.data.contact[: self.data.ncon]:
            pair = {c.geom1, c.geom2}
            if self.ball_geom in pair:
                other = (pair - {self.ball_geom}).pop() if len(pair) == 2 else None
                if other == self.paddle_geom and self.hit_time is None:
                    self.hit_time = self.t
                elif other == self.table_geom:
                    self.table_contacts.append((self.t, *self.ball))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.rng = self.np_random
        mujoco.mj_resetData(self.model, self.data)
        f = self.feeder
        start = (options or {}).get("q0", HOME)
        self.data.qpos[self.qadr] = start
        self.q_des = np.asarray(start, dtype=float).copy()
        self._ref0, self._vref, self._k_target = self.q_des.copy(), np.zeros(7), 0
        sp = f.speed + self.rng.normal(0, f.speed_sigma)
        el = f.elevation + self.rng.normal(0, f.angle_sigma)
        az = f.azimuth + self.rng.normal(0, f.angle_sigma)
        self.data.qpos[:3] = f.pos
        self.data.qpos[3:7] = [1, 0, 0, 0]
        self.data.qvel[:3] = sp * np.array([-np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        self.data.qvel[3:6] = self.rng.normal(0, f.spin_sigma, 3)
        mujoco.mj_forward(self.model, self.data)
        self._k, self.t, self.steps = 0, 0.0, 0
        self._next_frame = [cam.phase for cam in self.cameras]
        self.ekf, self.detections, self.hit_time, self.table_contacts = BallEKF(), [], None, []
        self.net_crossings, self._prev_x, self.exit, self.apex = [], float(self.data.qpos[0]), None, -np.inf
        self.truth = []
        # the episode starts at the first camera frame that sees the ball (not when the EKF has its
        # three detections: that wait varied by 20 ms and doubled the ball's timing spread)
        while self.ball[0] > self.robot.camera_start_x:
            self._physics_step()
        crossed, seen = self.t, len(self.detections)
        while not any(not d[4] and d[0] >= crossed for d in self.detections[seen:]):
            seen = len(self.detections)  # only a step's new detections need a look
            self._physics_step()
            if self.t > 2.0:
                raise RuntimeError("the cameras never saw the ball: check the feeder and camera settings")
        self.t0 = self.t
        return self._obs(), self._info()

    def _obs(self) -> np.ndarray:
        est = self.ekf.position(self.t)
        if est is not None:
            self._ball_est = est
        elif self.ekf.x is None:  # no track yet, or it is restarting: the latest detection
            self._ball_est = np.asarray(self.detections[-1][2], dtype=float)
        return np.concatenate([self.q, self.qd, self._ball_est])

    def _info(self) -> dict:
        return {"ball_true": self.ball, "t": self.t, "hit": self.hit_time is not None}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=float), -self.robot.max_delta, self.robot.max_delta)
        self._ref0 = self.q
        self.q_des = np.clip(self._ref0 + a, self.lo, self.hi)
        self._vref = (self.q_des - self._ref0) * self.robot.policy_hz
        self._k_target = self._k
        for _ in range(self.substeps):
            self._physics_step()
        self.truth.append((self.t, *self.ball))
        self.steps += 1
        truncated = self.steps >= self.robot.horizon
        return self._obs(), 0.0, False, truncated, self._info()

    # -- scoring a strike --
    def outcome(self, max_flight: float = 1.5) -> dict:
        """Fly the ball on (arm held at its last targets) until it lands or ``max_flight`` seconds
        pass: contact, over the net, landing point on the far side, distance to the target spot."""
        end = self.t + max_flight
        while self.t < end and self.hit_time is not None:
            if any(c[1] > 0 and c[0] > self.hit_time for c in self.table_contacts[-1:]):
                break  # landed on the far side
            if self.ball[2] < TABLE_Z - 0.1:  # fell past the table
                break
            self._physics_step()
        after = [c for c in self.table_contacts if self.hit_time is not None and c[0] > self.hit_time]
        crossed_net = any(z > NET_TOP + BALL_RADIUS for t, z in self.net_crossings
                          if self.hit_time is not None and t > self.hit_time)
        landing = next((c[1:3] for c in after if c[1] > 0), None)
        on_table = landing is not None and abs(landing[0]) <= TABLE_HALF[0] and abs(landing[1]) <= TABLE_HALF[1]
        dist = float(np.hypot(landing[0] - self.robot.target[0], landing[1] - self.robot.target[1])) \
            if landing is not None else np.nan
        exit_v = self.exit if self.exit is not None else np.full(6, np.nan)
        return {"contact": self.hit_time is not None, "over_net": crossed_net,
                "landed": bool(on_table and crossed_net), "landing": None if landing is None else list(landing),
                "target_distance": dist,
                "exit_velocity": exit_v[:3].tolist(),  # m/s, world frame
                "spin": float(exit_v[4]),  # rad/s about +y: > 0 topspin for a ball flying to +x
                "apex": float(self.apex - TABLE_Z) if self.hit_time is not None else np.nan}  # m above the table

    def render(self):
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, 480, 640)
        self._renderer.update_scene(self.data, camera="side_view")
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
