"""hmpc.study.bench: the solver comparison and the MPC timing, their figures checked against computations of their
own (the per-solver records, direct solves of the same instance, counts from the schedule's arithmetic), the
fields of DESIGN §10 with their types, and the files written."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hmpc import choreography
from hmpc.study import bench

ROW_FIELDS = {"problem": str, "solver": str, "instances": int, "time_ms_median": float, "time_ms_max": float,
              "iterations_median": float, "cost_rel_gap": float, "max_defect": float, "converged": bool}
MPC_FIELDS = {"iterations": int, "mean_ms": float, "max_ms": float}  # DESIGN §10, per MPC
MPC_SECONDS = 1.75  # key frames at 0 and 1.5 s switched (the CD-MPC's timing adaptation puts them at 0 and 1.52 s),
MPC_CD_SOLVES = 2  # the next at 2.08 s: outside, with 0.2 s of margin on either side
MPC_THREAD_SOLVES = 2


TOE_STEP = "tests/data/choreo/toe_step.yaml"
# key frame 8 of toe_step: the window opens with the left foot on its toe (then flat, both feet), so the CMP rows of the
# toe line bind at the optimum; the DDP's augmented Lagrangian converges there (12 outer iterations)
TOE_KEY = 8
SAME = 1e-6  # relative cost gap of back-ends that all converged on one instance (see the test)


@pytest.fixture(scope="module")
def choreo(robot):
    return choreography.load(None, robot)


@pytest.fixture(scope="module")
def toe_step(robot):
    return choreography.load(TOE_STEP, robot)


@pytest.fixture(scope="module")
def cd_result(robot, toe_step, tmp_path_factory):
    """Every back-end on the CD-MPC window of toe_step at TOE_KEY with its CMP constraints, files written (the
    unconstrained variant: `test_instance_sets_with_and_without_constraints`)."""
    out = tmp_path_factory.mktemp("bench")
    return bench.bench_solvers(robot, toe_step, problems=("cd",), keys=[TOE_KEY], out=out,
                               variants=("constrained",)), out


@pytest.fixture(scope="module")
def mpc_result(robot, choreo, tmp_path_factory):
    """`bench_mpc` over the first MPC_SECONDS of the dance, mpc.json written."""
    out = tmp_path_factory.mktemp("bench_mpc")
    return bench.bench_mpc(robot, choreo, seconds=MPC_SECONDS, out=out, thread_solves=MPC_THREAD_SOLVES), out


def _check_rows(result: dict, problems: set[str], solvers: set[str]) -> None:
    rows = result["rows"]
    assert {(r["problem"], r["solver"]) for r in rows} == {(p, s) for p in problems for s in solvers}
    for row in rows:
        for name, kind in ROW_FIELDS.items():
            assert isinstance(row[name], kind), (name, row[name])
        assert row["instances"] >= 1
        assert 0.0 < row["time_ms_median"] <= row["time_ms_max"]
        assert row["constrained"] == (not row["problem"].endswith("-unconstrained"))
        assert isinstance(row["constraint_violation"], float) and row["constraint_violation"] >= 0.0
        assert row["active_rows_median"] >= 0.0
    assert {"cpu", "cores", "python", "casadi"} <= set(result["machine"])


# ---------------------------------------------------------------- bench solvers


def test_solver_rows_fields_and_same_optimum(cd_result):
    """Every back-end on the constrained window: converged, the same optimum, defects and constraints closed, and
    active rows (the toe line)."""
    result, _ = cd_result
    _check_rows(result, {"cd"}, set(bench.SOLVERS))
    for row in result["rows"]:
        assert row["converged"], row
        assert row["cost_rel_gap"] <= SAME, row
        assert row["max_defect"] <= bench.DEFECT_TOL, row
        assert row["bound_violation"] <= bench.DEFECT_TOL, row
        assert row["constraint_violation"] <= bench.VIOLATION_TOL, row
        assert row["constrained"] and row["active_rows_median"] >= 1, row  # the toe line's strip: an edge binds
    assert result["passed"]
    costs = [r["cost"] for r in result["instances"]]
    assert max(costs) - min(costs) <= SAME * min(costs)


def test_the_constraints_change_the_optimum(robot, toe_step, cd_result):
    """The same window without its constraints: a lower cost, and its optimum violates the constrained rows by far
    (evaluated here by the constrained OCP): they bind, the two sets are not the same problem."""
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.mpc.cd import CDMPCOptions, CentroidalMPC
    from hmpc.solvers import make_solver

    result, _ = cd_result
    reference = ReferenceMotion(toe_step, robot)
    cd = CentroidalMPC(reference, CDMPCOptions())
    chain = bench.cd_chain(cd, [TOE_KEY])
    (on,) = bench.cd_instances(cd, [TOE_KEY], chain)
    unconstrained = CDMPCOptions(cmp_constraints=False, duration_constraints=False)
    (off,) = bench.cd_instances(CentroidalMPC(reference, unconstrained), [TOE_KEY], chain)
    assert off.problem == "cd-unconstrained" and not off.ocp.has_constraints and np.array_equal(on.ocp.x0, off.ocp.x0)
    free = make_solver(off.ocp, "cddp").solve(off.xs, off.us, max_iter=bench.MAX_ITER, tol=bench.SOLVE_TOL)
    assert free.converged and on.ocp.constraint_violation(free.xs, free.us) > 0.1  # 1 cm off the toe line
    assert all(off.ocp.cost(free.xs, free.us) < 0.5 * r["cost"] for r in result["instances"])


def test_cost_gaps_are_relative_to_the_best_feasible_cost(cd_result):
    """Every record's gap is (cost - best) / |best|, best the lowest cost of its instance (same problem) among the
    solutions whose defects and constraints are closed, recomputed here from the per-solver costs."""
    result, _ = cd_result
    records = result["instances"]
    for key in {(r["problem"], r["instance"]) for r in records}:
        group = [r for r in records if (r["problem"], r["instance"]) == key]
        best = min(r["cost"] for r in group if r["max_defect"] <= bench.DEFECT_TOL
                   and r["constraint_violation"] <= bench.VIOLATION_TOL)
        for r in group:
            assert r["cost_rel_gap"] == pytest.approx(max(0.0, (r["cost"] - best) / abs(best)), rel=1e-12, abs=1e-300)
        assert min(r["cost_rel_gap"] for r in group) == 0.0  # the best has no gap


def test_rows_summarize_their_records(cd_result):
    """A row's figures are the median, max, all-of of its solver's records."""
    result, _ = cd_result
    for row in result["rows"]:
        rs = [r for r in result["instances"] if (r["problem"], r["solver"]) == (row["problem"], row["solver"])]
        times = [r["time_ms"] for r in rs]
        assert row["instances"] == len(rs) == len(result["key_frames"])
        assert row["time_ms_median"] == float(np.median(times)) and row["time_ms_max"] == max(times)
        assert row["iterations_median"] == float(np.median([r["iterations"] for r in rs]))
        assert row["cost_rel_gap"] == max(r["cost_rel_gap"] for r in rs)
        assert row["max_defect"] == max(r["max_defect"] for r in rs)
        assert row["converged"] == all(r["converged"] for r in rs)
        assert row["constraint_violation"] == max(r["constraint_violation"] for r in rs)
        assert row["active_rows_median"] == float(np.median([r["active_rows"] for r in rs]))


def test_ddp_and_ipopt_reach_the_same_optimum_as_the_bench_reports(robot, toe_step, cd_result):
    """The bench's constrained instance solved here directly by the Python DDP (its options in the bench) and by
    Ipopt (same guess, tolerance and iteration limit): the costs, defects and violations the bench reports are those
    of these solutions, and the two optima agree. The DDP's augmented Lagrangian stops at a violation below
    constraint_tol = 1e-8 and stationarity below 1e-8, Ipopt at its tol 1e-8 with its bounds relaxed by 1e-8: each
    is off the exact optimum by ~1e-8 in the constraint rows (normalized by 0.1 m: ~1 nm of CMP), so 1e-5 in the
    trajectories (states up to ~6, a factor 1e3 of conditioning to spare) and 1e-6 relative in the cost, whose
    first-order change is that of the multipliers (~1e2) times the rows' offset (1e-8) over the cost (~1e2),
    measured ~1e-8."""
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.mpc.cd import CDMPCOptions, CentroidalMPC
    from hmpc.solvers import make_solver

    result, _ = cd_result
    cd = CentroidalMPC(ReferenceMotion(toe_step, robot), CDMPCOptions())
    assert result["key_frames"] == [TOE_KEY] and result["cd_start"] == "mpc"
    (inst,) = bench.cd_instances(cd, [TOE_KEY], bench.cd_chain(cd, [TOE_KEY]))
    assert inst.problem == "cd" and inst.ocp.has_constraints
    reported = {r["solver"]: r for r in result["instances"] if r["problem"] == "cd"}
    sols = {}
    for name in ("ddp", "ipopt"):
        sol = make_solver(inst.ocp, name, bench.bench_options(name)).solve(inst.xs, inst.us, max_iter=bench.MAX_ITER,
                                                                            tol=bench.SOLVE_TOL)
        sols[name] = sol
        cost = inst.ocp.cost(sol.xs, sol.us)
        assert cost == pytest.approx(sol.cost, rel=1e-12)  # the solver's own cost: the OCP's
        assert reported[name]["cost"] == pytest.approx(cost, rel=1e-12), name
        assert reported[name]["iterations"] == sol.iterations, name
        assert reported[name]["max_defect"] == pytest.approx(np.abs(inst.ocp.defects(sol.xs, sol.us)).max(),
                                                             rel=1e-6, abs=1e-15)
        assert reported[name]["constraint_violation"] == pytest.approx(sol.info["constraint_violation"], abs=1e-15)
    ddp, ipopt = sols["ddp"], sols["ipopt"]
    assert ddp.converged and ipopt.converged
    assert np.abs(ddp.xs - ipopt.xs).max() <= 1e-5 and np.abs(ddp.us - ipopt.us).max() <= 1e-5
    assert inst.ocp.cost(ddp.xs, ddp.us) == pytest.approx(inst.ocp.cost(ipopt.xs, ipopt.us), rel=SAME)


def test_active_rows_counts_the_binding_inequalities():
    """`active_rows` on a hand-made OCP whose rows at the given point are known: u <= 1 at u = 1 (active), u >= -5
    (inactive), a row 0 * u >= 0 (on its bound but independent of x and u: a free foot's), an equality x - u = 0 at
    x = u (not an inequality); N = 2 stages: 2 active rows. Moved off the bound by twice ACTIVE_TOL, none."""
    import casadi as ca

    from hmpc.ocp import OCP, Constraint, StageModel, TerminalModel

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p", 0)
    h = ca.Function("h", [x, u, p], [ca.vertcat(u, u, 0 * u, x - u)])
    c = Constraint(h, np.array([-np.inf, -5.0, 0.0, 0.0]), np.array([1.0, np.inf, np.inf, 0.0]))
    stage = StageModel(ca.Function("f", [x, u, p], [x + u]), ca.Function("y", [x, u, p], [u]), np.ones(1),
                       constraint=c)
    ocp = OCP([stage, stage], TerminalModel(ca.Function("yN", [x, p], [x]), np.ones(1)), np.zeros(1))
    xs, us = np.ones((3, 1)), np.ones((2, 1))
    assert bench.active_rows(ocp, xs, us) == 2
    # the equality rows then violated: not counted either way
    assert bench.active_rows(ocp, xs, us - 2 * bench.ACTIVE_TOL) == 0


def test_cddp_takes_the_iterations_of_ddp(cd_result):
    result, _ = cd_result
    its = {r["solver"]: r["iterations"] for r in result["instances"]}
    assert its["ddp"] == its["cddp"]


def test_markdown_table_json_and_figure_are_written(cd_result):
    result, out = cd_result
    md = (out / "solvers.md").read_text()
    assert "| problem | solver | instances | time median [ms]" in md and "| constraint violation |" in md
    for solver in bench.SOLVERS:
        assert f"| cd | {solver} | 1 |" in md
    png = (out / "solvers.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert json.loads((out / "solvers.json").read_text()) == {k: v for k, v in result.items() if k != "files"}
    assert "passed" in bench.solvers_text(result)


def test_instance_sets_with_and_without_constraints(robot, choreo):
    """A CD-MPC window and a WB-MPC problem of the dance by the C DDP, each with the MPC's constraints and without:
    the four problems in order, solved, defects closed, the constrained ones' constraints too."""
    result = bench.bench_solvers(robot, choreo, solvers=("cddp",), keys=[1])
    _check_rows(result, {"cd", "cd-unconstrained", "wb", "wb-unconstrained"}, {"cddp"})
    assert [r["problem"] for r in result["rows"]] == ["cd", "cd-unconstrained", "wb", "wb-unconstrained"]
    for row in result["rows"]:
        assert row["converged"] and row["max_defect"] <= bench.DEFECT_TOL, row
        assert row["constraint_violation"] <= bench.VIOLATION_TOL, row
    for record in result["instances"]:
        assert "key frame 1" in record["label"] and record["cost"] > 0.0
        assert record["constrained"] == (record["problem"] in ("cd", "wb"))
        if record["problem"].startswith("wb"):
            assert record["iterations"] >= 2  # the perturbed state is not solved by the guess


@pytest.mark.slow
def test_constrained_wb_instance_agrees_with_ipopt(robot, toe_step):
    """The WB-MPC problem of toe_step at TOE_KEY (left foot on its toe): the C DDP and Ipopt reach the same optimum
    (1e-6 relative, as the CD window above) with the contact wrench rows closed to VIOLATION_TOL and the same rows
    active (friction, CoP line); without its constraints the C DDP's optimum violates them by far, evaluated by
    the constrained OCP (they bind)."""
    result = bench.bench_solvers(robot, toe_step, problems=("wb",), solvers=("cddp", "ipopt"), keys=[TOE_KEY],
                                 variants=("constrained",))
    _check_rows(result, {"wb"}, {"cddp", "ipopt"})
    by = {r["solver"]: r for r in result["instances"]}
    for r in by.values():
        assert r["converged"] and r["constraint_violation"] <= bench.VIOLATION_TOL, r
    assert abs(by["cddp"]["cost"] - by["ipopt"]["cost"]) <= SAME * by["ipopt"]["cost"]
    assert by["cddp"]["active_rows"] == by["ipopt"]["active_rows"] > 0
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.mpc.cd import CDMPCOptions, CentroidalMPC
    from hmpc.mpc.wb import WBMPCOptions, WholeBodyMPC
    from hmpc.solvers import make_solver

    reference = ReferenceMotion(toe_step, robot)
    cd = CentroidalMPC(reference, CDMPCOptions())
    chain = bench.cd_chain(cd, [TOE_KEY])
    (on,) = bench.wb_instances(WholeBodyMPC(reference, cd, WBMPCOptions()), reference.table(), [TOE_KEY], chain)
    (off,) = bench.wb_instances(WholeBodyMPC(reference, cd, WBMPCOptions(wrench_constraints=False)),
                                reference.table(), [TOE_KEY], chain)
    assert off.problem == "wb-unconstrained" and not off.ocp.has_constraints
    free = make_solver(off.ocp, "cddp").solve(off.xs, off.us, max_iter=bench.MAX_ITER, tol=bench.SOLVE_TOL)
    assert free.converged and on.ocp.constraint_violation(free.xs, free.us) > 1e3 * bench.VIOLATION_TOL


def test_key_frames_and_perturbation_are_deterministic(robot, choreo):
    keys = bench.key_frames(choreo, 5)
    assert len(keys) == 5 and keys == sorted(keys) and 0 <= keys[0] and keys[-1] <= choreo.n_keyframes - 2
    from hmpc.choreography.reference import ReferenceMotion

    table = ReferenceMotion(choreo, robot).table()
    a, b = (bench.perturbed_state(table, 1.0, np.random.default_rng([0, 1])) for _ in range(2))
    wb, _ = table.at(1.0)
    assert np.array_equal(a.theta, b.theta) and np.array_equal(a.quat, b.quat)
    assert 0.0 < np.abs(a.theta - wb.theta[0]).max() < 0.1
    assert np.isclose(np.linalg.norm(a.quat), 1.0)


def test_bad_arguments(robot, choreo):
    with pytest.raises(ValueError, match="unknown"):
        bench.bench_solvers(robot, choreo, problems=("xx",))
    with pytest.raises(ValueError, match="cd_start"):
        bench.bench_solvers(robot, choreo, cd_start="nowhere")
    with pytest.raises(ValueError, match="key frames"):
        bench.bench_solvers(robot, choreo, keys=[choreo.n_keyframes])
    with pytest.raises(ValueError, match="variant"):
        bench.bench_solvers(robot, choreo, variants=("loose",))


@pytest.mark.slow
def test_full_solver_benchmark(robot, choreo, tmp_path):
    """The four instance sets of the dance at key frame 74 (a WB-MPC problem whose wrench rows bind), every
    back-end with the bench's settings: converged, the same optimum, constraints closed (`hmpc bench solvers` runs 5
    such key frames)."""
    result = bench.bench_solvers(robot, choreo, keys=[74], out=tmp_path)
    _check_rows(result, {"cd", "cd-unconstrained", "wb", "wb-unconstrained"}, set(bench.SOLVERS))
    for row in result["rows"]:
        if row["problem"] == "wb" and row["solver"] == "fatrop" and not row["converged"]:
            continue  # FATROP does not converge on this constrained WB problem (docs/status.md): reported, not hidden
        assert bench.row_passed(row) and row["cost_rel_gap"] <= SAME, row
    assert all(r["active_rows_median"] > 0 for r in result["rows"] if r["problem"] == "wb")


@pytest.mark.slow
def test_reference_start_squeezes_intervals_to_the_least_duration(robot, choreo):
    """From the reference state x_ref[0] (key frame 53) the optimum squeezes the first intervals: Ipopt stops on
    the least-duration rows (tau >= min_duration_ratio of the key interval, tighter than the bound tau >= 0.02 s,
    which stays inactive); the DDP, whose augmented Lagrangian has no bounds, does not converge there and ends
    below the bound with a lower cost: the documented gap of cd_start="reference"."""
    result = bench.bench_solvers(robot, choreo, problems=("cd",), solvers=("cddp", "ipopt"), keys=[53],
                                 cd_start="reference", variants=("constrained",))
    by = {r["solver"]: r for r in result["instances"]}
    ipopt, cddp = by["ipopt"], by["cddp"]
    assert ipopt["converged"] and ipopt["active_rows"] > 0 and ipopt["active_bounds"] == 0
    assert ipopt["bound_violation"] == 0.0 and ipopt["constraint_violation"] <= bench.VIOLATION_TOL
    assert not cddp["converged"] and cddp["bound_violation"] > 1e-3 and cddp["cost"] < ipopt["cost"]


# ---------------------------------------------------------------- bench mpc


def test_mpc_fields_of_the_design(mpc_result):
    """DESIGN §10's and §11's fields of `hmpc bench mpc` with their types, the MPCs' sizes as the command's help
    states."""
    result, _ = mpc_result
    for kind, horizon, iterations in (("cd", 15, 20), ("wb", 10, 2)):
        r = result[kind]
        for name, kind_type in MPC_FIELDS.items():
            assert isinstance(r[name], kind_type), (kind, name, r[name])
        assert (r["horizon"], r["iterations"]) == (horizon, iterations)
    assert 0.0 <= result["cd"]["converged_fraction"] <= 1.0 and result["wb"]["build_ms"] > 0.0
    assert isinstance(result["threads_speedup"], float)
    assert result["seconds"] == MPC_SECONDS
    for kind in ("cd", "wb"):
        assert result[kind]["constrained"] and not result["unconstrained"][kind]["constrained"]
        for name, kind_type in MPC_FIELDS.items():
            assert isinstance(result["unconstrained"][kind][name], kind_type), (kind, name)


def test_mpc_with_and_without_constraints(mpc_result):
    """The same schedule with and without the constraints (the same solves), the ratios those of the reported
    times, the violations of the constrained solves ordered and non-negative, the unconstrained ones' 0."""
    result, _ = mpc_result
    for kind in ("cd", "wb"):
        on, off, ratio = result[kind], result["unconstrained"][kind], result["constraints"][kind]
        assert on["solves"] == off["solves"] and on["horizon"] == off["horizon"]
        for stat in ("mean", "median", "max"):
            assert ratio[f"ratio_{stat}"] == on[f"{stat}_ms"] / off[f"{stat}_ms"]
        assert ratio["target"] == 1.5 and ratio["met"] == (ratio["ratio_mean"] <= 1.5)
        assert 0.0 <= on["violation_median"] <= on["violation_p95"] <= on["violation_max"]
        assert off["violation_median"] == off["violation_p95"] == off["violation_max"] == 0.0
    assert "constrained / unconstrained" in bench.mpc_text(result)


def test_run_figures_of_given_records():
    """`run_figures` on a hand-made run: the WB-MPC's first solve apart, the statistics of the rest, the CD-MPC's
    converged fraction and the violations' median and max, computed here by hand."""
    from types import SimpleNamespace

    from hmpc.mpc.schedule import SolveRecord

    records = [SolveRecord("cd", 0.0, 4.0, 20, True, violation=0.5), SolveRecord("cd", 1.5, 2.0, 10, False),
               *(SolveRecord("wb", 0.02 * i, ms, 2, True, violation=v)
                 for i, (ms, v) in enumerate([(9.0, 7.0), (1.0, 0.0), (3.0, 0.2), (2.0, 0.1)]))]
    run = SimpleNamespace(schedule=SimpleNamespace(records=records), cd_tau_min=[0.2, 0.1],
                          wb_problem_ms=[5.0, 0.5, 0.7, 0.6], wb_guess_ms=[1.0, 0.1, 0.3, 0.2])
    cd_opt, wb_opt = bench.mpc_options(constrained=True)
    cd, wb = bench.run_figures(run, cd_opt, wb_opt, 0.02)
    assert (cd["solves"], cd["mean_ms"], cd["max_ms"], cd["converged_fraction"]) == (2, 3.0, 4.0, 0.5)
    assert (cd["iterations_mean"], cd["tau_min"], cd["violation_median"], cd["violation_max"]) == (15.0, 0.1, 0.25, 0.5)
    assert cd["violation_p95"] == pytest.approx(0.475, rel=1e-12)  # 0 + 0.95 (0.5 - 0), linear interpolation
    assert (wb["solves"], wb["first_ms"], wb["mean_ms"], wb["median_ms"], wb["max_ms"]) == (3, 9.0, 2.0, 2.0, 3.0)
    assert (wb["problem_ms"], wb["guess_ms"]) == (pytest.approx(0.6, rel=1e-12), pytest.approx(0.2, rel=1e-12))
    assert wb["build_ms"] == pytest.approx(0.8, rel=1e-12)  # the problem and its guess (the first apart)
    assert (wb["violation_median"], wb["violation_max"]) == (0.1, 0.2)


def test_mpc_solve_counts_follow_the_schedule(mpc_result):
    """The WB-MPC every 20 ms from t = 0 to MPC_SECONDS inclusive, its first solve (which builds the solver)
    reported apart; the CD-MPC at each key frame switch in that time."""
    result, _ = mpc_result
    wb = result["wb"]
    assert wb["solves"] == math.floor(MPC_SECONDS / wb["period_s"] + 1e-9) and wb["period_s"] == 0.02
    assert result["cd"]["solves"] == MPC_CD_SOLVES


def test_mpc_times_are_consistent(mpc_result):
    """mean <= max, median <= max, all positive; the breakdown's means are the reported ones; the CD-MPC's wall
    time around a solve holds its solver time; the WB-MPC's solve time splits into problem building and solver."""
    result, _ = mpc_result
    cd, wb, b = result["cd"], result["wb"], result["breakdown"]
    for r in (cd, wb):
        assert 0.0 < r["mean_ms"] <= r["max_ms"] and 0.0 < r["median_ms"] <= r["max_ms"]
    assert wb["first_ms"] > 0.0
    assert b["cd"]["solver_ms_mean"] == cd["mean_ms"] and b["wb"]["solve_ms_mean"] == wb["mean_ms"]
    assert b["cd"]["wall_ms_mean"] >= cd["mean_ms"] and b["cd"]["wall_ms_max"] >= cd["max_ms"]
    assert b["cd"]["outside_solver_ms_total"] == pytest.approx(cd["solves"] * (b["cd"]["wall_ms_mean"] - cd["mean_ms"]),
                                                               rel=1e-9)
    assert 0.0 < b["wb"]["problem_ms_mean"] < wb["mean_ms"] and wb["build_ms"] == b["wb"]["problem_ms_mean"]
    assert b["wb"]["solver_ms_est"] == pytest.approx(wb["mean_ms"] - b["wb"]["problem_ms_mean"], rel=1e-12)
    for part in (b["cd"], b["wb"]):
        solver_ms = part.get("solver_ms_mean", part.get("solver_ms_est"))
        rest = solver_ms - part["linearizations_ms_est"] - part["algebra_ms_est"]
        assert part["line_search_and_rest_ms_est"] == pytest.approx(rest, rel=1e-9, abs=1e-12)
    assert b["summary"].startswith("CD-MPC: ") and "WB-MPC: " in b["summary"]


def test_mpc_iterations_stop_on_the_limits(mpc_result):
    """A solve of the plain DDP that does not converge runs to the iteration limit (the first CD-MPC solve's:
    first_iterations): the unconstrained CD-MPC's mean lies between what its unconverged solves ran and what the
    limits allow; with its constraints at most 20 an outer iteration (the first: first_iterations); the
    WB-MPC (2 iterations, tolerance 1e-10, one outer iteration) always runs both, so its breakdown counts 2
    linearizations a solve (final_expansion is off)."""
    from hmpc.mpc.cd import CDMPCOptions
    from hmpc.mpc.wb import WBMPCOptions

    result, _ = mpc_result
    cd, wb, b = result["cd"], result["wb"], result["breakdown"]
    free = result["unconstrained"]["cd"]
    first = CDMPCOptions().first_iterations  # the first window's limit (from the reference, before the dance)

    def most(r: dict, per: int) -> float:  # the largest mean the limits allow
        return (max(first, r["iterations"]) * per + r["iterations"] * per * (r["solves"] - 1)) / r["solves"]

    # every unconverged solve but perhaps the first ran 20 iterations
    unconverged = (1.0 - free["converged_fraction"]) * free["solves"]
    assert max(unconverged - 1, 0) * free["iterations"] / free["solves"] <= free["iterations_mean"] <= most(free, 1)
    assert cd["iterations_mean"] <= most(cd, cd["outer_iterations"])
    assert b["cd"]["iterations_mean"] == cd["iterations_mean"]
    assert b["cd"]["ms_per_iteration"] == pytest.approx(cd["mean_ms"] / cd["iterations_mean"], rel=1e-12)
    assert wb["ok_share"] == 1.0
    expansions = b["wb"]["linearizations_ms_est"] / b["wb"]["linearization_ms"]
    assert expansions == pytest.approx(wb["iterations"] + WBMPCOptions().final_expansion, rel=1e-12)


def test_unconverged_solves_are_counted_by_why_they_stopped():
    its, ok = [57, 20, 20, 7, 3, 12, 20, 5], [False, False, True, False, False, True, False, True]
    violation = [0.0, 0.0, 0.0, 1e-3, 1e-9, 0.5, 2.0, 0.0]
    limits = [200] + [20] * 7  # the first solve's limit is first_iterations: 57 of them is a stall
    assert bench.unconverged(its, ok, violation, limits, constraint_tol=1e-8) == {
        "iteration_limit": 2, "constraints_unmet": 1, "stalled": 2}


def test_mpc_says_why_cd_solves_did_not_converge(mpc_result):
    """The CD-MPC's unconverged solves, counted by reason, are all of them (from the converged fraction), none with
    constraints unmet where there are none; the text states the share, the target and the reasons."""
    result, _ = mpc_result
    for cd in (result["cd"], result["unconstrained"]["cd"]):
        why = cd["unconverged"]
        assert sum(why.values()) == round(cd["solves"] * (1.0 - cd["converged_fraction"]))
    assert result["unconstrained"]["cd"]["unconverged"]["constraints_unmet"] == 0
    assert result["targets"]["cd_converged_fraction"] == 0.95
    text, share = bench.mpc_text(result), 100 * result["cd"]["converged_fraction"]
    assert f"CD-MPC converged in {share:.1f} % of its solves (target >= 95 %)" in text
    assert f"{result['cd']['unconverged']['iteration_limit']} stopped by the iteration limit (20)" in text


def test_mpc_two_thread_speedup_is_physical(mpc_result):
    """Two threads cannot run more than min(2, usable cores) times as fast (0.25 of timing noise allowed), nor use
    more CPU per wall second than there are cores; the speed-up is the ratio of the reported per-solve times."""
    result, _ = mpc_result
    cores = result["machine"]["usable_cores"]
    assert result["threads_speedup"] == result["threads"]["wb_cddp"]["speedup"]
    for t in result["threads"].values():
        assert 0.0 < t["speedup"] <= min(2, cores) + 0.25, t
        assert t["speedup"] == pytest.approx(t["sequential_ms"] / t["threaded_ms"], rel=1e-12)
        assert 0.0 < t["cpu_per_wall"] <= cores + 0.25 and t["solves"] == 2 * MPC_THREAD_SOLVES


def test_mpc_json_and_text(mpc_result):
    result, out = mpc_result
    assert result["files"] == [str(out / "mpc.json")]
    assert json.loads((out / "mpc.json").read_text()) == {k: v for k, v in result.items() if k != "files"}
    text = bench.mpc_text(result)
    assert f"over {result['wb']['solves']} solves" in text and f"{result['threads_speedup']:.2f}x (C DDP)" in text


@pytest.mark.parametrize("keys, fragment", [("8,x", "key frame numbers separated by commas"),
                                            ("0,10", "key frames must lie in 0 .. 9")])
def test_bad_keys_are_bad_input(tmp_path, keys, fragment):
    """`hmpc bench solvers --keys`: not numbers, or outside the choreography's key frames (toe_step: 11, the last
    window starts at 9): exit 2, one line, before any solve."""
    from cli import assert_bad_input, hmpc

    assert_bad_input(hmpc("bench", "solvers", TOE_STEP, "--keys", keys, "--out", tmp_path / "out"), "--keys", fragment)


# ---------------------------------------------------------------- bench loop

def test_loop_bench_times_its_parts_and_sums_them(robot, choreo):
    result = bench.bench_loop(robot, choreo, seconds=0.03)
    assert result["cycles"] == 30 and result["seconds"] == pytest.approx(0.03)
    assert set(result["parts"]) == set(result["parts_median"]) == set(result["parts_max"]) == set(bench.LOOP_PARTS)
    assert sum(result["parts"].values()) == pytest.approx(result["cycle_ms"]["mean"], rel=1e-12)  # sums per cycle
    for name in bench.LOOP_PARTS:
        assert 0.0 < result["parts_median"][name] <= result["parts_max"][name] <= result["cycle_ms"]["max"]
    # CPU time within the wall time of the parts but for the bookkeeping around them; the solves' (about 1 ms a
    # cycle) left out
    assert 0.0 < result["cpu_ms_per_cycle"] <= result["cycle_ms"]["mean"] + 0.05
    alone = result["mujoco_alone_ms"]
    assert 0.0 < alone["median"] <= alone["max"]
    text = bench.loop_text(result)
    assert all(name in text for name in bench.LOOP_PARTS) and "MuJoCo's substeps alone" in text
