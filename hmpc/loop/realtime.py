"""The hybrid MPC on real threads against the wall clock (`hmpc dance --mode realtime`).

The schedule is the paper's (Fig. 6), `HybridController`'s own `HybridSchedule` made with a
`speed` (it decides every start, release and count), but solves run on threads while the
control loop goes on:

* one CD-MPC thread, handed each key frame switch in turn (a switch that arrives while it
  is busy waits for it: no key frame is skipped);
* n_threads WB-MPC threads; every `update_period` the next thread in turn is handed the
  state measured then. A thread still busy with its previous solve cannot take its turn:
  that turn is skipped and counted as a deadline miss, as is a solve that takes longer
  than `delay` (of simulation time: wall time x speed, see `Pacer`);
* every control cycle applies the newest finished WB-MPC solution (by start time).

Each WB-MPC thread has its own solver (sharing one compiled library, all made at start-up,
before the clock starts), and the C DDP releases the GIL, so solves overlap on the machine's
cores. The caller paces the control loop to the wall clock (`Pacer`);
nothing here is deterministic, which is what simulation mode is for.

Priorities (where the OS lets a thread lower its own: Linux): the control loop keeps the caller's,
the WB-MPC threads run `WB_NICE` and the CD-MPC thread `CD_NICE` nice levels below it, so that when
the cores are short the clock-keeping loop goes first and the CD-MPC, whose plan is needed only at
the next switch, last. Measured on the 2-core machine, whole built-in dance at speed 1, WB-MPC
deadline misses of the solves and how far the loop fell behind the clock at most: at the loop's
priority (four runs) 1.5, 1.5, 2.9, 3.4 %, 32 to 58 ms; WB-MPC and CD-MPC 2 and 5 levels below
(five runs) 0.4, 0.9, 0.9, 1.2, 2.4 %, 11 to 35 ms; 5 and 10 below, as here (four runs) 0.4,
0.4, 1.2, 6.0 %, 11 to 22 ms (the last run in one of this machine's slow spells, when every
timing doubles); 8 and 15 below (two runs) 0.3, 3.7 %, 8 and 20 ms.
"""

from __future__ import annotations

import os
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from hmpc.loop.control import TorqueCommand
from hmpc.loop.hybrid import HybridController
from hmpc.mpc.schedule import WBStart
from hmpc.robot.state import RobotState

WB_NICE = 5  # nice levels of the WB-MPC threads below the control loop
CD_NICE = 10  # and of the CD-MPC thread


