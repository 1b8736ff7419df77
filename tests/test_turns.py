"""Turns of any size (issue 13): the CD-MPC's base rotation in a chart per key frame, the WB-MPC's targets slerped
across charts, the windows of a choreography that spins (tests/data/choreo/spin.yaml: 450 degrees to the left,
270 back, 225 within some 15-key-frame windows) agreeing on every key frame, and that choreography danced.
The model's charts against a direct simulation and a 3π turn solved: tests/test_centroidal.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from formulations import centroidal as cdm
from hmpc import choreography
from hmpc.choreography.reference import ReferenceMotion
from hmpc.mpc.cd import CentroidalMPC, interval_evaluator
from hmpc.mpc.wb import TARGET_IN, TARGET_OUT, stage_targets
from hmpc.rotations import matrix_to_quat, quat_exp, quat_log, quat_multiply, quat_to_matrix, slerp

SPIN = Path(__file__).resolve().parent / "data" / "choreo" / "spin.yaml"
CONJUGATE = np.array([1.0, -1.0, -1.0, -1.0])


def heading(quat: np.ndarray) -> np.ndarray:
    """The yaw [rad] of the x axis of rotations (n, 4), unwrapped along the samples."""
    rot = quat_to_matrix(quat)
    return np.unwrap(np.arctan2(rot[:, 1, 0], rot[:, 0, 0]))


@pytest.fixture(scope="module")
def spin(robot):
    return CentroidalMPC(ReferenceMotion(choreography.load(SPIN, robot), robot))


def test_wb_targets_slerp_the_base_across_charts():
    """Consecutive key frames in different charts (the identity and the half turn, headings across π/2 and across
    ±π, tilted): the WB-MPC's base rotation target is the numpy slerp of the two world rotations, read against
    R̄ (1e-12 rad)."""
    rng = np.random.default_rng(13)
    mass = 40.0
    targets = stage_targets(interval_evaluator(mass), mass)
    for yaw in (1.45, 3.0, -3.05, 7.5):
        world = [quat_multiply(quat_exp([0.0, 0.0, yaw + turn]), quat_exp(rng.uniform(-0.1, 0.1, 3)))
                 for turn in (0.0, 0.3)]
        rots = np.array([quat_to_matrix(q) for q in world])
        charts = cdm.base_charts(rots)
        theta = cdm.chart_coordinates(rots, charts)
        s, tau = rng.uniform(0.2, 0.8), 0.4
        x0, x1, u = np.zeros(cdm.NX), np.zeros(cdm.NX), np.zeros(cdm.NU)
        x0[cdm.X["base_rot"]], x1[cdm.X["base_rot"]] = theta
        x1[cdm.X["t"]], u[cdm.U["tau"]] = tau, tau
        r_bar = quat_to_matrix(quat_exp([0.0, 0.0, yaw + 0.1]))
        col = np.zeros(TARGET_IN["r_bar"].stop)
        for name, value in {"x_start": x0, "x_end": x1, "u": u, "contact": [1.0, 1.0], "elapsed": s * tau,
                            "inertia": np.eye(3), "rate": 1.0, "chart_start": charts[0], "chart_end": charts[1],
                            "r_bar": r_bar}.items():
            col[TARGET_IN[name]] = np.ravel(value)
        got = np.array(targets(col)).ravel()[TARGET_OUT["base_rotation"]]
        want = quat_log(quat_multiply(slerp(world[0], world[1], s)[0], matrix_to_quat(r_bar) * CONJUGATE))
        assert np.abs(got - want).max() < 1e-12, yaw


def test_the_windows_of_a_spin_agree_on_every_key_frame(spin):
    """Every window of the spin's padded schedule writes each key frame alike (its chart, the base rotation in it,
    the feet's unwrapped yaw), so a plan shifted by one key frame starts the next window in its coordinates; the
    charts give back the reference's base rotations (1e-12) with |θ| within π/2 and the tilt, while the feet's yaw
    counts past 2π."""
    n = spin.options.horizon
    windows = [spin.window_reference(k0) for k0 in range(spin.n_keyframes)]
    rows = {}
    for k0, ref in enumerate(windows):
        for k in range(n + 1):
            row = np.concatenate([ref.x_ref[k], ref.charts[k].ravel()])
            assert np.array_equal(rows.setdefault(k0 + k, row), row), (k0, k)
    wb, _, _ = spin._key_references
    keys = sorted(rows)
    theta = np.array([rows[k][cdm.X["base_rot"]] for k in keys])
    charts = np.array([rows[k][cdm.NX:].reshape(3, 3) for k in keys])
    assert np.abs(cdm.chart_rotations(theta, charts) - quat_to_matrix(wb.base_quat[keys])).max() < 1e-12
    assert np.linalg.norm(theta, axis=1).max() < 0.5 * np.pi + 0.05
    assert np.any(charts[:, 0, 0] < 0) and np.any(charts[:, 0, 0] > 0)  # both charts in use
    yaw = np.array([rows[k][cdm.X["left_rpy"].stop - 1] for k in keys])
    assert yaw.max() == pytest.approx(np.radians(450.0), abs=1e-9)  # 2.5 turns, counted
    assert yaw[-1] == pytest.approx(np.pi, abs=1e-9)
    turned = heading(wb.base_quat[keys])
    assert np.abs(turned[n:] - turned[:-n]).max() > np.pi  # more than π within a window


def test_the_cd_plans_of_the_spin_follow_its_turns(robot):
    """The CD-MPC solved window after window over the spin's first 40 key frames (to 427 degrees): each plan's
    world base rotations (`CDPlan.base_rotations`) stay within 10 degrees of the reference's at all 16 key frames
    (measured: 8.4; the plan lags while turning, as its angular momentum is weighed against a reference of 0), and
    each window starts where the previous plan put its key frame, in the world."""
    cd = CentroidalMPC(ReferenceMotion(choreography.load(SPIN, robot), robot))
    wb, _, _ = cd._key_references
    previous = None
    for k0 in range(40):
        plan = cd.solve(k0)
        planned = plan.base_rotations()
        reference = quat_to_matrix(wb.base_quat[k0:k0 + len(planned)])
        error = np.linalg.norm(quat_log(matrix_to_quat(planned @ np.swapaxes(reference, -1, -2))), axis=-1)
        assert np.degrees(error).max() < 10.0, (k0, np.degrees(error).max())
        if previous is not None:
            assert np.abs(planned[0] - previous.base_rotations()[1]).max() < 1e-15
        previous = plan


@pytest.mark.slow
def test_the_spin_dances_to_its_end(robot):
    """Two full turns (450 degrees left, 270 back) in 20 s of stepping, danced to the end without a fall (about 65
    s). The base's heading, unwrapped at 1 kHz, ends within 3 degrees of the reference's 180 (measured: 0.5; the
    CD-MPC's base-rotation weight lets Part 1 stand 2.8 degrees from its key poses at the median, docs/weights.md)
    and never lags it by 15 degrees (measured: 8.8, while turning 45 degrees a step): no turn lost or gained. The
    CoM within 5 cm RMS of the reference (measured 3.0 cm; Part 1 3.5 cm)."""
    from hmpc.loop.dance import dance

    choreo = choreography.load(SPIN, robot)
    result = dance(robot, choreo, progress=False)
    assert not result.summary["fell"], result.summary["fall"]
    t = result.log["t"]
    assert t[-1] == pytest.approx(choreo.times[-1], abs=2e-3)
    measured = heading(result.log["base_quat"])
    wb = ReferenceMotion(choreo, robot).whole_body(t)
    error = np.degrees(measured - heading(wb.base_quat))
    assert np.degrees(heading(wb.base_quat)[-1]) == pytest.approx(180.0, abs=1e-6)
    assert abs(error[-1]) < 3.0 and np.abs(error).max() < 15.0, (error[-1], np.abs(error).max())
    assert result.summary["com_rms_err"] < 0.05
