"""The hybrid MPC: CD-MPC plans, WB-MPC solutions, the staggered schedule, determinism."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from formulations.centroidal import U, X
from hmpc import choreography
from hmpc.choreography.reference import ReferenceMotion
from hmpc.loop.dance import dance
from hmpc.loop.hybrid import HybridController, HybridOptions
from hmpc.mpc.cd import CDMPCOptions, CentroidalMPC, split_intervals
from hmpc.mpc.wb import WholeBodyMPC
from hmpc.mpc.weights import default_weights, effective_weights, with_weights
from hmpc.robot.meta import SIDES
from hmpc.robot.state import RobotState
from hmpc.rotations import matrix_to_quat, quat_exp, quat_log, quat_multiply, quat_to_matrix, rpy_to_matrix, slerp


@pytest.fixture(scope="module")
def reference(robot):
    return ReferenceMotion(choreography.load("part1", robot), robot)


@pytest.fixture(scope="module")
def plans(reference):
    cd = CentroidalMPC(reference)
    return cd, [cd.solve(k) for k in range(4)]


def test_cd_plan_is_consistent(plans):
    cd, (first, *later) = plans
    for plan in (first, *later):
        # the closed form evaluated at the planned key times gives the planned states
        p, v, L = plan.centroidal(plan.times[1:-1] - 1e-12)
        assert p == pytest.approx(plan.xs[1:-1, X["p"]], abs=1e-6)
        assert L == pytest.approx(plan.xs[1:-1, X["L"]], abs=1e-5)
        force, _ = cd.wrenches(plan, plan.times[:-1] + 1e-3)
        pos, _ = plan.footsteps()
        for i in range(len(SIDES)):
            swing = ~plan.contact[:, i]
            assert np.all(force[swing, i] == 0.0)  # no force on a swing foot
            stance = plan.contact[:, i]
            assert np.abs(pos[1:][stance, i] - pos[:-1][stance, i]).max(initial=0.0) < 1e-9  # stance feet stay
        assert np.all(plan.us[:, U["tau"]] > 0.0)


def test_split_intervals():
    times, parent = split_intervals(np.array([0.0, 1.0, 4.6, 5.1]), 1.5)  # 3.6 s: three of 1.2 s
    assert times == pytest.approx([0.0, 1.0, 2.2, 3.4, 4.6, 5.1], abs=1e-15)
    assert parent.tolist() == [0, 1, 1, 1, 2]
    same, parent = split_intervals(np.array([0.0, 1.5, 3.0]), 1.5)  # at the bound: not split
    assert same.tolist() == [0.0, 1.5, 3.0] and parent.tolist() == [0, 1]


def test_cd_mpc_splits_long_key_intervals(robot):
    """Part 1 at a quarter tempo has key intervals of up to 6 s: the CD-MPC's stages are at most 5 T = 1.51 s
    (humanoid32: l = 0.9 m), each foot's contact over a stage that of its key interval, and its first plan,
    solved to convergence, agrees with its own closed form (a plan left with defects does not: cold-started,
    20 iterations leave its key states 26 cm off). Unsplit, the 6 s stages make the window's states depend on its
    inputs by factors of e^(6 / 0.3): the solve stops far from any plan."""
    slow = choreography.load("part1", robot).at_tempo(0.25)
    cd = CentroidalMPC(ReferenceMotion(slow, robot))
    limit = 5.0 * np.sqrt(0.9 / 9.80665)
    keys = cd.key_times[: cd.n_keyframes]
    assert np.max(np.diff(keys)) <= limit + 1e-12 and keys[-1] == slow.times[-1]
    assert np.all(np.isin(slow.times, keys))
    assert cd.n_keyframes > slow.n_keyframes
    k = np.searchsorted(slow.times, keys[:-1], side="right") - 1  # each stage's key interval
    assert np.array_equal(cd.stance[: cd.n_keyframes - 1], slow.interval_kinds()[k] != "free")
    plan = cd.solve(0)
    assert plan.converged
    p, _, L = plan.centroidal(plan.times[1:-1] - 1e-12)
    assert p == pytest.approx(plan.xs[1:-1, X["p"]], abs=1e-6)
    unsplit = CentroidalMPC(ReferenceMotion(slow, robot), CDMPCOptions(max_interval=100.0)).solve(0)
    p, _, _ = unsplit.centroidal(unsplit.times[1:-1] - 1e-12)
    assert not unsplit.converged and np.max(np.abs(p - unsplit.xs[1:-1, X["p"]])) > 1.0


def test_cd_mpc_is_a_feed_forward_filter(plans):
    _, (first, second, *_) = plans
    assert second.k0 == first.k0 + 1
    assert second.xs[0] == pytest.approx(first.xs[1], abs=0.0)  # starts from its own previous plan


def test_cd_mpc_starts_its_stance_feet_where_the_soles_are(reference):
    """The support is measured: a stance foot moved by 5 cm starts the new window there, stays there, and is the
    WB-MPC's foot target; a foot in swing keeps the plan's start. The soles come from pinocchio's kinematics,
    checked against our CasADi kinematics."""
    from hmpc.robot.kinematics import SymbolicKinematics

    cd = CentroidalMPC(reference)
    plans = [cd.solve(k) for k in range(3)]
    k = next(k for k in range(3, 30) if cd.stance[k].any() and not cd.stance[k].all())  # one foot in stance
    for j in range(3, k):
        plans.append(cd.solve(j))
    prev = plans[-1]
    stance = cd.stance[k]
    feet = np.stack(
        [prev.xs[k - prev.k0, X[f"{side}_pos"]] for side in SIDES])
    moved = feet + np.where(stance[:, None], [0.05, -0.03, 0.0], 0.0)
    plan = cd.solve(k, moved + np.where(stance[:, None], 0.0, 1.0))  # a swing foot's measurement is not read
    pos, _ = plan.footsteps()
    for i, side in enumerate(SIDES):
        assert plan.xs[0, X[f"{side}_pos"]] == pytest.approx(moved[i] if stance[i] else feet[i], abs=0.0)
    i = int(np.argmax(stance))
    held = np.cumprod(plan.contact[:, i]).astype(bool)  # the stance from the window's start
    assert np.abs(pos[1:][held, i] - moved[i]).max() < 1e-9 and plan.violation < 1e-3
    wb = WholeBodyMPC(reference, cd)
    problem = wb.problem(plan.times[0] + 0.001, reference.robot.nominal_state(), plan)
    rows = wb.layout.y[f"foot_position_{SIDES[i]}"]
    target = np.array(problem.ocp.refs[0])[rows] * wb.layout.y_scale[rows]
    assert target == pytest.approx(moved[i], abs=1e-9)
    state = RobotState(np.array([0.1, 0.2, 0.8]), quat_exp(np.array([0.1, -0.2, 0.4])),
                       reference.robot.nominal_theta() + 0.1)
    fk = SymbolicKinematics(reference.robot).functions()["foot_pose"](state.pos, state.quat, state.theta)
    expected = np.stack([np.array(fk[0]).ravel(), np.array(fk[2]).ravel()])
    assert reference.robot.sole_positions(state) == pytest.approx(expected, abs=1e-12)


def test_cd_mpc_lowers_the_angular_momentum(robot):
    """The paper's point: the CD-MPC cancels the local angular momentum with the base rotation."""
    ref = ReferenceMotion(choreography.load(None, robot), robot)
    cd = CentroidalMPC(ref)
    table = ref.table()
    k0 = int(np.argmax([np.abs(table.at(t)[1].L).max() for t in ref.choreo.times[:-1]]))
    k0 = max(k0 - 2, 0)
    plan = cd.solve(k0)
    t = np.linspace(plan.times[0], plan.times[8], 400)
    _, _, L_cd = plan.centroidal(t)
    L_ref = table.at(t)[1].L
    assert np.linalg.norm(L_cd, axis=1).max() < 0.5 * np.linalg.norm(L_ref, axis=1).max()