def lower_priority(nice: int) -> bool:
    """Lower the calling thread's scheduling priority by `nice` levels (Linux: a thread's own nice value); False
    where the OS does not offer it (the thread then runs as before)."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + nice)
        return True
    except (AttributeError, OSError):
        return False


@dataclass
class _WBJob:
    start: WBStart
    state: RobotState  # measured at the start


class _Worker:
    """A thread that runs one job at a time handed to it through a one-slot queue."""

    def __init__(self, name: str, run, nice: int = 0):
        self.jobs: queue.Queue = queue.Queue(maxsize=1)
        self.busy = threading.Event()
        self.error: BaseException | None = None
        self._run = run
        self.nice = nice  # levels below its creator's priority (`lower_priority`)
        self.thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self.thread.start()

    def offer(self, job) -> bool:
        """Hand `job` over if idle; False when still busy with the previous one."""
        if self.busy.is_set():
            return False
        self.busy.set()
        self.jobs.put(job)
        return True

    def _loop(self) -> None:
        if self.nice:
            lower_priority(self.nice)
        while True:
            job = self.jobs.get()
            if job is None:
                return
            try:
                self._run(job)
            except BaseException as exc:  # reported by the control loop, which stops the run
                self.error = exc
            finally:
                self.busy.clear()

    def stop(self) -> None:
        self.jobs.put(None)
        self.thread.join(timeout=5.0)


class Pacer:
    """Holds a control loop to the wall clock: simulation time t runs at `speed` x wall time."""

    def __init__(self, t0: float, speed: float = 1.0):
        self.t0, self.speed = t0, speed
        self.wall0 = time.perf_counter()
        self.late_cycles = 0
        self.max_lag = 0.0  # s of simulation time the loop fell behind the clock

    def wait(self, t: float) -> None:
        due = self.wall0 + (t - self.t0) / self.speed
        lag = time.perf_counter() - due
        if lag < 0.0:
            time.sleep(-lag)
        else:
            self.late_cycles += lag > 1e-3
            self.max_lag = max(self.max_lag, lag * self.speed)


class RealtimeController:
    """`HybridController`'s CD-MPC and WB-MPC solves on threads; same update/command interface. `ctrl` must be
    made with a `speed` (its schedule on the wall clock)."""

    def __init__(self, ctrl: HybridController):
        if ctrl.schedule.speed is None:
            raise ValueError("RealtimeController: the HybridController must be made with a speed (wall clock)")
        self.ctrl = ctrl
        self.schedule = ctrl.schedule
        self.speed = ctrl.schedule.speed  # simulation time per wall time: a solve's deadline is `delay` of it
        self.options = ctrl.options
        self._lock = threading.Lock()  # serializes the schedule's calls and the key-frame queue
        self._key_queue: list[int] = []
        self._cd_feet: np.ndarray | None = None  # the measured soles when the queued switches were handed out
        self.cd_worker = _Worker("hmpc-cd", self._run_cd, CD_NICE)
        self.wb_workers = [_Worker(f"hmpc-wb{i}", lambda job, i=i: self._run_wb(job, i), WB_NICE)
                           for i in range(self.options.n_threads)]

    @property
    def skipped_turns(self) -> int:
        """WB-MPC turns lost to a thread still busy."""
        return self.schedule.skipped_turns

    def initial_state(self) -> RobotState:
        return self.ctrl.initial_state()

    def update(self, t: float, state: RobotState) -> None:
        """Hand out the solves due at time t [s] and apply the newest finished WB-MPC solution."""
        ctrl, schedule = self.ctrl, self.schedule
        for worker in (self.cd_worker, *self.wb_workers):
            if worker.error is not None:
                raise RuntimeError(f"{worker.thread.name} failed: {worker.error}") from worker.error
        with self._lock:
            while (k := schedule.next_switch(t)) is not None:
                self._key_queue.append(k)
            first = self._key_queue.pop(0) if schedule.plan is None and self._key_queue else None
        if first is not None:  # start-up: the first plan and WB-MPC solution, before the clock matters
            plan = ctrl.cd.solve(first, ctrl.robot.sole_positions(state))
            with self._lock:
                schedule.cd_finished(t, plan)
        if self._key_queue:
            with self._lock:
                self._cd_feet = ctrl.robot.sole_positions(state)  # the support at the switch
            self.cd_worker.offer(t)  # the time the switches were handed out
        with self._lock:
            starts = schedule.wb_starts(t)
        for job in starts:
            if job.first:  # start-up, before the clock starts: then every thread's solver made
                sol = ctrl.wb.solve(job.start, state, schedule.plan, schedule.applied)
                with self._lock:
                    schedule.wb_finished(job, sol)
                ctrl.wb.prepare_threads(range(self.options.n_threads), ctrl.wb.problem(t, state, schedule.plan).ocp)
            elif not self.wb_workers[job.thread].offer(_WBJob(job, state)):
                with self._lock:
                    schedule.wb_skipped(job)
        with self._lock:
            schedule.release(t)

    def command(self, t: float, state: RobotState) -> TorqueCommand:
        return self.ctrl.command(t, state)

    def close(self) -> None:
        for worker in (self.cd_worker, *self.wb_workers):
            worker.stop()

    # ---- the threads ----------------------------------------------------------------------
    def _run_cd(self, start: float) -> None:
        while True:
            with self._lock:
                if not self._key_queue:
                    return
                k, feet = self._key_queue.pop(0), self._cd_feet
            plan = self.ctrl.cd.solve(k, feet)
            with self._lock:
                self.schedule.cd_finished(start, plan)

    def _run_wb(self, job: _WBJob, thread: int) -> None:
        schedule = self.schedule
        sol = self.ctrl.wb.solve(job.start.start, job.state, schedule.plan, schedule.applied, thread=thread)
        with self._lock:
            schedule.wb_finished(job.start, sol)
