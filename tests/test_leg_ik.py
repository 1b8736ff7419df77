"""Leg inverse kinematics (the hmpc.robot.leg_ik package), checked against pinocchio forward kinematics of the
whole robot model (not LegIK's own reduced leg model)."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
import pytest

from hmpc.robot.leg_ik import LegIK
from hmpc.robot.leg_ik.algebra import ARRAYS, columns
from hmpc.robot.leg_ik.leg import POLISH_STEPS
from hmpc.robot.leg_ik.numeric import TOL, levenberg_marquardt
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot
from hmpc.robot.spec import axis_angle_matrix
from hmpc.robot.state import RobotState
from hmpc.rotations import matrix_to_quat, quat_to_matrix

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


def full_model_sole(robot: Robot, side: str, base: pin.SE3, leg_theta, data: pin.Data | None = None) -> pin.SE3:
    """World pose of the sole frame for leg angles [rad] and a base-link pose, by full-model
    pinocchio kinematics (the other joints at 0: they do not move the legs)."""
    pm = robot.pin_model
    root = base * pm.frames[pm.getFrameId(robot.meta.base_link)].placement.inverse()
    q = pin.neutral(pm)
    q[:7] = pin.SE3ToXYZQUAT(root)
    for name, value in zip(robot.meta.legs[side], leg_theta):
        q[pm.joints[pm.getJointId(name)].idx_q] = value
    data = pm.createData() if data is None else data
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


# ---- solve_batch: the vectorized closed form ------------------------------------------------------
def batch_of(samples: list[dict]) -> tuple[np.ndarray, ...]:
    """World poses (base, sole) as solve_batch's arrays base_pos, base_rot, foot_pos, foot_rot."""
    return (np.array([p["base"].translation for p in samples]), np.array([p["base"].rotation for p in samples]),
            np.array([p["sole"].translation for p in samples]), np.array([p["sole"].rotation for p in samples]))


def scalar_ok(res) -> bool:
    return res.reachable and res.within_limits and res.residual <= 1e-9


@pytest.fixture(scope="module")
def general_ik(tmp_path_factory) -> LegIK:
    return LegIK(modified_robot(tmp_path_factory.mktemp("general"), _tilted_hip_swapped_ankle))


@pytest.mark.parametrize("case", ["left", "right", "general"])
def test_batch_equals_scalar(robot, ik, general_ik, case):
    # poses partly beyond the limits and guesses up to 0.8 rad off (other branches, 2 pi shifts, more
    # than one branch costed): the batch takes the scalar solve's branch wherever it has the same guess
    side, solver = ("left", general_ik) if case == "general" else (case, ik)
    rng = np.random.default_rng({"left": 20, "right": 21, "general": 22}[case])
    leg = solver.legs[side]
    thetas = rng.uniform(leg.lo - 0.2, leg.hi + 0.2, (250, 6))
    thetas[:, KNEE] = rng.uniform(0.02, 2.4, len(thetas))
    samples = [world_frames(solver.robot, side, t, rng)[1] for t in thetas]
    guess = thetas + rng.uniform(-0.8, 0.8, thetas.shape)
    theta, residual, ok = solver.solve_batch(side, *batch_of(samples), guess)
    assert theta.shape == (len(samples), 6) and residual.shape == ok.shape == (len(samples),)
    for i, p in enumerate(samples):
        res = solve(solver, side, p, guess=guess[i])
        assert np.abs(theta[i] - res.theta).max() <= 1e-10
        assert ok[i] == scalar_ok(res) and (res.reachable and res.residual <= 1e-9)
        assert residual[i] <= 1e-9
    assert 0.2 < ok.mean() < 0.9  # both within and beyond the limits


def test_batch_singular_hip(robot, ik):
    # hip roll at 90 deg: the yaw and pitch axes align, both turns are singular (they keep the guess)
    # and the polish finds the pose; the batch as the scalar solve
    rng = np.random.default_rng(29)
    side, thetas = "right", []
    for i in range(8):
        theta0 = random_leg(ik, side, rng)
        theta0[1] = np.pi / 2 * (1 if i % 2 else -1)
        thetas.append(theta0)
    samples = [world_frames(robot, side, t, rng)[1] for t in thetas]
    guess = np.array(thetas) + rng.uniform(-0.3, 0.3, (len(thetas), 6))
    theta, residual, ok = ik.solve_batch(side, *batch_of(samples), guess)
    assert residual.max() <= 1e-9 and not ok.any()  # beyond the hip roll's range
    for t, g, p in zip(theta, guess, samples):
        res = solve(ik, side, p, guess=g)
        assert res.reachable and not res.within_limits and np.abs(t - res.theta).max() <= 1e-10
        assert max(sole_error(robot, side, p["base"], t, p["sole"])) <= 1e-9