def test_key_frames_switch_on_the_cd_mpc_schedule(reference):
    """Each CD-MPC solve is triggered when the previous plan reaches the key frame (not at the choreography's
    time, which timing adaptation moves away from), so every plan covers the time it is solved at; the WB-MPC's
    reference time runs through the key times of the plan with the rate of each stretched interval."""
    ctrl = HybridController(reference, HybridOptions())
    state = ctrl.initial_state()
    plans, shifts = [], []
    for i in range(int(1e3 * reference.choreo.times[5])):
        ctrl.update(i * 0.001, state)
        if not plans or ctrl.plan is not plans[-1]:
            plans.append(ctrl.plan)
            shifts.append(i * 0.001 - ctrl.plan.times[0])
    assert len(plans) >= 4
    assert all(-1e-12 <= s < 0.001 + 1e-12 for s in shifts)  # solved within the control cycle of its first key
    assert max(abs(p.times[0] - reference.choreo.times[p.k0]) for p in plans) > 0.01  # the schedule did move
    cd, plan = ctrl.cd, plans[-1]
    t_ref, rate = cd.reference_time(plan, plan.times[:4])
    assert t_ref == pytest.approx(reference.choreo.times[plan.k0:plan.k0 + 4], abs=1e-12)
    mid = 0.5 * (plan.times[1] + plan.times[2])
    t_mid, r_mid = cd.reference_time(plan, [mid])
    keys = reference.choreo.times[plan.k0 + 1:plan.k0 + 3]
    assert t_mid[0] == pytest.approx(keys.mean(), abs=1e-12)
    assert r_mid[0] == pytest.approx((keys[1] - keys[0]) / (plan.times[2] - plan.times[1]), rel=1e-12)


