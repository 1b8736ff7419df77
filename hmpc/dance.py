"""`hmpc dance`: a choreography danced in MuJoCo under the hybrid MPC, logged and summarized.

The run writes into its folder:

* ``log.npz``: every signal at the 1 kHz control rate — reference, CD-MPC, WB-MPC and
  measured CoM, ZMP and angular momentum (global L about the CoM, local L_hat), joint
  angles (reference and measured), foot contact, torques — and every solve (kind, start
  time, solve time, iterations, success). Written also when the run is interrupted or
  the robot falls, with what was logged so far.
* ``summary.json``: the figures of DESIGN §10 (fell, sim_time, wall_time, rtf,
  com_rms_err, L_peak, timing, n_cd_solves, n_wb_solves, deadline_misses, ...).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hmpc.kinematics import SymbolicKinematics
from hmpc.mpc.hybrid import HybridController, HybridOptions
from hmpc.reference import ReferenceMotion
from hmpc.robot import Robot
from hmpc.robot_meta import SIDES
from hmpc.sim import Simulation
from hmpc.support import zmp_inside_support


@dataclass
class DanceResult:
    summary: dict
    log_path: Path
    summary_path: Path


@dataclass
class _Log:
    """Signals by name, one row per control cycle."""

    rows: dict[str, list] = field(default_factory=dict)

    def add(self, **signals) -> None:
        for name, value in signals.items():
            self.rows.setdefault(name, []).append(np.asarray(value, dtype=float))

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: np.array(values) for name, values in self.rows.items()}


def zmp(positions: np.ndarray, forces: np.ndarray, moments: np.ndarray) -> np.ndarray:
    """Zero-moment point on the ground z = 0 [m] of contact wrenches (force [N], moment [N m]
    about its application point, world) at positions [m]; nan without vertical load."""
    total_f = forces.sum(0)
    total_m = (np.cross(positions, forces) + moments).sum(0)  # about the world origin
    if total_f[2] <= 1e-6:
        return np.full(2, np.nan)
    return np.array([-total_m[1] / total_f[2], total_m[0] / total_f[2]])


def dance(robot: Robot, choreo, out: Path, duration: float | None = None, options: HybridOptions | None = None,
          progress: bool = True) -> DanceResult:
    """Dance `choreo` (a Choreography) in simulation mode; see the module docstring."""
    out.mkdir(parents=True, exist_ok=True)
    reference = ReferenceMotion(choreo, robot)
    ctrl = HybridController(reference, options)
    sim = Simulation(robot)
    t_end = choreo.times[-1] if duration is None else min(choreo.times[0] + duration, choreo.times[-1])
    sim.reset(ctrl.initial_state())
    n_cycles = int(round((t_end - choreo.times[0]) / sim.config.control_period))
    t_grid = choreo.times[0] + sim.config.control_period * np.arange(n_cycles)
    ref_wb, ref_cen = reference.table(sim.config.control_period).at(t_grid)
    kin = SymbolicKinematics(robot).functions()
    log, fell, reason, interrupted = _Log(), False, "", False
    wall0 = time.perf_counter()
    bar = _Progress(n_cycles, enabled=progress)
    try:
        for i in range(n_cycles):
            t = float(t_grid[i])
            state = sim.state()
            ctrl.update(t, state)
            cmd = ctrl.command(t, state)
            _log_cycle(log, i, t, state, cmd, ctrl, sim, kin, ref_wb, ref_cen)
            sim.step(cmd.tau)
            why = sim.fall()
            if why:
                fell, reason = True, f"fell at t = {sim.time:.3f} s: {why}"
                break
            bar.update(i + 1)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        wall = time.perf_counter() - wall0
        arrays = log.arrays()
        records = ctrl.records
        arrays |= {
            "solve_kind": np.array([r.kind for r in records]), "solve_start": np.array([r.start for r in records]),
            "solve_ms": np.array([r.solve_ms for r in records]),
            "solve_iterations": np.array([r.iterations for r in records]),
            "solve_ok": np.array([r.ok for r in records]), "solve_thread": np.array([r.thread for r in records]),
            "key_times": choreo.times, "joint_names": np.array(robot.joint_names),
        }
        log_path = out / "log.npz"
        np.savez_compressed(log_path, **arrays)
        summary = _summary(arrays, ctrl, robot, choreo, fell, reason, interrupted, wall)
        summary_path = out / "summary.json"
        summary_path.write_text(json.dumps(summary, indent=2))
    return DanceResult(summary, log_path, summary_path)


def _log_cycle(log: _Log, i: int, t: float, state, cmd, ctrl: HybridController, sim: Simulation, kin, ref_wb,
               ref_cen) -> None:
    args = (state.pos, state.quat, state.theta)
    com = np.asarray(kin["com"](*args)).ravel()
    _, L = (np.asarray(v).ravel() for v in kin["centroidal_momentum"](*args, state.vel, state.omega, state.dtheta))
    l_hat = np.asarray(kin["local_angular_momentum"](state.theta, state.dtheta)).ravel()
    wrenches = sim.foot_wrenches()
    cops = np.array([w.cop if np.all(np.isfinite(w.cop)) else np.zeros(3) for w in wrenches.values()])
    forces = np.array([w.force for w in wrenches.values()])
    measured_zmp = zmp(cops, forces, np.zeros((2, 3)))
    plan = ctrl.plan
    cd_p, _, cd_L = (a[0] for a in plan.centroidal(np.array([t])))
    cd_f, cd_m = ctrl.cd.wrenches(plan, np.array([t]))
    pos, _ = plan.footsteps()
    k = int(plan.interval(np.array([t]))[0])
    cd_zmp = zmp(pos[k], cd_f[0], cd_m[0])
    sol, lay = ctrl.applied, ctrl.wb.layout
    x_star = sol.state_at(t)
    u_star = sol.us[sol.stage(t)[0]]
    wb_forces = np.array([u_star[lay.u[f"f_{s}"]] for s in SIDES])
    wb_moments = np.array([u_star[lay.u[f"eta_{s}"]] for s in SIDES])
    wb_state = lay.unpack_state(x_star, sol.r_bar)
    wb_L = np.asarray(kin["centroidal_momentum"](wb_state.pos, wb_state.quat, wb_state.theta, wb_state.vel,
                                                 wb_state.omega, wb_state.dtheta)[1]).ravel()
    wb_pose = kin["foot_pose"](wb_state.pos, wb_state.quat, wb_state.theta)
    wb_feet = np.array([np.asarray(wb_pose[0]).ravel(), np.asarray(wb_pose[2]).ravel()])
    feet = kin["foot_pose"](*args)
    foot_pos = np.array([np.asarray(feet[0]).ravel(), np.asarray(feet[2]).ravel()])
    foot_rot = np.array([np.asarray(feet[1]), np.asarray(feet[3])])
    log.add(
        t=t, com=com, L=L, L_hat=l_hat, zmp=measured_zmp, foot_force=forces, contact=forces[:, 2] > 1.0,
        foot_pose_pos=foot_pos, foot_pose_rot=foot_rot,
        theta=state.theta, base_pos=state.pos, base_quat=state.quat, tau=cmd.tau, saturated=cmd.saturated,
        ref_com=ref_cen.com[i], ref_L=ref_cen.L[i], ref_L_hat=ref_cen.L_hat[i], ref_theta=ref_wb.theta[i],
        ref_foot_pos=ref_wb.foot_pos[i], ref_zmp=_reference_zmp(ref_cen, ref_wb, i, ctrl.robot.mass),
        cd_com=cd_p, cd_L=cd_L, cd_zmp=cd_zmp, cd_foot_pos=pos[k],
        wb_com=x_star[lay.x["p"]], wb_L=wb_L, wb_zmp=zmp(wb_feet, wb_forces, wb_moments),
    )


def _reference_zmp(cen, wb, i: int, mass: float) -> np.ndarray:
    """ZMP of the reference motion from its CoM acceleration (finite differences) and L rate,
    neglected here: the linear inverted pendulum reading p_xy - z / (z'' + g) p''_xy."""
    j0, j1 = max(i - 1, 0), min(i + 1, len(cen.com) - 1)
    if j1 - j0 < 2:
        return cen.com[i, :2].copy()
    dt = wb.t[j1] - wb.t[j0]
    acc = (cen.com_vel[j1] - cen.com_vel[j0]) / dt
    z = cen.com[i, 2]
    return cen.com[i, :2] - z * acc[:2] / (acc[2] + 9.80665)


def _summary(arrays: dict, ctrl: HybridController, robot: Robot, choreo, fell: bool, reason: str,
             interrupted: bool, wall: float) -> dict:
    t = arrays.get("t", np.zeros(0))
    sim_time = float(t[-1] - t[0] + 0.001) if len(t) else 0.0
    kinds = arrays["solve_kind"]

    def timing(kind: str) -> dict:
        ms = arrays["solve_ms"][kinds == kind]
        its = arrays["solve_iterations"][kinds == kind]
        if not len(ms):
            return {"mean_ms": None, "max_ms": None, "median_ms": None, "iterations": None}
        return {"mean_ms": float(ms.mean()), "max_ms": float(ms.max()), "median_ms": float(np.median(ms)),
                "iterations": float(np.median(its))}

    def peak(name: str) -> float | None:
        return float(np.linalg.norm(arrays[name], axis=1).max()) if name in arrays and len(arrays[name]) else None

    com_err = arrays["com"] - arrays["ref_com"] if "com" in arrays else np.zeros((0, 3))
    in_support = zmp_inside_support(arrays, robot) if "zmp" in arrays else None
    return {
        "choreography": choreo.name, "robot": robot.name, "mode": "sim",
        "fell": fell, "fall": reason, "interrupted": interrupted,
        "sim_time": sim_time, "wall_time": wall, "rtf": sim_time / wall if wall > 0 else None,
        "com_rms_err": float(np.sqrt(np.mean(np.sum(com_err**2, axis=1)))) if len(com_err) else None,
        "zmp_in_support": in_support,
        "L_peak": {"reference": peak("ref_L"), "cd": peak("cd_L"), "wb": peak("wb_L"), "measured": peak("L")},
        "timing": {"cd": timing("cd"), "wb": timing("wb")},
        "n_cd_solves": int(np.sum(kinds == "cd")), "n_wb_solves": int(np.sum(kinds == "wb")),
        "deadline_misses": ctrl.deadline_misses, "solve_failures": ctrl.failures,
        "torque_saturation_share": float(np.mean(arrays["saturated"])) if "saturated" in arrays else None,
    }


class _Progress:
    """A progress bar on stderr: redrawn in place on a terminal, a line per 10 % elsewhere."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.last = total, enabled, -1
        self.tty = sys.stderr.isatty()
        self.start = time.perf_counter()

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        pct = int(100 * done / max(self.total, 1))
        step = 1 if self.tty else 10
        if pct // step == self.last // step:
            return
        self.last = pct
        rate = done / max(time.perf_counter() - self.start, 1e-9) / 1000.0
        bar = "#" * (pct // 4) + "." * (25 - pct // 4)
        line = f"  dancing [{bar}] {pct:3d}%  {rate:.3f} sim-s per wall-s"
        print(f"\r{line}" if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)
