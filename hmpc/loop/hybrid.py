"""The hybrid MPC of the paper (§IV-A, §IV-D): CD-MPC at key frame switches, staggered
WB-MPC threads, inverse-dynamics torques at 1 kHz.

Scheduling (paper Fig. 6; `hmpc.mpc.schedule.HybridSchedule`, which owns it): n_p WB-MPC
threads; thread i+1 starts its solve `update_period` after thread i, each solve starting from the
state measured when it starts and taking up to `delay` to finish; the newest finished solution is
applied, with its feedback gains, until a newer one finishes.

`HybridController` holds the MPCs, their schedule and the torque law. Its `update` is the
simulation-time driver: a solve started at t is released at t + delay (simulation time), so a run
reproduces bit for bit whatever the machine's load; its problem is built at t and its solve runs on a
worker thread until then (`HybridOptions.solve_on_worker`: the C DDP releases the GIL, so a second core
takes the solves; the results are those of solving at once). The
single-thread zero-latency mode (`HybridOptions.debug()`) releases every solve at once. Made
with a `speed`, its schedule runs on the wall clock instead, driven by
`hmpc.loop.realtime.RealtimeController`.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from hmpc.choreography.reference import ReferenceMotion
from hmpc.loop.control import InverseDynamics, TorqueCommand, Wrench
from hmpc.loop.cycle import NativeCycle
from hmpc.loop.estimate import EstimatorOptions
from hmpc.mpc.cd import CDMPCOptions, CDPlan, CentroidalMPC
from hmpc.mpc.schedule import FaultSource, HybridSchedule, SolveRecord, WBStart
from hmpc.mpc.wb import WBMPCOptions, WBSolution, WholeBodyMPC
from hmpc.robot.meta import SIDES
from hmpc.robot.state import RobotState


@dataclass(frozen=True)
class HybridOptions:
    n_threads: int = 5  # WB-MPC threads (paper Table I(a))
    update_period: float = 0.004  # s between WB-MPC solve starts
    delay: float = 0.020  # s from a solve's start to its release (emulated in simulation mode)
    cd: CDMPCOptions = field(default_factory=CDMPCOptions)
    wb: WBMPCOptions = field(default_factory=WBMPCOptions)
    # the state estimator between the sensors and the controller (hmpc.loop.estimate.make_estimator): "auto" filters
    # where the run's sensors are noisy, with their noise levels; None: none; or EstimatorOptions
    estimator: EstimatorOptions | str | None = "auto"
    # simulation mode: each WB-MPC solve runs on a worker thread between its start and its release (the same
    # solves and results; a second core busy); False: at its start, on the calling thread
    solve_on_worker: bool = True

    @classmethod
    def debug(cls, **kw) -> HybridOptions:
        """One thread, no latency: every WB-MPC solve is applied as soon as it starts."""
        return cls(n_threads=1, delay=0.0, **kw)


class HybridController:
    """CD-MPC + staggered WB-MPC + inverse dynamics for one robot and one reference motion."""

    def __init__(self, reference: ReferenceMotion, options: HybridOptions | None = None, speed: float | None = None,
                 faults: FaultSource | None = None):
        """`speed`: None for simulation time (driven by `update`); x for solves on threads against the wall
        clock, simulation time running at x times wall time (driven by `RealtimeController`). `faults`: injected
        solve faults and extra latency (`hmpc.loop.perturb.SolveFaults`; None: none)."""
        self.options = opt = options or HybridOptions()
        self.reference = reference
        self.robot = reference.robot
        self.cd = CentroidalMPC(reference, opt.cd)
        self.wb = WholeBodyMPC(reference, self.cd, opt.wb)
        self.inverse_dynamics = InverseDynamics(self.robot)
        self.cycle = NativeCycle(self.inverse_dynamics, self.wb.layout)  # compiled before any cycle is timed
        reference.table()  # the reference grid every WB-MPC problem reads: built before any solve is timed
        self.key_times = reference.choreo.times
        self.schedule = HybridSchedule(self.cd, opt.n_threads, opt.update_period, opt.delay, speed, faults)
        self._worker: ThreadPoolExecutor | None = None  # simulation mode: where the WB-MPC solves run
        self._solving: dict[int, Future] = {}  # simulation mode: each thread's solve on the worker, until its next

    # ---- the schedule's state -----------------------------------------------------------
    @property
    def plan(self) -> CDPlan | None:
        """The latest CD-MPC plan."""
        return self.schedule.plan

    @property
    def applied(self) -> WBSolution | None:
        """The WB-MPC solution in force."""
        return self.schedule.applied

    @property
    def records(self) -> list[SolveRecord]:
        """Every solve so far, in the order reported."""
        return self.schedule.records

    @property
    def failures(self) -> int:
        """WB-MPC solves that failed."""
        return self.schedule.failures

    @property
    def deadline_misses(self) -> int:
        """WB-MPC solves later than `delay`, and turns skipped (`HybridSchedule`)."""
        return self.schedule.deadline_misses

    # ---- the clock's events -----------------------------------------------------------
    def initial_state(self) -> RobotState:
        """The reference pose at the first key frame, at rest."""
        wb = self.reference.whole_body(np.array([self.key_times[0]]))
        return RobotState(wb.base_pos[0], wb.base_quat[0], wb.theta[0])

    def update(self, t: float, state: RobotState) -> None:
        """Run the solves due at time t [s] (simulation mode) and release the finished ones. A WB-MPC problem is
        built at its start; its solve, released `delay` later, runs meanwhile on a worker thread (the C DDP
        releases the GIL), each of the `n_threads` threads' problems on its own solver: the solves and their
        results are those of solving at once, on a second core."""
        schedule = self.schedule
        schedule.advance(t, lambda k: self.cd.solve(k, self.robot.sole_positions(state)), lambda job: self._start_wb(
            job, state), deferred=True)

    def _start_wb(self, job: WBStart, state: RobotState) -> Callable[[], WBSolution]:
        """Build `job`'s problem now and start its solve on the worker (the start-up one: solved at once). A thread's
        solver takes one problem at a time: its previous solve is waited for first, however late the worker is
        (the machine's load must not change what is solved)."""
        previous = self._solving.pop(job.thread, None)
        if previous is not None:
            previous.result()
        finish = self.wb.start(job.start, state, self.schedule.plan, self.schedule.applied, thread=job.thread)
        if job.first or self.options.delay == 0.0 or not self.options.solve_on_worker:
            solution = finish()
            return lambda: solution
        if self._worker is None:
            self.wb.prepare_threads(range(self.options.n_threads), self.wb.problem(job.start, state, self.plan).ocp)
            self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hmpc-wb-sim")
        self._solving[job.thread] = future = self._worker.submit(finish)
        return future.result

    def close(self) -> None:
        """End of a run: the WB-MPC solves still running are finished and recorded (not applied), the worker
        stopped."""
        self.schedule.drain()
        self._solving.clear()
        if self._worker is not None:
            self._worker.shutdown()
            self._worker = None

    def switch_time(self, k: int) -> float:
        """When the CD-MPC is triggered for key frame k [s] (`CentroidalMPC.switch_time` of the latest plan)."""
        return self.schedule.switch_time(k)

    # ---- control ------------------------------------------------------------------------
    def command(self, t: float, state: RobotState) -> TorqueCommand:
        """Joint torques at time t from the applied WB-MPC solution and its feedback gains: the compiled cycle
        (`hmpc.loop.cycle.NativeCycle`), bound to a solution when it is applied."""
        sol = self.applied
        if sol is not self.cycle.solution:
            self.cycle.apply(sol)
        return self.cycle.command(t, state)

    def reference_command(self, t: float, state: RobotState) -> TorqueCommand:
        """`command` in readable Python (numpy and pinocchio): the reference the native cycle is checked against."""
        sol, lay = self.applied, self.wb.layout
        x = lay.pack_state(state, sol.r_bar)
        u = sol.control(t, x)
        # a swing foot carries no wrench (as in the WB-MPC's dynamics), a stance foot's is saturated into its cone
        pairs = sol.wrenches(sol.stage(t)[0], u, lay)
        wrenches = {side: Wrench(*pairs[i]) for i, side in enumerate(SIDES)}
        return self.inverse_dynamics.command(state, u[lay.u["ddtheta"]], wrenches)
