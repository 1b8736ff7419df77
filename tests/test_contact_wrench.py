"""Contact wrench constraints (formulations.contact) against wrenches built from point forces on the sole."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from formulations import contact as wc
from formulations.centroidal import rpy_matrix

SOLE = (-0.10, 0.15, -0.05, 0.05)
WEIGHT = 400.0  # N
F_MIN = 4.0


def _rows_function():
    f, eta, c, par = ca.SX.sym("f", 3), ca.SX.sym("eta", 3), ca.SX.sym("c"), ca.SX.sym("p", wc.N_PARAM)
    rows = wc.wrench_rows(f, eta, c, par, WEIGHT)
    return ca.Function("rows", [f, eta, c, par], [rows.h]), rows.lower, rows.upper


ROWS, LOWER, UPPER = _rows_function()


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return np.array(rpy_matrix(np.array([roll, pitch, yaw])))


def _wrench(points: np.ndarray, forces: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Resultant force and moment about `origin` of point forces (world)."""
    return forces.sum(0), np.cross(points - origin, forces).sum(0)


def _rows(kind, normal, rot, force, moment, flag=1.0):
    par = wc.contact_parameters(kind, normal, rot, SOLE, F_MIN)
    return np.array(ROWS(force, moment, flag, par)).ravel()


def _in_cone(rng, frame: np.ndarray, n: int, mu: float) -> np.ndarray:
    """n forces strictly inside the friction pyramid of the frame (columns t_x, t_y, normal)."""
    fz = rng.uniform(20.0, 100.0, n)
    local = np.column_stack([rng.uniform(-0.95, 0.95, n) * mu * fz, rng.uniform(-0.95, 0.95, n) * mu * fz, fz])
    return local @ frame.T


@pytest.mark.parametrize("angles", [(0.0, 0.0, 0.0), (0.0, 0.0, 2.5), (0.2, -0.15, -1.0)])
def test_flat_contact_rows_are_the_cop_and_cone_margins(angles):
    """Point forces inside the cone at points of the sole: every row >= 0, and the CoP rows are the CoP's
    distances to the sole's edges times f_z (normalized)."""
    rng = np.random.default_rng(0)
    rot = _rotation(*angles)
    origin = np.array([0.3, -0.2, 0.05])
    normal = rot[:, 2]  # a flat contact on the surface under the sole
    local = np.column_stack([rng.uniform(SOLE[0], SOLE[1], 4), rng.uniform(SOLE[2], SOLE[3], 4), np.zeros(4)])
    points = origin + local @ rot.T
    frame = wc.contact_frame(normal, rot)
    forces = _in_cone(rng, frame, 4, wc.FRICTION)
    f, eta = _wrench(points, forces, origin)
    h = _rows("flat", normal, rot, f, eta)
    assert np.all(h[: wc.N_CONTACT_ROWS] > 0) and np.allclose(h[wc.N_CONTACT_ROWS:], 0.0)
    fz = f @ normal
    cop = (forces @ normal) @ local[:, :2] / fz  # in the sole frame, which is the contact frame here
    scale = WEIGHT * wc.MOMENT_LENGTH
    expected = np.array([cop[0] - SOLE[0], SOLE[1] - cop[0], cop[1] - SOLE[2], SOLE[3] - cop[1]]) * fz / scale
    np.testing.assert_allclose(h[5:9], expected, rtol=1e-12, atol=1e-12)
    assert h[0] == pytest.approx((fz - F_MIN) / WEIGHT, rel=1e-12)


def test_flat_contact_rows_catch_each_violation():
    rot, normal = np.eye(3), np.array([0.0, 0.0, 1.0])
    origin = np.zeros(3)
    cases = {  # point (sole frame), force (world) -> the row that must go negative
        1: ([0.0, 0.0, 0.0], [2.5 * 50.0, 0.0, 50.0]),  # slides forward: mu f_z - f_x < 0
        4: ([0.0, 0.0, 0.0], [0.0, -2.5 * 50.0, 50.0]),
        6: ([0.2, 0.0, 0.0], [0.0, 0.0, 50.0]),  # CoP ahead of the toe edge
        5: ([-0.12, 0.0, 0.0], [0.0, 0.0, 50.0]),
        8: ([0.0, 0.07, 0.0], [0.0, 0.0, 50.0]),
        7: ([0.0, -0.07, 0.0], [0.0, 0.0, 50.0]),
        0: ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),  # below the least normal force
    }
    for row, (point, force) in cases.items():
        f, eta = _wrench(np.array([point]), np.array([force]), origin)
        h = _rows("flat", normal, rot, f, eta)
        assert h[row] < 0, row
        assert np.all(np.delete(h[: wc.N_CONTACT_ROWS], row) >= 0), row