def _targets_by_numpy(wb: WholeBodyMPC, plan, t: np.ndarray, r_bar: np.ndarray) -> dict[str, np.ndarray]:
    """The WB-MPC's targets computed independently: the plan's closed form and wrenches, quaternion slerp of the
    base, matrices from quaternions, cycloids and roll-pitch-yaw in numpy."""
    cd = wb.cd
    k, times = plan.interval(t), plan.times
    tau = times[k + 1] - times[k]
    s = np.clip((t - times[k]) / tau, 0.0, 1.0)
    p, v, L = plan.centroidal(t)
    force, moment = cd.wrenches(plan, t)
    q = quat_multiply(quat_exp(plan.xs[:, X["base_rot"]]), matrix_to_quat(plan.charts))  # R = Exp(θ) C
    base = quat_to_matrix(slerp(q[k], q[k + 1], s)[0])
    t_ref, rate = cd.reference_time(plan, t)
    joints, cen = wb.reference.table().at(t_ref)
    omega = np.linalg.solve(cen.inertia, (L - np.einsum("nij,nj->ni", base, rate[:, None] * cen.L_hat))[..., None])
    tangent = quat_log(quat_multiply(matrix_to_quat(base), matrix_to_quat(r_bar.T)))
    out = {"com_position": p, "com_velocity": v, "angular_momentum": L, "base_rotation": tangent,
           "base_angular_velocity": omega[..., 0], "joint_angle": joints.theta,
           "joint_velocity": rate[:, None] * joints.dtheta}
    arc, darc = s - np.sin(2 * np.pi * s) / (2 * np.pi), (1.0 - np.cos(2 * np.pi * s)) / tau
    pos, rpy = plan.footsteps()
    for i, side in enumerate(SIDES):
        swing = ~plan.contact[k, i][:, None]
        dp, dr = swing * (pos[k + 1, i] - pos[k, i]), swing * (rpy[k + 1, i] - rpy[k, i])
        out |= {f"foot_force_{side}": force[:, i], f"foot_moment_{side}": moment[:, i],
                f"foot_position_{side}": pos[k, i] + arc[:, None] * dp, f"foot_velocity_{side}": darc[:, None] * dp,
                f"foot_angular_velocity_{side}": darc[:, None] * dr,
                f"foot_rotation_{side}": rpy_to_matrix(rpy[k, i] + arc[:, None] * dr).reshape(-1, 9)}
    return out


def test_wb_mpc_targets_match_a_numpy_evaluation(reference):
    """`stage_targets` (one SX function over the stage times) against the same targets in numpy, on a plan whose
    key frames have moved, at stage times across its key frames with a foot in swing, for a tilted R̄."""
    cd = CentroidalMPC(reference)
    plan = [cd.solve(k) for k in range(6)][-1]
    wb = WholeBodyMPC(reference, cd)
    state = reference.robot.nominal_state()
    state = RobotState(state.pos, matrix_to_quat(rpy_to_matrix(np.array([0.1, -0.2, 0.7]))), state.theta)
    t0 = plan.times[1] - 0.07
    problem = wb.problem(t0, state, plan)
    t = wb.stage_times(t0)
    assert plan.interval(t).min() < plan.interval(t).max()  # the horizon crosses a key frame
    assert not problem.contact[1:].all()  # into a swing
    expected = _targets_by_numpy(wb, plan, t, state.rot)
    lay, n = wb.layout, wb.options.horizon
    refs = np.array(problem.ocp.refs[:n])
    for name, value in expected.items():
        if name.startswith("foot_rotation"):
            got = np.array(problem.ocp.params)[:, lay.p[f"R_ref_{name.removeprefix('foot_rotation_')}"]]
            assert got == pytest.approx(value, abs=1e-12), name
        else:
            got = refs[:, lay.y[name]] * lay.y_scale[lay.y[name]]
            assert got == pytest.approx(value[:n], rel=1e-10, abs=1e-10), name
    params = np.array(problem.ocp.params)
    assert np.array_equal(params[:, lay.p["R_bar"]], np.broadcast_to(state.rot.ravel(), (n + 1, 9)))
    assert np.array_equal(params[:, lay.p["contact"]], plan.contact[plan.interval(t)])
    unset = np.ones(lay.ny, bool)  # the outputs without a target: zero
    for name in expected:
        unset[lay.y[name.replace("foot_rotation", "foot_position")]] = False
    assert not refs[:, unset].any() and unset.any()


