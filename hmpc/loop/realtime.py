"""The hybrid MPC on real threads against the wall clock (`hmpc dance --mode realtime`).

The schedule is the paper's (Fig. 6) and `HybridController`'s, but solves run on threads
while the control loop goes on:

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
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass

from hmpc.loop.control import TorqueCommand
from hmpc.loop.hybrid import HybridController, SolveRecord
from hmpc.mpc.wb import WBSolution
from hmpc.robot.state import RobotState


@dataclass
class _Job:
    start: float  # s, simulation time of the measured state
    state: RobotState


class _Worker:
    """A thread that runs one job at a time handed to it through a one-slot queue."""

    def __init__(self, name: str, run):
        self.jobs: queue.Queue = queue.Queue(maxsize=1)
        self.busy = threading.Event()
        self.error: BaseException | None = None
        self._run = run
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
    """`HybridController`'s CD-MPC and WB-MPC solves on threads; same update/command interface."""

    def __init__(self, ctrl: HybridController, speed: float = 1.0):
        self.ctrl = ctrl
        self.speed = speed  # simulation time per wall time: a solve's deadline is `delay` of simulation time
        self.options = ctrl.options
        self._lock = threading.Lock()
        self._finished: list[WBSolution] = []
        self._key_queue: list[int] = []
        self.cd_worker = _Worker("hmpc-cd", self._run_cd)
        self.wb_workers = [_Worker(f"hmpc-wb{i}", lambda job, i=i: self._run_wb(job, i))
                           for i in range(self.options.n_threads)]
        self._next_key = 0
        self._next_wb = 0.0
        self._turn = 0
        self.skipped_turns = 0

    def initial_state(self) -> RobotState:
        return self.ctrl.initial_state()

    def update(self, t: float, state: RobotState) -> None:
        """Hand out the solves due at time t [s] and apply the newest finished WB-MPC solution."""
        ctrl, opt = self.ctrl, self.options
        for worker in (self.cd_worker, *self.wb_workers):
            if worker.error is not None:
                raise RuntimeError(f"{worker.thread.name} failed: {worker.error}") from worker.error
        with self._lock:
            while self._next_key < len(ctrl.key_times) - 1 and t >= ctrl.switch_time(self._next_key) - 1e-12:
                self._key_queue.append(self._next_key)
                self._next_key += 1
            first = self._key_queue.pop(0) if ctrl.plan is None else None
        if first is not None:  # start-up: the first plan and WB-MPC solution, before the clock matters
            ctrl._solve_cd(first, t)
        if self._key_queue:
            self.cd_worker.offer(_Job(t, state))
        if ctrl.applied is None:  # start-up, before the clock starts: every thread's solver ready
            ctrl.applied = ctrl._solve_wb(t, state, thread=0)
            ctrl.wb.prepare_threads(range(opt.n_threads), ctrl.wb.problem(t, state, ctrl.plan).ocp)
            self._next_wb = t + opt.update_period
        while t >= self._next_wb - 1e-12:
            worker = self.wb_workers[self._turn % opt.n_threads]
            if not worker.offer(_Job(self._next_wb, state)):
                with self._lock:
                    self.skipped_turns += 1
                    ctrl.deadline_misses += 1
            self._turn += 1
            self._next_wb += opt.update_period
        with self._lock:
            finished, self._finished = self._finished, []
        for sol in sorted(finished, key=lambda s: s.t0):
            if sol.ok and sol.t0 >= ctrl.applied.t0:
                ctrl.applied = sol

    def command(self, t: float, state: RobotState) -> TorqueCommand:
        return self.ctrl.command(t, state)

    def close(self) -> None:
        for worker in (self.cd_worker, *self.wb_workers):
            worker.stop()

    # ---- the threads ----------------------------------------------------------------------
    def _run_cd(self, job: _Job) -> None:
        while True:
            with self._lock:
                if not self._key_queue:
                    return
                k = self._key_queue.pop(0)
            plan = self.ctrl.cd.solve(k)
            with self._lock:
                self.ctrl.records.append(SolveRecord("cd", job.start, plan.solve_ms, plan.iterations,
                                                     plan.converged))
                self.ctrl.plan = plan

    def _run_wb(self, job: _Job, thread: int) -> None:
        ctrl = self.ctrl
        sol = ctrl.wb.solve(job.start, job.state, ctrl.plan, ctrl.applied, thread=thread)
        with self._lock:
            ctrl.records.append(SolveRecord("wb", job.start, sol.solve_ms, sol.iterations, sol.ok, thread))
            ctrl.failures += not sol.ok
            ctrl.deadline_misses += sol.solve_ms * self.speed > 1e3 * self.options.delay
            self._finished.append(sol)
