"""Leg inverse kinematics (hmpc.leg_ik), checked against pinocchio forward kinematics of the
whole robot model (not LegIK's own reduced leg model)."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
import pytest

from hmpc.leg_ik import LegIK
from hmpc.robot import Robot, RobotState
from hmpc.robot_meta import SIDES
from hmpc.robot_spec import axis_angle_matrix
from hmpc.rotations import matrix_to_quat

X, Y, Z = np.eye(3)
KNEE = 3  # the knee's place in meta.legs[side]


@pytest.fixture(scope="module")
def ik(robot) -> LegIK:
    return LegIK(robot)


# ---- the independent reference: pinocchio on the full model ---------------------------------
def world_frames(robot: Robot, side: str, leg_theta, rng: np.random.Generator) -> tuple[pin.Data, dict]:
    """Full-model kinematics with the given leg angles [rad], a random root pose and random
    other joints; returns the data and the world poses (pinocchio SE3) of base and sole."""
    pm = robot.pin_model
    theta = rng.uniform(-0.3, 0.3, robot.n_dof)
    theta[[robot.index[n] for n in robot.meta.legs[side]]] = leg_theta
    state = RobotState(rng.normal(0.0, 0.5, 3), matrix_to_quat(pin.exp3(rng.normal(0.0, 1.0, 3))), theta)
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, robot.to_pinocchio(state)[0])
    poses = {"base": data.oMf[pm.getFrameId(robot.meta.base_link)].copy(),
             "sole": data.oMf[pm.getFrameId(robot.meta.feet[side].frame)].copy()}
    return data, poses


def full_model_sole(robot: Robot, side: str, base: pin.SE3, leg_theta) -> pin.SE3:
    """World pose of the sole frame for leg angles [rad] and a base-link pose, by full-model
    pinocchio kinematics (the other joints at 0: they do not move the legs)."""
    pm = robot.pin_model
    root = base * pm.frames[pm.getFrameId(robot.meta.base_link)].placement.inverse()
    q = pin.neutral(pm)
    q[:7] = pin.SE3ToXYZQUAT(root)
    for name, value in zip(robot.meta.legs[side], leg_theta):
        q[pm.joints[pm.getJointId(name)].idx_q] = value
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, q)
    return data.oMf[pm.getFrameId(robot.meta.feet[side].frame)].copy()


def sole_error(robot: Robot, side: str, base: pin.SE3, leg_theta, sole: pin.SE3) -> tuple[float, float]:
    """Position [m] and orientation [rad] error of the sole frame reached by leg angles."""
    reached = full_model_sole(robot, side, base, leg_theta)
    return (float(np.linalg.norm(reached.translation - sole.translation)),
            float(np.linalg.norm(pin.log3(reached.rotation.T @ sole.rotation))))


def random_leg(ik: LegIK, side: str, rng: np.random.Generator, knee=(0.02, 2.4)) -> np.ndarray:
    """Random leg angles [rad] within the joint limits, the knee within `knee`."""
    leg = ik.legs[side]
    theta = rng.uniform(leg.lo, leg.hi)
    theta[KNEE] = rng.uniform(*knee)
    return theta


def solve(ik: LegIK, side: str, poses: dict, **kw):
    b, s = poses["base"], poses["sole"]
    return ik.solve(side, b.translation, b.rotation, s.translation, s.rotation, **kw)


# ---- closed form on random reachable poses -----------------------------------------------------
@pytest.mark.parametrize("side", SIDES)
def test_random_poses_closed_form(robot, ik, side, record_property):
    rng = np.random.default_rng(1 if side == "left" else 2)
    times = []
    for _ in range(120):
        theta0 = random_leg(ik, side, rng)
        _, poses = world_frames(robot, side, theta0, rng)
        start = time.perf_counter()
        res = solve(ik, side, poses)
        times.append(time.perf_counter() - start)
        assert res.method == "closed_form" and res.reachable and res.within_limits and res.message == ""
        pos_err, rot_err = sole_error(robot, side, poses["base"], res.theta, poses["sole"])
        assert pos_err <= 1e-9 and rot_err <= 1e-9 and res.residual <= 1e-9
        near = solve(ik, side, poses, guess=theta0 + rng.uniform(-0.05, 0.05, 6))
        assert np.abs(near.theta - theta0).max() <= 1e-8
    record_property("median_solve_us", 1e6 * float(np.median(times)))
    print(f"\n{side}: median closed-form solve {1e6 * np.median(times):.0f} us")


def test_forward_matches_full_model(robot, ik):
    rng = np.random.default_rng(3)
    for side in SIDES:
        theta0 = random_leg(ik, side, rng)
        _, poses = world_frames(robot, side, theta0, rng)
        pos, rot = ik.forward(side, poses["base"].translation, poses["base"].rotation, theta0)
        assert np.allclose(pos, poses["sole"].translation, atol=1e-12)
        assert np.allclose(rot, poses["sole"].rotation, atol=1e-12)


# ---- stretched knee and reach -------------------------------------------------------------------
def hip_and_ankle(robot: Robot, side: str, data: pin.Data) -> tuple[np.ndarray, np.ndarray]:
    """World hip and ankle points of humanoid32 (the hip pitch and ankle roll joint origins)."""
    pm, leg = robot.pin_model, robot.meta.legs[side]
    return data.oMi[pm.getJointId(leg[2])].translation, data.oMi[pm.getJointId(leg[4])].translation


@pytest.mark.parametrize("side", SIDES)
def test_stretched_knee(robot, ik, side):
    rng = np.random.default_rng(4)
    for _ in range(20):
        theta0 = random_leg(ik, side, rng, knee=(0.0, 0.0))
        data, poses = world_frames(robot, side, theta0, rng)
        res = solve(ik, side, poses)
        assert res.reachable and res.within_limits and res.method == "closed_form"
        assert res.theta[KNEE] == 0.0
        assert np.abs(res.theta - theta0).max() <= 1e-9 and res.residual <= 1e-12
        # a hair beyond full stretch (< 1e-9 m) is still reachable, at full stretch
        hip, ankle = hip_and_ankle(robot, side, data)
        out = (ankle - hip) / np.linalg.norm(ankle - hip)
        beyond = pin.SE3(poses["sole"].rotation, poses["sole"].translation + 5e-10 * out)
        res = solve(ik, side, {"base": poses["base"], "sole": beyond})
        assert res.reachable and res.message == "" and res.theta[KNEE] == 0.0
        assert np.abs(res.theta - theta0).max() <= 1e-8 and res.residual <= 1e-9


@pytest.mark.parametrize("method", ["auto", "newton"])
def test_out_of_reach_is_reported(robot, ik, method):
    rng = np.random.default_rng(5)
    side = "left"
    theta0 = random_leg(ik, side, rng, knee=(0.0, 0.0))
    data, poses = world_frames(robot, side, theta0, rng)
    hip, ankle = hip_and_ankle(robot, side, data)
    out = (ankle - hip) / np.linalg.norm(ankle - hip)
    far = pin.SE3(poses["sole"].rotation, poses["sole"].translation + 0.05 * out)
    res = solve(ik, side, {"base": poses["base"], "sole": far}, method=method)  # must not raise
    assert not res.reachable
    assert "0.05 m beyond the leg's reach" in res.message
    assert res.residual >= 0.049


def test_unreachable_orientation_is_reported(ik):
    # the sole rolled 1 rad right under the hip with a bent knee: beyond the ankle's reach
    res = ik.solve("left", np.zeros(3), np.eye(3), np.array([0.0, 0.08, -0.6]), axis_angle_matrix(X, 1.0))
    assert not res.reachable and "orientation" in res.message and res.residual > 0.1


# ---- joint limits: reported, never clipped ------------------------------------------------------
def test_limits_reported_not_clipped(robot, ik):
    rng = np.random.default_rng(6)
    side = "right"
    leg = ik.legs[side]
    theta0 = random_leg(ik, side, rng)
    theta0[1] = leg.hi[1] + 0.1  # hip roll beyond its range
    _, poses = world_frames(robot, side, theta0, rng)
    res = solve(ik, side, poses, guess=theta0)
    assert res.reachable and not res.within_limits
    assert np.abs(res.theta - theta0).max() <= 1e-8


# ---- continuity along a path -----------------------------------------------------------------
def step_path(n: int) -> np.ndarray:
    """Leg angles (n, 6) [rad] of a smooth stepping motion whose knee stretches fully once
    (knee = 0.5 |cos(pi s)|^1.5: nearly stretched around s = 1/2, like the paper's dance)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    start = np.array([0.1, 0.05, -0.3, 0.0, -0.05, -0.2])
    end = np.array([-0.2, -0.1, -0.6, 0.0, 0.1, 0.25])
    theta = start + (end - start) * (1 - np.cos(np.pi * s)) / 2
    theta[:, KNEE] = 0.5 * np.abs(np.cos(np.pi * s[:, 0])) ** 1.5
    return theta


@pytest.mark.parametrize("method", ["auto", "newton"])
def test_continuity_along_a_step(robot, ik, method):
    rng = np.random.default_rng(7)
    side, n = "left", 201  # the middle sample is at full stretch
    truth = step_path(n)
    base_pos = np.linspace([0.0, 0.0, 0.8], [0.3, 0.05, 0.75], n)
    base_rot = np.array([axis_angle_matrix(Z, 0.3 * s) @ axis_angle_matrix(Y, 0.1 * s) for s in np.linspace(0, 1, n)])
    bases = [pin.SE3(r, p) for p, r in zip(base_pos, base_rot)]
    soles = [full_model_sole(robot, side, b, t) for b, t in zip(bases, truth)]
    results = ik.solve_many(side, base_pos, base_rot, np.array([s.translation for s in soles]),
                            np.array([s.rotation for s in soles]), guess=truth[0] + rng.uniform(-0.1, 0.1, 6),
                            method=method)
    theta = np.array([r.theta for r in results])
    assert all(r.reachable and r.residual <= 1e-9 for r in results)
    assert {r.method for r in results} == {"closed_form" if method == "auto" else "newton"}
    for b, t, s in zip(bases, theta, soles):
        assert max(sole_error(robot, side, b, t, s)) <= 1e-9
    speed = np.abs(np.diff(truth, axis=0)).max()
    assert np.abs(np.diff(theta, axis=0)).max() <= 2.0 * speed
    # Newton settles a near-stretched knee only to ~sqrt(its 1e-12 residual / leg length)
    assert np.abs(theta - truth).max() <= (1e-9 if method == "auto" else 1e-5)


# ---- Newton alone -------------------------------------------------------------------------------
def test_newton_from_a_nearby_guess(robot, ik):
    rng = np.random.default_rng(8)
    for i in range(60):
        side = SIDES[i % 2]
        theta0 = random_leg(ik, side, rng)
        _, poses = world_frames(robot, side, theta0, rng)
        res = solve(ik, side, poses, guess=theta0 + rng.uniform(-0.3, 0.3, 6), method="newton")
        assert res.method == "newton" and res.reachable and res.residual <= 1e-9
        assert max(sole_error(robot, side, poses["base"], res.theta, poses["sole"])) <= 1e-9


def test_bad_arguments(ik):
    with pytest.raises(ValueError, match="side"):
        ik.solve("middle", np.zeros(3), np.eye(3), np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match="method"):
        ik.solve("left", np.zeros(3), np.eye(3), np.zeros(3), np.eye(3), method="magic")


# ---- other leg geometries -----------------------------------------------------------------------
def modified_robot(tmp_path, change) -> Robot:
    """humanoid32 with `change(links by name)` applied to its left leg, loaded from tmp_path."""
    from robots.humanoid32 import build

    spec, meta = build()
    change({link.name: link for link in spec.links})
    xml = tmp_path / "leggy.xml"
    xml.write_text(spec.to_mjcf())
    meta.mjcf = xml.resolve()
    meta.save(tmp_path / "leggy.robot.yaml")
    return Robot.load(tmp_path / "leggy.robot.yaml")


def _tilted_hip_swapped_ankle(links: dict) -> None:
    """Hip yaw-pitch-roll with a tilted yaw axis, a turned and offset knee (no longer
    parallel to any hip axis), ankle pitch-roll, a turned and offset sole frame."""
    yaw = np.array([0.1, 0.05, 1.0]) / np.linalg.norm([0.1, 0.05, 1.0])
    links["l_hip_yaw_link"].joint.axis = yaw
    links["l_hip_roll_link"].pos = -0.055 * yaw  # the hip point stays on the yaw axis
    links["l_hip_roll_link"].joint.axis, links["l_hip_pitch_link"].joint.axis = Y, X
    links["l_knee_link"].rot = axis_angle_matrix(Z, 0.4)
    links["l_knee_link"].pos = np.array([0.03, 0.01, -0.36])
    links["l_ankle_roll_link"].joint.axis, links["l_ankle_pitch_link"].joint.axis = Y, X
    sole = links["l_ankle_pitch_link"].sites[0]
    sole.pos, sole.rot = np.array([0.02, 0.01, -0.104]), axis_angle_matrix(np.array([0.3, 0.2, 1.0]), 0.5)


def _offset_ankle(links: dict) -> None:
    """Ankle axes that do not meet: no closed form."""
    links["l_ankle_pitch_link"].pos = np.array([0.0, 0.0, -0.02])


def general_poses(robot: Robot, ik: LegIK, n: int, rng) -> list[tuple[np.ndarray, dict]]:
    out = []
    for _ in range(n):
        theta0 = rng.uniform(-0.6, 0.6, 6)
        theta0[KNEE] = rng.uniform(0.1, 2.0)
        out.append((theta0, world_frames(robot, "left", theta0, rng)[1]))
    return out


def test_general_chain_closed_form(tmp_path):
    robot = modified_robot(tmp_path, _tilted_hip_swapped_ankle)
    ik = LegIK(robot)
    assert ik.closed_form_available("left") == (True, "")
    rng = np.random.default_rng(9)
    for theta0, poses in general_poses(robot, ik, 40, rng):
        res = solve(ik, "left", poses, guess=theta0 + rng.uniform(-0.05, 0.05, 6))
        assert res.method == "closed_form" and res.reachable and res.residual <= 1e-9
        assert max(sole_error(robot, "left", poses["base"], res.theta, poses["sole"])) <= 1e-9
        assert np.abs(res.theta - theta0).max() <= 1e-8


def test_chain_without_closed_form_uses_newton(tmp_path):
    robot = modified_robot(tmp_path, _offset_ankle)
    ik = LegIK(robot)
    available, why = ik.closed_form_available("left")
    assert not available and "last two axes" in why
    with pytest.raises(ValueError, match="no closed form"):
        ik.solve("left", np.zeros(3), np.eye(3), np.zeros(3), np.eye(3), method="closed_form")
    rng = np.random.default_rng(10)
    for theta0, poses in general_poses(robot, ik, 10, rng):
        res = solve(ik, "left", poses, guess=theta0 + rng.uniform(-0.2, 0.2, 6))
        assert res.method == "newton" and res.reachable and res.residual <= 1e-9
