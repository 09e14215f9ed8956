"""The simulated table-tennis robot: scene physics, control rates, tracking."""

import mujoco
import numpy as np
import pytest

from flair_lib.tabletennis.environment import HOME, SCENE, TableTennisEnv
from flair_lib.tabletennis.vision import DRAG_K, TABLE_Z, BallEKF, naive_estimates


def _ball_only(z0: float, v0=(0.0, 0.0, 0.0), seconds: float = 1.0) -> np.ndarray:
    m = mujoco.MjModel.from_xml_path(str(SCENE))
    d = mujoco.MjData(m)
    d.qpos[:3] = (-0.5, 0.0, z0)
    d.qvel[:3] = v0
    out = []
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
        out.append(d.qpos[:3].copy())
    return np.array(out)


def test_table_bounce_meets_the_ittf_rebound():
    # ITTF: dropped from 30.5 cm onto the table, the ball rebounds to about 23-26 cm
    z = _ball_only(TABLE_Z + 0.02 + 0.305)[:, 2] - TABLE_Z - 0.02
    first = int(np.argmax(z < 1e-3))
    assert 0.23 <= z[first:].max() <= 0.26


def test_air_drag_is_the_textbook_sphere():
    m = mujoco.MjModel.from_xml_path(str(SCENE))
    d = mujoco.MjData(m)
    m.opt.gravity[:] = 0
    d.qpos[:3] = (0.0, 0.0, 1.5)
    d.qvel[:3] = (10.0, 0.0, 0.0)
    mujoco.mj_step(m, d)
    assert (10.0 - d.qvel[0]) / m.opt.timestep == pytest.approx(DRAG_K * 100, rel=0.02)


def test_control_rates_episode_length_and_spaces():
    env = TableTennisEnv()
    obs, _ = env.reset(seed=0)
    assert obs.shape == (17,) and env.action_space.shape == (7,)
    assert env.substeps == 10 and env.pd_every == 2  # 100 Hz policy, 500 Hz PD, 1 kHz physics
    updates = []
    real = env._physics_step

    def counting():
        before = env.data.ctrl.copy()
        real()
        updates.append(not np.array_equal(before, env.data.ctrl))

    env._physics_step = counting
    t0, done, steps = env.t, False, 0
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(7))
        done, steps = term or trunc, steps + 1
    assert steps == 100 and env.t - t0 == pytest.approx(1.0)
    assert sum(updates) <= 500  # the torque changes at most at the PD rate
    np.testing.assert_allclose(env.q, HOME, atol=5e-3)  # zero action holds the pose (no anchor: drifts slowly)


def test_same_seed_same_episode():
    a, b = TableTennisEnv(), TableTennisEnv()
    oa, ob = a.reset(seed=3)[0], b.reset(seed=3)[0]
    act = np.full(7, 0.01)
    for _ in range(20):
        oa, ob = a.step(act)[0], b.step(act)[0]
    np.testing.assert_array_equal(oa, ob)


@pytest.mark.parametrize("outliers", [False, True])
def test_ekf_tracks_the_ball_better_than_the_cameras(outliers):
    errs = {"ekf": [], "single": [], "average": []}
    for seed in range(4):
        env = TableTennisEnv(outliers=outliers)
        env.reset(seed=seed, options={"q0": np.zeros(7)})  # arm upright, out of the ball's way
        ts, est, tru = [], [], []
        for _ in range(60):  # until the ball reaches the robot
            obs, *_, info = env.step(np.zeros(7))
            ts.append(env.t), est.append(obs[14:]), tru.append(info["ball_true"])
        ts, est, tru = map(np.array, (ts, est, tru))
        one, avg = naive_estimates(env.detections, ts, len(env.cameras))
        for k, e in (("ekf", est), ("single", one), ("average", avg)):
            err = np.linalg.norm(e - tru, axis=1)
            errs[k] += list(err[np.isfinite(err)])
    rmse = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errs.items()}
    assert rmse["ekf"] < 0.015  # 15 mm
    assert rmse["ekf"] < 0.5 * min(rmse["single"], rmse["average"])


def test_ekf_bounce_model_and_gate():
    ekf = BallEKF(drag_k=0.0, accel_sigma=0.0)
    r = np.random.default_rng(0)
    cov = np.eye(3) * 1e-6
    p0, v0 = np.array([-0.5, 0.0, TABLE_Z + 0.3]), np.array([-2.0, 0.0, 0.0])
    for t in (0.0, 0.01, 0.02):  # three consistent detections start the track
        ekf.update(t, p0 + v0 * t + [0, 0, -0.5 * 9.81 * t**2] + r.normal(0, 1e-3, 3), cov)
    assert ekf.x is not None
    ekf.predict(0.4)  # the ball hits the table at ~0.24 s and comes back up
    assert ekf.x[5] > 0 and ekf.x[2] > TABLE_Z
    assert not ekf.update(0.4, ekf.x[:3] + [0.0, 0.0, 1.0], cov)  # a far-off detection is gated out


