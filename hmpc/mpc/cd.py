"""CD-MPC (paper §IV-B): the long-horizon centroidal MPC, one stage per key-frame interval (a long interval split
into several, `CDMPCOptions.max_interval`).

Each solve looks `horizon` key frames ahead from the key frame the dance has reached, with the closed-form
centroidal model of formulations.centroidal. It is triggered at every key frame switch, on its own schedule (the
time its latest plan gives the key frame, which timing adaptation shifts from the choreography's), so that the
time of a new plan's first key frame is the time it is solved; it is a feed-forward filter: it starts from its
own previous plan (the state that plan predicted for the new window's first key frame), never from the robot's
measured CoM or momentum. Only the support is measured: a foot in contact starts where the robot's sole really
is (`solve(k0, feet)`), so that a foot that slid or was pushed is where the plan's CMPs and the WB-MPC's foot
targets put it, and the next steps go back to the choreography from there. Past the last key frame the schedule
is padded with key frames that hold the final pose (one per second), so every window has the same length.

A `CDPlan` is what the WB-MPC reads: the planned key times, CoM, angular momentum, base
rotation and footsteps, and, at any time inside the window, the closed-form centroidal
state and the contact wrenches of eq. (3).

Turns of any size: the state's base rotation is a rotation vector in a chart per key frame
(`formulations.centroidal.base_charts`, of the reference's base rotation at the key frame, fixed for the dance), so
a shifted plan is in the charts of the next window; `CDPlan.base_rotations` gives the world rotations. The feet's
yaw is unwrapped once over the whole schedule, so every window and the plan it starts from agree on it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from formulations import centroidal as cdm
from hmpc.choreography.reference import ReferenceMotion
from hmpc.mpc.weights import default_weights
from hmpc.ocp import OCP
from hmpc.robot.meta import SIDES
from hmpc.rotations import matrix_to_rpy, quat_to_matrix
from hmpc.solvers import DDPOptions, Solver, make_solver

PAD_INTERVAL = 1.0  # s, spacing of the hold key frames after the last one


@dataclass(frozen=True)
class CDMPCOptions:
    horizon: int = 15  # key-frame intervals ahead (paper Table I(a))
    iterations: int = 20  # solver iterations per solve
    # the first solve's: its window starts from the reference, not from a plan, and is solved before the dance
    # starts moving; a plan left with defects would put the plan's key states off its own closed form
    first_iterations: int = 200
    n_substeps: int = 10  # base-rotation sub-steps per interval
    solver: str = "cddp"
    # on |Q_u|∞ (normalized units, cost ~5) and the defects: plans solved to 1e-6 differ from plans solved to 1e-10
    # from the same start by at most 0.3 µm of CoM, 3.4 µs of key time and 4e-5 kg m²/s of L along the built-in
    # dance (median 1.4 nm); 1e-8 left 14 % of the solves at their 20 iterations with |Q_u| of 1e-7 .. 1e-6
    tol: float = 1e-6
    constraint_tol: float = 1e-6  # on the constraint rows' violation (normalized: 1e-6 of MOMENT_LENGTH, of T)
    # The weights by name, complete (every key of formulations.centroidal.TABLE_1B_WEIGHTS): by default the
    # effective ones, hmpc.mpc.weights.CD_WEIGHTS (with the paper's and why ours differ).
    weights: Mapping[str, float] = field(default_factory=lambda: default_weights("cd"))
    # Each stance foot's CMP offset inside the CoP region of its contact kind (formulations.contact.cop_region);
    # the DDPs by an augmented Lagrangian of at most `outer_iterations` multiplier updates a solve (of `iterations`
    # each), warm-started from the previous plan's multipliers (1: one update a key frame, as the WB-MPC's).
    cmp_constraints: bool = True
    # Timing adaptation within bounds: every interval lasts at least min_duration_ratio of its key interval
    # (formulations.centroidal.duration_row). Unbounded, a solve shortened the quick steps of a dance retargeted on
    # another robot to 10-26 ms, left its plans unconverged and the robot fell.
    duration_constraints: bool = True
    min_duration_ratio: float = 0.5
    outer_iterations: int = 1
    penalty: float = 1e4  # the augmented Lagrangian's first ρ (DDPOptions.rho0)
    # The longest CD-MPC interval, in the model's time unit T = √(l/g) (`formulations.common.Scales`): a longer key
    # interval is split into equal stages (`split_intervals`). Over an interval the CoM moves as e^(±λt) with
    # λ ≈ 1/T: a long one makes the window's end states depend on its inputs by factors of e^(τ/T) and the solve
    # ill-conditioned. 5 T is 1.5 s on humanoid32 (l = 0.9 m), the longest interval its dances have.
    max_interval: float = 5.0

    def iteration_limit(self, first: bool) -> int:
        """A solve's iteration limit: `iterations`, or for the first solve of a dance `first_iterations` (if more)."""
        return max(self.iterations, self.first_iterations) if first else self.iterations

    def ddp_options(self) -> DDPOptions:
        """The options of the CD-MPC's DDP solver (`solver` "ddp" or "cddp"); a solve gives its own iteration limit
        (`iteration_limit`) and `tol` (`CentroidalMPC.solve`)."""
        return DDPOptions(max_outer=self.outer_iterations, rho0=self.penalty, constraint_tol=self.constraint_tol)


