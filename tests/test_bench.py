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


@pytest.fixture(scope="module")
def choreo(robot):
    return choreography.load(None, robot)


@pytest.fixture(scope="module")
def cd_result(robot, choreo, tmp_path_factory):
    """Every back-end on the CD-MPC window at key frame 0 (the CD-MPC's first window), files written."""
    out = tmp_path_factory.mktemp("bench")
    return bench.bench_solvers(robot, choreo, problems=("cd",), keys=[0], out=out), out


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
    assert {"cpu", "cores", "python", "casadi"} <= set(result["machine"])


# ---------------------------------------------------------------- bench solvers


def test_solver_rows_fields_and_same_optimum(cd_result):
    result, _ = cd_result
    _check_rows(result, {"cd"}, set(bench.SOLVERS))
    for row in result["rows"]:
        assert row["converged"], row
        assert row["cost_rel_gap"] <= bench.GAP_TOL, row
        assert row["max_defect"] <= bench.DEFECT_TOL, row
        assert row["bound_violation"] <= bench.DEFECT_TOL, row
    assert result["passed"]
    costs = [r["cost"] for r in result["instances"]]
    assert max(costs) - min(costs) <= bench.GAP_TOL * min(costs)


def test_cost_gaps_are_relative_to_the_best_feasible_cost(cd_result):
    """Every record's gap is (cost - best) / |best|, best the lowest cost of its instance among the solutions
    whose defects are closed, recomputed here from the per-solver costs."""
    result, _ = cd_result
    records = result["instances"]
    for instance in {r["instance"] for r in records}:
        group = [r for r in records if r["instance"] == instance]
        best = min(r["cost"] for r in group if r["max_defect"] <= bench.DEFECT_TOL)
        for r in group:
            assert r["cost_rel_gap"] == pytest.approx(max(0.0, (r["cost"] - best) / abs(best)), rel=1e-12, abs=1e-300)
    assert min(r["cost_rel_gap"] for r in records) == 0.0  # the best has no gap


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


def test_ddp_and_ipopt_reach_the_same_optimum_as_the_bench_reports(robot, choreo, cd_result):
    """The bench's instance solved here directly by the Python DDP and by Ipopt (same guess, tolerance and
    iteration limit): the costs and defects the bench reports are those of these solutions, and the two optima
    agree. Both stop at max |defect| and stationarity below SOLVE_TOL = 1e-8; the solutions of this instance (states
    up to 6.5, inputs up to 3.2) then differ by ~3e-9, so 1e-6 (100 x the tolerance) bounds them with a condition
    number of 100 to spare; the cost, stationary at both, differs to second order: 1e-9 relative is 1e5 x tighter
    than the bench's GAP_TOL and still 1e4 x what is seen (1.4e-13)."""
    from hmpc.choreography.reference import ReferenceMotion
    from hmpc.mpc.cd import CDMPCOptions, CentroidalMPC
    from hmpc.solvers import make_solver

    result, _ = cd_result
    cd = CentroidalMPC(ReferenceMotion(choreo, robot), CDMPCOptions())
    assert result["key_frames"] == [0] and result["cd_start"] == "mpc"
    (inst,) = bench.cd_instances(cd, [0])  # at key frame 0 the CD-MPC starts from the reference state x_ref[0]
    reported = {r["solver"]: r for r in result["instances"]}
    sols = {}
    for name in ("ddp", "ipopt"):
        sol = make_solver(inst.ocp, name).solve(inst.xs, inst.us, max_iter=bench.MAX_ITER, tol=bench.SOLVE_TOL)
        sols[name] = sol
        cost = inst.ocp.cost(sol.xs, sol.us)
        assert cost == pytest.approx(sol.cost, rel=1e-12)  # the solver's own cost: the OCP's
        assert reported[name]["cost"] == pytest.approx(cost, rel=1e-12), name
        assert reported[name]["iterations"] == sol.iterations, name
        assert reported[name]["max_defect"] == pytest.approx(np.abs(inst.ocp.defects(sol.xs, sol.us)).max(),
                                                             rel=1e-6, abs=1e-15)
    ddp, ipopt = sols["ddp"], sols["ipopt"]
    assert ddp.converged and ipopt.converged
    assert np.abs(ddp.xs - ipopt.xs).max() <= 1e-6 and np.abs(ddp.us - ipopt.us).max() <= 1e-6
    assert inst.ocp.cost(ddp.xs, ddp.us) == pytest.approx(inst.ocp.cost(ipopt.xs, ipopt.us), rel=1e-9)


