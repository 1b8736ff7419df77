"""formulations.whole_body: the WB-MPC model against pinocchio (momenta, their rates, feet), a direct numpy
evaluation of the Euler step, finite differences of its Jacobian, and the expression sizes."""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from formulations import whole_body as wb
from hmpc.ocp import OCP
from hmpc.robot.check import random_states
from hmpc.robot.state import RobotState
from hmpc.rotations import quat_exp, quat_to_matrix

SAMPLES = 4


@pytest.fixture(scope="module")
def model(robot) -> wb.WholeBodyModel:
    return wb.WholeBodyModel(robot)


@pytest.fixture(scope="module")
def fns(model) -> dict[str, ca.Function]:
    return {**model.functions(), "F": model.dynamics(), "y": model.output(), "yN": model.terminal_output()}


# ---------------------------------------------------------------------------------------------
# numeric references (pinocchio and numpy)
# ---------------------------------------------------------------------------------------------


def _exp(w: np.ndarray) -> np.ndarray:
    return quat_to_matrix(quat_exp(w))


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


class Sample:
    """A random state with R̄ near its rotation, random inputs and foot reference rotations."""

    def __init__(self, robot, layout: wb.Layout, state: RobotState, rng: np.random.Generator):
        self.state = state
        self.r_bar = _exp(-rng.normal(scale=0.3, size=3)) @ state.rot  # so q = Log(R R̄ᵀ) is some 0.5 rad
        self.x = layout.pack_state(state, self.r_bar)
        self.foot_refs = {side: _exp(rng.normal(scale=0.3, size=3)) for side in wb.FEET}
        self.p = layout.parameters(self.r_bar, self.foot_refs)
        mg = robot.mass * 9.81
        self.u = np.concatenate([rng.normal(scale=5.0, size=robot.n_dof),
                                 *(np.concatenate([rng.normal(scale=0.5 * mg, size=3), rng.normal(scale=20.0, size=3)])
                                   for _ in wb.FEET)])
        self.ddtheta = self.u[layout.u["ddtheta"]]


@pytest.fixture(scope="module")
def samples(robot, model) -> list[Sample]:
    rng = np.random.default_rng(7)
    return [Sample(robot, model.layout, s, rng) for s in random_states(robot, SAMPLES, seed=3)]


def pin_momentum(robot, q: np.ndarray, v: np.ndarray) -> pin.Force:
    pm, pd = robot.pin_model, robot.pin_model.createData()
    return pin.computeCentroidalMomentum(pm, pd, q, v)


def pin_composite_inertia(robot, q: np.ndarray) -> np.ndarray:
    pm, pd = robot.pin_model, robot.pin_model.createData()
    pin.ccrba(pm, pd, q, np.zeros(pm.nv))
    return pd.Ig.inertia.copy()


