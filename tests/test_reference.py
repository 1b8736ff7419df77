"""hmpc.choreography.reference: the interpolated reference motion, its leg joint rates (leg Jacobian, checked
against finite differences of the leg IK) and its centroidal references (checked against the
symbolic kinematics); and the reference benchmark's fields."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import REPO

from hmpc import choreography
from hmpc.choreography.reference import ReferenceMotion
from hmpc.robot import leg_ik
from hmpc.robot.kinematics import SymbolicKinematics
from hmpc.robot.meta import SIDES
from hmpc.rotations import quat_to_matrix
from hmpc.study import bench

MARGIN = 1e-3  # s: test times this far inside a moving segment (finite differences stay in it)


@pytest.fixture(scope="module")
def ref(robot) -> ReferenceMotion:
    return ReferenceMotion(choreography.load("part1", robot), robot)


@pytest.fixture(scope="module")
def inner_times(ref) -> np.ndarray:
    """Random times inside moving segments, MARGIN away from their ends (kinks of the interpolation)."""
    c, rng = ref.choreo, np.random.default_rng(0)
    t = rng.uniform(c.times[0], c.times[-1], 4000)
    seg = ref.segments(t)
    end = c.times[seg.k + 1]
    start = end - c.transition[seg.k + 1]
    keep = (t - start > MARGIN) & (end - t > MARGIN)
    return t[keep][:300]


def _leg_columns(ref: ReferenceMotion) -> np.ndarray:
    return np.concatenate([ref.legs[side] for side in SIDES])


def test_leg_rates_are_the_derivative_of_the_ik_positions(ref, inner_times):
    """Against an independent 5-point central difference of the IK angles (step 1e-4 s)."""
    h, legs = 1e-4, _leg_columns(ref)
    wb = ref.whole_body(inner_times)
    th = {k: ref.whole_body(inner_times + k * h).theta[:, legs] for k in (-2, -1, 1, 2)}
    fd = (th[-2] - 8 * th[-1] + 8 * th[1] - th[2]) / (12 * h)
    err = np.abs(wb.dtheta[:, legs] - fd) / np.maximum(np.abs(fd), 1.0)
    assert np.abs(fd).max() > 1.0  # not vacuous: the legs move
    assert err.max() < 1e-7, err.max()


def test_leg_rates_match_the_central_differences_they_replace(ref, inner_times):
    wb, seg = ref.whole_body(inner_times), ref.segments(inner_times)
    for side in SIDES:
        fd = ref._leg_rates_fd(side, inner_times, seg)
        err = np.abs(wb.dtheta[:, ref.legs[side]] - fd) / np.maximum(np.abs(fd), 1.0)
        assert err.max() < 1e-6, (side, err.max())


@pytest.fixture(scope="module")
def hello(robot, tmp_path_factory) -> choreography.Choreography:
    """The documented example (docs/choreography.md): 2 s, a hold from 1.0 s to 1.2 s."""
    text = (REPO / "docs" / "choreography.md").read_text()
    path = tmp_path_factory.mktemp("hello") / "hello.yaml"
    path.write_text(text.split("```yaml\n")[1].split("```")[0])
    return choreography.load(path, robot)


def test_everything_holds_still_outside_the_transitions(robot, hello):
    ref = ReferenceMotion(hello, robot)
    wb = ref.whole_body([1.05, 1.15, 2.0, 2.5])  # in the hold, at and after the last key frame
    assert not np.any(wb.dtheta) and not np.any(wb.base_vel) and not np.any(wb.foot_vel)
    assert np.array_equal(wb.theta[0], wb.theta[1]) and np.array_equal(wb.theta[2], wb.theta[3])
    cen = ref.centroidal(wb)
    assert np.abs(cen.L).max() < 1e-12 and np.abs(cen.com_vel).max() < 1e-12 and np.abs(cen.L_hat).max() < 1e-12
    moving = ref.whole_body([1.3])
    assert np.abs(moving.dtheta[0, _leg_columns(ref)]).max() > 0.01  # the left foot steps


def test_stance_feet_stay_put_and_ik_is_exact(ref, inner_times):
    wb = ref.whole_body(inner_times)
    assert wb.ik_residual.max() < 1e-9
    for i, side in enumerate(SIDES):
        rot_b = quat_to_matrix(wb.base_quat)
        reached = np.array([ref.ik.forward(side, p, r, th)[0]
                            for p, r, th in zip(wb.base_pos[:20], rot_b[:20], wb.theta[:20, ref.legs[side]])])
        assert np.abs(reached - wb.foot_pos[:20, i]).max() < 1e-9


def test_rates_batch_solves_the_pinocchio_jacobian(robot, ref):
    """The vectorized block elimination against pinocchio's sole Jacobian and a dense solve."""
    rng, n = np.random.default_rng(1), 50
    for side in SIDES:
        leg = ref.ik.legs[side]
        theta = leg.nominal + rng.uniform(-0.4, 0.4, (n, 6))
        theta[:, 3] = rng.uniform(0.2, 1.5, n)  # the knee bent: a regular Jacobian
        base_pos = rng.normal(0.0, 0.5, (n, 3))
        base_rot = np.array([pin.exp3(rng.normal(0.0, 1.0, 3)) for _ in range(n)])
        twists = [rng.normal(0.0, 1.0, (n, 3)) for _ in range(4)]
        rates, singular = ref.ik.rates_batch(side, base_pos, base_rot, *twists, theta)
        assert not singular.any()
        for i in range(n):
            root = leg.root(base_pos[i], base_rot[i])
            pin.computeJointJacobians(leg.model, leg.data, leg.config(root, theta[i]))
            sole = pin.updateFramePlacement(leg.model, leg.data, leg.sole_id).translation
            jac = pin.getFrameJacobian(leg.model, leg.data, leg.sole_id, pin.LOCAL_WORLD_ALIGNED)[:, 6:]
            v_b, w_b, v_f, w_f = (tw[i] for tw in twists)
            twist = np.concatenate([v_f - v_b - np.cross(w_b, sole - base_pos[i]), w_f - w_b])
            assert np.allclose(jac @ rates[i], twist, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("change", ["tilted_hip", "offset_ankle"])
def test_rates_batch_on_other_legs(tmp_path, change):
    """A closed-form leg with tilted and offset axes (block elimination, general turns) and one
    without a closed form (pinocchio per sample): moving the joints at the rates moves the sole,
    by finite differences of full-model kinematics, with its twist relative to the base."""
    from test_leg_ik import _offset_ankle, _tilted_hip_swapped_ankle, full_model_sole, modified_robot

    robot = modified_robot(tmp_path, {"tilted_hip": _tilted_hip_swapped_ankle, "offset_ankle": _offset_ankle}[change])
    ik, rng, n, h = leg_ik.LegIK(robot), np.random.default_rng(2), 8, 1e-5
    assert ik.closed_form_available("left")[0] == (change == "tilted_hip")
    theta = rng.uniform(-0.5, 0.5, (n, 6))
    theta[:, 3] = rng.uniform(0.3, 1.5, n)
    bases = [pin.SE3(pin.exp3(rng.normal(0.0, 1.0, 3)), rng.normal(0.0, 0.5, 3)) for _ in range(n)]
    twists = [rng.normal(0.0, 1.0, (n, 3)) for _ in range(4)]
    rates, singular = ik.rates_batch("left", np.array([b.translation for b in bases]),
                                     np.array([b.rotation for b in bases]), *twists, theta)
    assert not singular.any()
    for i, base in enumerate(bases):
        plus, minus = (full_model_sole(robot, "left", base, theta[i] + sign * h * rates[i]) for sign in (1, -1))
        moved = np.concatenate([(plus.translation - minus.translation) / (2 * h),
                                pin.log3(plus.rotation @ minus.rotation.T) / (2 * h)])
        v_b, w_b, v_f, w_f = (tw[i] for tw in twists)
        sole = full_model_sole(robot, "left", base, theta[i]).translation
        relative = np.concatenate([v_f - v_b - np.cross(w_b, sole - base.translation), w_f - w_b])
        assert np.abs(moved - relative).max() < 1e-7, (i, np.abs(moved - relative).max())


def test_singular_leg_jacobian_falls_back_to_central_differences(ref, inner_times, monkeypatch):
    t = inner_times[:40]
    regular = ref.whole_body(t).dtheta
    monkeypatch.setattr("hmpc.robot.leg_ik.rates.RATE_SINGULAR", 2.0)  # above any Hadamard ratio: all singular
    wb = ref.whole_body(t)
    rates, singular = ref.ik.rates_batch("left", wb.base_pos, quat_to_matrix(wb.base_quat), wb.base_vel,
                                         wb.base_omega, wb.foot_vel[:, 0], wb.foot_omega[:, 0],
                                         wb.theta[:, ref.legs["left"]])
    assert singular.all() and np.isnan(rates).all()
    legs = _leg_columns(ref)
    assert np.isfinite(wb.dtheta).all()
    assert np.abs(wb.dtheta[:, legs] - regular[:, legs]).max() < 1e-5 * max(1.0, np.abs(regular).max())


def test_centroidal_matches_the_symbolic_kinematics(robot, ref, inner_times):
    """The base-frame recursion (compiled) against kinematics' com, centroidal_momentum,
    composite_inertia and local_angular_momentum (evaluated by CasADi, not compiled)."""
    t = inner_times[:25]
    wb = ref.whole_body(t)
    cen = ref.centroidal(wb)
    fns = SymbolicKinematics(robot).functions()
    for i in range(len(t)):
        q, th, dth = wb.base_quat[i], wb.theta[i], wb.dtheta[i]
        h_lin, ang = fns["centroidal_momentum"](wb.base_pos[i], q, th, wb.base_vel[i], wb.base_omega[i], dth)
        expected = {"com": fns["com"](wb.base_pos[i], q, th), "com_vel": h_lin / robot.mass, "L": ang,
                    "inertia": fns["composite_inertia"](q, th), "L_hat": fns["local_angular_momentum"](th, dth)}
        for name, value in expected.items():
            value = np.array(value).reshape(getattr(cen, name)[i].shape)
            assert np.allclose(getattr(cen, name)[i], value, rtol=1e-12, atol=1e-12), (name, i)


def test_table_lookup(ref):
    table = ref.table(0.01)
    assert len(table.wb.t) == len(ref.grid(0.01)) and table is ref.table(0.01)
    wb, cen = table.at([0.0, 1.004, 1e9])
    assert np.allclose(wb.t, [0.0, 1.0, table.wb.t[-1]])
    assert cen.inertia.shape == (3, 3, 3) and np.allclose(cen.inertia, cen.inertia.transpose(0, 2, 1))


def test_bench_reference_fields(robot, hello):
    result = bench.bench_reference(robot, hello, dt=0.01, repeat=2)
    assert {"samples", "duration_s", "whole_body_ms", "centroidal_ms", "total_ms", "machine"} <= set(result)
    assert result["samples"] == int(round((hello.duration + 1.0) / 0.01)) + 1
    assert result["duration_s"] == pytest.approx(hello.duration + 1.0)
    for part in ("whole_body_ms", "centroidal_ms", "total_ms"):
        assert 0.0 < result[part]["median"] <= result[part]["max"], part
    assert result["total_ms"]["max"] <= result["whole_body_ms"]["max"] + result["centroidal_ms"]["max"] + 1e-9
    assert {"cpu", "cores", "python"} <= set(result["machine"])
    with pytest.raises(ValueError):
        bench.bench_reference(robot, hello, repeat=0)
