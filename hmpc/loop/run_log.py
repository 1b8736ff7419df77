"""What a dance run logs: raw records at the control rate, and the signals derived from them.

The control loop records only what it has at hand, cheaply (`RunRecorder.record`: the
measured state, the torques, the contact forces and centres of pressure, the applied
WB-MPC state x*(t) and input u*(t) with its R̄, and which CD-MPC plan was current), so
that it can keep up with the wall clock. `derive_signals` turns the records into the
signals of the paper's figures, in batches through compiled kinematics, after the run:
measured (no prefix), reference (ref_), CD-MPC (cd_) and WB-MPC (wb_) CoM, angular momenta,
ZMP and feet. The reference key poses are interpolated linearly, so the reference CoM does not
accelerate between key frames: its ZMP is the CoM's ground projection (the impulses at the key
frames are left out).

Every key, its shape, unit and stored dtype: `hmpc.loop.log_schema`, which writes, loads and
checks the log."""

from __future__ import annotations

import numpy as np

from hmpc.choreography.reference import ReferenceTable
from hmpc.mpc.cd import CDPlan, CentroidalMPC
from hmpc.native.build import BatchFunction
from hmpc.robot.kinematics import SymbolicKinematics
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot
from hmpc.robot.state import RobotState
from hmpc.rotations import matrix_to_quat, quat_exp, quat_multiply, quat_to_matrix


class RunRecorder:
    """Raw records of a run, one row per control cycle, written into preallocated arrays (cheap: values
    copied, nothing computed). `capacity`: the rows expected (e.g. the run's control cycles); the arrays
    double when a run records more."""

    # the columns, in `record`'s argument order (the state's six parts for `state`)
    COLUMNS = ("t", "base_pos", "base_quat", "theta", "base_vel", "base_omega", "dtheta", "tau", "saturated",
               "foot_force", "foot_cop", "wb_x", "wb_u", "wb_r_bar", "cd_plan")

    def __init__(self, capacity: int = 1024):
        self.capacity = max(int(capacity), 1)
        self.columns: dict[str, np.ndarray] = {}
        self.plans: list[CDPlan] = []
        self.n = 0
        self._rows: tuple[np.ndarray, ...] = ()  # the columns in COLUMNS order

    def record(self, t: float, state: RobotState, tau: np.ndarray, saturated: bool, forces: np.ndarray,
               cops: np.ndarray, wb_x: np.ndarray, wb_u: np.ndarray, r_bar: np.ndarray, plan: CDPlan) -> None:
        """One control cycle's row: time [s], the measured state, torques [N m], whether one saturated, the feet's
        contact forces (2, 3) [N] and centres of pressure (2, 3) [m], the applied WB-MPC x*(t), u*(t) and R̄ (3, 3),
        and the CD-MPC plan in force (kept once, recorded by its index)."""
        if not self.plans or self.plans[-1] is not plan:
            self.plans.append(plan)
        if self.n == 0:
            values = (t, state.pos, state.quat, state.theta, state.vel, state.omega, state.dtheta, tau, saturated,
                      forces, cops, wb_x, wb_u, r_bar, 0)
            self.columns = {name: np.empty((self.capacity, *np.shape(v))) for name, v in zip(self.COLUMNS, values)}
            self._rows = tuple(self.columns.values())
        elif self.n == len(self._rows[0]):
            self.columns = {name: np.concatenate([c, np.empty_like(c)]) for name, c in self.columns.items()}
            self._rows = tuple(self.columns.values())
        i = self.n
        (c_t, c_pos, c_quat, c_theta, c_vel, c_omega, c_dtheta, c_tau, c_sat, c_force, c_cop, c_x, c_u, c_r,
         c_plan) = self._rows
        c_t[i], c_pos[i], c_quat[i], c_theta[i], c_vel[i] = t, state.pos, state.quat, state.theta, state.vel
        c_omega[i], c_dtheta[i], c_tau[i], c_sat[i], c_force[i] = state.omega, state.dtheta, tau, saturated, forces
        c_cop[i], c_x[i], c_u[i], c_r[i], c_plan[i] = cops, wb_x, wb_u, r_bar, len(self.plans) - 1
        self.n += 1

    def __len__(self) -> int:
        return self.n

    def arrays(self) -> dict[str, np.ndarray]:
        """The records so far, one row per cycle (copies)."""
        return {name: c[: self.n].copy() for name, c in self.columns.items()}


def zmp(positions: np.ndarray, forces: np.ndarray, moments: np.ndarray) -> np.ndarray:
    """Zero-moment points (..., 2) on the ground z = 0 [m] of contact wrenches (..., 2, 3) (force [N],
    moment [N m] about the application point, world) at `positions` (..., 2, 3) [m]; nan without load."""
    total_f = forces.sum(-2)
    total_m = (np.cross(positions, forces) + moments).sum(-2)  # about the world origin
    fz = total_f[..., 2]
    loaded = fz > 1e-6
    safe = np.where(loaded, fz, 1.0)
    out = np.stack([-total_m[..., 1] / safe, total_m[..., 0] / safe], -1)
    return np.where(loaded[..., None], out, np.nan)