def test_wb_warm_start_is_resampled_and_re_expressed_for_the_new_r_bar(reference):
    """initial_guess: the previous solution at the new stage times (linear between its stages), its base rotation
    the same in the world, Exp(q_new) R̄_new = Exp(q) R̄_warm, for an R̄ turned by some 40 degrees."""
    from hmpc.mpc.wb import WBSolution

    cd = CentroidalMPC(reference)
    plan = cd.solve(0)
    wb = WholeBodyMPC(reference, cd)
    lay, n, rng = wb.layout, wb.options.horizon, np.random.default_rng(2)
    r_warm = quat_to_matrix(quat_exp(rng.normal(scale=0.3, size=3)))
    xs = rng.normal(scale=0.2, size=(n + 1, lay.nx))
    warm = WBSolution(plan.times[0], wb.options.dt, xs, rng.normal(size=(n, lay.nu)), np.zeros((n, lay.nu, lay.nx)),
                      r_warm, np.ones((n, 2), bool), 2, 1.0, True, np.zeros((n, 2, 18)))
    state = reference.robot.nominal_state()
    state = RobotState(state.pos, matrix_to_quat(quat_to_matrix(quat_exp([0.3, -0.4, 0.5])) @ r_warm), state.theta)
    t0 = plan.times[0] + 0.013  # between the warm stages
    problem = wb.problem(t0, state, plan)
    guess, _ = wb.initial_guess(problem, t0, warm)
    a = 0.013 / wb.options.dt
    q = lay.x["q"]
    for s in range(1, n):
        expected = (1 - a) * xs[s] + a * xs[s + 1]
        assert np.allclose(np.delete(guess[s], np.r_[q]), np.delete(expected, np.r_[q]), atol=1e-15)
        world = quat_to_matrix(quat_exp(guess[s, q])) @ problem.r_bar
        assert np.abs(world - quat_to_matrix(quat_exp(expected[q])) @ r_warm).max() < 1e-14
    assert np.array_equal(guess[0], problem.ocp.x0)


def test_schedule_staggers_and_applies_the_newest(reference):
    ctrl = HybridController(reference, HybridOptions())
    state = ctrl.initial_state()
    for i in range(30):
        ctrl.update(i * 0.001, state)
    # at 29 ms the solves released are those started at least 20 ms before: the newest started at 8 ms; the
    # solves run on a worker meanwhile, and are recorded when they are due (the start-up one at once)
    assert ctrl.applied.t0 == pytest.approx(0.008)
    assert [r.start for r in ctrl.records if r.kind == "wb"] == pytest.approx([0.0, 0.004, 0.008])
    for i in range(30, 60):
        ctrl.update(i * 0.001, state)
    starts = [r.start for r in ctrl.records if r.kind == "wb"]
    assert starts[:4] == pytest.approx([0.0, 0.004, 0.008, 0.012])  # start-up solve, then every 4 ms
    threads = [r.thread for r in ctrl.records if r.kind == "wb"][1:]
    assert threads[:6] == [1, 2, 3, 4, 0, 1]  # five threads in turn