@pytest.mark.parametrize("kind,edge", [("toe", SOLE[1]), ("heel", SOLE[0])])
def test_line_contact_holds_forces_on_its_line_only(kind, edge):
    """A foot pitched onto its toe (heel) edge on the floor: forces on the edge line pass, the CoP in the middle of
    the line's strip; a force a centimetre off the line (beyond the strip's half-width) violates a row."""
    pitch = 0.3 if kind == "toe" else -0.3
    rot = _rotation(0.0, pitch, 0.7)
    line = rot @ np.array([edge, 0.0, 0.0])
    origin = np.array([0.1, 0.2, 0.0]) - line * [0, 0, 1]  # the edge on the floor z = 0
    normal = np.array([0.0, 0.0, 1.0])
    rng = np.random.default_rng(1)
    ys = rng.uniform(SOLE[2], SOLE[3], 3)
    points = origin + np.array([rot @ np.array([edge, y, 0.0]) for y in ys])
    assert np.allclose(points[:, 2], 0.0)
    frame = wc.contact_frame(normal, rot)
    forces = _in_cone(rng, frame, 3, wc.FRICTION)
    f, eta = _wrench(points, forces, origin)
    h = _rows(kind, normal, rot, f, eta)
    assert np.all(h[: wc.N_CONTACT_ROWS] > -1e-12)
    strip = wc.LINE_HALF_WIDTH * (f @ normal) / (WEIGHT * wc.MOMENT_LENGTH)  # the CoP in the strip's middle
    np.testing.assert_allclose(h[5:7], strip, rtol=1e-10)
    off = points[:1] + 0.01 * frame[:, 0]
    f, eta = _wrench(off, forces[:1], origin)
    assert min(_rows(kind, normal, rot, f, eta)[5:7]) < -1e-4


def test_inclined_surface_uses_its_own_frame():
    """On a surface inclined 0.4 rad, a force along the surface normal is in the cone, a vertical force of the
    same size leaning out of the cone (tan 0.4 < mu, so rotate the surface steeper than atan(mu)) is not."""
    tilt = 1.2  # rad: atan(2) = 1.107 < 1.2, a vertical force on this surface slips
    rot = _rotation(tilt, 0.0, 0.0)
    normal = rot[:, 2]
    along = _rows("flat", normal, rot, 100.0 * normal, np.zeros(3))
    assert np.all(along[: wc.N_CONTACT_ROWS] > 0)
    vertical = _rows("flat", normal, rot, np.array([0.0, 0.0, 100.0]), np.zeros(3))
    assert min(vertical[1:5]) < 0


def test_free_foot_rows_are_its_wrench():
    f, eta = np.array([1.0, -2.0, 30.0]), np.array([0.5, 0.1, -0.2])
    h = _rows("free", [0, 0, 1], np.eye(3), f, eta, flag=0.0)
    np.testing.assert_allclose(h[: wc.N_CONTACT_ROWS], 0.0)
    np.testing.assert_allclose(h[wc.N_CONTACT_ROWS:], np.concatenate([f / WEIGHT, eta / (WEIGHT * wc.MOMENT_LENGTH)]))
    assert np.all(LOWER[wc.N_CONTACT_ROWS:] == 0) and np.all(UPPER[wc.N_CONTACT_ROWS:] == 0)


def test_cop_region_in_the_heading_frame():
    yaw = 2.0
    flat = wc.cop_region("flat", _rotation(0.0, 0.0, yaw), SOLE)
    np.testing.assert_allclose(flat, SOLE, atol=1e-12)
    toe = wc.cop_region("toe", _rotation(0.0, 0.4, yaw), SOLE)
    w = wc.LINE_HALF_WIDTH
    np.testing.assert_allclose(toe, [(SOLE[1] - w) * np.cos(0.4), (SOLE[1] + w) * np.cos(0.4), *SOLE[2:]], atol=1e-12)
    np.testing.assert_allclose(wc.cop_region("free", np.eye(3), SOLE), 0.0)
    with pytest.raises(ValueError, match="unknown contact kind"):
        wc.cop_region("tiptoe", np.eye(3), SOLE)


def test_cd_mpc_cmp_rows_bound_the_offset_in_the_heading_frame():
    from formulations import centroidal as cd

    models = cd.cd_mpc_models(40.0, n_substeps=2)
    x, u = np.zeros(cd.NX), np.zeros(cd.NU)
    yaw = 0.8
    x[cd.X["left_rpy"]] = [0.0, 0.0, yaw]
    region = np.array([(*wc.cop_region("flat", _rotation(0, 0, yaw), SOLE), yaw),
                       (*wc.cop_region("toe", np.eye(3), SOLE), 0.0)])
    p = cd.stage_parameters([True, True], np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 3)), region)
    inside = np.array([np.cos(yaw), np.sin(yaw)]) * 0.14  # 0.14 m ahead along the left foot's heading
    u[cd.U["left_r"]] = inside
    u[cd.U["right_r"]] = [SOLE[1], 0.0]  # on the right foot's toe line
    h = np.array(models.constraint(x, u, p)).ravel()
    np.testing.assert_allclose(h[:4], np.array([0.14 - SOLE[0], SOLE[1] - 0.14, 0.05, 0.05]) / wc.MOMENT_LENGTH,
                               atol=1e-12)
    np.testing.assert_allclose(h[4:6], wc.LINE_HALF_WIDTH / wc.MOMENT_LENGTH, atol=1e-12)  # the strip's middle
    u[cd.U["left_r"]] = inside * 0.16 / 0.14  # past the toe edge
    assert np.array(models.constraint(x, u, p)).ravel()[1] < 0
    p_swing = cd.stage_parameters([False, True], np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 3)), region)
    assert np.all(np.array(models.constraint(x, u, p_swing)).ravel()[:4] == 0)


