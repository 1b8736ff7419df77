"""WB-MPC (paper §IV-C): the short-horizon whole-body MPC, 10 steps of 20 ms.

Each solve starts from the measured robot state and tracks:

* the CoM position and velocity and the angular momentum of the latest CD-MPC plan,
  through its closed form at every stage time;
* the base rotation the CD-MPC planned at its key frames (slerp between them: by the relative rotation of
  consecutive key frames, whatever their charts, so the base turns by any amount) and the
  base angular velocity that eq. (2) gives for the planned angular momentum,
  omega = I^-1 (L_cd - R L_hat), with I and L_hat of the reference motion;
* the feet along cycloids between the CD-MPC footsteps (zero velocity at both ends);
* the contact wrenches of eq. (3) with the CD-MPC stiffness, offset and moment;
* the joint angles and velocities of the interpolated key poses on the CD-MPC's schedule
  (`CentroidalMPC.reference_time`: a key interval that the CD-MPC stretched is danced slower),
  and zero joint accelerations.

A problem is built by two C calls: the plan and the reference looked up at the horizon's stage times
(`hmpc.mpc.gather`, hand-written), then the generated `stage_problem` over them (the targets, the stage
parameters with the contact surfaces, y_ref). The deployment tree builds it the same way without Python.

The result is a `WBSolution`: the planned trajectory with its feedback gains, applied
as u = u* + K (x - x*) until a newer solution replaces it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from formulations import contact as wrench_cone
from formulations.centroidal import NU as CD_NU
from formulations.centroidal import NX as CD_NX
from formulations.centroidal import U as CD_U
from formulations.centroidal import X as CD_X
from formulations.centroidal import rpy_matrix, solve3
from formulations.common import Field, layout_slices, rotation_exp, rotation_log, row_major_matrix
from formulations.whole_body import Layout, wb_mpc_models
from hmpc.choreography.reference import ReferenceMotion
from hmpc.mpc.cd import CDPlan, CentroidalMPC
from hmpc.mpc.gather import StageGather
from hmpc.mpc.weights import default_weights
from hmpc.native.build import BatchFunction, CFunction, compile_functions
from hmpc.ocp import OCP
from hmpc.robot.kinematics import quat_to_matrix
from hmpc.robot.meta import SIDES
from hmpc.robot.state import RobotState
from hmpc.solvers import DDPOptions, Solver, make_solver


@dataclass(frozen=True)
class WBMPCOptions:
    horizon: int = 10  # steps (paper Table I(a))
    dt: float = 0.02  # s per step
    iterations: int = 2  # per solve
    tol: float = 1e-10  # the solver's tolerance: far below what 2 iterations reach, so a solve takes all of them
    solver: str = "cddp"
    # The DDP back-ends apply the gains of their last backward pass and skip the expansion at the final
    # iterate (DDPOptions.final_expansion): 2 linearizations a solve instead of 3.
    final_expansion: bool = False
    # The weights by name, complete (every key of formulations.whole_body.TABLE_1C_WEIGHTS): by default the
    # effective ones, hmpc.mpc.weights.WB_WEIGHTS (with the paper's and why ours differ).
    weights: Mapping[str, float] = field(default_factory=lambda: default_weights("wb"))
    # Contact wrenches constrained (unilateral, friction pyramid, CoP region, zero when free: formulations.contact);
    # the DDPs by an augmented Lagrangian of `outer_iterations` multiplier updates a solve, warm-started from the
    # previous solution's multipliers (1: the real-time variant, as the 2 iterations are).
    wrench_constraints: bool = True
    outer_iterations: int = 1
    penalty: float = 1e4  # the augmented Lagrangian's ρ (DDPOptions.rho0; it stays there: the solves are truncated)
    # μ of the friction pyramids (the constraints and the torque law's saturation): each contact surface's, at most
    # this. A force planned on the edge of the true cone slips at the first error, so the plan keeps a margin below
    # the ground's friction (the simulated floor's is 1.0, hmpc.loop.sim.SimConfig; the choreographies' surfaces say
    # 2.0, the reference controller's value, by default).
    max_friction: float = 0.8

    def ddp_options(self) -> DDPOptions:
        """The options of the WB-MPC's DDP solver (`solver` "ddp" or "cddp"); a solve gives its own `iterations` and
        `tol` (`WholeBodyMPC.start`)."""
        return DDPOptions(final_expansion=self.final_expansion, max_outer=self.outer_iterations, rho0=self.penalty)


@dataclass
class WBSolution:
    """A WB-MPC solution: stage k covers [t0 + k dt, t0 + (k+1) dt)."""

    t0: float
    dt: float
    xs: np.ndarray  # (N+1, 76)
    us: np.ndarray  # (N, 44)
    gains: np.ndarray  # (N, 44, 76)
    r_bar: np.ndarray  # (3, 3) the base rotation the state's q is relative to
    contact: np.ndarray  # (N, 2) bool: the feet planned in stance over each stage (left, right)
    iterations: int
    solve_ms: float
    ok: bool
    surfaces: np.ndarray  # (N, 2, contact.N_PARAM): each foot's contact over each stage (`formulations.contact`)
    multipliers: np.ndarray | None = None  # (N, nc) of the wrench constraints (None: unconstrained, or no DDP)
    rho: float | None = None  # the augmented Lagrangian's final penalty
    violation: float = 0.0  # max violation of the wrench constraints (normalized rows, formulations.contact)

    def surface_parameters(self) -> np.ndarray:
        """(N, 2 N_PARAM): the stages' contact parameters, both feet in a row (`formulations.contact.PARAM`)."""
        return np.asarray(self.surfaces, dtype=float).reshape(len(self.us), -1)

    def wrenches(self, k: int, u: np.ndarray, layout) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per foot (left, right) the wrench (force [N], moment [N m] about the sole origin, world) that the torque
        law applies for input u at stage k: masked by contact, saturated into its cone (`saturate_wrench`)."""
        par = self.surface_parameters()[k].reshape(2, -1)
        return [tuple(np.array(v, dtype=float).ravel() for v in wrench_cone.saturate_wrench(
            ca.DM(u[layout.u[f"f_{side}"]]), ca.DM(u[layout.u[f"eta_{side}"]]), float(self.contact[k][i]),
            ca.DM(par[i]))) for i, side in enumerate(SIDES)]

    def stages(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The stages holding times t [s] (n,) and the fractions of them elapsed (clamped to the horizon)."""
        s = (np.asarray(t, dtype=float) - self.t0) / self.dt
        k = np.minimum(np.maximum(np.floor(s), 0), len(self.us) - 1).astype(int)  # np.clip: 5x slower here
        return k, np.minimum(np.maximum(s - k, 0.0), 1.0)

    def stage(self, t: float) -> tuple[int, float]:
        """The stage holding time t [s] and the fraction of it elapsed (clamped to the horizon): `stages` of one
        time in float arithmetic (the same operations, bit for bit; the control cycle's, so no arrays)."""
        s = (t - self.t0) / self.dt
        k = min(max(math.floor(s), 0), len(self.us) - 1)
        return k, float(min(max(s - k, 0.0), 1.0))

    def state_at(self, t: float) -> np.ndarray:
        k, a = self.stage(t)
        return (1.0 - a) * self.xs[k] + a * self.xs[k + 1]

    def control(self, t: float, x: np.ndarray) -> np.ndarray:
        """u = u*_k + K_k (x - x*(t)) at time t for the measured state x (packed with this r_bar)."""
        k, _ = self.stage(t)
        return self.us[k] + self.gains[k] @ (x - self.state_at(t))