class SignalDeriver:
    """The batched kinematics `derive_signals` needs for one robot (compiled once, cached)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        fns = SymbolicKinematics(robot).functions()
        self.fns = {name: BatchFunction(fns[name], name=f"{robot.name}_{name}_batch")
                    for name in ("com", "centroidal_momentum", "local_angular_momentum", "foot_pose")}

    def kinematics(self, pos, quat, theta, vel, omega, dtheta) -> dict[str, np.ndarray]:
        """CoM, L, L_hat and sole poses of states given as arrays with one row per sample."""
        (com,) = self.fns["com"](pos, quat, theta)
        _, L = self.fns["centroidal_momentum"](pos, quat, theta, vel, omega, dtheta)
        (l_hat,) = self.fns["local_angular_momentum"](theta, dtheta)
        p_l, r_l, p_r, r_r = self.fns["foot_pose"](pos, quat, theta)
        return {"com": com, "L": L, "L_hat": l_hat, "foot_pos": np.stack([p_l, p_r], 1),
                "foot_rot": np.stack([r_l, r_r], 1)}


def derive_signals(raw: dict[str, np.ndarray], plans: list[CDPlan], deriver: SignalDeriver, cd: CentroidalMPC,
                   layout, table: ReferenceTable) -> dict[str, np.ndarray]:
    """The figure signals (see the module docstring) of the raw records `raw` of a run."""
    if not len(raw.get("t", [])):
        return {}
    t = raw["t"]
    out: dict[str, np.ndarray] = {}
    measured = deriver.kinematics(raw["base_pos"], raw["base_quat"], raw["theta"], raw["base_vel"],
                                  raw["base_omega"], raw["dtheta"])
    forces, cops = raw["foot_force"], np.nan_to_num(raw["foot_cop"])
    out |= {"com": measured["com"], "L": measured["L"], "L_hat": measured["L_hat"],
            "zmp": zmp(cops, forces, np.zeros_like(forces)), "contact": forces[..., 2] > 1.0,
            "foot_pose_pos": measured["foot_pos"], "foot_pose_rot": measured["foot_rot"]}
    wb, cen = table.at(t)
    out |= {"ref_com": cen.com, "ref_L": cen.L, "ref_L_hat": cen.L_hat, "ref_theta": wb.theta,
            "ref_foot_pos": wb.foot_pos, "ref_foot_quat": wb.foot_quat, "ref_base_quat": wb.base_quat,
            "ref_stance": wb.stance,
            "ref_zmp": cen.com[:, :2].copy()}
    out |= _cd_signals(t, raw["cd_plan"].astype(int), plans, cd)
    out |= _wb_signals(raw, deriver, layout)
    return out


def _cd_signals(t: np.ndarray, plan_index: np.ndarray, plans: list[CDPlan], cd: CentroidalMPC) -> dict:
    n = len(t)
    com, L, zmp_xy, feet = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 2)), np.zeros((n, 2, 3))
    for j, plan in enumerate(plans):
        rows = np.flatnonzero(plan_index == j)
        if not len(rows):
            continue
        p, _, l_cd = plan.centroidal(t[rows])
        force, moment = cd.wrenches(plan, t[rows])
        steps, _ = plan.footsteps()
        at = steps[plan.interval(t[rows])]
        com[rows], L[rows], feet[rows] = p, l_cd, at
        zmp_xy[rows] = zmp(at, force, moment)
    return {"cd_com": com, "cd_L": L, "cd_zmp": zmp_xy, "cd_foot_pos": feet}


def _wb_signals(raw: dict, deriver: SignalDeriver, layout) -> dict:
    """WB-MPC CoM, L and ZMP of the applied x*(t), u*(t) (x relative to the logged R̄)."""
    x, u, r_bar = raw["wb_x"], raw["wb_u"], raw["wb_r_bar"]
    lay = layout
    theta, dtheta, omega = x[:, lay.x["theta"]], x[:, lay.x["dtheta"]], x[:, lay.x["omega"]]
    quat = quat_multiply(quat_exp(x[:, lay.x["q"]]), matrix_to_quat(r_bar))
    rot = quat_to_matrix(quat)
    c_b, dc_b = (np.asarray(v).T for v in lay.base_com(theta.T, dtheta.T))
    arm = np.einsum("nij,nj->ni", rot, c_b)
    pos = x[:, lay.x["p"]] - arm
    vel = x[:, lay.x["v"]] - np.cross(omega, arm) - np.einsum("nij,nj->ni", rot, dc_b)
    kin = deriver.kinematics(pos, quat, theta, vel, omega, dtheta)
    forces = np.stack([u[:, lay.u[f"f_{s}"]] for s in SIDES], 1)
    moments = np.stack([u[:, lay.u[f"eta_{s}"]] for s in SIDES], 1)
    return {"wb_com": x[:, lay.x["p"]], "wb_L": kin["L"], "wb_zmp": zmp(kin["foot_pos"], forces, moments)}
