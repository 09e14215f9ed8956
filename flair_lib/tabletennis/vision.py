"""Simulated ball tracking for the table-tennis robot (supplementary §1.2): three stereo cameras and
an Extended Kalman Filter that fuses them.

Cameras. Each stereo pair sits at a fixed, calibrated pose and reports the ball's 3-D position at
``rate_hz`` (60) with its own phase. Noise follows stereo geometry: a pixel error ``pixel_sigma``
gives a lateral error ``z * pixel_sigma / f`` and a depth error ``z**2 * pixel_sigma / (f * b)`` at
depth ``z`` (focal length ``f`` in pixels, baseline ``b``), so each detection carries its own
covariance. A detection is missed with ``p_miss``, the ball is unseen outside the field of view, and
with ``p_outlier`` the camera reports a false detection anywhere in the play volume.

EKF. State ``[p, v]`` (6). Between measurements the ball flies ballistically with quadratic drag,
``a = g - k |v| v``, integrated in small steps; crossing the table top inside the table bounces it
(``v_z <- -e_n v_z``, ``v_xy <- e_t v_xy``), and the covariance goes through the same linear map.
Measurements are gated by their Mahalanobis distance (chi-square, 3 degrees of freedom); the track
starts from three mutually consistent detections and restarts after ``lost_after`` gated detections
in a row. Written by
hand because the bounce and the per-detection covariance are not what general Kalman libraries offer
(and filterpy, the usual choice, is unmaintained); it is ~100 lines.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import stats

TABLE_Z = 0.76  # table top
BALL_RADIUS = 0.02
TABLE_HALF = (1.37, 0.7625)
PLAY_VOLUME = ((-2.2, 2.0), (-1.2, 1.2), (0.7, 2.0))  # where false detections appear
AIR_DENSITY, DRAG_CD, BALL_MASS = 1.204, 0.5, 0.0027
DRAG_K = 0.5 * AIR_DENSITY * DRAG_CD * np.pi * BALL_RADIUS**2 / BALL_MASS  # a = -k |v| v, 1/m


def look_at(pos, target) -> np.ndarray:
    """World-from-camera rotation whose third column (the optical axis) points at ``target``."""
    z = np.asarray(target, float) - np.asarray(pos, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


@dataclass(frozen=True)
class StereoCamera:
    name: str
    pos: tuple[float, float, float]
    target: tuple[float, float, float]
    focal_px: float = 800.0
    baseline: float = 0.2
    pixel_sigma: float = 0.5
    rate_hz: float = 60.0
    phase: float = 0.0  # seconds, first frame
    fov_deg: float = 70.0
    p_miss: float = 0.08
    p_outlier: float = 0.02

    @cached_property
    def rotation(self) -> np.ndarray:
        return look_at(self.pos, self.target)

    def covariance(self, p: np.ndarray) -> np.ndarray:
        """World-frame covariance of a detection at ``p`` (3,)."""
        r = self.rotation
        depth = max(float((np.asarray(p) - self.pos) @ r[:, 2]), 0.1)
        lat = depth * self.pixel_sigma / self.focal_px
        ax = depth**2 * self.pixel_sigma / (self.focal_px * self.baseline)
        return r @ np.diag([lat**2, lat**2, ax**2]) @ r.T

    def sees(self, p: np.ndarray) -> bool:
        d = np.asarray(p) - self.pos
        cos = d @ self.rotation[:, 2] / np.linalg.norm(d)
        return cos > np.cos(np.radians(self.fov_deg / 2))

    def detect(self, p: np.ndarray, r: np.random.Generator, outliers: bool = True):
        """A detection ``(position (3,), covariance (3, 3), is_outlier)`` of a ball at ``p``, or None."""
        if outliers and r.random() < self.p_outlier:
            fake = np.array([r.uniform(*lim) for lim in PLAY_VOLUME])
            return fake, self.covariance(fake), True
        if not self.sees(p) or r.random() < self.p_miss:
            return None
        cov = self.covariance(p)
        return r.multivariate_normal(p, cov), cov, False


@dataclass
class BallEKF:
    """EKF on ``[p, v]`` with ballistic + drag prediction, a table-bounce model and gating."""

    drag_k: float = DRAG_K
    gravity: float = 9.81
    e_normal: float = 0.89  # the scene's: 30.5 cm drop, 24.0 cm rebound (tests)
    e_tangent: float = 0.95  # the scene's horizontal speed kept through a bounce without spin (measured)
    accel_sigma: float = 2.0  # process noise, m/s^2 (spin, drag error)
    gate_p: float = 0.999
    step: float = 0.002  # integration step of the prediction
    x: np.ndarray | None = None
    P: np.ndarray | None = None
    t: float = 0.0
    lost_after: int = 6  # consecutive gated detections that mean the track is lost
    rejected: int = 0
    resets: int = 0
    _misses: int = 0
    _pending: list = field(default_factory=list)

    @property
    def gate(self) -> float:
        return float(stats.chi2.ppf(self.gate_p, 3))

    def _accel_jac(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.linalg.norm(v)
        a = np.array([0.0, 0.0, -self.gravity]) - self.drag_k * s * v
        jac = -self.drag_k * (s * np.eye(3) + (np.outer(v, v) / s if s > 1e-9 else 0.0))
        return a, jac

    def _predict_step(self, dt: float) -> None:
        p, v = self.x[:3], self.x[3:]
        a, ja = self._accel_jac(v)
        f = np.eye(6)
        f[:3, 3:] = dt * np.eye(3)
        f[3:, 3:] += dt * ja
        q = self.accel_sigma**2 * np.block([[dt**3 / 3 * np.eye(3), dt**2 / 2 * np.eye(3)],
                                            [dt**2 / 2 * np.eye(3), dt * np.eye(3)]])
        self.x = np.concatenate([p + dt * v + 0.5 * dt**2 * a, v + dt * a])
        self.P = f @ self.P @ f.T + q
        z_contact = TABLE_Z + BALL_RADIUS
        on_table = abs(self.x[0]) <= TABLE_HALF[0] and abs(self.x[1]) <= TABLE_HALF[1]
        if on_table and self.x[2] < z_contact and self.x[5] < 0:  # bounce
            b = np.diag([1, 1, 1, self.e_tangent, self.e_tangent, -self.e_normal])
            self.x = b @ self.x
            self.x[2] = 2 * z_contact - self.x[2]
            self.P = b @ self.P @ b.T

    def _initialise(self, t: float, z: np.ndarray, cov: np.ndarray) -> None:
        """Start from three detections that agree: two finite-difference velocities within 3 m/s of
        each other and below 30 m/s (a false detection among them fails this)."""
        self._pending = [*self._pending[-2:], (t, z, cov)]
        if len(self._pending) < 3:
            return
        (t0, z0, _), (t1, z1, _), (t2, z2, c2) = self._pending
        if min(t1 - t0, t2 - t1) < 1e-3:
            return
        v01, v12 = (z1 - z0) / (t1 - t0), (z2 - z1) / (t2 - t1)
        if np.linalg.norm(v12) < 30 and np.linalg.norm(v12 - v01) < 3.0:
            self.x, self.t = np.concatenate([z2, v12]), t2
            self.P = np.block([[c2, np.zeros((3, 3))], [np.zeros((3, 3)), 4.0 * np.eye(3)]])
            self._pending.clear()

    def predict(self, t: float) -> None:
        """Propagate the estimate to time ``t``."""
        while self.x is not None and t - self.t > 1e-12:
            dt = min(self.step, t - self.t)
            self._predict_step(dt)
            self.t += dt

    def update(self, t: float, z: np.ndarray, cov: np.ndarray) -> bool:
        """Fuse a detection taken at ``t``; False if the gate rejected it."""
        if self.x is None:
            self._initialise(t, z, cov)
            return True
        self.predict(t)
        h = np.hstack([np.eye(3), np.zeros((3, 3))])
        y = z - self.x[:3]
        s = self.P[:3, :3] + cov
        if y @ np.linalg.solve(s, y) > self.gate:
            self.rejected += 1
            self._misses += 1
            if self._misses >= self.lost_after:  # track lost (an outlier got in): start again
                self.x, self.P, self._misses, self.resets = None, None, 0, self.resets + 1
                self._pending.clear()
            return False
        self._misses = 0
        k = self.P @ h.T @ np.linalg.inv(s)
        self.x = self.x + k @ y
        self.P = (np.eye(6) - k @ h) @ self.P
        self.P = 0.5 * (self.P + self.P.T)
        return True

    def position(self, t: float) -> np.ndarray | None:
        """The estimated position at ``t`` (predicted forward without changing the filter)."""
        if self.x is None:
            return None
        saved = (self.x.copy(), self.P.copy(), self.t)
        self.predict(t)
        out = self.x[:3].copy()
        self.x, self.P, self.t = saved
        return out


def naive_estimates(detections: list, times: np.ndarray, n_cameras: int, single: int = 0,
                    window: float = 1 / 60) -> tuple[np.ndarray, np.ndarray]:
    """The two estimates the EKF is compared with, at each of ``times`` (T,): camera ``single``'s latest
    detection, and the mean of every camera's latest detection within ``window`` (NaN when there is
    none). ``detections``: ``(t, camera, position, covariance, is_outlier)`` in time order.
    Returns two (T, 3) arrays."""
    one, avg = np.full((len(times), 3), np.nan), np.full((len(times), 3), np.nan)
    latest: list = [None] * n_cameras
    i = 0
    for k, t in enumerate(times):
        while i < len(detections) and detections[i][0] <= t + 1e-12:
            latest[detections[i][1]] = detections[i]
            i += 1
        if latest[single] is not None:
            one[k] = latest[single][2]
        fresh = [d[2] for d in latest if d is not None and t - d[0] < window]
        if fresh:
            avg[k] = np.mean(fresh, axis=0)
    return one, avg
