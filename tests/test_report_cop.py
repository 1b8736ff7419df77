"""The planned centre of pressure (hmpc.loop.log_schema) against point forces summed into a wrench, the contact
kinds a run log records, and cop.png (hmpc.study.report)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from run_logs import JOINTS, synthetic_log

from hmpc.loop import log_schema
from hmpc.rotations import rpy_to_matrix
from hmpc.study.report import _cop_figure, _save

SOLE = (-0.10, 0.15, -0.05, 0.05)  # humanoid32's sole rectangle [m], sole frame
SOLES = {"left": SOLE, "right": SOLE}
WEIGHT = 57.32 * 9.80665  # humanoid32's weight [N]
RNG_SEED = 12


def point_forces(rng: np.random.Generator, points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Forces (m, 3) [N] at `points`, pressing along `normal` (20 to 200 N) with tangential parts inside a friction
    cone of 0.5."""
    tangent = rng.normal(size=(len(points), 3))
    tangent -= np.outer(tangent @ normal, normal)
    press = rng.uniform(20.0, 200.0, len(points))
    return press[:, None] * normal + 0.5 * rng.uniform(0.0, 1.0, (len(points), 1)) * press[:, None] * (
        tangent / np.linalg.norm(tangent, axis=1, keepdims=True))


def wrench_about(origin: np.ndarray, points: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The total force and the moment about `origin` of point forces."""
    return forces.sum(0), np.cross(points - origin, forces).sum(0)


def pressure_centre(points: np.ndarray, forces: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The centre of pressure of point forces on one plane: their points weighted by the normal forces."""
    weights = forces @ normal
    return weights @ points / weights.sum()


def sole_points(rng: np.random.Generator, m: int) -> np.ndarray:
    """m random points (m, 3) of the sole rectangle, sole frame."""
    return np.stack([rng.uniform(SOLE[0], SOLE[1], m), rng.uniform(SOLE[2], SOLE[3], m), np.zeros(m)], 1)


def toe_pose(pitch: float, yaw: float, line_centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sole frame (origin, rotation) pitched by `pitch` [rad] onto its toe line, whose centre is at `line_centre`."""
    rot = rpy_to_matrix([0.0, pitch, yaw])
    return line_centre - rot @ [SOLE[1], 0.0, 0.0], rot


def test_flat_sole_on_the_floor() -> None:
    rng = np.random.default_rng(RNG_SEED)
    origin, rot = np.array([0.3, -0.1, 0.0]), rpy_to_matrix([0.0, 0.0, 0.7])
    points = origin + sole_points(rng, 7) @ rot.T
    ez = np.array([0.0, 0.0, 1.0])
    forces = point_forces(rng, points, ez)
    f, eta = wrench_about(origin, points, forces)
    cop = log_schema.cop_on_plane(f, eta, origin, origin * [1.0, 1.0, 0.0], ez, 1.0)
    np.testing.assert_allclose(cop, pressure_centre(points, forces, ez), atol=1e-12)


def test_sole_pitched_onto_its_toe() -> None:
    """Forces along the toe line of a sole pitched 0.3 rad: the moment about the sole origin (0.045 m above the
    floor) moves onto the line, and in the sole frame the CoP is at x_max, z = 0."""
    rng = np.random.default_rng(RNG_SEED + 1)
    line_centre = np.array([0.2, 0.08, 0.0])
    origin, rot = toe_pose(0.3, -0.4, line_centre)
    assert origin[2] == pytest.approx(SOLE[1] * np.sin(0.3))
    lateral = rng.uniform(SOLE[2], SOLE[3], 5)
    points = line_centre + np.outer(lateral, rot[:, 1])
    ez = np.array([0.0, 0.0, 1.0])
    forces = point_forces(rng, points, ez)
    f, eta = wrench_about(origin, points, forces)
    cop = log_schema.cop_on_plane(f, eta, origin, line_centre, ez, 1.0)
    np.testing.assert_allclose(cop, pressure_centre(points, forces, ez), atol=1e-12)
    local = rot.T @ (cop - origin)
    weights = forces[:, 2] / forces[:, 2].sum()
    np.testing.assert_allclose(local, [SOLE[1], weights @ lateral, 0.0], atol=1e-12)


def test_inclined_surface_and_the_force_threshold() -> None:
    """On a plane rolled 0.4 rad the CoP is the normal-force weighted mean of the points, whichever point of the
    plane the formula starts from; a normal force under the threshold gives nan."""
    rng = np.random.default_rng(RNG_SEED + 2)
    rot = rpy_to_matrix([0.4, 0.0, 0.2])
    normal, origin = rot[:, 2], np.array([0.1, 0.3, 0.12])
    points = origin + sole_points(rng, 6) @ rot.T
    forces = point_forces(rng, points, normal)
    f, eta = wrench_about(origin, points, forces)
    ref = pressure_centre(points, forces, normal)
    for start in (origin, origin + 0.3 * rot[:, 0] - 0.2 * rot[:, 1]):
        np.testing.assert_allclose(log_schema.cop_on_plane(f, eta, origin, start, normal, 1.0), ref, atol=1e-12)
    fn = f @ normal
    batch = log_schema.cop_on_plane(np.stack([f, 0.5 * f]), np.stack([eta, 0.5 * eta]), origin, origin, normal,
                                    0.75 * fn)
    np.testing.assert_allclose(batch[0], ref, atol=1e-12)
    assert np.isnan(batch[1]).all()


def test_wb_wrenches_read_the_layout_of_the_wb_mpc_input() -> None:
    from formulations.whole_body import make_layout
    from hmpc.robot.kinematics import SymbolicKinematics
    from hmpc.robot.model import Robot

    robot = Robot.load("humanoid32")
    lay = make_layout(robot, SymbolicKinematics(robot))
    u = np.arange(2.0 * lay.nu).reshape(2, lay.nu)
    force, moment = log_schema.wb_wrenches({"wb_u": u, "joint_names": np.array(robot.joint_names)})
    for i, side in enumerate(("left", "right")):
        np.testing.assert_array_equal(force[:, i], u[:, lay.u[f"f_{side}"]])
        np.testing.assert_array_equal(moment[:, i], u[:, lay.u[f"eta_{side}"]])


TOE_ROWS = slice(100, 200)  # the left foot's toe contact in the log of `toe_log`
FREE_ROWS = slice(200, 250)  # the left foot free
STONE = {"point": [0.5, -0.1, 0.1], "normal": [0.0, -np.sin(0.3), np.cos(0.3)], "friction": 2.0}
LEFT_X = 0.5  # m: the left sole stands beside the stone, within a sole length of it, and far from the floor's point


def toe_log(rng: np.random.Generator, n: int = 300) -> tuple[dict, np.ndarray, np.ndarray]:
    """A synthetic log whose left sole stands flat on the floor, then pitched 0.25 rad onto its toe (TOE_ROWS,
    point forces along the line), then free (no force), and whose right sole stands on an inclined stone (STONE,
    point forces over the sole); the run_info records both surfaces and the left foot's contacts. Returns the log
    and the reference CoP (n, 2, 3) [m] (nan where free) and the lateral toe positions' weighted mean per row."""
    log = synthetic_log(n=n, joint_names=JOINTS)
    ez = np.array([0.0, 0.0, 1.0])
    pos, rot = np.zeros((n, 2, 3)), np.tile(np.eye(3), (n, 2, 1, 1))
    u, ref, lateral_mean = np.zeros((n, len(JOINTS) + 12)), np.full((n, 2, 3), np.nan), np.zeros(n)
    stone_rot = rpy_to_matrix([0.3, 0.0, 0.0])
    stone_origin = np.asarray(STONE["point"])
    for k in range(n):
        if k < TOE_ROWS.start:
            pos[k, 0], rot[k, 0] = [LEFT_X, 0.08, 0.0], np.eye(3)
            points = pos[k, 0] + sole_points(rng, 4)
        elif k < TOE_ROWS.stop:
            line_centre = np.array([LEFT_X + SOLE[1], 0.08, 0.0])
            pos[k, 0], rot[k, 0] = toe_pose(0.25, 0.0, line_centre)
            lateral = rng.uniform(SOLE[2], SOLE[3], 3)
            points = line_centre + np.outer(lateral, rot[k, 0][:, 1])
        else:
            pos[k, 0], rot[k, 0] = [LEFT_X + 0.1, 0.08, 0.05], np.eye(3)
            points = None
        if points is not None:
            forces = point_forces(rng, points, ez)
            u[k, 32:35], u[k, 35:38] = wrench_about(pos[k, 0], points, forces)
            ref[k, 0] = pressure_centre(points, forces, ez)
            if TOE_ROWS.start <= k < TOE_ROWS.stop:
                lateral_mean[k] = forces[:, 2] @ lateral / forces[:, 2].sum()
        pos[k, 1], rot[k, 1] = stone_origin + [0.01, 0.02, 0.0] @ stone_rot.T, stone_rot
        points = pos[k, 1] + sole_points(rng, 4) @ stone_rot.T
        forces = point_forces(rng, points, stone_rot[:, 2])
        u[k, 38:41], u[k, 41:44] = wrench_about(pos[k, 1], points, forces)
        ref[k, 1] = pressure_centre(points, forces, stone_rot[:, 2])
    t = log["t"]
    contacts = {"left": [{"start": 0.0, "end": float(t[TOE_ROWS.start]), "kind": "flat"},
                         {"start": float(t[TOE_ROWS.start]), "end": float(t[TOE_ROWS.stop]), "kind": "toe"},
                         {"start": float(t[TOE_ROWS.stop]), "end": None, "kind": "free"}],
                "right": [{"start": 0.0, "end": None, "kind": "flat"}]}
    floor = {"point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0], "friction": 2.0}
    run = json.loads(str(log["run_info"])) | {"surfaces": [floor, STONE], "contacts": contacts}
    log |= {"foot_pose_pos": pos, "foot_pose_rot": rot, "wb_u": u, "run_info": np.array(json.dumps(run))}
    return log, ref, lateral_mean


def test_planned_cop_of_a_log_on_the_toe_line_and_a_stone() -> None:
    log, ref, lateral_mean = toe_log(np.random.default_rng(RNG_SEED + 3))
    kinds = log_schema.contact_kinds(log)
    assert (kinds[:TOE_ROWS.start, 0] == "flat").all() and (kinds[TOE_ROWS, 0] == "toe").all()
    assert (kinds[TOE_ROWS.stop:, 0] == "free").all() and (kinds[:, 1] == "flat").all()
    cop = log_schema.planned_cop(log, SOLES, WEIGHT)
    np.testing.assert_allclose(cop, ref, atol=1e-12)  # nan where free: no force
    local = log_schema.in_sole_frame(log, cop)
    np.testing.assert_allclose(local[TOE_ROWS, 0, 0], SOLE[1], atol=1e-12)
    np.testing.assert_allclose(local[TOE_ROWS, 0, 1], lateral_mean[TOE_ROWS], atol=1e-12)
    np.testing.assert_allclose(local[:, 1, 2], 0.0, atol=1e-12)  # on the stone's plane, not the floor's
    point, normal = log_schema.contact_planes(log, SOLES, kinds)
    np.testing.assert_allclose(normal[:, 1], np.tile(STONE["normal"], (len(cop), 1)), atol=1e-15)
    np.testing.assert_allclose(normal[:, 0], np.tile([0.0, 0.0, 1.0], (len(cop), 1)), atol=1e-15)


def test_contact_kinds_of_a_log_without_them_follow_the_reference_stance() -> None:
    log = synthetic_log(n=100)
    np.testing.assert_array_equal(log_schema.contact_kinds(log) == "flat", log["ref_stance"])


def test_run_info_records_the_choreography_contacts() -> None:
    from hmpc.choreography.yaml_format import load_choreography
    from hmpc.robot.model import Robot

    robot = Robot.load("humanoid32")
    choreo = load_choreography(Path(__file__).parent / "data" / "choreo" / "toe_step.yaml", robot)
    run = log_schema.run_identity(robot, choreo)
    t = np.linspace(choreo.times[0], choreo.times[-1] + 0.5, 2001)
    kinds = log_schema.contact_kinds({"t": t, "run_info": np.array(json.dumps(run))})
    k = np.clip(np.searchsorted(choreo.times, t, side="right") - 1, 0, choreo.n_keyframes - 2)
    inside = t < choreo.times[-1]
    np.testing.assert_array_equal(kinds[inside], choreo.interval_kinds()[k[inside]])
    np.testing.assert_array_equal(kinds[~inside], np.broadcast_to(choreo.kind[-1], kinds[~inside].shape))
    assert {"toe", "flat", "free"} <= set(kinds.ravel())


def test_cop_figure_draws_the_planned_and_measured_cop_in_the_sole_frame(tmp_path: Path) -> None:
    log, ref, _ = toe_log(np.random.default_rng(RNG_SEED + 4))
    log["foot_cop"] = ref  # measured as planned
    fig = _cop_figure(log, SOLES, WEIGHT)
    ax = fig.axes[0]  # left sole, x
    planned, measured = (line.get_ydata() for line in ax.lines if line.get_label().startswith(("planned", "meas")))
    np.testing.assert_allclose(planned[TOE_ROWS], SOLE[1], atol=1e-12)
    np.testing.assert_allclose(measured, planned, atol=1e-12, equal_nan=True)
    edges = sorted(line.get_ydata()[0] for line in ax.lines if line.get_linestyle() == "--")
    assert edges == [SOLE[0], SOLE[1]]
    assert _save(fig, tmp_path / "cop.png", "toe").stat().st_size > 20_000