def test_the_sim_driver_and_the_mpc_bench_make_the_same_solves(reference, monkeypatch):
    """`bench mpc`'s run (`run_mpcs`) and `HybridController.update` on the bench's schedule (one WB-MPC thread,
    here every 100 ms, each solution applied at once) from the same perturbed states, the CD-MPC planning from its
    own plan's soles as the bench's does, make the same solves in the same order from the same inputs: the same
    records but for the times taken, the same final plan and solution bit for bit."""
    from hmpc.study.bench import SEED, perturbed_state, run_mpcs

    period, t0, table = 0.1, float(reference.choreo.times[0]), reference.table()
    bench = run_mpcs(WholeBodyMPC(reference, CentroidalMPC(reference)), table, t0 + 2.3, period)
    ctrl = HybridController(reference, HybridOptions(n_threads=1, update_period=period, delay=0.0))
    solve = ctrl.cd.solve
    monkeypatch.setattr(ctrl.cd, "solve", lambda k, feet=None: solve(k))  # the measured soles left out
    rng = np.random.default_rng(SEED)
    for t in t0 + period * np.arange(24):
        ctrl.update(float(t), perturbed_state(table, float(t), rng))

    def solves(records):
        return [(r.kind, r.start, r.iterations, r.ok, r.thread) for r in records]

    assert ctrl.records is ctrl.schedule.records
    assert solves(ctrl.records) == solves(bench.schedule.records)
    assert [r.kind for r in ctrl.records].count("cd") >= 3 and len(ctrl.records) >= 27
    assert np.array_equal(ctrl.applied.xs, bench.schedule.applied.xs)
    assert np.array_equal(ctrl.plan.xs, bench.schedule.plan.xs)


def test_simulation_mode_reproduces_bit_for_bit(tmp_path, robot):
    choreo = choreography.load("part1", robot)
    runs = [dance(robot, choreo, tmp_path / f"run{i}", duration=0.12, progress=False) for i in range(2)]
    logs = [np.load(r.log_path) for r in runs]
    for name in ("theta", "tau", "com", "zmp"):
        assert np.array_equal(logs[0][name], logs[1][name], equal_nan=True), name
    assert not runs[0].summary["fell"]


def test_a_late_worker_solves_what_solving_at_once_solves(reference, monkeypatch):
    """Simulation mode on a loaded machine: every solve on the worker starts 30 ms late on the wall clock, so a
    thread's next problem is built before its previous solve has begun. The solves, and the solution applied, are
    still bit for bit those of solving each problem at its start on the calling thread."""
    import threading
    import time

    from hmpc.solvers.cddp import CDDP

    solve = CDDP.solve

    def late(self, *args, **kw):
        if threading.current_thread() is not threading.main_thread():
            time.sleep(0.03)
        return solve(self, *args, **kw)

    monkeypatch.setattr(CDDP, "solve", late)
    t0, runs = float(reference.choreo.times[0]), []
    for on_worker in (True, False):
        ctrl = HybridController(reference, HybridOptions(solve_on_worker=on_worker))
        state = ctrl.initial_state()
        for i in range(50):
            ctrl.update(t0 + 0.001 * i, state)
        ctrl.close()
        runs.append(ctrl)
    late_run, at_once = runs
    assert len([r for r in at_once.records if r.kind == "wb"]) >= 12
    assert [(r.kind, r.start, r.iterations, r.ok, r.thread, r.violation) for r in late_run.records] == \
        [(r.kind, r.start, r.iterations, r.ok, r.thread, r.violation) for r in at_once.records]
    assert np.array_equal(late_run.applied.xs, at_once.applied.xs)
    assert np.array_equal(late_run.applied.gains, at_once.applied.gains)

def test_a_dance_records_the_weights_its_models_were_built_with(tmp_path, robot, reference):
    """summary.json's `weights` are those of the options the MPCs were built from, as written: a profile's values
    reach the CD-MPC's and the WB-MPC's stage weights, entry by entry of their outputs."""
    options = with_weights(HybridOptions(), {"cd": {"base_rotation": 10.0}, "wb": {"com_position": 500.0}})
    result = dance(robot, reference.choreo, tmp_path / "run", duration=0.03, options=options, progress=False)
    recorded = json.loads(result.summary_path.read_text())["weights"]
    assert recorded == result.summary["weights"] == effective_weights(options)
    assert recorded["cd"] == default_weights("cd") | {"base_rotation": 10.0}
    assert recorded["wb"] == default_weights("wb") | {"com_position": 500.0}
    ctrl = HybridController(reference, options)
    cd_w = ctrl.cd.models.stage((True, True)).weights
    assert np.all(cd_w[X["base_rot"]] == 10.0) and np.all(cd_w[X["p"]] == recorded["cd"]["com_position"])
    wb_w, y = ctrl.wb.stage_model.weights, ctrl.wb.layout.y
    assert np.all(wb_w[y["com_position"]] == 500.0) and np.all(wb_w[y["joint_limit"]] == 2000.0)
    assert np.all(wb_w[y["joint_angle"]][ctrl.wb.layout.leg_joints] == recorded["wb"]["leg_joint_angle"])
    assert np.array_equal(ctrl.wb.terminal_model.weights, wb_w[:ctrl.wb.layout.ny_terminal])


