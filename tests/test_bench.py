"""hmpc.study.bench: the solver comparison on dance instances (fields, same optimum, files) and the MPC timing."""

from __future__ import annotations

import numpy as np
import pytest

from hmpc import choreography
from hmpc.study import bench

ROW_FIELDS = {"problem": str, "solver": str, "instances": int, "time_ms_median": float, "time_ms_max": float,
              "iterations_median": float, "cost_rel_gap": float, "max_defect": float, "converged": bool}


@pytest.fixture(scope="module")
def choreo(robot):
    return choreography.load(None, robot)


@pytest.fixture(scope="module")
def cd_result(robot, choreo, tmp_path_factory):
    """Every back-end on the CD-MPC window at key frame 0 (the CD-MPC's first window), files written."""
    out = tmp_path_factory.mktemp("bench")
    return bench.bench_solvers(robot, choreo, problems=("cd",), keys=[0], out=out), out


def _check_rows(result: dict, problems: set[str], solvers: set[str]) -> None:
    rows = result["rows"]
    assert {(r["problem"], r["solver"]) for r in rows} == {(p, s) for p in problems for s in solvers}
    for row in rows:
        for name, kind in ROW_FIELDS.items():
            assert isinstance(row[name], kind), (name, row[name])
        assert row["instances"] >= 1
        assert 0.0 < row["time_ms_median"] <= row["time_ms_max"]
    assert {"cpu", "cores", "python", "casadi"} <= set(result["machine"])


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


def test_cddp_takes_the_iterations_of_ddp(cd_result):
    result, _ = cd_result
    its = {r["solver"]: r["iterations"] for r in result["instances"]}
    assert its["ddp"] == its["cddp"]


def test_markdown_table_and_figure_are_written(cd_result):
    result, out = cd_result
    md = (out / "solvers.md").read_text()
    assert "| problem | solver | instances | time median [ms]" in md
    for solver in bench.SOLVERS:
        assert f"| cd | {solver} | 1 |" in md
    png = (out / "solvers.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert (out / "solvers.json").is_file()
    assert "passed" in bench.solvers_text(result)


def test_wb_instance(robot, choreo):
    """A WB-MPC problem of the dance (the Python DDP and the NLPs: the slow test): solved, defects closed."""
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


@pytest.mark.slow
def test_reference_start_squeezes_intervals_to_the_duration_bound(robot, choreo):
    """From the reference state x_ref[0] (key frame 53) the bounded optimum has intervals at tau = 0.02 s;
    the DDP, without bounds, goes below: the documented gap of cd_start="reference"."""
    result = bench.bench_solvers(robot, choreo, problems=("cd",), solvers=("cddp", "ipopt"), keys=[53],
                                 cd_start="reference")
    by = {r["solver"]: r for r in result["instances"]}
    assert by["ipopt"]["converged"] and by["ipopt"]["active_bounds"] > 0
    assert by["cddp"]["bound_violation"] > 1e-3 and by["cddp"]["cost"] < by["ipopt"]["cost"]


@pytest.mark.slow
def test_mpc_benchmark(robot, choreo, tmp_path):
    result = bench.bench_mpc(robot, choreo, seconds=2.0, out=tmp_path, thread_solves=4)
    for kind, horizon, iterations in (("cd", 15, 20), ("wb", 10, 2)):
        r = result[kind]
        assert (r["horizon"], r["iterations"]) == (horizon, iterations)
        assert r["solves"] >= 1 and 0.0 < r["mean_ms"] <= r["max_ms"]
    assert result["wb"]["ok_share"] == 1.0
    assert result["threads_speedup"] > 0.0
    assert result["breakdown"]["wb"]["problem_ms_mean"] > 0.0 and result["breakdown"]["summary"]
    assert (tmp_path / "mpc.json").is_file()
    assert "WB-MPC" in bench.mpc_text(result)
