"""formulations.common: the pieces both formulations share, and that they really share them."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from formulations import centroidal as cd
from formulations import common
from formulations import whole_body as wb


def test_both_formulations_use_the_shared_definitions():
    assert cd.Scales is wb.Scales is common.Scales
    assert cd.rotation_exp is wb.so3_exp is common.rotation_exp and cd.rotation_log is common.rotation_log
    assert cd.GRAVITY is wb.GRAVITY is common.GRAVITY and cd.FEET == wb.FEET == ("left", "right")
    assert not common.GRAVITY.flags.writeable and common.GRAVITY.tolist() == [0.0, 0.0, -9.80665]


def test_scales_union_and_defaults():
    s = common.Scales(50.0, 0.81)
    g = common.STANDARD_GRAVITY
    assert s.time == pytest.approx(np.sqrt(0.81 / g))
    assert (s.velocity, s.angular_velocity, s.stiffness) == pytest.approx((0.81 / s.time, 1 / s.time, 1 / s.time))
    assert s.angular_acceleration == pytest.approx(g / 0.81)
    assert (s.force, s.moment, s.angle) == pytest.approx((50 * g, 50 * g * 0.81, 1.0))
    assert s.angular_momentum == pytest.approx(50 * 0.81**2 / s.time)
    assert common.Scales(50.0).length == 0.9 and cd.cd_mpc_models(50.0, n_substeps=2).scales.length == 0.9
    fields = [common.Field("a", 2, "length"), common.Field("b", 1, "force")]
    assert s.vector(fields).tolist() == [0.81, 0.81, 50 * g]
    assert common.layout_slices(fields) == {"a": slice(0, 2), "b": slice(2, 3)}
    assert common.field_vector(fields, lambda f: np.arange(2.0) if f.name == "a" else 7).tolist() == [0.0, 1.0, 7.0]


@pytest.mark.parametrize("x", [0.0, 1e-300, 0.5, 1.0, 2.0, 1e3])
def test_switched_branches_and_reverse_mode_derivatives_stay_finite(x):
    """sin √x / √x: the series at 0 (where the closed form is 0/0), every derivative finite in both AD modes."""
    z = ca.SX.sym("z")
    f = common.switched(z, common._SIN_1, lambda s: ca.sin(ca.sqrt(s)) / ca.sqrt(s), common.ROTATION_SWITCH)
    fun = ca.Function("f", [z], [f])
    rev = ca.Function("r", [z], [ca.gradient(f, z), ca.hessian(f, z)[0]])
    y = np.sqrt(x)
    assert float(fun(x)) == pytest.approx(np.sin(y) / y if x else 1.0, rel=1e-15)
    for v in (*rev(x), fun.jacobian()(x, 0.0)):
        assert np.all(np.isfinite(np.array(v)))


def test_rotation_helpers():
    w = np.array([0.3, -0.4, 1.2])
    R = np.array(common.rotation_exp(w))
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-15) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(np.array(common.rotation_log(R)).ravel(), w, atol=1e-15)
    assert np.allclose(np.array(common.skew(w)) @ [1.0, 2.0, 3.0], np.cross(w, [1.0, 2.0, 3.0]))
    theta = np.linalg.norm(w)
    assert np.allclose(np.array(common.skew_part(R)).ravel(), np.sin(theta) * w / theta, atol=1e-15)
    assert np.array_equal(np.array(common.row_major_matrix(ca.DM(np.arange(9.0)))), np.arange(9.0).reshape(3, 3))