@dataclass
class WBProblem:
    """One WB-MPC problem: the OCP, the base rotation R̄ its q is relative to, the reference wrenches."""

    ocp: OCP
    r_bar: np.ndarray
    force: np.ndarray  # (N, 2, 3) N
    moment: np.ndarray  # (N, 2, 3) N m
    contact: np.ndarray  # (N + 1, 2) bool, the CD-MPC's stance at each stage time


# One stage time's column of `stage_targets`: its inputs (the CD-MPC's interval with the charts of its key frames'
# base rotations, row-major; then the reference there and R̄)
# and its outputs (targets in SI units, world frame; sole rotations row-major), by name.
TARGET_IN = layout_slices([Field(n, k, "") for n, k in (
    ("x_start", CD_NX), ("x_end", CD_NX), ("u", CD_NU), ("contact", 2), ("elapsed", 1), ("inertia", 9),
    ("l_hat", 3), ("rate", 1), ("chart_start", 9), ("chart_end", 9), ("r_bar", 9))])
TARGET_OUT = layout_slices([Field(n, k, "") for n, k in (
    ("com_position", 3), ("com_velocity", 3), ("angular_momentum", 3), ("base_angular_velocity", 3),
    ("base_rotation", 3), *((f"{q}_{side}", k) for q, k in (("foot_force", 3), ("foot_moment", 3),
                                                             ("foot_position", 3), ("foot_velocity", 3),
                                                             ("foot_angular_velocity", 3), ("foot_rotation", 9))
                            for side in SIDES))])