def mpc_models(mass: float, length: float, options: CDMPCOptions) -> cdm.CDMPCModels:
    """The CD-MPC's models of a robot of `mass` [kg] and length scale `length` [m] (`Robot.cd_length_scale`) under
    `options` (sub-steps, weights, constraints)."""
    return cdm.cd_mpc_models(mass, n_substeps=options.n_substeps, weights=dict(options.weights), length=length,
                             cmp_constraints=options.cmp_constraints, duration_constraints=options.duration_constraints)


def split_intervals(times: np.ndarray, max_interval: float) -> tuple[np.ndarray, np.ndarray]:
    """Key times [s] (K,) with every interval longer than `max_interval` [s] split into the fewest equal ones
    that are not; and for each interval of the result, the index of the key interval it belongs to."""
    times = np.asarray(times, dtype=float)
    if not max_interval > 0:
        raise ValueError("split_intervals: max_interval must be positive")
    parts = np.maximum(np.ceil(np.diff(times) / max_interval - 1e-9).astype(int), 1)
    out = [times[:1]] + [times[k] + (times[k + 1] - times[k]) * np.arange(1, n + 1) / n for k, n in enumerate(parts)]
    return np.concatenate(out), np.repeat(np.arange(len(parts)), parts)


@dataclass
class CDPlan:
    """One CD-MPC solution over a window of key frames k0 .. k0 + N (of the padded schedule)."""

    k0: int
    xs: np.ndarray  # (N+1, 25)
    us: np.ndarray  # (N, 25)
    contact: np.ndarray  # (N, 2) stance of each foot over each interval
    iterations: int
    solve_ms: float
    converged: bool
    cost: float
    evaluate: ca.Function = field(repr=False)  # (x, u, contact flags, t) -> p, v, L
    kinds: np.ndarray  # (N, 2) str: each foot's contact kind over each interval (contact.KINDS)
    normals: np.ndarray  # (N, 2, 3): the unit normal of each foot's contact surface there (world)
    frictions: np.ndarray  # (N, 2): the friction coefficient of each foot's contact surface there
    charts: np.ndarray  # (N+1, 3, 3): the chart of the base rotation at each key frame (xs' base_rot is in it)
    multipliers: list | None = None  # of the CMP constraints, N+1 entries (Solution.info["multipliers"])
    rho: float | None = None
    violation: float = 0.0  # max violation of the CMP constraints (normalized rows)

    @property
    def times(self) -> np.ndarray:
        """Planned key-frame times [s] (the CD-MPC may shift them: timing adaptation)."""
        return self.xs[:, cdm.X["t"].start]

    def key_time(self, k: int) -> float:
        """The planned time [s] of key frame k (k0 <= k <= k0 + N): when the controller switches to it."""
        return float(self.times[k - self.k0])

    def interval(self, t: np.ndarray) -> np.ndarray:
        """Index of the planned interval holding each time (clamped to the window)."""
        # np.minimum/maximum: np.clip takes some 10 us on a horizon's few entries (every WB-MPC problem calls this)
        return np.minimum(np.maximum(np.searchsorted(self.times, t, side="right") - 1, 0), len(self.us) - 1)

    def centroidal(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CoM p [m], velocity v [m/s] and angular momentum L [kg m^2/s] at times t [s] (n,)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = self.interval(t)
        local = np.clip(t - self.times[k], 0.0, None)
        out = self.evaluate(self.xs[k].T, self.us[k].T, self.contact[k].T.astype(float), local[None, :])
        return tuple(np.array(o).T for o in out)

    def base_rotations(self) -> np.ndarray:
        """Planned base rotations (N+1, 3, 3) at the key frames (world): Exp(base_rot) in each key frame's chart."""
        return cdm.chart_rotations(self.xs[:, cdm.X["base_rot"]], self.charts)

    def footsteps(self) -> tuple[np.ndarray, np.ndarray]:
        """Planned sole positions (N+1, 2, 3) [m] and roll-pitch-yaw (N+1, 2, 3) [rad] at the key frames."""
        pos = np.stack([self.xs[:, cdm.X[f"{s}_pos"]] for s in SIDES], 1)
        rpy = np.stack([self.xs[:, cdm.X[f"{s}_rpy"]] for s in SIDES], 1)
        return pos, rpy

    def wrenches(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Contact force (n, 2, 3) [N] and moment (n, 2, 3) [N m] of eq. (3) at times t [s]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = self.interval(t)
        p, _, _ = self.centroidal(t)
        pos, _ = self.footsteps()
        force, moment = np.zeros((len(t), 2, 3)), np.zeros((len(t), 2, 3))
        for i, side in enumerate(SIDES):
            lam = self.us[k, cdm.U[f"{side}_lambda"]][:, 0] * self.contact[k, i]
            r = np.concatenate([self.us[k, cdm.U[f"{side}_r"]], np.zeros((len(t), 1))], 1)
            force[:, i] = (lam**2)[:, None] * (p - (pos[k, i] + r))
            moment[:, i] = self.us[k, cdm.U[f"{side}_eta"]] * self.contact[k, i][:, None]
        return force, moment  # force per unit mass (times the robot mass: CentroidalMPC.wrenches)


def interval_evaluator(mass: float, gravity=cdm.GRAVITY) -> ca.Function:
    """(x, u, contact flags, t) -> (p, v, L) of the closed form inside one CD-MPC interval, t [s] after its start
    (SI, world)."""
    x, u = ca.SX.sym("x", cdm.NX), ca.SX.sym("u", cdm.NU)
    flags, t = ca.SX.sym("c", 2), ca.SX.sym("t")
    state = cdm.cd_mpc_interval(x, u, flags, mass, gravity).at(t)
    return ca.Function("cd_at", [x, u, flags, t], list(state))


class CentroidalMPC:
    """The CD-MPC of a reference motion."""

    def __init__(self, reference: ReferenceMotion, options: CDMPCOptions | None = None):
        self.reference = reference
        self.options = opt = options or CDMPCOptions()
        self.mass = reference.robot.mass
        self.models = mpc_models(self.mass, reference.robot.cd_length_scale, opt)
        c = reference.choreo
        # the CD-MPC's key frames: the choreography's, long intervals split (`max_interval`), then the hold
        times, parent = split_intervals(c.times, opt.max_interval * self.models.scales.time)
        pad = c.times[-1] + PAD_INTERVAL * np.arange(1, opt.horizon + 1)
        self.key_times = np.concatenate([times, pad])

        def per_stage(per_interval: np.ndarray, hold: np.ndarray) -> np.ndarray:
            """Per-key-interval values (K-1, ...) on the CD-MPC's stages, then `hold` (...) over the padding."""
            return np.concatenate([per_interval[parent], np.repeat(hold[None], opt.horizon, 0)])

        # each foot's contact over each interval (free, flat, toe, heel) and its surface's normal; the hold after
        # the last key frame: feet in contact there stay so
        kinds = c.interval_kinds()
        self.kinds = per_stage(kinds, c.kind[-1])
        self.normals = per_stage(c.surface_normal[:-1], c.surface_normal[-1])
        self.frictions = per_stage(c.friction[:-1], c.friction[-1])
        self.stance = self.kinds != "free"
        # a foot in contact whose pose changes over the interval (`Choreography.stance` is false) rolls about its
        # toe or heel line (`interval_kinds` admits no other moving contact)
        self.rolling = per_stage((kinds != "free") & ~c.stance(), np.zeros(2, dtype=bool))
        self._plan: CDPlan | None = None
        self._solver: Solver | None = None

    @property
    def n_keyframes(self) -> int:
        """The CD-MPC's key frames (the choreography's and those splitting its long intervals), padding excluded."""
        return len(self.key_times) - self.options.horizon

    @cached_property
    def _foot_rpy(self) -> np.ndarray:
        """Roll-pitch-yaw (K, 2, 3) [rad] of the soles at every key frame of the padded schedule, the yaw unwrapped
        over it all (a foot turning by more than π over several key frames keeps counting)."""
        wb, _, n_keys = self._key_references
        rpy = matrix_to_rpy(quat_to_matrix(wb.foot_quat[:n_keys]))
        rpy[..., 2] = np.unwrap(rpy[..., 2], axis=0)
        return rpy

    @cached_property
    def _key_references(self):
        """Whole-body and centroidal reference at every key frame and every sub-step of the padded schedule."""
        n_sub = self.options.n_substeps
        starts = self.key_times[:-1]
        steps = np.diff(self.key_times)
        sub_t = (starts[:, None] + steps[:, None] * np.arange(n_sub)[None, :] / n_sub).ravel()
        wb = self.reference.whole_body(np.concatenate([self.key_times, sub_t]))
        cen = self.reference.centroidal(wb)
        n_keys = len(self.key_times)
        return wb, cen, n_keys

    def window_reference(self, k0: int) -> cdm.CDMPCReference:
        """References and parameters of the window starting at key frame k0."""
        n, n_sub = self.options.horizon, self.options.n_substeps
        wb, cen, n_keys = self._key_references
        keys = np.arange(k0, k0 + n + 1)
        sub = (n_keys + (np.arange(k0, k0 + n)[:, None] * n_sub + np.arange(n_sub)[None, :])).ravel()
        return cdm.cd_mpc_reference(
            self.models, self.key_times[keys], cen.com[keys], quat_to_matrix(wb.base_quat[keys]), wb.foot_pos[keys],
            self._foot_rpy[keys],
            self.stance[k0:k0 + n], cen.inertia[sub].reshape(n, n_sub, 3, 3), cen.L_hat[sub].reshape(n, n_sub, 3),
            com_vel=cen.com_vel[keys], kinds=self.kinds[k0:k0 + n], rolling=self.rolling[k0:k0 + n],
            soles=[self.reference.robot.meta.feet[side].sole for side in SIDES],
            min_duration_ratio=self.options.min_duration_ratio,
        )

    @cached_property
    def evaluate(self) -> ca.Function:
        """`interval_evaluator` of this MPC's mass and gravity."""
        return interval_evaluator(self.mass, self.models.gravity)

    @property
    def plan(self) -> CDPlan | None:
        """The plan the next solve starts from: the last one with finite trajectories (None before the first)."""
        return self._plan

    @plan.setter
    def plan(self, plan: CDPlan | None) -> None:
        """Solve the next window from `plan` (an earlier one of this MPC, to solve a window again: benchmarks)."""
        self._plan = plan

    def window_start(self, k0: int, ref: cdm.CDMPCReference, feet: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
        """Where the solve of the window at key frame k0 (reference `ref`) starts: x0, the guess (xs, us) and the
        augmented Lagrangian's start ({} or multipliers and rho). From the previous plan, `shift` key frames earlier:
        x0 its prediction, the guess its rest then the reference for the last `shift` intervals, its multipliers
        shifted with zeros after them and its penalty; without one, the reference. `feet` (2, 3): as `solve`'s."""
        prev = self._plan
        if prev is None:
            x0 = ref.x_ref[0].copy()
            xs_init, us_init = ref.x_ref.copy(), ref.u_ref.copy()
        else:
            shift = k0 - prev.k0
            if shift <= 0 or shift > len(prev.us):
                raise ValueError(f"CD-MPC windows must advance: from key frame {prev.k0} to {k0}")
            x0 = prev.xs[shift].copy()  # feed-forward: the previous plan's prediction
            xs_init = np.concatenate([prev.xs[shift:], np.repeat(prev.xs[-1:], shift, 0)])
            us_init = np.concatenate([prev.us[shift:], ref.u_ref[-shift:]])
            xs_init[-shift:] = ref.x_ref[-shift:]
        if feet is not None:
            for i, side in enumerate(SIDES):
                if self.stance[k0, i]:
                    x0[cdm.X[f"{side}_pos"]] = feet[i]
            xs_init[0] = x0
        start_al = {}
        if prev is not None and prev.multipliers is not None and prev.multipliers[0] is not None:
            shift = k0 - prev.k0
            lam = list(prev.multipliers[shift:-1]) + [np.zeros_like(prev.multipliers[0])] * shift + [None]
            start_al = {"multipliers": lam, "rho": prev.rho}
        return x0, xs_init, us_init, start_al

    def solve(self, k0: int, feet: np.ndarray | None = None) -> CDPlan:
        """Plan the window starting at key frame k0, from the previous plan where there is one; `feet` (2, 3) [m,
        world], the measured sole origins (left, right) at the solve: the start of each foot in contact over the
        window's first interval (None: the plan's)."""
        opt = self.options
        ref = self.window_reference(k0)
        prev = self._plan
        x0, xs_init, us_init, start_al = self.window_start(k0, ref, feet)
        ocp = cdm.cd_mpc_ocp(self.models, ref, x0)
        solver = self._solver_for(ocp)
        start = time.perf_counter()
        sol = solver.solve(xs_init, us_init, max_iter=opt.iteration_limit(prev is None), tol=opt.tol, **start_al)
        elapsed = 1e3 * (time.perf_counter() - start)
        plan = CDPlan(k0, sol.xs, sol.us, np.array(ref.contacts, dtype=bool), sol.iterations, elapsed, sol.converged,
                      sol.cost, self.evaluate, self.kinds[k0:k0 + opt.horizon], self.normals[k0:k0 + opt.horizon],
                      self.frictions[k0:k0 + opt.horizon], ref.charts,
                      sol.info.get("multipliers"), sol.info.get("rho"),
                      float(sol.info.get("constraint_violation", 0.0)))
        if np.all(np.isfinite(sol.xs)) and np.all(np.isfinite(sol.us)):
            self._plan = plan
        return self._plan or plan

    @property
    def solver(self) -> Solver | None:
        """The solver of the windows (None before the first solve); e.g. to set its callbacks."""
        return self._solver

    def _solver_for(self, ocp: OCP) -> Solver:
        """The solver of the windows, built on the first and given each new one (`Solver.set_problem`). The stage
        models of the contact modes share their Functions (the contact flags are parameters) and differ only in
        their bounds, which every back-end reads as data (the DDPs ignore them): a dance builds one solver."""
        if self._solver is None:
            opt = self.options
            self._solver = make_solver(ocp, opt.solver, opt.ddp_options() if opt.solver in ("ddp", "cddp") else None)
        else:
            self._solver.set_problem(ocp)
        return self._solver

    def switch_time(self, plan: CDPlan | None, k: int) -> float:
        """When the CD-MPC is triggered for key frame k [s]: at its time in `plan`, the latest (the CD-MPC's own
        schedule, which timing adaptation shifts from the choreography's); at the choreography's without one."""
        if plan is None or not plan.k0 < k <= plan.k0 + len(plan.us):
            return float(self.key_times[k])
        return plan.key_time(k)

    def reference_time(self, plan: CDPlan, t) -> tuple[np.ndarray, np.ndarray]:
        """The choreography's time [s] at times t [s] (n,) of `plan`, whose key frames the CD-MPC may have shifted
        (timing adaptation): each planned interval maps linearly onto its key interval; and the rate
        d(choreography time)/dt by which the reference's velocities are scaled there."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = plan.interval(t)
        times, keys = plan.times, self.key_times[plan.k0:plan.k0 + len(plan.times)]
        rate = (keys[k + 1] - keys[k]) / (times[k + 1] - times[k])
        return keys[k] + rate * np.minimum(np.maximum(t - times[k], 0.0), times[k + 1] - times[k]), rate

    def wrenches(self, plan: CDPlan, t) -> tuple[np.ndarray, np.ndarray]:
        """Contact force [N] and moment [N m] per foot at times t, eq. (3) with the robot mass."""
        force, moment = plan.wrenches(t)
        return self.mass * force, moment