def test_dances_the_first_seconds_of_the_builtin_dance(tmp_path, robot):
    result = dance(robot, choreography.load(None, robot), tmp_path / "dance", duration=3.0, progress=False)
    s = result.summary
    assert not s["fell"], s["fall"]
    assert s["com_rms_err"] < 0.05 and s["zmp_in_support"] > 0.9
    log = np.load(result.log_path)
    assert s["com_rms_err_cd"] == pytest.approx(np.sqrt(np.mean(np.sum((log["com"] - log["cd_com"]) ** 2, 1))))
    assert s["com_rms_err_cd"] < 0.05
    # the loop's wall time leaves out the start-up (solvers built, first solves)
    assert s["startup_s"] > 0 and s["rtf"] == pytest.approx(s["sim_time"] / s["wall_time"])


def test_dances_the_first_seconds_of_a_shared_sequence(tmp_path, robot):
    from conftest import reference_file

    choreo = choreography.load(reference_file("choreonoid", "motion", "boxstep.pseq"), robot)
    result = dance(robot, choreo, tmp_path / "boxstep", duration=3.0, progress=False)
    assert not result.summary["fell"], result.summary["fall"]


def test_realtime_mode_solves_on_threads_against_the_wall_clock(tmp_path, robot):
    choreo = choreography.load("part1", robot)
    result = dance(robot, choreo, tmp_path / "rt", duration=0.1, progress=False, mode="realtime")
    s, log = result.summary, np.load(result.log_path)
    assert s["mode"] == "realtime" and not s["fell"]
    # never ahead of the clock: cycles 1 to 99 are paced (cycle 0 is the start-up, its solve applied at once)
    assert s["realtime"]["speed"] == 1.0 and s["wall_time"] >= 0.098
    wb = log["solve_kind"] == "wb"
    # every 4 ms a thread takes its turn or the turn is skipped (counted as a deadline miss)
    assert wb.sum() + s["realtime"]["skipped_turns"] >= 0.1 / 0.004
    assert len(set(log["solve_thread"][wb].tolist())) > 1
    assert s["deadline_misses"] >= s["realtime"]["skipped_turns"]
    assert len(log["t"]) == 100 and np.all(np.isfinite(log["tau"]))


@pytest.mark.skipif(not hasattr(os, "setpriority"), reason="no per-thread priorities here")
def test_realtime_solver_threads_run_below_the_control_loop():
    """A realtime worker lowers its own thread's priority by its nice levels (the WB-MPC's `WB_NICE`, the CD-MPC's
    `CD_NICE`), and only its own: the calling thread keeps its priority."""
    import threading
    import time

    from hmpc.loop.realtime import CD_NICE, WB_NICE, _Worker

    def priority() -> int:
        return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    base, seen = priority(), {}
    for nice in (WB_NICE, CD_NICE):
        worker = _Worker(f"test-{nice}", lambda job: seen.__setitem__(job, priority()), nice)
        assert worker.offer(nice)
        for _ in range(500):
            if nice in seen:
                break
            time.sleep(0.01)
        worker.stop()
        assert seen[nice] == min(base + nice, 19)
    assert priority() == base and 0 < WB_NICE < CD_NICE


def test_interrupt_keeps_the_log_so_far(tmp_path, robot, monkeypatch):
    from hmpc.loop.sim import Simulation

    steps = {"n": 0}
    original = Simulation.step

    def step(self, torque):  # Ctrl-C arrives during the 40th control cycle
        steps["n"] += 1
        if steps["n"] == 40:
            raise KeyboardInterrupt
        original(self, torque)

    monkeypatch.setattr(Simulation, "step", step)
    result = dance(robot, choreography.load("part1", robot), tmp_path / "int", duration=1.0, progress=False)
    log = np.load(result.log_path)
    assert result.summary["interrupted"] and not result.summary["fell"]
    assert len(log["t"]) == 40 and len(log["com"]) == 40  # the raw records and the signals derived from them
    assert result.summary["sim_time"] == pytest.approx(0.040)