def test_ik_reaches_a_pose_and_the_interception_is_predicted():
    from flair_lib.tabletennis import strikes

    ik = strikes.IK()
    p, r = ik.frame(HOME)
    q, err = ik.solve(p, r[:, 2], HOME + 0.1)
    assert err < 0.005
    env = TableTennisEnv(outliers=False)
    env.reset(seed=0, options={"q0": np.zeros(7)})
    for _ in range(15):
        env.step(np.zeros(7))
    p_hit, t_hit = strikes.interception(env.ekf, env.t)
    while env.ball[0] > strikes.HIT_X:
        env.step(np.zeros(7))
    assert abs(env.t - t_hit) < 0.03 and np.linalg.norm(env.ball[1:] - p_hit[1:]) < 0.08


def test_a_push_demonstration_returns_the_ball():
    from flair_lib.tabletennis import strikes

    env = TableTennisEnv()
    env.reset(seed=0)
    demo = strikes.plan(env, strikes.STRIKES["push"])
    out, pairs = strikes.replay(env, demo, seed=0)
    assert len(pairs) == env.robot.horizon and pairs[0][0].shape == (17,)
    assert out["contact"] and out["over_net"] and out["landed"]


def test_best_of_five_noisy_demonstrations_is_the_best_replay():
    from flair_lib.tabletennis import strikes

    env = TableTennisEnv()
    demo, launch, outcomes = strikes.best_of_noisy(env, strikes.STRIKES["push"], [1, 2, 3])
    assert len(outcomes) == 3 and demo.strike == "push"
    assert [o["launch"] for o in outcomes] == [1, 2, 3]  # each demonstration meets its own ball
    out, _ = strikes.replay(env, demo, launch)
    assert strikes.score(out) == max(strikes.score(o) for o in outcomes)


def test_position_loop_tracks_a_ramp_within_a_step():
    # the 500 Hz loop interpolates each 100 Hz target: a joint ramp commanded with Equation 1's
    # actions (next target minus the current position) is followed: after the start-up transient
    # (about 50 ms from rest, at most ~1.3 steps behind) within a quarter of one step
    env = TableTennisEnv()
    env.reset(seed=0)
    target = env.q.copy()
    errs = []
    for _ in range(20):
        target[3] += 0.02  # rad per 10 ms step: 2 rad/s at the elbow
        env.step(target - env.q)
        errs.append(abs(env.q[3] - target[3]))
    assert max(errs) < 0.03 and max(errs[6:]) < 0.005


@pytest.mark.parametrize("name", ["slice", "topspin", "lob"])
def test_every_strike_demonstration_lands_on_a_known_launch(name):
    from flair_lib.tabletennis import strikes

    env = TableTennisEnv()
    env.reset(seed=0)
    demo = strikes.plan(env, strikes.STRIKES[name])
    out, _ = strikes.replay(env, demo, seed=0)
    assert out["contact"] and out["over_net"]
    assert np.isfinite(out["apex"]) and len(out["exit_velocity"]) == 3


def test_strike_styles_differ_in_the_ball_they_send():
    from flair_lib.tabletennis import strikes

    env = TableTennisEnv()
    apex, speed = {}, {}
    for name in ("topspin", "lob"):
        env.reset(seed=0)
        out, _ = strikes.replay(env, strikes.plan(env, strikes.STRIKES[name]), seed=0)
        apex[name], speed[name] = out["apex"], out["exit_velocity"][0]
    assert apex["lob"] > apex["topspin"] + 0.3 and speed["topspin"] > speed["lob"] + 0.5


def test_prediction_error_is_measured_against_truth_and_leaves_the_paddle_solid():
    # the demonstrator's re-plan schedule rests on this measurement: late predictions (the ball
    # near the paddle) must be better than early ones, and the paddle must collide again afterwards
    from flair_lib.tabletennis import strikes

    env = TableTennisEnv()
    g = env.model.geom("paddle").id
    before = (int(env.model.geom_contype[g]), int(env.model.geom_conaffinity[g]))
    err = strikes.prediction_error(env, [0, 1, 2, 3, 4], (10, 45))
    assert err.shape == (5, 2, 3) and np.isfinite(err).all()
    assert np.abs(err[:, 1, 0]).mean() < np.abs(err[:, 0, 0]).mean()  # lateral, late vs early
    assert np.abs(err[:, 1]).max(axis=0)[:2].max() < 0.05  # within 5 cm once the ball is near
    assert (int(env.model.geom_contype[g]), int(env.model.geom_conaffinity[g])) == before