def stage_targets(evaluate: ca.Function, mass: float) -> ca.Function:
    """The WB-MPC's targets at one stage time from the CD-MPC plan's interval holding it (`TARGET_IN` ->
    `TARGET_OUT`, one column each): the closed form (p, v, L), the wrenches of eq. (3) masked by contact, the base
    rotation slerped between the interval's key frames (R = Exp(θ) C in their charts: the slerp is of the relative
    rotation R1 R0', small however far the base has turned) as q = Log(R R̄') and omega = I^-1 (L - R rate L_hat),
    and the swing feet along cycloids c(s) = s - sin(2 pi s) / (2 pi) of the interval's fraction s from one
    footstep to the next (zero velocity at both ends). `evaluate` is `CentroidalMPC.evaluate`; `CDPlan.wrenches` is
    eq. (3) in numpy (the run logs' CD-MPC ZMP), and tests/test_mpc.py checks every target against numpy."""
    col = ca.SX.sym("in", TARGET_IN["r_bar"].stop)
    x0, x1, u, c = (col[TARGET_IN[k]] for k in ("x_start", "x_end", "u", "contact"))
    elapsed, rate = col[TARGET_IN["elapsed"]], col[TARGET_IN["rate"]]
    tau = x1[CD_X["t"]] - x0[CD_X["t"]]
    s = ca.fmin(ca.fmax(elapsed / tau, 0.0), 1.0)
    arc, darc = s - ca.sin(2 * np.pi * s) / (2 * np.pi), (1.0 - ca.cos(2 * np.pi * s)) / tau
    p, v, L = evaluate(x0, u, c, ca.fmax(elapsed, 0.0))
    r0, r1 = (ca.mtimes(rotation_exp(x[CD_X["base_rot"]]), row_major_matrix(col[TARGET_IN[chart]]))
              for x, chart in ((x0, "chart_start"), (x1, "chart_end")))  # R = Exp(θ) C (`base_charts`)
    rot = ca.mtimes(rotation_exp(s * rotation_log(ca.mtimes(r1, r0.T))), r0)
    r_bar_t = ca.reshape(col[TARGET_IN["r_bar"]], 3, 3)  # R̄ row-major, read column-major: R̄'
    l_hat = ca.mtimes(rot, rate * col[TARGET_IN["l_hat"]])
    out = {"com_position": p, "com_velocity": v, "angular_momentum": L,
           "base_rotation": rotation_log(ca.mtimes(rot, r_bar_t)),
           "base_angular_velocity": solve3(ca.reshape(col[TARGET_IN["inertia"]], 3, 3), L - l_hat)}
    for i, side in enumerate(SIDES):
        lam = u[CD_U[f"{side}_lambda"]] * c[i]
        contact_point = x0[CD_X[f"{side}_pos"]] + ca.vertcat(u[CD_U[f"{side}_r"]], 0.0)
        swing = 1.0 - c[i]
        dp = swing * (x1[CD_X[f"{side}_pos"]] - x0[CD_X[f"{side}_pos"]])
        dr = swing * (x1[CD_X[f"{side}_rpy"]] - x0[CD_X[f"{side}_rpy"]])
        out |= {f"foot_force_{side}": mass * lam**2 * (p - contact_point),
                f"foot_moment_{side}": c[i] * u[CD_U[f"{side}_eta"]],
                f"foot_position_{side}": x0[CD_X[f"{side}_pos"]] + arc * dp, f"foot_velocity_{side}": darc * dp,
                f"foot_angular_velocity_{side}": darc * dr,
                f"foot_rotation_{side}": ca.reshape(rpy_matrix(x0[CD_X[f"{side}_rpy"]] + arc * dr).T, 9, 1)}
    return ca.Function("wb_stage_targets", [col], [ca.vertcat(*(out[k] for k in TARGET_OUT))])


