"""The native control cycle against pinocchio and against the Python law it replaces.

Tolerances: the symbolic RNEA and inertia block are the same algorithms as pinocchio's in another
operation order, so they agree to rounding: 1e-10 relative to the largest joint force. The whole cycle
differs from the numpy/pinocchio path only in rounding (K (x - x*) summed in another order), so torques
agree to 1e-9 of each joint's torque limit (the scale of a torque command: an error of 1e-9 of it is far
below any physical effect; the observed difference is about 1e-15)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from formulations.whole_body import make_layout
from hmpc.loop.control import InverseDynamics, Wrench
from hmpc.loop.cycle import NativeCycle
from hmpc.mpc.wb import WBSolution
from hmpc.robot.check import random_states
from hmpc.robot.dynamics import SymbolicDynamics
from hmpc.robot.kinematics import SymbolicKinematics, quat_to_matrix
from hmpc.robot.meta import SIDES


@pytest.fixture(scope="module")
def dynamics_fn(robot):
    """(p, quat, theta, v, dtheta, a, ddtheta, f_ext (joint frames, one 6-row per joint)) -> (rnea, M_bb)."""
    dyn = SymbolicDynamics(robot)
    n, nj = robot.n_dof, robot.pin_model.njoints
    p, quat, theta = ca.SX.sym("p", 3), ca.SX.sym("q", 4), ca.SX.sym("theta", n)
    v, dtheta, a, ddtheta = ca.SX.sym("v", 6), ca.SX.sym("dtheta", n), ca.SX.sym("a", 6), ca.SX.sym("ddtheta", n)
    fext = ca.SX.sym("fext", 6, nj - 1)
    placements = dyn.placements(p, quat_to_matrix(quat), theta)
    forces = {j: (fext[:3, j - 1], fext[3:, j - 1]) for j in range(1, nj)}
    tau = dyn.rnea(placements, v, dtheta, a, ddtheta, forces)
    return ca.Function("dyn", [p, quat, theta, v, dtheta, a, ddtheta, fext],
                       [tau, dyn.base_block(*dyn.base_inertia(theta))])


def test_rnea_and_base_inertia_match_pinocchio(robot, dynamics_fn):
    m, d = robot.pin_model, robot.pin_model.createData()
    rng = np.random.default_rng(3)
    for s in random_states(robot, 8, seed=11):
        q, v = robot.to_pinocchio(s)
        acc = rng.normal(scale=3.0, size=m.nv)
        fext = rng.normal(scale=[50, 50, 300, 10, 10, 10], size=(m.njoints, 6))
        fext[0] = 0.0
        ref = pin.rnea(m, d, q, v, acc, pin.StdVec_Force([pin.Force(f) for f in fext]))
        tau, m_bb = dynamics_fn(s.pos, q[[6, 3, 4, 5]], s.theta, v[:6], v[6:], acc[:6], acc[6:], fext[1:].T)
        assert np.asarray(tau).ravel() == pytest.approx(ref, abs=1e-10 * np.abs(ref).max())
        crba = pin.crba(m, d, q)[:6, :6]
        assert np.asarray(m_bb) == pytest.approx(np.triu(crba) + np.triu(crba, 1).T, abs=1e-10 * np.abs(crba).max())


@pytest.fixture(scope="module")
def cycle(robot):
    ctrl = InverseDynamics(robot)
    layout = make_layout(robot, SymbolicKinematics(robot))
    return ctrl, layout, NativeCycle(ctrl, layout)


def _random_solution(robot, layout, rng, t0: float) -> WBSolution:
    """A WB-MPC solution around random states, with random gains of a realistic size (N m per unit of x)."""
    n_stage = 10
    states = random_states(robot, n_stage + 1, seed=int(rng.integers(1000)))
    r_bar = states[0].rot
    xs = np.array([layout.pack_state(s, r_bar) for s in states])
    us = rng.normal(scale=1.0, size=(n_stage, layout.nu))
    us[:, layout.u["ddtheta"]] *= 3.0
    for side in SIDES:
        us[:, layout.u[f"f_{side}"]] = rng.normal([0, 0, 300], [30, 30, 50], size=(n_stage, 3))
        us[:, layout.u[f"eta_{side}"]] = rng.normal(scale=5.0, size=(n_stage, 3))
    gains = rng.normal(scale=20.0, size=(n_stage, layout.nu, layout.nx))
    contact = rng.random((n_stage, 2)) > 0.3
    kinds = np.where(contact, rng.choice(["flat", "toe", "heel"], size=(n_stage, 2)), "free")
    feet = np.array([[s.rot @ np.diag([1.0, -1.0, -1.0]) for _ in SIDES] for s in states[:n_stage]])
    surfaces = layout.surface_parameters(kinds, np.broadcast_to([0.0, 0.0, 1.0], (n_stage, 2, 3)), feet)
    return WBSolution(t0, 0.02, xs, us, gains, r_bar, contact, 1, 0.0, True, surfaces)


def _python_law(ctrl, layout, sol: WBSolution, t: float, state):
    """The law of HybridController.reference_command, step by step."""
    x = layout.pack_state(state, sol.r_bar)
    u = sol.control(t, x)
    wrenches = {side: Wrench(*w) for side, w in zip(SIDES, sol.wrenches(sol.stage(t)[0], u, layout))}
    return x, u, ctrl.command(state, u[layout.u["ddtheta"]], wrenches)


def test_the_native_cycle_reproduces_the_python_law_on_random_states(robot, cycle):
    ctrl, layout, native = cycle
    rng = np.random.default_rng(5)
    saturated = changed = 0
    for trial in range(4):
        sol = _random_solution(robot, layout, rng, t0=1.0 + trial)
        native.apply(sol)
        for s, t in zip(random_states(robot, 6, seed=20 + trial), [0.99, 1.0, 1.013, 1.05, 1.2, 1.3]):
            s.dtheta *= 0.5
            t = t + trial
            x, u, ref = _python_law(ctrl, layout, sol, t, s)
            k = sol.stage(t)[0]
            raw = [sol.contact[k][i] * u[layout.u[f"{q}_{side}"]] for i, side in enumerate(SIDES) for q in ("f", "eta")]
            changed += not np.allclose(np.concatenate(raw), np.concatenate(sum(sol.wrenches(k, u, layout), ())))
            cmd = native.command(t, s)
            assert native.stage(t) == sol.stage(t)
            assert np.all(np.abs(native.x - x) <= 1e-12 * (1 + np.abs(x)))
            assert native.u == pytest.approx(u, rel=1e-10, abs=1e-9)
            assert cmd.base_acc == pytest.approx(ref.base_acc, rel=1e-9, abs=1e-9)
            assert np.all(np.abs(cmd.tau - ref.tau) <= 1e-9 * robot.torque_limit)
            assert cmd.saturated == ref.saturated
            saturated += ref.saturated
    assert 0 < saturated < 24  # both branches of the clipping were seen
    assert 0 < changed < 24  # wrenches inside and outside their cones were seen


def test_one_stage_is_the_stages_of_one_time_bit_for_bit(robot, cycle):
    """`WBSolution.stage` (float arithmetic, the control cycle's and the log's) against `stages` (numpy arrays), on
    times before, over and after the horizon, stage boundaries included."""
    _, layout, _ = cycle
    rng = np.random.default_rng(9)
    sol = _random_solution(robot, layout, rng, t0=1.234)
    times = np.concatenate([rng.uniform(1.2, 1.5, 2000), 1.234 + 0.02 * np.arange(12), [0.0, 9.0]])
    k, alpha = sol.stages(times)
    for t, k_t, a_t in zip(times, k, alpha):
        assert sol.stage(float(t)) == (int(k_t), float(a_t))
    assert set(k) == set(range(10)) and 0.0 in alpha and 1.0 in alpha


def test_the_native_cycle_follows_a_short_dance(robot):
    """On the states a short closed-loop run visits (real WB-MPC solutions applied, the native torques
    driving MuJoCo), the native and the Python law give the same torques."""
    from hmpc.choreography.loading import load
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.loop.hybrid import HybridController
    from hmpc.loop.sim import Simulation

    choreo = load(None, robot)
    ctrl = HybridController(ReferenceMotion(choreo, robot))
    sim = Simulation(robot)
    sim.reset(ctrl.initial_state())
    worst, solutions = 0.0, set()
    for i in range(120):
        t = choreo.times[0] + 0.001 * i
        state = sim.state()
        ctrl.update(t, state)
        cmd, ref = ctrl.command(t, state), ctrl.reference_command(t, state)
        worst = max(worst, float(np.max(np.abs(cmd.tau - ref.tau) / robot.torque_limit)))
        assert cmd.saturated == ref.saturated
        solutions.add(id(ctrl.applied))
        sim.step(cmd.tau)
    assert len(solutions) >= 5  # several solutions were applied and re-bound
    assert worst <= 1e-9
