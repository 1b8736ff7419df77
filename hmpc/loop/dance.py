"""`hmpc dance`: a choreography danced in MuJoCo under the hybrid MPC, logged and summarized.

Two modes: "sim" runs every solve at once and releases it after the emulated latency
(simulation time, reproducible bit for bit; `hmpc.loop.hybrid`); "realtime" runs the solves
on threads and holds the control loop to the wall clock (`hmpc.loop.realtime`).

`dance` returns a `DanceResult`: the summary, the run log in memory (float64) and its derived
signals. Given an `out` folder it also writes there:

* ``log.npz``: every signal at the 1 kHz control rate — the raw records of the loop
  (measured state, torques, contact forces, applied WB-MPC u*) and the signals derived
  from them after the run (`hmpc.loop.run_log`): reference, CD-MPC, WB-MPC and measured CoM,
  ZMP and angular momentum (global L about the CoM, local L_hat), joint angles, foot
  contact — every solve (kind, start time, solve time, iterations, success), the effective
  options and what was danced by which robot. Its keys, units and dtypes (float32 for the
  derived signals): `hmpc.loop.log_schema`. Written also when the run is interrupted or the
  robot falls, with what was logged so far.
* ``summary.json``: the figures of DESIGN §10 (fell, sim_time, wall_time, rtf,
  com_rms_err, L_peak, timing, n_cd_solves, n_wb_solves, deadline_misses, ...), computed from
  the float64 log before it is written; wall_time and rtf time the control loop, startup_s
  the start-up before it (building the solvers, compiling their generated C on a machine's
  first run, the first solves); and com_rms_err_cd: the CoM's RMS distance from the CD-MPC's
  plan (com_rms_err, from the choreography's, includes the key frames' shifts by timing
  adaptation).

Perturbed (a `hmpc.loop.perturb.Scenario`): pushes, model error, torque limits and friction act on the
simulation, noise on what the controller measures (the log records the true, simulated state), latency and
faults on the schedule. The summary always has `perturbations` (as applied: random push times drawn; {} for
none), `robustness` (`hmpc.loop.perturb.robustness`) and `fall_time` [s] (None without a fall); the log's
``push_force`` is the pushes' force per cycle and run_info lists them. Without a perturbation nothing is
drawn or changed: the run is the unperturbed one bit for bit.
"""

from __future__ import annotations

import gc
import json
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from hmpc import stop
from hmpc.choreography.reference import ReferenceMotion
from hmpc.loop import log_schema
from hmpc.loop.estimate import make_estimator
from hmpc.loop.hybrid import HybridController, HybridOptions
from hmpc.loop.log_schema import Signals
from hmpc.loop.perturb import Measurement, Scenario, SolveFaults, robustness
from hmpc.loop.realtime import Pacer, RealtimeController
from hmpc.loop.run_log import RunRecorder, SignalDeriver, derive_signals
from hmpc.loop.sim import SimConfig, Simulation
from hmpc.loop.terrain import choreography_surfaces
from hmpc.mpc.weights import effective_weights
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot
from hmpc.rotations import quat_angle

MODES = ("sim", "realtime")


@dataclass
class DanceResult:
    """What a dance gives: `summary` (the figures of summary.json), `signals` (the derived signals,
    keyed as in `hmpc.loop.log_schema`, with `.t` [s]), `log` (the whole run log in memory, float64:
    raw records, signals, solves, run keys) and `paths` (the files written by name, "summary" and
    "log"; empty without an output folder)."""

    summary: dict
    signals: Signals
    log: dict[str, np.ndarray]
    paths: dict[str, Path] = field(default_factory=dict)

    @property
    def log_path(self) -> Path | None:
        return self.paths.get("log")

    @property
    def summary_path(self) -> Path | None:
        return self.paths.get("summary")