def problem_inputs(n_dof: int) -> dict[str, slice]:
    """One stage time's column of `stage_problem`: `TARGET_IN`, then the reference at the stage's reference time
    (joint angles and rates, sole poses, quaternions (w, x, y, z) and twists, world), the contact kinds (indices in
    `formulations.contact.KINDS`), surface normals and friction of the CD-MPC's interval, and the reference's sole
    poses at the interval's first key frame; per foot, left then right."""
    return layout_slices([Field(n, k, "") for n, k in (
        ("targets", TARGET_IN["r_bar"].stop), ("theta", n_dof), ("dtheta", n_dof), ("kind", 2), ("normal", 6),
        ("friction", 2), ("foot_pos", 6), ("foot_quat", 8), ("foot_vel", 6), ("foot_omega", 6), ("key_foot_pos", 6),
        ("key_foot_quat", 8))])


def stage_problem(targets: ca.Function, layout: Layout, max_friction: float) -> ca.Function:
    """One stage of the WB-MPC's problem from its column (`problem_inputs`): (`TARGET_OUT` of `stage_targets`, the
    stage parameters p (`layout.p`), y_ref (`layout.y`, normalized)).

    The targets are `stage_targets`' and the joint references the reference's, their rates scaled by the CD-MPC's
    schedule. Feet on a toe or heel line follow the reference motion's roll about it: the CD-MPC holds a stance
    foot's pose (that of the interval's first key frame), so the pose targets become the reference pose at the
    stage's time moved rigidly by D = T_cd T_key⁻¹ (T_cd the CD-MPC's pose of the foot, T_key the reference's at the
    key frame): R = R_cd R_keyᵀ R_ref(t), p = R_cd R_keyᵀ (p_ref(t) − p_key) + p_cd, velocities turned by R_cd R_keyᵀ
    and scaled by the schedule's rate. At the key frame that is T_cd; the line, still in the reference, stays still.
    The contact parameters are `formulations.contact.contact_parameter_function`'s, μ at most `max_friction`."""
    slots = problem_inputs(layout.n_dof)
    col = ca.SX.sym("in", slots["key_foot_quat"].stop)
    out = targets(col[slots["targets"]])
    target = {name: out[TARGET_OUT[name]] for name in TARGET_OUT}
    rate = col[TARGET_IN["rate"]]
    values = {name: v for name, v in target.items() if not name.startswith("foot_rotation")}
    values |= {"joint_angle": col[slots["theta"]], "joint_velocity": rate * col[slots["dtheta"]]}
    par = ca.SX.zeros(layout.npar)
    par[layout.p["R_bar"]] = col[TARGET_IN["r_bar"]]
    par[layout.p["contact"]] = col[TARGET_IN["contact"]]
    contact_parameters = wrench_cone.contact_parameter_function()
    min_force = wrench_cone.MIN_FORCE_FRACTION * layout.weight
    kind = col[slots["kind"]]
    toe, heel = (wrench_cone.KINDS.index(k) for k in ("toe", "heel"))
    for i, side in enumerate(SIDES):
        def part(name: str, size: int, i: int = i) -> ca.SX:
            return col[slots[name]][size * i:size * (i + 1)]

        rolling = ca.logic_or(kind[i] == toe, kind[i] == heel)
        r_cd = row_major_matrix(target[f"foot_rotation_{side}"])
        turn = ca.mtimes(r_cd, _unit_quat_matrix(part("key_foot_quat", 4)).T)  # R_cd R_keyᵀ
        moved = ca.mtimes(turn, part("foot_pos", 3) - part("key_foot_pos", 3)) + target[f"foot_position_{side}"]
        values[f"foot_position_{side}"] = ca.if_else(rolling, moved, target[f"foot_position_{side}"])
        for name, twist in (("foot_velocity", "foot_vel"), ("foot_angular_velocity", "foot_omega")):
            values[f"{name}_{side}"] = ca.if_else(rolling, rate * ca.mtimes(turn, part(twist, 3)),
                                                  target[f"{name}_{side}"])
        rot = ca.if_else(rolling, ca.mtimes(turn, _unit_quat_matrix(part("foot_quat", 4))), r_cd)
        rot9 = ca.reshape(rot.T, 9, 1)  # row-major
        par[layout.p[f"R_ref_{side}"]] = rot9
        par[layout.p[f"surface_{side}"]] = contact_parameters(kind[i], part("normal", 3), rot9,
                                                              ca.DM(layout.soles[side]), min_force,
                                                              ca.fmin(col[slots["friction"]][i], max_friction))
    return ca.Function("wb_stage_problem", [col], [out, par, layout.reference(values)], {"cse": True})


