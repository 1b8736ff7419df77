"""The hybrid MPC's schedule (paper Fig. 6, §IV-D), one object for every driver.

`HybridSchedule` decides when solves start and which solution is applied; it runs none itself
and reads no clock: a driver tells it what time it is and what finished.

* Key frame switches: key frame k is due once the time reaches `switch_time(plan, k)` of the
  latest CD-MPC plan (`CentroidalMPC.switch_time`: the CD-MPC's own schedule, which timing
  adaptation shifts from the choreography's); every key frame is handed out once, in order.
* WB-MPC starts: the first (start-up) solve starts at the first time the schedule is asked, on
  thread 0, and is applied as soon as it finishes; then every `update_period` the next of the
  `n_threads` threads in turn starts one (thread i+1 `update_period` after thread i).
* Release: a finished solve is applied if it started later than the applied one (the newest by
  start time wins); a failed one keeps the previous. In simulation time (`speed` None) a solve is
  released `delay` after its start; on the wall clock (`speed` x) as soon as it is reported.
* Perturbations (`faults`, None: none; `hmpc.loop.perturb.SolveFaults` is one): a WB-MPC solve after the
  start-up one may be made to fail (recorded as failed, never applied) or to arrive late (released a second
  `delay` later, a deadline miss), every one released an extra delay later; a CD-MPC solve after the first
  may fail (recorded as failed, its plan discarded: the previous one stays the latest).
* Bookkeeping: a `SolveRecord` per solve (in the order reported), failures, skipped turns, and
  deadline misses: a solve that took longer than `delay` of simulation time (its measured time
  in simulation time, x `speed` on the wall clock; none in the zero-latency simulation mode,
  delay 0), or a turn its thread was too busy to take (`wb_skipped`).

`advance` is the simulation-time driver: every solve due is computed at once by the callables
it is given. A threaded driver (hmpc.loop.realtime) calls the event methods itself; the schedule
is not thread-safe, so it serializes its calls (one lock).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

SLACK = 1e-12  # s: an event this close ahead of the current time is due


class KeyFrameClock(Protocol):
    """When key frames switch: `CentroidalMPC` is one."""

    @property
    def n_keyframes(self) -> int: ...

    def switch_time(self, plan, k: int) -> float:
        """The time [s] key frame k is due, given the latest plan (None before the first)."""
        ...


class CDResult(Protocol):
    """What the schedule reads of a CD-MPC plan (`CDPlan`)."""

    solve_ms: float
    iterations: int
    converged: bool
    violation: float


class WBResult(Protocol):
    """What the schedule reads of a WB-MPC solution (`WBSolution`)."""

    solve_ms: float
    iterations: int
    ok: bool
    violation: float


class FaultSource(Protocol):
    """The injected faults and latency of a perturbed run (`hmpc.loop.perturb.SolveFaults`)."""

    def wb(self) -> str:
        """The fate of the next WB-MPC solve: "ok", "fail" or "late"."""
        ...

    def extra_delay(self) -> float:
        """The extra release delay [s] of the next WB-MPC solve."""
        ...

    def cd_fails(self, start: float) -> bool:
        """Whether the CD-MPC solve started at `start` [s] fails."""
        ...


@dataclass
class SolveRecord:
    """One MPC solve: when it started [s, simulation time], how long it took [ms], how it went."""

    kind: str  # "cd" | "wb"
    start: float
    solve_ms: float
    iterations: int
    ok: bool
    thread: int = 0
    violation: float = 0.0  # max violation of the MPC's constraints (their normalized rows) at the solution


@dataclass(frozen=True)
class WBStart:
    """A WB-MPC solve due: its start time [s, simulation time] (the state measured then) and thread."""

    start: float
    thread: int
    first: bool = False  # the start-up solve, applied as soon as it finishes


@dataclass
class _Pending:
    release: float  # s, simulation time from which it may be applied
    start: float
    solution: WBResult
    ok: bool = True  # False: failed (by the solver or injected), never applied


@dataclass(eq=False)
class HybridSchedule:
    """Key frame switches, staggered WB-MPC starts, release of the newest solution and the solve bookkeeping
    (see the module docstring). `speed`: None for simulation time; x for solves on the wall clock, simulation
    time running at x times wall time."""

    clock: KeyFrameClock
    n_threads: int = 5
    update_period: float = 0.004  # s between WB-MPC starts
    delay: float = 0.020  # s from a start to its release (simulation time) or its deadline (wall clock)
    speed: float | None = None
    faults: FaultSource | None = None  # injected faults and latency (None: none)
    plan: CDResult | None = field(default=None, init=False)  # the latest CD-MPC plan
    applied: WBResult | None = field(default=None, init=False)  # the WB-MPC solution in force
    records: list[SolveRecord] = field(default_factory=list, init=False)
    failures: int = field(default=0, init=False)
    deadline_misses: int = field(default=0, init=False)
    skipped_turns: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if self.n_threads < 1 or not self.update_period > 0.0 or not self.delay >= 0.0:
            raise ValueError(f"HybridSchedule: need n_threads >= 1, update_period > 0 and delay >= 0, not "
                             f"{self.n_threads}, {self.update_period}, {self.delay}")
        if self.speed is not None and not self.speed > 0.0:
            raise ValueError(f"HybridSchedule: speed must be positive, not {self.speed}")
        self._next_key = 0
        self._turn = 0  # WB-MPC starts handed out (the start-up one included)
        self._next_wb = 0.0
        self._pending: list[_Pending] = []
        self._running: list[tuple[WBStart, Callable[[], WBResult]]] = []  # deferred solves not yet finished
        self._applied_start = 0.0

    # ---- key frames -----------------------------------------------------------------------
    def switch_time(self, k: int) -> float:
        """When key frame k is due [s], on the latest plan's schedule."""
        return self.clock.switch_time(self.plan, k)

    def next_switch(self, t: float) -> int | None:
        """The next key frame due at time t [s], handed out once (None when none is due); call again after each
        `cd_finished`, whose plan may move the next one's time."""
        k = self._next_key
        if k < self.clock.n_keyframes - 1 and t >= self.switch_time(k) - SLACK:
            self._next_key += 1
            return k
        return None

    def cd_finished(self, start: float, plan: CDResult) -> None:
        """A CD-MPC solve started at `start` [s] finished with `plan`, from now on the latest (unless an
        injected fault fails it: the previous plan stays; never the first)."""
        failed = self.faults is not None and self.plan is not None and self.faults.cd_fails(start)
        self.records.append(SolveRecord("cd", start, plan.solve_ms, plan.iterations, plan.converged and not failed,
                                        violation=plan.violation))
        if not failed:
            self.plan = plan

    # ---- WB-MPC ---------------------------------------------------------------------------
    def wb_starts(self, t: float) -> list[WBStart]:
        """The WB-MPC solves due at time t [s], in order: the start-up one at the first call, then one every
        `update_period`, threads in turn."""
        starts = []
        if self._turn == 0:
            starts.append(WBStart(t, 0, first=True))
            self._turn, self._next_wb = 1, t + self.update_period
        while t >= self._next_wb - SLACK:
            starts.append(WBStart(self._next_wb, self._turn % self.n_threads))
            self._turn += 1
            self._next_wb += self.update_period
        return starts

    def wb_finished(self, job: WBStart, solution: WBResult) -> None:
        """The solve `job` finished with `solution`: recorded, counted, and released (at once if it is the
        start-up solve, which must succeed: there is nothing to keep instead)."""
        fate = "ok" if self.faults is None or job.first else self.faults.wb()
        ok = solution.ok and fate != "fail"
        self.records.append(SolveRecord("wb", job.start, solution.solve_ms, solution.iterations, ok, job.thread,
                                        solution.violation))
        self.failures += not ok
        self.deadline_misses += self._late(solution.solve_ms) or fate == "late"
        if job.first:
            if not solution.ok:
                raise RuntimeError("the first WB-MPC solve failed")
            self.applied, self._applied_start = solution, job.start
        else:
            release = job.start + self.delay if self.speed is None else job.start
            if self.faults is not None:
                release += self.faults.extra_delay() + (self.delay if fate == "late" else 0.0)
            self._pending.append(_Pending(release, job.start, solution, ok))

    def drain(self) -> None:
        """Finish the deferred solves still running (`advance`): recorded, not released (the run has ended)."""
        running, self._running = self._running, []
        for job, result in running:
            self.wb_finished(job, result())

    def wb_skipped(self, job: WBStart) -> None:
        """`job`'s thread was still busy: its turn is lost, a deadline miss."""
        self.skipped_turns += 1
        self.deadline_misses += 1

    def release(self, t: float) -> None:
        """Apply the newest solution (by start time) released by time t [s]; a failed one keeps the previous."""
        due = [p for p in self._pending if p.release <= t + SLACK]
        self._pending = [p for p in self._pending if p.release > t + SLACK]
        for p in sorted(due, key=lambda p: p.start):
            if p.ok and (self.applied is None or p.start >= self._applied_start):
                self.applied, self._applied_start = p.solution, p.start

    def _late(self, solve_ms: float) -> bool:
        """Whether a solve of `solve_ms` [ms, measured] missed its deadline of `delay` (simulation time)."""
        if self.speed is None:
            return self.delay > 0.0 and solve_ms > 1e3 * self.delay
        return solve_ms * self.speed > 1e3 * self.delay

    # ---- the simulation-time driver -------------------------------------------------------
    def advance(self, t: float, solve_cd: Callable[[int], CDResult], solve_wb: Callable[[WBStart], WBResult],
                deferred: bool = False) -> None:
        """Time t [s]: compute at once every solve due (`solve_cd(k)` for key frame k, `solve_wb(job)`), then
        release what is due. `solve_wb` reads `plan` and `applied` as they are when it is called. `deferred`:
        `solve_wb(job)` starts the solve and returns a call that gives its result (`WholeBodyMPC.start`, the
        solve running meanwhile on another thread); the schedule calls it when the result is due, at once for the
        start-up solve and `delay` after the start for the others, in the order of their starts. The solves,
        their results and when they are released are the same either way."""
        while (k := self.next_switch(t)) is not None:
            self.cd_finished(t, solve_cd(k))
        for job in self.wb_starts(t):
            if deferred:
                self._running.append((job, solve_wb(job)))
            else:
                self.wb_finished(job, solve_wb(job))
        while self._running and (self._running[0][0].first or self._running[0][0].start + self.delay <= t + SLACK):
            job, result = self._running.pop(0)
            self.wb_finished(job, result())
        self.release(t)
