"""The torque command of a WB-MPC solution as one CasADi function: measured state -> WB-MPC feedback ->
inverse-dynamics torques (`command_function`), which the 1 kHz control cycle calls compiled (`hmpc.loop.cycle`)
and the deployment tree holds (`hmpc.deploy.tree`: wb_control_cycle).

It states, in CasADi SX, everything between the measured `RobotState` and the torque command, as the readable
Python of `HybridController` does it in three steps:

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
The symbolic law also keeps the command a pure function (deterministic, no MjData state). M_bb is solved by
its block structure (3x3 solve of the composite inertia about the CoM).
"""

from __future__ import annotations

import casadi as ca

from formulations import contact as wrench_cone
from formulations.whole_body import Layout
from hmpc.robot.dynamics import SymbolicDynamics
from hmpc.robot.kinematics import quat_to_matrix
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot
from hmpc.robot.state import state_vector_size, state_vector_slices

# the cycle function's inputs, in order (the measured state as one vector: pos, quat, theta, vel, omega, dtheta)
INPUTS = ("state", "x_k", "x_next", "u_k", "gain_t", "contact", "surface", "r_bar", "alpha")
OUTPUTS = ("tau", "base_acc", "n_saturated", "x", "u")


def command_function(robot: Robot, layout: Layout, name: str = "control_cycle") -> ca.Function:
    """The control cycle as one CasADi Function (see the module docstring). Inputs: `state` (13 + 2n: base
    position [m], quaternion (w, x, y, z), θ [rad], base velocity [m/s] and angular velocity [rad/s] (world),
    θ̇ [rad/s]), `x_k`, `x_next` (nx: x*_k, x*_k+1), `u_k` (nu), `gain_t` (nx x nu: K_kᵀ, i.e. K_k row-major),
    `contact` (2: left, right), `surface` (2 N_PARAM: each foot's `formulations.contact.PARAM`), `r_bar` (9: R̄
    row-major), `alpha` (1). Outputs: `tau` (n, N m, clipped),
    `base_acc` (6, pinocchio's local free-flyer acceleration), `n_saturated` (joints at their limit), `x`, `u`.
    The damping and limits are the robot's (`Robot.joint_damping`, `Robot.torque_limit`), as `InverseDynamics`'."""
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
    tau = dyn.rnea(placements, base_vel, dtheta, base_acc, ddtheta, fext)[6:] + ca.DM(robot.joint_damping) * dtheta
    limit = ca.DM(robot.torque_limit)
    clipped = ca.fmin(ca.fmax(tau, -limit), limit)
    n_saturated = ca.sum1(ca.if_else(clipped != tau, 1.0, 0.0))
    return ca.Function(name, [state, x_k, x_next, u_k, gain_t, contact, surface, r_bar_t, alpha],
                       [clipped, base_acc, n_saturated, x, u], list(INPUTS), list(OUTPUTS), {"cse": True})