@pytest.mark.parametrize("side", SIDES)
def test_batch_residual_by_pinocchio(robot, ik, side):
    # the batch's numpy forward kinematics against full-model pinocchio: solved poses reached, and the
    # residual of poses out of reach is the error pinocchio measures
    rng = np.random.default_rng(23 if side == "left" else 24)
    samples, far = [], []
    for i in range(60):
        theta0 = random_leg(ik, side, rng, knee=(0.0, 0.0) if i % 2 else (0.02, 2.4))
        data, poses = world_frames(robot, side, theta0, rng)
        if i % 2:  # out of reach, by up to 5 cm
            hip, ankle = hip_and_ankle(robot, side, data)
            poses["sole"] = pin.SE3(poses["sole"].rotation, poses["sole"].translation
                                    + rng.uniform(0.001, 0.05) * (ankle - hip) / np.linalg.norm(ankle - hip))
        (far if i % 2 else samples).append(poses)
    theta, residual, ok = ik.solve_batch(side, *batch_of(samples + far), np.tile(ik.legs[side].nominal, (60, 1)))
    assert ok[:len(samples)].all() and not ok[len(samples):].any()
    for t, r, p in zip(theta, residual, samples + far):
        pos_err, rot_err = sole_error(robot, side, p["base"], t, p["sole"])
        assert abs(r - max(pos_err, rot_err)) <= 1e-12
    assert residual[:len(samples)].max() <= 1e-12 and residual[len(samples):].min() >= 1e-3


def test_batch_stretched_and_unreachable(robot, ik):
    # a batch mixing bent, stretched, a hair beyond stretch (still reachable), beyond reach and an
    # orientation beyond the ankle: ok is False exactly for the unreachable ones
    rng = np.random.default_rng(25)
    side, samples, truth, expect = "left", [], [], []
    for i in range(40):
        kind = i % 5
        theta0 = random_leg(ik, side, rng, knee=(0.02, 2.4) if kind == 0 else (0.0, 0.0))
        data, poses = world_frames(robot, side, theta0, rng)
        hip, ankle = hip_and_ankle(robot, side, data)
        out = (ankle - hip) / np.linalg.norm(ankle - hip)
        if kind == 2:
            poses["sole"] = pin.SE3(poses["sole"].rotation, poses["sole"].translation + 5e-10 * out)
        elif kind == 3:
            poses["sole"] = pin.SE3(poses["sole"].rotation, poses["sole"].translation + 0.02 * out)
        elif kind == 4:  # under the hip with a bent knee, the sole rolled 1 rad beyond the ankle
            poses = {"base": pin.SE3(np.eye(3), np.zeros(3)),
                     "sole": pin.SE3(axis_angle_matrix(X, 1.0), np.array([0.0, 0.08, -0.6]))}
        samples.append(poses)
        truth.append(theta0)
        expect.append(kind < 3)
    guess = np.array(truth) + rng.uniform(-0.05, 0.05, (len(truth), 6))
    theta, residual, ok = ik.solve_batch(side, *batch_of(samples), guess)
    assert list(ok) == expect
    for i, (t, p) in enumerate(zip(truth, samples)):
        if i % 5 in (1, 2):
            assert theta[i, KNEE] == 0.0 and np.abs(theta[i] - t).max() <= 1e-8
            assert residual[i] <= (1e-12 if i % 5 == 1 else 1e-9)
        elif i % 5 == 0:
            assert np.abs(theta[i] - t).max() <= 1e-9 and residual[i] <= 1e-12
        else:
            assert residual[i] > 0.01
        assert np.abs(theta[i] - solve(ik, side, p, guess=guess[i]).theta).max() <= 1e-10


def test_batch_path_is_continuous(robot, ik):
    # the step path sampled densely (its knee stretches fully once), guessed by the straight line
    # between its end postures as reference.py guesses by the key frames: continuous, and the truth
    side, n = "right", 2001
    truth = step_path(n)
    s = np.linspace(0.0, 1.0, n)
    base_pos = np.linspace([0.0, 0.0, 0.8], [0.3, -0.05, 0.75], n)
    base_rot = np.array([axis_angle_matrix(Z, -0.3 * a) @ axis_angle_matrix(X, 0.1 * a) for a in s])
    data = robot.pin_model.createData()
    soles = [full_model_sole(robot, side, pin.SE3(r, p), t, data) for p, r, t in zip(base_pos, base_rot, truth)]
    guess = truth[0] + s[:, None] * (truth[-1] - truth[0])
    theta, residual, ok = ik.solve_batch(side, base_pos, base_rot, np.array([q.translation for q in soles]),
                                         np.array([q.rotation for q in soles]), guess)
    assert ok.all() and residual.max() <= 1e-9
    assert np.abs(theta - truth).max() <= 1e-9
    assert np.abs(np.diff(theta, axis=0)).max() <= 2.0 * np.abs(np.diff(truth, axis=0)).max()


