"""The hybrid schedule (hmpc.mpc.schedule) on its own, with fake solvers that cost nothing: key frame switches
on the latest plan's times, staggered WB-MPC starts, release after the delay, the newest solution by start time,
failures and deadline misses; and the threaded driver's turns (hmpc.loop.realtime) on the same object."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest

from hmpc.loop.realtime import RealtimeController
from hmpc.mpc.schedule import HybridSchedule, WBStart

CYCLE = 0.001  # s, the control period the tests step the schedule by
KEY_TIMES = (0.0, 0.1, 0.25, 0.3, 0.5)
SHIFT = 0.0123  # s: each plan puts the key frames after its own this much later per key frame


@dataclass
class Plan:
    """A fake CD-MPC plan solved at key frame k0: it moves key frame k to KEY_TIMES[k] + k SHIFT."""

    k0: int
    solve_ms: float = 2.0
    iterations: int = 7
    converged: bool = True
    violation: float = 0.0


class Clock:
    """A fake `CentroidalMPC` as the schedule sees it: the choreography's key times, and each plan's own."""

    n_keyframes = len(KEY_TIMES)

    def switch_time(self, plan: Plan | None, k: int) -> float:
        if plan is None or not plan.k0 < k:
            return KEY_TIMES[k]
        return KEY_TIMES[k] + k * SHIFT


@dataclass
class Solution:
    start: float
    ok: bool = True
    solve_ms: float = 5.0
    iterations: int = 2
    violation: float = 0.0


@dataclass
class FakeSolvers:
    """Solves that cost nothing, logged with the time they were asked at; `fail` and `slow` pick solves by start."""

    fail: set = field(default_factory=set)
    slow: dict = field(default_factory=dict)  # start [s, rounded to 1e-9] -> solve_ms
    asked: list = field(default_factory=list)  # (kind, key frame or start, current time)
    now: float = 0.0

    def cd(self, k: int) -> Plan:
        self.asked.append(("cd", k, self.now))
        return Plan(k)

    def wb(self, job: WBStart) -> Solution:
        key = round(job.start, 9)
        self.asked.append(("wb", job.start, self.now))
        return Solution(job.start, key not in self.fail, self.slow.get(key, 5.0))


def run(schedule: HybridSchedule, solvers: FakeSolvers, t_end: float, step: float = CYCLE) -> list:
    """Advance `schedule` every `step` up to t_end [s]; the start of the applied solution after each step."""
    applied = []
    for i in range(int(round(t_end / step)) + 1):
        solvers.now = i * step
        schedule.advance(i * step, solvers.cd, solvers.wb)
        applied.append(schedule.applied.start)
    return applied


def first_cycle_at_or_after(t: float) -> float:
    return math.ceil(t / CYCLE - 1e-9) * CYCLE


def test_key_frames_switch_on_the_latest_plans_times():
    schedule, solvers = HybridSchedule(Clock()), FakeSolvers()
    run(schedule, solvers, 0.6)
    # key frame 0 at its choreography time, every later one where the plan before it moved it; the last key
    # frame (4) ends the dance and is never switched to
    expected = [first_cycle_at_or_after(KEY_TIMES[0])] + [first_cycle_at_or_after(KEY_TIMES[k] + k * SHIFT)
                                                           for k in range(1, 4)]
    cd = [r for r in schedule.records if r.kind == "cd"]
    assert [r.start for r in cd] == pytest.approx(expected, abs=1e-12)
    assert [k for kind, k, _ in solvers.asked if kind == "cd"] == [0, 1, 2, 3]
    assert all(r.solve_ms == 2.0 and r.iterations == 7 and r.ok and r.thread == 0 for r in cd)
    assert schedule.plan.k0 == 3


def test_switches_due_at_once_are_handed_out_in_order_each_on_the_plan_before_it():
    schedule, solvers = HybridSchedule(Clock()), FakeSolvers()
    for t in (0.0, 0.2, 0.35):
        solvers.now = t
        schedule.advance(t, solvers.cd, solvers.wb)
    # at 0.2 s key frame 1 (0.1123 s) is due, key frame 2 (0.2746 s) not yet; at 0.35 s 2 and 3 (0.3369 s)
    assert [(k, now) for kind, k, now in solvers.asked if kind == "cd"] == [(0, 0.0), (1, 0.2), (2, 0.35), (3, 0.35)]
    assert schedule.switch_time(4) == pytest.approx(KEY_TIMES[4] + 4 * SHIFT)


def test_wb_solves_start_staggered_over_the_threads():
    schedule, solvers = HybridSchedule(Clock(), n_threads=5, update_period=0.004, delay=0.020), FakeSolvers()
    run(schedule, solvers, 0.05)
    wb = [r for r in schedule.records if r.kind == "wb"]
    assert [r.start for r in wb] == pytest.approx([0.004 * i for i in range(13)], abs=1e-12)  # 0 .. 48 ms
    assert [r.thread for r in wb] == [i % 5 for i in range(13)]  # start-up on thread 0, then 1, 2, 3, 4, 0, ...
    # each solve is asked for in the control cycle that reaches its start, from the state measured then
    assert all(start - 1e-12 <= now < start + CYCLE for kind, start, now in solvers.asked if kind == "wb")


@pytest.mark.parametrize("delay", [0.020, 0.0105])
def test_a_solve_is_applied_delay_after_its_start(delay):
    schedule, solvers = HybridSchedule(Clock(), update_period=0.004, delay=delay), FakeSolvers()
    applied = run(schedule, solvers, 0.06)
    for i, got in enumerate(applied):  # the start-up solve at once, then the newest started delay ago or more
        released = [0.004 * j for j in range(1, 16) if 0.004 * j + delay <= i * CYCLE + 1e-12]
        assert got == pytest.approx(max(released, default=0.0), abs=1e-12), i


def test_zero_latency_applies_each_solve_as_it_starts():
    schedule, solvers = HybridSchedule(Clock(), n_threads=1, update_period=0.004, delay=0.0), FakeSolvers()
    applied = run(schedule, solvers, 0.03)
    assert applied == pytest.approx([0.004 * (i // 4) for i in range(31)], abs=1e-12)
    assert {r.thread for r in schedule.records} == {0}


def test_a_failed_solve_keeps_the_previous_one_and_is_counted():
    solvers = FakeSolvers(fail={0.012, 0.016})
    schedule = HybridSchedule(Clock(), update_period=0.004, delay=0.020)
    applied = run(schedule, solvers, 0.05)
    # 8 ms released at 28 ms; the failed 12 and 16 ms solves would have been applied at 32 and 36 ms; 20 ms at 40
    assert applied[28:44] == pytest.approx([0.008] * 12 + [0.020] * 4, abs=1e-12)
    assert schedule.failures == 2 and schedule.deadline_misses == 0
    assert [r.ok for r in schedule.records if r.kind == "wb"][2:6] == [True, False, False, True]


def test_a_failed_start_up_solve_stops_the_run():
    schedule = HybridSchedule(Clock())
    with pytest.raises(RuntimeError, match="first WB-MPC solve failed"):
        schedule.advance(0.0, FakeSolvers().cd, lambda job: Solution(job.start, ok=False))


def test_deadline_misses_in_simulation_time():
    slow = {0.0: 20.5, 0.004: 20.0, 0.008: 35.0, 0.012: 1.0}  # ms: a solve over 20 ms misses, 20.0 does not
    schedule = HybridSchedule(Clock(), update_period=0.004, delay=0.020)
    run(schedule, FakeSolvers(slow=slow), 0.012)
    assert schedule.deadline_misses == 2 and schedule.failures == 0
    # zero latency (delay 0) emulates instant solves: no deadline to miss
    zero = HybridSchedule(Clock(), n_threads=1, update_period=0.004, delay=0.0)
    run(zero, FakeSolvers(slow=slow), 0.012)
    assert zero.deadline_misses == 0


def test_on_the_wall_clock_the_newest_reported_solution_wins_and_misses_scale_with_speed():
    schedule = HybridSchedule(Clock(), n_threads=3, update_period=0.004, delay=0.020, speed=0.5)
    assert schedule.next_switch(0.0) == 0 and schedule.next_switch(0.0) is None
    schedule.cd_finished(0.0, Plan(0))
    (first,) = schedule.wb_starts(0.0)
    assert first == WBStart(0.0, 0, first=True)
    schedule.wb_finished(first, Solution(0.0, solve_ms=50.0))  # 25 ms of simulation time: a miss
    assert schedule.applied.start == 0.0
    a, b = schedule.wb_starts(0.008)
    assert (a.start, a.thread, b.start, b.thread) == pytest.approx((0.004, 1, 0.008, 2), abs=1e-12)
    schedule.release(0.009)
    assert schedule.applied.start == 0.0  # nothing reported yet
    schedule.wb_finished(b, Solution(b.start, solve_ms=39.0))  # 19.5 ms of simulation time: in time
    schedule.release(0.009)
    assert schedule.applied.start == b.start  # released as soon as reported, not delay after its start
    schedule.wb_finished(a, Solution(a.start))
    schedule.release(0.010)
    assert schedule.applied.start == b.start  # the older one, finished later, does not replace it
    (c,) = schedule.wb_starts(0.012)
    schedule.wb_skipped(c)
    assert (schedule.deadline_misses, schedule.skipped_turns, schedule.failures) == (2, 1, 0)
    assert [(r.kind, r.start, r.thread) for r in schedule.records] == [
        ("cd", 0.0, 0), ("wb", 0.0, 0), ("wb", b.start, 2), ("wb", a.start, 1)]  # in the order reported


@pytest.mark.parametrize("bad", [dict(n_threads=0), dict(update_period=0.0), dict(delay=-1e-3), dict(speed=0.0)])
def test_options_that_cannot_schedule_are_refused(bad):
    with pytest.raises(ValueError, match="HybridSchedule"):
        HybridSchedule(Clock(), **bad)


def test_the_threaded_driver_hands_turns_to_idle_threads_on_the_schedule():
    """RealtimeController on fake MPCs whose worker solves wait for a gate: a thread still busy at its turn
    loses it (skipped, a deadline miss), and the newest solution by start time is applied once reported."""
    gate, done = threading.Event(), threading.Semaphore(0)

    def wb_solve(t0, state, plan, warm, thread=0):
        if thread == 0 and warm is None:  # the start-up solve, on the control loop
            return Solution(t0)
        gate.wait(5.0)
        done.release()
        return Solution(t0)

    schedule = HybridSchedule(Clock(), n_threads=2, update_period=0.004, delay=0.020, speed=1.0)
    wb = SimpleNamespace(solve=wb_solve, prepare_threads=lambda threads, ocp: None,
                         problem=lambda t, state, plan: SimpleNamespace(ocp=None))
    ctrl = SimpleNamespace(schedule=schedule, options=SimpleNamespace(n_threads=2),
                           cd=SimpleNamespace(solve=lambda k, feet: Plan(k)), wb=wb,
                           robot=SimpleNamespace(sole_positions=lambda state: None))
    driver = RealtimeController(ctrl)
    try:
        for t in (0.0, 0.004, 0.008, 0.012):  # threads 1, 0 take their turns at 4 and 8 ms; 1 is busy at 12 ms
            driver.update(t, None)
        assert (driver.skipped_turns, schedule.deadline_misses, schedule.applied.start) == (1, 1, 0.0)
        gate.set()
        assert done.acquire(timeout=5.0) and done.acquire(timeout=5.0)
        while any(w.busy.is_set() for w in driver.wb_workers):
            threading.Event().wait(1e-3)
        gate.clear()  # the next solve waits: what is applied below was reported before
        driver.update(0.016, None)  # thread 0's turn: idle again
        assert schedule.applied.start == pytest.approx(0.008)
        wb_records = [r for r in schedule.records if r.kind == "wb"]
        assert sorted((round(r.start, 9), r.thread) for r in wb_records[:3]) == [(0.0, 0), (0.004, 1), (0.008, 0)]
    finally:
        gate.set()
        driver.close()


def test_the_threaded_driver_needs_a_wall_clock_schedule():
    ctrl = SimpleNamespace(schedule=HybridSchedule(Clock()), options=SimpleNamespace(n_threads=1))
    with pytest.raises(ValueError, match="made with a speed"):
        RealtimeController(ctrl)
