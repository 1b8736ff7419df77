"""The hybrid MPC of the paper (§IV-A, §IV-D): CD-MPC at key frame switches, staggered
WB-MPC threads, inverse-dynamics torques at 1 kHz.

Scheduling (paper Fig. 6): n_p WB-MPC threads; thread i+1 starts its solve
`update_period` after thread i, each solve starting from the state measured when it
starts and taking up to `delay` to finish; the newest finished solution is applied,
with its feedback gains, until a newer one finishes.

`HybridController` holds that logic against an abstract clock. Simulation mode runs it
deterministically: a solve started at t is computed at once and released at t + delay
(simulation time), so a run reproduces bit for bit whatever the machine's load. The
single-thread zero-latency mode (`HybridOptions.debug()`) releases every solve at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hmpc.choreography.reference import ReferenceMotion
from hmpc.loop.control import InverseDynamics, TorqueCommand, Wrench
from hmpc.mpc.cd import CDMPCOptions, CDPlan, CentroidalMPC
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

    @classmethod
    def debug(cls, **kw) -> HybridOptions:
        """One thread, no latency: every WB-MPC solve is applied as soon as it starts."""
        return cls(n_threads=1, delay=0.0, **kw)


@dataclass
class SolveRecord:
    """One MPC solve: when it started [s, simulation time], how long it took [ms], how it went."""

    kind: str  # "cd" | "wb"
    start: float
    solve_ms: float
    iterations: int
    ok: bool
    thread: int = 0


@dataclass
class _Pending:
    release: float
    solution: WBSolution
    thread: int


class HybridController:
    """CD-MPC + staggered WB-MPC + inverse dynamics for one robot and one reference motion."""

    def __init__(self, reference: ReferenceMotion, options: HybridOptions | None = None):
        self.options = opt = options or HybridOptions()
        self.reference = reference
        self.robot = reference.robot
        self.cd = CentroidalMPC(reference, opt.cd)
        self.wb = WholeBodyMPC(reference, self.cd, opt.wb)
        self.inverse_dynamics = InverseDynamics(self.robot)
        reference.table()  # the reference grid every WB-MPC problem reads: built before any solve is timed
        self.key_times = reference.choreo.times
        self.plan: CDPlan | None = None
        self.applied: WBSolution | None = None
        self.pending: list[_Pending] = []
        self.records: list[SolveRecord] = []
        self.failures = 0
        self.deadline_misses = 0
        self._next_key = 0
        self._next_wb = 0.0
        self._wb_count = 0

    # ---- the clock's events -----------------------------------------------------------
    def initial_state(self) -> RobotState:
        """The reference pose at the first key frame, at rest."""
        wb = self.reference.whole_body(np.array([self.key_times[0]]))
        return RobotState(wb.base_pos[0], wb.base_quat[0], wb.theta[0])

    def update(self, t: float, state: RobotState) -> None:
        """Run the solves due at time t [s] (simulation mode) and release the finished ones."""
        while self._next_key < len(self.key_times) - 1 and t >= self.switch_time(self._next_key) - 1e-12:
            self._solve_cd(self._next_key, t)
            self._next_key += 1
        if self.applied is None:  # start-up: one solve applied at once
            sol = self._solve_wb(t, state, thread=0)
            if not sol.ok:
                raise RuntimeError("the first WB-MPC solve failed")
            self.applied = sol
            self._next_wb = t + self.options.update_period
        while t >= self._next_wb - 1e-12:
            thread = self._wb_count % self.options.n_threads
            sol = self._solve_wb(self._next_wb, state, thread)
            self.pending.append(_Pending(self._next_wb + self.options.delay, sol, thread))
            self._next_wb += self.options.update_period
        self._release(t)

    def switch_time(self, k: int) -> float:
        """When the CD-MPC is triggered for key frame k [s] (`CentroidalMPC.switch_time` of the latest plan)."""
        return self.cd.switch_time(self.plan, k)

    def _solve_cd(self, k: int, t: float) -> None:
        plan = self.cd.solve(k)
        self.records.append(SolveRecord("cd", t, plan.solve_ms, plan.iterations, plan.converged))
        self.plan = plan

    def _solve_wb(self, t: float, state: RobotState, thread: int) -> WBSolution:
        warm = self.applied
        sol = self.wb.solve(t, state, self.plan, warm)
        self._wb_count += 1
        self.records.append(SolveRecord("wb", t, sol.solve_ms, sol.iterations, sol.ok, thread))
        if not sol.ok:
            self.failures += 1
        if self.options.delay > 0.0 and sol.solve_ms > 1e3 * self.options.delay:
            self.deadline_misses += 1
        return sol

    def _release(self, t: float) -> None:
        """Apply the newest finished solution (by start time); a failed one keeps the previous."""
        due = [p for p in self.pending if p.release <= t + 1e-12]
        self.pending = [p for p in self.pending if p.release > t + 1e-12]
        for p in sorted(due, key=lambda p: p.solution.t0):
            if p.solution.ok and (self.applied is None or p.solution.t0 >= self.applied.t0):
                self.applied = p.solution

    # ---- control ------------------------------------------------------------------------
    def command(self, t: float, state: RobotState) -> TorqueCommand:
        """Joint torques at time t from the applied WB-MPC solution and its feedback gains."""
        sol, lay = self.applied, self.wb.layout
        x = lay.pack_state(state, sol.r_bar)
        u = sol.control(t, x)
        stance = sol.contact[sol.stage(t)[0]]  # a swing foot carries no wrench (as in the WB-MPC's dynamics)
        wrenches = {side: Wrench(stance[i] * u[lay.u[f"f_{side}"]], stance[i] * u[lay.u[f"eta_{side}"]])
                    for i, side in enumerate(SIDES)}
        return self.inverse_dynamics.command(state, u[lay.u["ddtheta"]], wrenches)