def test_batch_polish_and_jacobian(robot, ik):
    # the batch's Levenberg-Marquardt polish: its analytic world Jacobian against finite differences,
    # and convergence to TOL within POLISH_STEPS from postures 1e-6 rad off
    side = "left"
    leg, rng = ik.legs[side], np.random.default_rng(26)
    samples = [world_frames(robot, side, random_leg(ik, side, rng), rng)[1] for _ in range(20)]
    base_pos, base_rot, foot_pos, foot_rot = batch_of(samples)
    truth, _, ok = ik.solve_batch(side, base_pos, base_rot, foot_pos, foot_rot, np.tile(leg.nominal, (20, 1)))
    assert ok.all()
    chain = leg.chain
    evaluate = chain.evaluator(*chain.parent(columns(base_rot), columns(base_pos), ARRAYS),
                               columns(foot_rot), columns(foot_pos))
    rows = np.arange(20)
    _, _, jac = evaluate(truth, rows)  # at the solution (the error's Jacobian there is exactly -jac)
    for k in range(6):
        step = np.zeros(6)
        step[k] = 1e-6
        e_plus, _, _ = evaluate(truth + step, rows)
        e_minus, _, _ = evaluate(truth - step, rows)
        assert np.abs((e_minus - e_plus) / 2e-6 - jac[:, :, k]).max() <= 1e-8
    start = truth + rng.uniform(-1e-6, 1e-6, truth.shape)
    polished, residual, taken = levenberg_marquardt(evaluate, start, POLISH_STEPS)
    assert residual.max() <= TOL and taken.max() <= POLISH_STEPS
    assert np.abs(polished - truth).max() <= 1e-10


def test_batch_without_closed_form(tmp_path):
    robot = modified_robot(tmp_path, _offset_ankle)
    ik = LegIK(robot)
    rng = np.random.default_rng(27)
    poses = general_poses(robot, ik, 8, rng)
    guess = np.array([t for t, _ in poses]) + rng.uniform(-0.2, 0.2, (len(poses), 6))
    theta, residual, ok = ik.solve_batch("left", *batch_of([p for _, p in poses]), guess)
    for i, (_, p) in enumerate(poses):
        res = solve(ik, "left", p, guess=guess[i])
        assert np.array_equal(theta[i], res.theta) and residual[i] == res.residual and ok[i] == scalar_ok(res)


def test_batch_arguments(ik):
    # a base pose for all samples, the nominal guess by default, no samples, a bad side
    feet = np.array([[0.0, 0.08, -0.6], [0.05, 0.1, -0.55], [0.0, 0.08, -0.879]])  # the last: knee stretched
    theta, residual, ok = ik.solve_batch("left", np.zeros(3), np.eye(3), feet, np.eye(3))
    for t, r, k, foot in zip(theta, residual, ok, feet):
        res = ik.solve("left", np.zeros(3), np.eye(3), foot, np.eye(3))
        assert np.abs(t - res.theta).max() <= 1e-10 and k == scalar_ok(res) and r <= 1e-9
    assert ok.all() and theta[2, KNEE] == 0.0
    empty = ik.solve_batch("left", np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3)))
    assert [a.shape for a in empty] == [(0, 6), (0,), (0,)]
    with pytest.raises(ValueError, match="side"):
        ik.solve_batch("middle", np.zeros(3), np.eye(3), feet, np.eye(3))


def test_batch_timing(robot, ik, record_property):
    # 35,000 random reachable samples of one leg (a 35 s trajectory at 1 kHz): timed, not asserted
    side, n = "left", 35_000
    leg, rng = ik.legs[side], np.random.default_rng(28)
    truth = rng.uniform(leg.lo, leg.hi, (n, 6))
    truth[:, KNEE] = rng.uniform(0.02, 2.4, n)
    base_pos = rng.normal(0.0, 0.5, (n, 3))
    base_rot = quat_to_matrix(rng.normal(0.0, 1.0, (n, 4)))
    spot = rng.choice(n, 50, replace=False)  # the targets: numpy kinematics, checked by pinocchio here
    chain, xp = leg.chain, ARRAYS
    sole_rot, sole_pos, _, _ = chain.forward(*chain.parent(columns(base_rot), columns(base_pos), xp),
                                             np.ascontiguousarray(truth.T), xp)
    foot_rot, foot_pos = np.moveaxis(np.array(sole_rot), [0, 1], [1, 2]), np.array(sole_pos).T
    data = robot.pin_model.createData()
    for i in spot:
        reached = full_model_sole(robot, side, pin.SE3(base_rot[i], base_pos[i]), truth[i], data)
        assert np.allclose(reached.rotation, foot_rot[i], atol=1e-12)
        assert np.allclose(reached.translation, foot_pos[i], atol=1e-12)
    guess = truth + rng.uniform(-0.05, 0.05, truth.shape)
    times = []
    for _ in range(3):
        start = time.perf_counter()
        theta, residual, ok = ik.solve_batch(side, base_pos, base_rot, foot_pos, foot_rot, guess)
        times.append(time.perf_counter() - start)
    assert ok.all() and residual.max() <= 1e-9 and np.abs(theta - truth).max() <= 1e-9
    record_property("batch_35k_ms", 1e3 * min(times))
    print(f"\nsolve_batch: {n} samples in {1e3 * min(times):.0f} ms (best of 3)")
