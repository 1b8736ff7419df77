"""The 1 kHz control cycle in one native call: measured state -> WB-MPC feedback -> inverse-dynamics torques.

The cycle is `hmpc.mpc.command.command_function` (the state conversion, the feedback law on the newest WB-MPC
solution, inverse dynamics; its docstring says how and why), compiled.

`NativeCycle` compiles the function (cached by content hash, `hmpc.native.build`) and binds its buffers
once: the applied solution's arrays are bound when a solution is applied (`apply`), and each cycle only
writes the measured state into a preallocated buffer, points the call at stage k's rows and calls the C
function (GIL kept: a call of microseconds). Rounding differs from the numpy/pinocchio path in the last
bits (summation order of K (x − x*), the RNEA's operation order): tests/test_cycle.py bounds it.
"""

from __future__ import annotations

import numpy as np

from formulations.whole_body import Layout
from hmpc.loop.control import InverseDynamics, TorqueCommand
from hmpc.mpc.command import command_function
from hmpc.native.build import BoundCall, compile_functions
from hmpc.robot.state import RobotState, state_vector_size, state_vector_slices


class NativeCycle:
    """The compiled control cycle with its buffers bound (see the module docstring).

    `apply(sol)` binds a WB-MPC solution (a `WBSolution`: t0, dt, xs, us, gains, contact, r_bar); `command(t,
    state)` gives the `TorqueCommand` of `InverseDynamics.command` for the solution's feedback at time t [s]."""

    def __init__(self, ctrl: InverseDynamics, layout: Layout):
        robot = ctrl.robot
        self.n_dof, self.nx, self.nu = robot.n_dof, layout.nx, layout.nu
        fn = command_function(robot, layout, name=f"{robot.name}_control_cycle")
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