def rebase_function() -> ca.Function:
    """(q, M) -> Log(Exp(q) M): a warm start's base rotation q re-expressed for a new R̄, M = R̄_warm R̄ᵀ
    (`WholeBodyMPC.initial_guess`)."""
    q, m = ca.SX.sym("q", 3), ca.SX.sym("m", 3, 3)
    return ca.Function("wb_rebase", [q, m], [rotation_log(ca.mtimes(rotation_exp(q), m))])


def _unit_quat_matrix(quat: ca.SX) -> ca.SX:
    return quat_to_matrix(quat / ca.norm_2(quat))


class WholeBodyMPC:
    """The WB-MPC of a robot tracking a reference motion and CD-MPC plans."""

    def __init__(self, reference: ReferenceMotion, cd: CentroidalMPC, options: WBMPCOptions | None = None):
        self.reference, self.cd = reference, cd
        self.robot = reference.robot
        self.options = opt = options or WBMPCOptions()
        self.stage_model, self.terminal_model, self.layout = wb_mpc_models(self.robot, opt.dt, dict(opt.weights),
                                                                           opt.wrench_constraints)
        self.mass = self.robot.mass
        self._solvers: dict[int, Solver] = {}  # one per thread: every problem has the same stage models

    # ---- references -------------------------------------------------------------------
    def stage_times(self, t0: float) -> np.ndarray:
        return t0 + self.options.dt * np.arange(self.options.horizon + 1)

    @cached_property
    def _stage_problem(self) -> BatchFunction:
        """`stage_problem` at the horizon's stage times, as generated C (cached): a row of `problem_inputs` per stage
        time -> its targets, p and y_ref. It keeps the GIL: released for its tens of microseconds, a realtime WB-MPC
        thread could wait a switch interval to take it back."""
        fn = stage_problem(stage_targets(self.cd.evaluate, self.mass), self.layout, self.options.max_friction)
        return BatchFunction(fn, batch=self.options.horizon + 1, name=f"{self.robot.name}_wb_stage_problem",
                             release_gil=False)

    @cached_property
    def _gather(self) -> StageGather:
        """The stage columns of a problem from the plan and the reference table, in C (`hmpc.mpc.gather`)."""
        return StageGather(self.reference.table(), self.cd.key_times, problem_inputs(self.robot.n_dof), TARGET_IN)

    @cached_property
    def _pack_state(self) -> CFunction:
        """`Layout.pack_state` as generated C (`Layout.state_function`; cached): (`RobotState.vector`, R̄) -> x,
        a ninth of numpy's time. It keeps the GIL, as `_stage_problem`."""
        fn = self.layout.state_function()
        return CFunction(compile_functions([fn], f"{self.robot.name}_pack_state").library, fn, release_gil=False)

    @cached_property
    def _rebase(self) -> BatchFunction:
        """`rebase_function` at the horizon's stage times, as generated C (cached). It keeps the GIL, as
        `_stage_problem`."""
        return BatchFunction(rebase_function(), batch=self.options.horizon + 1, release_gil=False)

    def problem(self, t0: float, state: RobotState, plan: CDPlan) -> WBProblem:
        """The OCP of the solve starting at t0 [s] from `state`, tracking `plan` (see the module docstring): the
        plan and the reference looked up at the stage times in one C call (`hmpc.mpc.gather`), then every stage's
        targets, parameters and y_ref in one generated C call (`stage_problem`)."""
        lay, n = self.layout, self.options.horizon
        r_bar = state.rot
        columns = self._gather(plan, t0, self.options.dt, n + 1, r_bar)
        out, params, refs = self._stage_problem(columns)
        x0 = self._pack_state(state.vector(), r_bar)[0].ravel()  # R̄ C-ordered, read column-major: R̄ᵀ
        ocp = OCP([self.stage_model] * n, self.terminal_model, x0, list(params),
                  [*refs[:n], refs[n, :lay.ny_terminal].copy()], list(self._weights))
        wrench = out[:n, self._wrench_columns]  # (n, force/moment, side, xyz)
        return WBProblem(ocp, r_bar, wrench[:, 0], wrench[:, 1], columns[:, TARGET_IN["contact"]].astype(bool))

    @cached_property
    def _weights(self) -> list[np.ndarray]:
        """The stages' and the terminal's weights, one copy of the arrays shared by every problem's list (the solvers
        only read them)."""
        return [*[np.array(self.stage_model.weights, dtype=float)] * self.options.horizon,
                np.array(self.terminal_model.weights, dtype=float)]

    @cached_property
    def _wrench_columns(self) -> np.ndarray:
        """The columns of `stage_problem`'s targets holding the feet's reference forces and moments, (2, 2, 3):
        force/moment, side, xyz."""
        return np.array([[np.r_[TARGET_OUT[f"foot_{w}_{side}"]] for side in SIDES] for w in ("force", "moment")])

    # ---- solving ----------------------------------------------------------------------
    def initial_guess(self, problem: WBProblem, t0: float, warm: WBSolution | None):
        """The previous solution resampled at the new stage times and re-expressed for the new R̄;
        without one, the measured state held and the reference wrenches."""
        lay, n, ocp = self.layout, self.options.horizon, problem.ocp
        if warm is None:
            xs = np.repeat(ocp.x0[None], n + 1, 0)
            us = np.zeros((n, lay.nu))
            for i, side in enumerate(SIDES):
                us[:, lay.u[f"f_{side}"]] = problem.force[:, i]
                us[:, lay.u[f"eta_{side}"]] = problem.moment[:, i]
            return xs, us
        t = self.stage_times(t0)
        k, a = warm.stages(t)
        xs = (1.0 - a)[:, None] * warm.xs[k] + a[:, None] * warm.xs[k + 1]
        us = warm.us[k[:-1]].copy()
        q = lay.x["q"]
        # Exp(q_new) R̄_new = Exp(q) R̄_warm: q_new = Log(Exp(q) R̄_warm R̄_new')
        turn = (warm.r_bar @ problem.r_bar.T).T.ravel()  # column-major, as CasADi reads it
        xs[:, q] = self._rebase(xs[:, q], np.broadcast_to(turn, (n + 1, 9)))[0]
        xs[0] = ocp.x0
        return xs, us

    def prepare_threads(self, threads, ocp: OCP) -> None:
        """Build the solvers of `threads` for problems shaped like `ocp`: the first is compiled (or loaded from
        the cache), the others are its `for_thread` twins (sharing what the back-end can share)."""
        opt = self.options
        for thread in threads:
            if thread in self._solvers:
                continue
            first = next(iter(self._solvers.values()), None)
            if first is not None:
                self._solvers[thread] = first.for_thread()
            else:
                options = opt.ddp_options() if opt.solver in ("ddp", "cddp") else None
                self._solvers[thread] = make_solver(ocp, opt.solver, options)

    def solver(self, thread: int = 0) -> Solver:
        """The solver of `thread` (built by `prepare_threads` or its first solve); e.g. to set its callbacks."""
        return self._solvers[thread]

    def solve(self, t0: float, state: RobotState, plan: CDPlan, warm: WBSolution | None = None,
              thread: int = 0) -> WBSolution:
        """Solve the problem starting at t0 [s] from `state`; solves on different `thread`s may overlap."""
        return self.start(t0, state, plan, warm, thread)()

    def start(self, t0: float, state: RobotState, plan: CDPlan, warm: WBSolution | None = None,
              thread: int = 0) -> Callable[[], WBSolution]:
        """`solve` in two steps: the problem starting at t0 [s] from `state` is built now, and the call returned
        solves it (on any Python thread: it reads only what was built here and `thread`'s solver, so solves of
        different threads may run at the same time). Its solve_ms counts both steps' time."""
        opt = self.options
        if thread not in self._solvers:  # built outside the timed solve
            self.prepare_threads([thread], self.problem(t0, state, plan).ocp)
        solver = self._solvers[thread]
        start = time.perf_counter()
        problem = self.problem(t0, state, plan)
        xs, us = self.initial_guess(problem, t0, warm)
        solver.set_problem(problem.ocp)
        start_al = self.multipliers_start(t0, warm) if opt.solver in ("ddp", "cddp") else {}
        r_bar = state.rot.copy()
        build_ms = 1e3 * (time.perf_counter() - start)

        def finish() -> WBSolution:
            begin = time.perf_counter()
            sol = solver.solve(xs, us, max_iter=opt.iterations, tol=opt.tol, **start_al)
            elapsed = build_ms + 1e3 * (time.perf_counter() - begin)
            ok = bool(np.all(np.isfinite(sol.xs)) and np.all(np.isfinite(sol.us)))
            lay = self.layout
            gains = sol.gains if sol.gains is not None else np.zeros((opt.horizon, lay.nu, lay.nx))
            surfaces = np.array([[problem.ocp.params[k][lay.p[f"surface_{side}"]] for side in SIDES]
                                 for k in range(opt.horizon)])
            lam = sol.info.get("multipliers")
            multipliers = None if lam is None or lam[0] is None else np.array(lam[:-1], dtype=float)
            return WBSolution(t0, opt.dt, sol.xs, sol.us, gains, r_bar, problem.contact[:-1].copy(),
                              sol.iterations, elapsed, ok, surfaces, multipliers, sol.info.get("rho"),
                              float(sol.info.get("constraint_violation", 0.0)))

        return finish

    def multipliers_start(self, t0: float, warm: WBSolution | None) -> dict:
        """The augmented Lagrangian's start of a solve at t0 [s]: the warm solution's multipliers resampled at the
        new stages (as its inputs, `initial_guess`) and its penalty; none (zeros, the first penalty) without."""
        if warm is None or warm.multipliers is None:
            return {}
        k, _ = warm.stages(self.stage_times(t0)[:-1])
        return {"multipliers": [*warm.multipliers[k], None], "rho": warm.rho}