def test_cddp_takes_the_iterations_of_ddp(cd_result):
    result, _ = cd_result
    its = {r["solver"]: r["iterations"] for r in result["instances"]}
    assert its["ddp"] == its["cddp"]


def test_markdown_table_json_and_figure_are_written(cd_result):
    result, out = cd_result
    md = (out / "solvers.md").read_text()
    assert "| problem | solver | instances | time median [ms]" in md
    for solver in bench.SOLVERS:
        assert f"| cd | {solver} | 1 |" in md
    png = (out / "solvers.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert json.loads((out / "solvers.json").read_text()) == {k: v for k, v in result.items() if k != "files"}
    assert "passed" in bench.solvers_text(result)


def test_wb_instance(robot, choreo):
    """A WB-MPC problem of the dance by the C DDP: solved, defects closed."""
    result = bench.bench_solvers(robot, choreo, problems=("wb",), solvers=("cddp",), keys=[1])
    _check_rows(result, {"wb"}, {"cddp"})
    (row,) = result["rows"]
    assert row["converged"] and row["max_defect"] <= bench.DEFECT_TOL, row
    assert row["iterations_median"] >= 2  # the perturbed state is not solved by the guess
    (record,) = result["instances"]
    assert "key frame 1" in record["label"] and record["cost"] > 0.0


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


@pytest.mark.slow
def test_full_solver_benchmark(robot, choreo, tmp_path):
    """5 CD-MPC and 5 WB-MPC instances of the dance, every back-end: the same optimum."""
    result = bench.bench_solvers(robot, choreo, instances=5, out=tmp_path)
    _check_rows(result, {"cd", "wb"}, set(bench.SOLVERS))
    for row in result["rows"]:
        assert row["instances"] == 5
        assert row["converged"] and row["cost_rel_gap"] <= bench.GAP_TOL and row["max_defect"] <= bench.DEFECT_TOL
    assert result["passed"]


def test_reference_start_squeezes_intervals_to_the_duration_bound(robot, choreo):
    """From the reference state x_ref[0] (key frame 53) the bounded optimum has intervals at tau = 0.02 s;
    the DDP, without bounds, goes below: the documented gap of cd_start="reference"."""
    result = bench.bench_solvers(robot, choreo, problems=("cd",), solvers=("cddp", "ipopt"), keys=[53],
                                 cd_start="reference")
    by = {r["solver"]: r for r in result["instances"]}
    assert by["ipopt"]["converged"] and by["ipopt"]["active_bounds"] > 0
    assert by["cddp"]["bound_violation"] > 1e-3 and by["cddp"]["cost"] < by["ipopt"]["cost"]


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
    """A solve that does not converge runs to the iteration limit: the CD-MPC's mean lies between
    (1 - converged fraction) x 20 and 20; the WB-MPC (2 iterations, tolerance 1e-10) always runs both, so its
    breakdown counts 2 linearizations a solve (final_expansion is off)."""
    from hmpc.mpc.wb import WBMPCOptions

    result, _ = mpc_result
    cd, wb, b = result["cd"], result["wb"], result["breakdown"]
    assert (1.0 - cd["converged_fraction"]) * cd["iterations"] <= cd["iterations_mean"] <= cd["iterations"]
    assert b["cd"]["iterations_mean"] == cd["iterations_mean"]
    assert b["cd"]["ms_per_iteration"] == pytest.approx(cd["mean_ms"] / cd["iterations_mean"], rel=1e-12)
    assert wb["ok_share"] == 1.0
    expansions = b["wb"]["linearizations_ms_est"] / b["wb"]["linearization_ms"]
    assert expansions == pytest.approx(wb["iterations"] + WBMPCOptions().final_expansion, rel=1e-12)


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