def pin_momentum_rate(robot, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """dL/dt [N m] (angular, about the CoM, world) for the generalized acceleration a (pinocchio's, exact)."""
    pm, pd = robot.pin_model, robot.pin_model.createData()
    pin.computeCentroidalMomentumTimeVariation(pm, pd, q, v, a)
    return pd.dhg.angular.copy()


def along_motion(robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Configuration and velocity at time t of the motion through (q, v) with acceleration a (to O(t²))."""
    return pin.integrate(robot.pin_model, q, t * v + 0.5 * t * t * a), v + t * a


def momentum_rate_fd(robot, q: np.ndarray, v: np.ndarray, a: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """dL/dt by central differences of pinocchio's angular momentum along the motion."""
    ends = [pin_momentum(robot, *along_motion(robot, q, v, a, t)).angular for t in (h, -h)]
    return (ends[0] - ends[1]) / (2.0 * h)


def inertia_rate_fd(robot, q: np.ndarray, v: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """dIg/dt by central differences of pinocchio's composite inertia along q(t) = q ⊕ t v."""
    ends = [pin_composite_inertia(robot, pin.integrate(robot.pin_model, q, t * v)) for t in (h, -h)]
    return (ends[0] - ends[1]) / (2.0 * h)


def at_rest_base(robot, theta: np.ndarray, dtheta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return robot.to_pinocchio(RobotState(np.zeros(3), [1.0, 0.0, 0.0, 0.0], theta, dtheta=dtheta))


def contact_torque(robot, layout: wb.Layout, s: Sample) -> np.ndarray:
    """Σ η_l + (p_l − p) × f_l with the soles and the CoM of pinocchio."""
    pm, pd = robot.pin_model, robot.pin_model.createData()
    q, _ = robot.to_pinocchio(s.state)
    com = pin.centerOfMass(pm, pd, q)
    pin.framesForwardKinematics(pm, pd, q)
    out = np.zeros(3)
    for side in wb.FEET:
        sole = pd.oMf[pm.getFrameId(robot.meta.feet[side].frame)].translation
        out += s.u[layout.u[f"eta_{side}"]] + np.cross(sole - com, s.u[layout.u[f"f_{side}"]])
    return out


def jl_inverse_times(w: np.ndarray, v: np.ndarray) -> np.ndarray:
    """J_l(w)⁻¹ v by the closed form (numpy)."""
    th = np.linalg.norm(w)
    c = (1.0 - 0.5 * th / np.tan(0.5 * th)) / th**2
    return v - 0.5 * np.cross(w, v) + c * np.cross(w, np.cross(w, v))


def _vec(a) -> np.ndarray:
    return np.asarray(a, dtype=float).ravel()


# ---------------------------------------------------------------------------------------------
# tests
# ---------------------------------------------------------------------------------------------


def test_layout_sizes_and_weights(model):
    lay = model.layout
    assert (lay.nx, lay.nu, lay.npar, lay.ny, lay.ny_terminal) == (76, 44, 65, 179, 135)
    assert lay.u["f_left"] == slice(32, 35) and lay.u["eta_right"] == slice(41, 44)
    assert lay.y["foot_force"] == slice(lay.y["foot_force_left"].start, lay.y["foot_force_right"].stop)
    stage, terminal = model.models()
    w = stage.weights
    assert np.all(w[lay.y["foot_force"]] == 200.0) and np.all(w[lay.y["joint_acceleration"]] == 100.0)
    assert np.all(w[lay.y["joint_angle"]][lay.leg_joints] == 0.0) and lay.leg_joints.sum() == 12
    assert np.all(w[lay.y["joint_velocity"]][~lay.leg_joints] == 10.0)
    assert np.array_equal(terminal.weights, w[: lay.ny_terminal])
    assert 0.9 < lay.scales.length < 0.95
    with pytest.raises(ValueError, match="unknown"):
        model.models({"com_pos": 1.0})


def test_pack_unpack_round_trip(model, samples):
    for s in samples:
        back = model.layout.unpack_state(s.x, s.r_bar)
        assert np.allclose(back.rot, s.state.rot, atol=1e-12)
        for a, b in ((back.pos, s.state.pos), (back.vel, s.state.vel), (back.omega, s.state.omega),
                     (back.theta, s.state.theta), (back.dtheta, s.state.dtheta)):
            assert np.allclose(a, b, atol=1e-12)


def test_state_function_is_pack_state(model, samples):
    """The CasADi state conversion (generated to C for the WB-MPC and the control cycle) gives pack_state's x:
    the same formulas but q by the matrix log instead of the quaternion's, so equal to rounding."""
    fn = model.layout.state_function()
    for s in samples:
        x = np.asarray(fn(s.state.vector(), s.r_bar.T)).ravel()
        assert np.max(np.abs(x - s.x)) < 1e-13


def test_angular_momentum_and_base_quantities_match_pinocchio(robot, fns, samples):
    """(1) L = I ω + R L̂ and CoM, I, and at rest I_b, L̂ against pinocchio."""
    for s in samples:
        q, v = robot.to_pinocchio(s.state)
        rot, inertia, _, momentum = (np.asarray(a) for a in fns["centroidal"](s.x, s.p))
        assert np.allclose(rot, s.state.rot, atol=1e-12)
        assert np.allclose(_vec(momentum), pin_momentum(robot, q, v).angular, atol=1e-9)
        assert np.allclose(inertia, pin_composite_inertia(robot, q), atol=1e-9)
        out = fns["base_motion"](s.state.theta, s.state.dtheta, s.ddtheta)
        q0, v0 = at_rest_base(robot, s.state.theta, s.state.dtheta)
        assert np.allclose(np.asarray(out[2]), pin_composite_inertia(robot, q0), atol=1e-9)
        assert np.allclose(_vec(out[4]), pin_momentum(robot, q0, v0).angular, atol=1e-9)


def test_inertia_rate_against_finite_differences(robot, fns, samples):
    """(2) İ (world) against central differences of pinocchio's Ig along the motion."""
    for s in samples:
        q, v = robot.to_pinocchio(s.state)
        rate = np.asarray(fns["centroidal"](s.x, s.p)[2])
        fd = inertia_rate_fd(robot, q, v)
        assert np.allclose(rate, fd, atol=1e-7 * max(1.0, np.abs(fd).max()))


def test_local_momentum_rate(robot, fns, samples):
    """(3) dL̂/dt against central differences of pinocchio's L with the base at rest (and its exact rate)."""
    for s in samples:
        q0, v0 = at_rest_base(robot, s.state.theta, s.state.dtheta)
        a0 = np.concatenate([np.zeros(6), s.ddtheta])
        rate = _vec(fns["base_motion"](s.state.theta, s.state.dtheta, s.ddtheta)[5])
        fd = momentum_rate_fd(robot, q0, v0, a0)
        assert np.allclose(rate, fd, atol=1e-7 * max(1.0, np.abs(fd).max()))
        assert np.allclose(rate, pin_momentum_rate(robot, q0, v0, a0), atol=1e-9)


def test_base_angular_acceleration_satisfies_centroidal_dynamics(robot, model, fns, samples):
    """(4) With ω̇ of eq. (6) the whole robot's dL/dt (pinocchio) equals Σ η_l + (p_l − p) × f_l."""
    for s in samples:
        omega_dot, torque = (_vec(a) for a in fns["angular_acceleration"](s.x, s.u, s.p))
        expected = contact_torque(robot, model.layout, s)
        assert np.allclose(torque, expected, atol=1e-9 * max(1.0, np.abs(expected).max()))
        q, v = robot.to_pinocchio(s.state)
        a = np.concatenate([np.zeros(3), s.state.rot.T @ omega_dot, s.ddtheta])  # pinocchio: local ang. acc.
        fd = momentum_rate_fd(robot, q, v, a)
        assert np.allclose(fd, expected, atol=1e-7 * max(1.0, np.abs(expected).max()))
        assert np.allclose(pin_momentum_rate(robot, q, v, a), expected, atol=1e-8 * max(1.0, np.abs(expected).max()))
        # the regrouped bias of the step equals eq. (6) written literally with the model's own I, İ, L̂, dL̂/dt
        rot, inertia, inertia_rate, _ = (np.asarray(o) for o in fns["centroidal"](s.x, s.p))
        out = fns["base_motion"](s.state.theta, s.state.dtheta, s.ddtheta)
        l_hat, dl_hat, omega = _vec(out[4]), _vec(out[5]), s.state.omega
        bracket = inertia_rate @ omega + np.cross(omega, rot @ l_hat) + rot @ dl_hat
        literal = np.linalg.solve(inertia, torque - bracket)
        assert np.allclose(omega_dot, literal, rtol=1e-10, atol=1e-10)


def test_euler_step_matches_numpy(robot, model, fns, samples):
    """(5) F against the same equations evaluated from pinocchio quantities with numpy."""
    lay, dt = model.layout, model.layout.dt
    for s in samples:
        x_next = _vec(fns["F"](s.x, s.u, s.p))
        q, v = robot.to_pinocchio(s.state)
        forces = sum(s.u[lay.u[f"f_{side}"]] for side in wb.FEET)
        bias = pin_momentum_rate(robot, q, v, np.concatenate([np.zeros(6), s.ddtheta]))  # dL/dt at ω̇ = 0
        omega_dot = np.linalg.solve(pin_composite_inertia(robot, q), contact_torque(robot, lay, s) - bias)
        x = {name: s.x[sl] for name, sl in lay.x.items()}
        expected = np.concatenate([
            x["p"] + dt * x["v"], x["v"] + dt * (forces / robot.mass + wb.GRAVITY),
            x["q"] + dt * jl_inverse_times(x["q"], x["omega"]), x["omega"] + dt * omega_dot,
            x["theta"] + dt * x["dtheta"], x["dtheta"] + dt * s.ddtheta,
        ])
        assert np.allclose(x_next, expected, rtol=1e-10, atol=1e-10)


def test_swing_foot_carries_no_wrench(robot, model, fns, samples):
    """With a foot's contact flag 0 its wrench input has no effect on the step (the same step as with that
    input zeroed and the flag 1), while the output still reports the input (for the cost to pull it to 0)."""
    lay = model.layout
    for s in samples[:3]:
        for i, side in enumerate(wb.FEET):
            flags = np.ones(2)
            flags[i] = 0.0
            p_swing = lay.parameters(s.r_bar, s.foot_refs, flags)
            zeroed = s.u.copy()
            zeroed[lay.u[f"f_{side}"]] = zeroed[lay.u[f"eta_{side}"]] = 0.0
            swing = _vec(fns["F"](s.x, s.u, p_swing))
            assert np.allclose(swing, _vec(fns["F"](s.x, zeroed, s.p)), rtol=1e-12, atol=1e-12)
            assert not np.allclose(swing, _vec(fns["F"](s.x, s.u, s.p)))
            y = _vec(fns["y"](s.x, s.u, p_swing)) * lay.y_scale
            assert np.allclose(y[lay.y[f"foot_force_{side}"]], s.u[lay.u[f"f_{side}"]], rtol=1e-12)


def test_joint_limit_output_is_the_incursion_into_the_band_inside_the_limits(robot, model, fns, samples):
    lay, (lo, hi) = model.layout, robot.joint_limits
    s = samples[0]
    theta = np.clip(s.x[lay.x["theta"]], lo, hi)
    theta[:3] = lo[:3] + [0.0, 0.01, 0.2]  # at the limit, inside the band, clear of it
    theta[3:5] = hi[3:5] - [0.0, 0.02]
    x = s.x.copy()
    x[lay.x["theta"]] = theta
    y = _vec(fns["y"](x, s.u, s.p)) * lay.y_scale
    m = wb.JOINT_LIMIT_MARGIN
    expected = np.maximum(0.0, lo + m - theta) - np.maximum(0.0, theta - hi + m)
    assert np.allclose(y[lay.y["joint_limit"]], expected, atol=1e-12)
    assert np.allclose(y[lay.y["joint_limit"]][:5], [m, m - 0.01, 0.0, -m, -(m - 0.02)], atol=1e-12)


def test_rotation_helpers():
    """Exp(q⁺) R̄ = Exp(Δt ω) R + O(Δt²) (error / 4 when Δt halves); Exp and J_l⁻¹ across their series switch."""
    q, omega = np.array([0.4, -0.3, 0.5]), np.array([1.0, 2.0, -1.5])

    def error(dt: float) -> float:
        q_next = q + dt * jl_inverse_times(q, omega)
        return float(np.abs(_exp(q_next) - _exp(dt * omega) @ _exp(q)).max())

    assert error(0.01) / error(0.005) == pytest.approx(4.0, rel=0.05)
    w, v = ca.SX.sym("w", 3), ca.SX.sym("v", 3)
    jl = ca.Function("jl", [w, v], [wb.so3_left_jacobian_inverse_times(w, v)])
    exp = ca.Function("exp", [w], [wb.so3_exp(w)])
    axis = q / np.linalg.norm(q)
    for angle in (1e-4, 0.5, 0.999, 1.001, 3.0):  # the series serves |q| <= 1
        assert np.allclose(_vec(jl(angle * axis, omega)), jl_inverse_times(angle * axis, omega), rtol=1e-14, atol=1e-14)
        assert np.allclose(np.asarray(exp(angle * axis)), _exp(angle * axis), atol=1e-15)
    assert np.allclose(_vec(jl(np.zeros(3), omega)), omega) and np.allclose(np.asarray(exp(np.zeros(3))), np.eye(3))


def test_outputs_match_pinocchio(robot, model, fns, samples):
    """(6) The outputs (feet in particular) against pinocchio frame placements and velocities."""
    lay, pm = model.layout, robot.pin_model
    pd = pm.createData()
    (lo, hi), m_lim = robot.joint_limits, wb.JOINT_LIMIT_MARGIN
    for s in samples:
        y = _vec(fns["y"](s.x, s.u, s.p)) * lay.y_scale
        assert np.allclose(_vec(fns["yN"](s.x, s.p)) * lay.y_scale[: lay.ny_terminal], y[: lay.ny_terminal])
        q, v = robot.to_pinocchio(s.state)
        pin.forwardKinematics(pm, pd, q, v)
        pin.updateFramePlacements(pm, pd)
        expected = {"com_position": pin.centerOfMass(pm, pd, q, v), "com_velocity": pd.vcom[0],
                    "base_rotation": s.x[lay.x["q"]], "base_angular_velocity": s.state.omega,
                    "angular_momentum": pin_momentum(robot, q, v).angular, "joint_angle": s.state.theta,
                    "joint_velocity": s.state.dtheta, "joint_acceleration": s.ddtheta,
                    "joint_limit": (np.maximum(0.0, lo + m_lim - s.state.theta)
                                    - np.maximum(0.0, s.state.theta - hi + m_lim))}
        for side in wb.FEET:
            fid = pm.getFrameId(robot.meta.feet[side].frame)
            twist = pin.getFrameVelocity(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED)
            m = s.foot_refs[side].T @ pd.oMf[fid].rotation
            expected |= {f"foot_position_{side}": pd.oMf[fid].translation, f"foot_velocity_{side}": twist.linear,
                         f"foot_rotation_{side}": 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0],
                                                                  m[1, 0] - m[0, 1]]),
                         f"foot_angular_velocity_{side}": twist.angular,
                         f"foot_force_{side}": s.u[lay.u[f"f_{side}"]],
                         f"foot_moment_{side}": s.u[lay.u[f"eta_{side}"]]}
        for name, value in expected.items():
            assert np.allclose(y[lay.y[name]], value, atol=1e-9), name
        # references normalize by the same scales
        assert np.allclose(lay.reference(expected) * lay.y_scale, y, atol=1e-9)


def test_jacobian_against_finite_differences(model, fns, samples):
    """(7) ∂F/∂[x; u] (CasADi AD) against central differences at a random point."""
    lay, s, f = model.layout, samples[0], fns["F"]
    x, u, p = ca.SX.sym("x", lay.nx), ca.SX.sym("u", lay.nu), ca.SX.sym("p", lay.npar)
    jac = ca.Function("J", [x, u, p], [ca.jacobian(f(x, u, p), ca.vertcat(x, u))])
    z, h = np.concatenate([s.x, s.u]), 1e-6
    step = np.maximum(1.0, np.abs(z)) * h

    def at(zz: np.ndarray) -> np.ndarray:
        return _vec(f(zz[: lay.nx], zz[lay.nx:], s.p))

    fd = np.stack([(at(z + step[i] * e) - at(z - step[i] * e)) / (2 * step[i]) for i, e in enumerate(np.eye(len(z)))],
                  axis=1)
    ad = np.asarray(jac(s.x, s.u, s.p))
    assert np.allclose(ad, fd, rtol=1e-8, atol=1e-8)


def test_models_run_in_an_ocp(robot, model, samples):
    """The models plug into hmpc.ocp: a rollout from a packed state, residuals of the right size."""
    stage, terminal, layout = wb.wb_mpc_models(robot)
    s = samples[0]
    ocp = OCP([stage] * 2, terminal, s.x, params=[s.p] * 3)
    xs = ocp.rollout(np.tile(s.u, (2, 1)))
    assert xs.shape == (3, layout.nx) and np.all(np.isfinite(xs))
    assert [len(r) for r in ocp.residuals(xs, np.tile(s.u, (2, 1)))] == [179, 179, 135]


def seconds_per_eval(fun: ca.Function, args: tuple, batch: int = 100) -> float:
    """Evaluation time of fun (CasADi virtual machine), batched through map to leave out Python's call overhead."""
    batched, cols = fun.map(batch), [np.tile(a, (batch, 1)).T for a in args]
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        batched(*cols)
        best = min(best, time.perf_counter() - t0)
    return best / batch


def test_expression_sizes(model, fns, samples, capsys):
    """(8) Instruction counts of F and of its Jacobian (printed; the report quotes them) and evaluation times."""
    lay, f = model.layout, fns["F"]
    x, u, p = ca.SX.sym("x", lay.nx), ca.SX.sym("u", lay.nu), ca.SX.sym("p", lay.npar)
    jac = ca.Function("J", [x, u, p], [ca.jacobian(f(x, u, p), ca.vertcat(x, u))], {"cse": True})
    args = (samples[0].x, samples[0].u, samples[0].p)
    with capsys.disabled():
        for name, fun in (("step F", f), ("dF/d[x;u]", jac), ("output y", fns["y"])):
            print(f"\nWB {name}: {fun.n_instructions()} instructions, {seconds_per_eval(fun, args) * 1e6:.0f} us/eval")
    assert f.n_instructions() < 10_000
    assert jac.n_instructions() < 60_000