def dance(robot: Robot, choreo, out: Path | None = None, duration: float | None = None,
          options: HybridOptions | None = None, progress: bool = True, mode: str = "sim",
          speed: float = 1.0, scenario: Scenario | None = None) -> DanceResult:
    """Dance `choreo` (a Choreography) for `duration` s (None: to its end) in `mode` ("sim" or
    "realtime", the wall clock running at `speed` x simulation time) under the perturbations of `scenario`
    (None: none), writing log.npz and summary.json into `out` (None: nothing written); see the module
    docstring."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected one of {MODES}")
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
    t0 = choreo.times[0]
    t_end = choreo.times[-1] if duration is None else min(t0 + duration, choreo.times[-1])
    applied = (scenario or Scenario()).resolved(t0, t_end)
    faults = SolveFaults(applied) if applied.faults is not None or applied.latency is not None else None
    reference = ReferenceMotion(choreo, robot)
    ctrl = HybridController(reference, options, speed if mode == "realtime" else None, faults)
    config = SimConfig() if applied.friction is None else SimConfig(friction=applied.friction)
    sim = Simulation(robot, config, tuple(replace(p, time=p.time - t0) for p in applied.pushes),  # sim clock: 0 at t0
                     applied.model_error, 1.0 if applied.torque_scale is None else applied.torque_scale,
                     terrain=choreography_surfaces(choreo))
    measure = Measurement(applied)
    estimator = make_estimator(ctrl.options.estimator, applied.noise, sim.config.control_period)
    commanded = (None, None)  # the accelerations of the last command (joints, base angular in world) [rad/s²]
    deriver = SignalDeriver(robot)  # compiled before the clock starts
    sim.reset(ctrl.initial_state())
    if estimator is not None:  # standing still before the music starts, the robot settles its estimator
        estimator.settle(measure, sim.state())
    n_cycles = int(round((t_end - choreo.times[0]) / sim.config.control_period))
    t_grid = choreo.times[0] + sim.config.control_period * np.arange(n_cycles)
    table = reference.table(sim.config.control_period)
    driver = RealtimeController(ctrl) if mode == "realtime" else ctrl
    pacer = None
    rec, fell, reason, interrupted = RunRecorder(n_cycles), False, "", False
    push_force, fall_time = np.zeros((n_cycles, 3)), None  # N per cycle (a cycle stopped before its step: 0)
    wall0 = time.perf_counter()
    loop0 = None  # when start-up ended: the first cycle's update builds the solvers (a first run compiles them)
    bar = _Progress(n_cycles, enabled=progress)
    try:
        with stop.polling():  # a signal stops the loop at the start of a cycle
            for i in range(n_cycles):
                stop.raise_if_requested()  # Ctrl-C or SIGTERM during the last cycle
                t = float(t_grid[i])
                if mode == "realtime" and ctrl.applied is not None:
                    pacer = pacer or Pacer(t, speed)
                    pacer.wait(t)
                state = sim.state()
                seen = measure(state)  # what the controller measures (the state itself without noise)
                if estimator is not None:
                    seen = estimator(seen, *commanded)
                driver.update(t, seen)
                if loop0 is None:
                    loop0 = time.perf_counter()
                    bar.restart()
                    if mode == "realtime":  # what start-up made (models, solvers, tables) out of the collector's
                        gc.freeze()  # reach: a full collection otherwise stops the loop some 17 ms once a run
                cmd = driver.command(t, seen)
                if estimator is not None:
                    commanded = (cmd.joint_acc, seen.rot @ cmd.base_acc[3:])
                record_cycle(rec, t, state, cmd, ctrl, sim)
                sim.step(cmd.tau)
                push_force[i] = sim.push_force
                why = sim.fall()
                if why:
                    fell, reason, fall_time = True, f"fell at t = {sim.time:.3f} s: {why}", t0 + sim.time
                    break
                bar.update(i + 1)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        gc.unfreeze()
        driver.close()
        bar.close()
        end = time.perf_counter()
        loop_start = end if loop0 is None else loop0
        startup, wall = loop_start - wall0, end - loop_start
        raw = rec.arrays()
        layout = ctrl.wb.layout
        as_applied = {} if applied.empty else applied.as_applied(robot.meta.base_link)
        extra = {} if applied.empty else {"perturbations": as_applied}
        identity = log_schema.run_identity(robot, choreo, mode=mode, speed=speed, duration=duration, **extra)
        raw["push_force"] = push_force[:len(rec)]
        arrays = (raw | derive_signals(raw, rec.plans, deriver, ctrl.cd, layout, table)
                  | log_schema.solve_columns(ctrl.records)
                  | log_schema.run_columns(choreo.times, robot.joint_names, ctrl.options, identity))
        summary = _summary(arrays, ctrl, robot, choreo, mode, fell, reason, interrupted, wall, startup)
        soles = {side: robot.meta.feet[side].sole for side in SIDES}
        summary |= {"fall_time": fall_time, "perturbations": as_applied,
                    "estimator": None if estimator is None else {**asdict(estimator.options),
                                                                 "settling_cycles": estimator.settling_cycles},
                    "robustness": robustness(arrays, soles, applied.pushes) if "com" in arrays else None}
        if pacer is not None:
            summary["realtime"] = {"speed": speed, "late_cycles": pacer.late_cycles, "max_lag_s": pacer.max_lag,
                                   "skipped_turns": driver.skipped_turns}
        log = log_schema.complete(arrays, {"j": robot.n_dof, "nu": layout.nu, "nx": layout.nx})
        paths = {} if out is None else _write(out, log, summary)
    return DanceResult(summary, log_schema.signals(log), log, paths)


def _write(out: Path, log: dict, summary: dict) -> dict[str, Path]:
    """summary.json and log.npz in the run folder `out`."""
    summary_path = out / "summary.json"
    summary_path.write_text(json.dumps(summary, indent=2))
    return {"summary": summary_path, "log": log_schema.write(out / log_schema.LOG_NAME, log)}


def record_cycle(rec: RunRecorder, t: float, state, cmd, ctrl: HybridController, sim: Simulation) -> None:
    """One control cycle's raw record: the measured state and contacts, the command, the applied plans."""
    forces, cops = sim.foot_wrench_arrays()
    sol = ctrl.applied
    k, _ = sol.stage(t)  # the stage the command used
    rec.record(t, state, cmd.tau, cmd.saturated, forces, cops, sol.state_at(t), sol.us[k], sol.r_bar, ctrl.plan)


