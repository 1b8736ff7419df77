"""The 1 kHz control cycle in one native call: measured state -> WB-MPC feedback -> inverse-dynamics torques.

`cycle_function` states, in CasADi SX, everything between the measured `RobotState` and the torque
command, as the readable Python of `HybridController` does it in three steps:

1. the state conversion `Layout.pack_state`: x of the measured state relative to the solution's R̄
   (`Layout.state_function`: CoM position and velocity from the base CoM offset c_b(θ), q = Log(R R̄ᵀ));
2. the feedback law `WBSolution.control`: u = u*_k + K_k (x − x*(t)), x*(t) = (1 − α) x*_k + α x*_k+1 at the
   stage k holding t and the fraction α of it elapsed; the wrenches masked by the stage's contact flags and
   saturated into the stage's contact wrench cones (`formulations.contact.saturate_wrench`: the WB-MPC's
   constraints hold at its planned state, the feedback can leave them);
3. inverse dynamics, the law of `hmpc.loop.control.InverseDynamics.command`: the base acceleration from the
   floating-base rows M_bb a_b = −(RNEA with a_b = 0)[:6], then the joint rows of the RNEA with it, the
   foot wrenches as external forces, plus the joint damping, clipped to the torque limits.

Which dynamics, and why: an SX RNEA and the floating-base inertia block of our own
(`hmpc.robot.dynamics`, checked against pinocchio's `rnea`/`crba` in tests/test_cycle.py), not MuJoCo's
`mj_inverse`. The law needs the RNEA with zero base acceleration and prescribed external foot wrenches
(not MuJoCo's contact forces), and a base acceleration solved from it; mj_inverse computes the inverse
dynamics with its own contact model and armature/damping terms, so it would need a second call, the
mass matrix and the foot Jacobians from Python to state the same law, and would not run in one call.
The symbolic law also keeps the cycle a pure function (deterministic, no MjData state). M_bb is solved by
its block structure (3x3 solve of the composite inertia about the CoM).

`NativeCycle` compiles the function (cached by content hash, `hmpc.native.build`) and binds its buffers
once: the applied solution's arrays are bound when a solution is applied (`apply`), and each cycle only
writes the measured state into a preallocated buffer, points the call at stage k's rows and calls the C
function (GIL kept: a call of microseconds). Rounding differs from the numpy/pinocchio path in the last
bits (summation order of K (x − x*), the RNEA's operation order): tests/test_cycle.py bounds it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from formulations import contact as wrench_cone
from formulations.whole_body import Layout
from hmpc.loop.control import InverseDynamics, TorqueCommand
from hmpc.native.build import BoundCall, compile_functions
from hmpc.robot.dynamics import SymbolicDynamics
from hmpc.robot.kinematics import quat_to_matrix
from hmpc.robot.meta import SIDES
from hmpc.robot.state import RobotState, state_vector_size, state_vector_slices

# the cycle function's inputs, in order (the measured state as one vector: pos, quat, theta, vel, omega, dtheta)
INPUTS = ("state", "x_k", "x_next", "u_k", "gain_t", "contact", "surface", "r_bar", "alpha")
OUTPUTS = ("tau", "base_acc", "n_saturated", "x", "u")


def cycle_function(ctrl: InverseDynamics, layout: Layout, name: str = "control_cycle") -> ca.Function:
    """The control cycle as one CasADi Function (see the module docstring). Inputs: `state` (13 + 2n: base
    position [m], quaternion (w, x, y, z), θ [rad], base velocity [m/s] and angular velocity [rad/s] (world),
    θ̇ [rad/s]), `x_k`, `x_next` (nx: x*_k, x*_k+1), `u_k` (nu), `gain_t` (nx x nu: K_kᵀ, i.e. K_k row-major),
    `contact` (2: left, right), `surface` (2 N_PARAM: each foot's `formulations.contact.PARAM`), `r_bar` (9: R̄
    row-major), `alpha` (1). Outputs: `tau` (n, N m, clipped),
    `base_acc` (6, pinocchio's local free-flyer acceleration), `n_saturated` (joints at their limit), `x`, `u`."""
    robot = ctrl.robot
    n, nx, nu = robot.n_dof, layout.nx, layout.nu
    dyn = SymbolicDynamics(robot)
    kin = dyn.kin
    state = ca.SX.sym("state", state_vector_size(n))
    x_k, x_next, u_k = ca.SX.sym("x_k", nx), ca.SX.sym("x_next", nx), ca.SX.sym("u_k", nu)
    gain_t, contact = ca.SX.sym("gain_t", nx, nu), ca.SX.sym("contact", 2)
    surface = ca.SX.sym("surface", 2 * wrench_cone.N_PARAM)
    r_bar_t, alpha = ca.SX.sym("r_bar", 3, 3), ca.SX.sym("alpha")  # R̄ row-major read column-major: R̄ᵀ
    pos, quat, theta, vel, omega, dtheta = (state[s] for s in state_vector_slices(n))
    rot = quat_to_matrix(quat / ca.norm_2(quat))
    # 1. the state conversion (Layout.pack_state)
    x = layout.state_function()(state, r_bar_t)
    # 2. the feedback law (WBSolution.control), the wrenches masked by contact
    u = u_k + ca.mtimes(gain_t.T, x - ((1.0 - alpha) * x_k + alpha * x_next))
    ddtheta = u[layout.u["ddtheta"]]
    # 3. inverse dynamics (InverseDynamics.command)
    frames = kin.frames(pos, rot, theta)
    fext: dict[int, list] = {}
    for i, side in enumerate(SIDES):
        force, moment = wrench_cone.saturate_wrench(u[layout.u[f"f_{side}"]], u[layout.u[f"eta_{side}"]], contact[i],
                                                    surface[i * wrench_cone.N_PARAM:(i + 1) * wrench_cone.N_PARAM])
        sole, _ = kin.foot_pose(frames, side)
        joint = kin.feet[side][0]
        p_j, r_j = frames.pos[joint], frames.rot[joint]
        local = [ca.mtimes(r_j.T, force), ca.mtimes(r_j.T, moment + ca.cross(sole, force) - ca.cross(p_j, force))]
        fext[joint] = [a + b for a, b in zip(fext[joint], local)] if joint in fext else local
    placements = dyn.placements(pos, rot, theta)
    base_vel = ca.vertcat(ca.mtimes(rot.T, vel), ca.mtimes(rot.T, omega))
    residual = dyn.rnea(placements, base_vel, dtheta, ca.SX.zeros(6), ddtheta, fext)[:6]
    base_acc = dyn.solve_base(*dyn.base_inertia(theta), -residual)
    tau = dyn.rnea(placements, base_vel, dtheta, base_acc, ddtheta, fext)[6:] + ca.DM(ctrl.damping) * dtheta
    limit = ca.DM(ctrl.limit)
    clipped = ca.fmin(ca.fmax(tau, -limit), limit)
    n_saturated = ca.sum1(ca.if_else(clipped != tau, 1.0, 0.0))
    return ca.Function(name, [state, x_k, x_next, u_k, gain_t, contact, surface, r_bar_t, alpha],
                       [clipped, base_acc, n_saturated, x, u], list(INPUTS), list(OUTPUTS), {"cse": True})


class NativeCycle:
    """The compiled control cycle with its buffers bound (see the module docstring).

    `apply(sol)` binds a WB-MPC solution (a `WBSolution`: t0, dt, xs, us, gains, contact, r_bar); `command(t,
    state)` gives the `TorqueCommand` of `InverseDynamics.command` for the solution's feedback at time t [s]."""

    def __init__(self, ctrl: InverseDynamics, layout: Layout):
        robot = ctrl.robot
        self.n_dof, self.nx, self.nu = robot.n_dof, layout.nx, layout.nu
        fn = cycle_function(ctrl, layout, name=f"{robot.name}_control_cycle")
        self.library = compile_functions([fn], fn.name())
        self.state = np.empty(state_vector_size(self.n_dof))
        self.alpha = np.zeros(1)
        self._stage_rows = [np.zeros(fn.nnz_in(i)) for i in range(1, 7)]  # x_k, x_next, u_k, gain_t, contact, surface
        self.r_bar = np.eye(3).ravel()
        self.outputs = [np.empty(fn.nnz_out(i)) for i in range(fn.n_out())]
        self.tau, self.base_acc, self.n_saturated, self.x, self.u = self.outputs
        self.call = BoundCall(self.library.library, fn.name(), [self.state, *self._stage_rows, self.r_bar,
                                                                self.alpha], self.outputs)
        self._slices = state_vector_slices(self.n_dof)
        self._ddtheta = layout.u["ddtheta"]
        self.solution = None
        self._contact = np.zeros((0, 2))

    def apply(self, sol) -> None:
        """Bind the WB-MPC solution `sol` (its arrays are read in place from now on; they must not change)."""
        self.solution = sol
        self._xs = np.ascontiguousarray(sol.xs, dtype=float)
        self._us = np.ascontiguousarray(sol.us, dtype=float)
        self._gains = np.ascontiguousarray(sol.gains, dtype=float)
        self._contact = np.ascontiguousarray(sol.contact, dtype=float)
        self._surfaces = np.ascontiguousarray(sol.surface_parameters(), dtype=float)
        self.r_bar[:] = np.asarray(sol.r_bar, dtype=float).ravel()
        self._base = [a.ctypes.data for a in (self._xs, self._us, self._gains, self._contact, self._surfaces)]
        self._stride = [8 * self.nx, 8 * self.nu, 8 * self.nu * self.nx, 16, 8 * self._surfaces.shape[1]]

    def stage(self, t: float) -> tuple[int, float]:
        """`WBSolution.stage` of the bound solution: the stage holding t [s] and the fraction of it elapsed."""
        return self.solution.stage(t)

    def evaluate(self, t: float, state: RobotState) -> int:
        """Run the cycle at time t [s] on `state` (outputs in `tau`, `base_acc`, `x`, `u`); the stage k used."""
        k, a = self.stage(t)
        buf, sl = self.state, self._slices
        buf[sl[0]], buf[sl[1]], buf[sl[2]] = state.pos, state.quat, state.theta
        buf[sl[3]], buf[sl[4]], buf[sl[5]] = state.vel, state.omega, state.dtheta
        self.alpha[0] = a
        xs, us, gains, contact, surfaces = self._base
        sx, su, sg, sc, ss = self._stride
        point = self.call.arg
        point[1], point[2], point[3] = xs + k * sx, xs + (k + 1) * sx, us + k * su
        point[4], point[5], point[6] = gains + k * sg, contact + k * sc, surfaces + k * ss
        status = self.call()
        if status:
            raise RuntimeError(f"{self.call.name} returned status {status}")
        return k

    def command(self, t: float, state: RobotState) -> TorqueCommand:
        """The torque command at time t [s] for the measured `state` under the bound solution."""
        self.evaluate(t, state)
        return TorqueCommand(self.tau.copy(), self.base_acc.copy(), bool(self.n_saturated[0] > 0),
                             self.u[self._ddtheta].copy())