def test_saturated_wrench_satisfies_every_row_and_keeps_admissible_ones():
    f, eta, c, par = ca.SX.sym("f", 3), ca.SX.sym("eta", 3), ca.SX.sym("c"), ca.SX.sym("p", wc.N_PARAM)
    saturate = ca.Function("s", [f, eta, c, par], list(wc.saturate_wrench(f, eta, c, par)))
    rng = np.random.default_rng(3)
    for kind in ("flat", "toe", "heel"):
        for _ in range(50):
            rot = _rotation(*rng.uniform(-0.3, 0.3, 2), rng.uniform(-3, 3))
            par_v = wc.contact_parameters(kind, rot[:, 2] if kind == "flat" else [0, 0, 1], rot, SOLE, F_MIN)
            force, moment = rng.normal(0, 150, 3), rng.normal(0, 30, 3)
            fs, ms = (np.array(v).ravel() for v in saturate(force, moment, 1.0, par_v))
            h = np.array(ROWS(fs, ms, 1.0, par_v)).ravel()
            assert h[: wc.N_CONTACT_ROWS].min() > -1e-12, kind
            f2, m2 = (np.array(v).ravel() for v in saturate(fs, ms, 1.0, par_v))
            np.testing.assert_allclose(np.concatenate([f2, m2]), np.concatenate([fs, ms]), atol=1e-10)
    free = saturate([1.0, 2.0, 3.0], [0.1, 0.2, 0.3], 0.0, par_v)
    assert all(np.all(np.array(v) == 0) for v in free)


def test_cd_mpc_rolling_stance_foot_moves_and_pinned_one_stays():
    from formulations import centroidal as cd

    models = cd.cd_mpc_models(40.0, n_substeps=2)
    x, u = np.zeros(cd.NX), np.zeros(cd.NU)
    x[cd.X["p"]] = [0.0, 0.0, 0.8]
    u[cd.U["tau"]] = 0.5
    for side in ("left", "right"):
        u[cd.U[f"{side}_vel"]], u[cd.U[f"{side}_omega"]] = [0.1, 0.0, 0.02], [0.0, 0.3, 0.0]
    inertias = np.tile(np.eye(3), (2, 1, 1))
    p = cd.stage_parameters([True, True], inertias, np.zeros((2, 3)), rolling=[True, False])
    nxt = np.array(models.dynamics(x, u, p)).ravel()
    np.testing.assert_allclose(nxt[cd.X["left_pos"]], [0.05, 0.0, 0.01], atol=1e-15)
    np.testing.assert_allclose(nxt[cd.X["left_rpy"]], [0.0, 0.15, 0.0], atol=1e-15)
    np.testing.assert_allclose(nxt[cd.X["right_pos"]], 0.0, atol=0)
    assert models.stage((True, True), (True, False)).u_bounds[0][cd.U["left_vel"]][0] == -np.inf
    assert models.stage((True, True)).u_bounds[0][cd.U["left_vel"]][0] == 0.0


def test_compiled_contact_parameters_equal_casadi_s():
    """The WB-MPC's generated C of the contact parameters (a batch of both feet over its stages) gives what
    CasADi's virtual machine gives to rounding (the same operations; on the floor's normal bit for bit), every
    kind, random normals and feet, and feet along the normal (the fallback axis), so the frames the constraint
    tests above check."""
    from hmpc.native.build import BatchFunction
    from hmpc.rotations import quat_to_matrix

    rng = np.random.default_rng(5)
    batch = BatchFunction(wc.contact_parameter_function(), batch=22, release_gil=False)
    kinds = rng.choice(wc.KINDS, size=(11, 2))
    q = rng.normal(size=(11, 2, 4))
    rot = quat_to_matrix(q / np.linalg.norm(q, axis=-1, keepdims=True))
    normals = rng.normal(size=(11, 2, 3))
    normals[::3] = 2.0 * rot[::3, :, :, 0]  # along the foot's x axis
    args = (kinds, normals, rot, SOLE, F_MIN, rng.uniform(0.3, 1.5, (11, 2)))
    expected = wc.contact_parameters(*args)
    got = batch(*wc.contact_parameter_inputs(*args))[0].reshape(11, 2, wc.N_PARAM)
    assert np.max(np.abs(got - expected)) < 1e-15
    frames = expected[..., wc.PARAM["frame"]].reshape(11, 2, 3, 3)
    assert np.allclose(frames @ np.swapaxes(frames, -1, -2), np.eye(3), atol=1e-14)
    n = normals / np.linalg.norm(normals, axis=-1, keepdims=True)
    assert np.allclose(frames[..., :, 2], n, atol=1e-15)
    with pytest.raises(ValueError, match="unknown contact kind 'toes'"):
        wc.contact_parameter_inputs(np.array(["flat", "toes"]), normals[0], rot[0], SOLE, F_MIN)