def _summary(arrays: dict, ctrl: HybridController, robot: Robot, choreo, mode: str, fell: bool, reason: str,
             interrupted: bool, wall: float, startup: float) -> dict:
    t = arrays.get("t", np.zeros(0))
    sim_time = float(t[-1] - t[0] + 0.001) if len(t) else 0.0
    kinds = arrays["solve_kind"]

    def timing(kind: str) -> dict:
        ms = arrays["solve_ms"][kinds == kind]
        its = arrays["solve_iterations"][kinds == kind]
        violation = arrays["solve_violation"][kinds == kind]
        if not len(ms):
            return {"mean_ms": None, "max_ms": None, "median_ms": None, "iterations": None,
                    "violation_median": None, "violation_max": None}
        return {"mean_ms": float(ms.mean()), "max_ms": float(ms.max()), "median_ms": float(np.median(ms)),
                "iterations": float(np.median(its)),
                "violation_median": float(np.median(violation)), "violation_max": float(violation.max())}

    def peak(name: str) -> float | None:
        return float(np.linalg.norm(arrays[name], axis=1).max()) if name in arrays and len(arrays[name]) else None

    def rms(a: str, b: str) -> float | None:
        """RMS distance [m] between two CoM signals."""
        if a not in arrays or not len(arrays[a]):
            return None
        return float(np.sqrt(np.mean(np.sum((arrays[a] - arrays[b]) ** 2, axis=1))))

    soles = {side: robot.meta.feet[side].sole for side in SIDES}
    in_support = log_schema.zmp_in_support(arrays, soles) if "zmp" in arrays else None
    return {
        "choreography": choreo.name, "tempo": choreo.tempo, "robot": robot.name,
        "robot_meta": str(robot.meta.path) if robot.meta.path else None, "mode": mode,
        "fell": fell, "fall": reason, "interrupted": interrupted,
        # wall_time: the control loop after start-up (startup_s: building the solvers, compiling them on a
        # machine's first run, and the first solves)
        "sim_time": sim_time, "wall_time": wall, "rtf": sim_time / wall if wall > 0 else None, "startup_s": startup,
        # against the choreography's clock (which the CD-MPC's timing adaptation shifts), and against the CD-MPC
        "com_rms_err": rms("com", "ref_com"), "com_rms_err_cd": rms("com", "cd_com"),
        # RMS over the cycles of the angle [rad] between the measured and the reference base orientation
        "base_rot_rms_err": (float(np.sqrt(np.mean(quat_angle(arrays["base_quat"], arrays["ref_base_quat"]) ** 2)))
                             if len(arrays.get("ref_base_quat", ())) else None),
        "zmp_in_support": in_support,
        "L_peak": {"reference": peak("ref_L"), "cd": peak("cd_L"), "wb": peak("wb_L"), "measured": peak("L")},
        "timing": {"cd": timing("cd"), "wb": timing("wb")},
        "n_cd_solves": int(np.sum(kinds == "cd")), "n_wb_solves": int(np.sum(kinds == "wb")),
        "n_threads": ctrl.options.n_threads, "deadline_ms": 1e3 * ctrl.options.delay,
        "deadline_misses": ctrl.deadline_misses, "solve_failures": ctrl.failures,
        "torque_saturation_share": float(np.mean(arrays["saturated"])) if "saturated" in arrays else None,
        "weights": effective_weights(ctrl.options),  # the weights of each MPC by name, as its models got them
    }


class _Progress:
    """A progress bar on stderr: redrawn in place on a terminal, a line per 10 % elsewhere."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.last = total, enabled, -1
        self.tty = sys.stderr.isatty()
        self.start = time.perf_counter()
        if enabled:
            print("  starting: building the solvers (the first run on a machine also compiles them)",
                  file=sys.stderr, flush=True)

    def restart(self) -> None:
        """Measure the rate from now (start-up over)."""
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
