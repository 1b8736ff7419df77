"""The Solver protocol of all four back-ends: checked new data (set_problem), per-thread twins, per-iteration
callbacks (logger, verbose printer), and that none of it changes a solution."""

from __future__ import annotations

import threading

import casadi as ca
import numpy as np
import pytest
from test_solvers import TIGHT, _pendulum_models, infeasible_guess, pendulum, unicycle

from hmpc.ocp import OCP, Solution, StageModel
from hmpc.solvers import (
    SOLVERS,
    CallbackLogger,
    CallbackVerbose,
    DDPOptions,
    Iteration,
    NLPOptions,
    Solver,
    make_solver,
)

DDPS = ("ddp", "cddp")
PRINTED = 1e-8  # FATROP's figures come from its printed table: the cost to 9 significant digits


def build(ocp: OCP, name: str, tol: float = TIGHT, **ddp) -> Solver:
    """The back-end `name` at tolerance `tol` (a skip where this casadi lacks the NLP plug-in)."""
    if name in DDPS:
        return make_solver(ocp, name, DDPOptions(tol=tol, **ddp))
    if not ca.has_nlpsol(name):
        pytest.skip(f"casadi {ca.__version__} has no {name} plugin")
    return make_solver(ocp, name, NLPOptions(tol=tol))


def assert_identical(a: Solution, b: Solution) -> None:
    """The same solve: trajectories, gains, cost, iterations bit for bit."""
    assert a.iterations == b.iterations and a.converged == b.converged and a.cost == b.cost
    assert np.array_equal(a.xs, b.xs) and np.array_equal(a.us, b.us)
    assert (a.gains is None) == (b.gains is None) and (a.gains is None or np.array_equal(a.gains, b.gains))


def logged(solver: Solver, *guess, **limits) -> tuple[Solution, CallbackLogger]:
    """A solve with a CallbackLogger as the solver's only callback (removed afterwards)."""
    log = CallbackLogger()
    solver.callbacks = [log]
    try:
        return solver.solve(*guess, **limits), log
    finally:
        solver.callbacks = []


def bounded_twin(stage: StageModel, limit: float) -> StageModel:
    """The stage model with an input box: the same Functions, other bounds."""
    return StageModel(stage.dynamics, stage.output, stage.weights, u_bounds=(np.array([-limit]), np.array([limit])))


# ---------------------------------------------------------------- the protocol, and set_problem


@pytest.mark.parametrize("name", SOLVERS)
def test_every_back_end_is_a_solver_with_a_read_only_ocp(name):
    ocp = pendulum(noise=0.3)
    solver = build(ocp, name)
    assert isinstance(solver, Solver) and solver.name == name and solver.ocp is ocp
    assert solver.options.tol == TIGHT and solver.callbacks == ()
    with pytest.raises(AttributeError):
        solver.ocp = pendulum(noise=0.3)
    sol = solver.solve()
    assert sol.solver == name and sol.converged
    assert sol.cost == pytest.approx(ocp.cost(sol.xs, sol.us), rel=1e-12)  # the OCP's own numpy cost
    xs, us = solver.warm_start_shift(sol)
    assert np.array_equal(xs[:-1], sol.xs[1:]) and np.array_equal(us[-1], sol.us[-1])


@pytest.mark.parametrize("name", SOLVERS)
def test_set_problem_takes_new_data_of_the_same_models(name):
    """New x0, references, parameters and (the same Functions with) input bounds: the solve equals that of a solver
    built for the new OCP, bit for bit. (FATROP starts a solve from the internal state its previous solve on the
    same instance left: 13 iterations against 14 here; so it is compared on a first solve.)"""
    ocp = pendulum(noise=0.1)
    solver = build(ocp, name)
    first = solver.solve() if name != "fatrop" else build(ocp, name).solve()
    rng = np.random.default_rng(3)
    stage = ocp.stages[0]
    limit = 0.8 * np.abs(first.us).max()
    other = OCP([bounded_twin(stage, limit)] * ocp.N, ocp.terminal, ocp.x0 + np.array([0.2, -0.3]),
                params=[p * 1.05 for p in ocp.params], refs=[r + 0.1 * rng.standard_normal(r.shape) for r in ocp.refs])
    solver.set_problem(other)
    assert solver.ocp is other
    second = solver.solve()
    assert abs(second.cost - first.cost) > 1e-3 and np.allclose(second.xs[0], other.x0, atol=1e-10)
    assert_identical(second, build(other, name).solve())
    if name not in DDPS:  # the NLP back-ends read the bounds of the new models (the DDPs ignore bounds)
        assert np.abs(second.us).max() <= limit * (1 + 1e-8) < np.abs(first.us).max()


@pytest.mark.parametrize("name", SOLVERS)
def test_set_problem_refuses_other_models_and_sizes(name):
    ocp = pendulum(N=12, noise=0.1)
    solver = build(ocp, name)
    who = f"{type(solver).__name__}.set_problem"
    stage, term = _pendulum_models()  # equal models, but other Functions
    mixed = pendulum(N=12, noise=0.1, mixed=True)  # stage 3 has another output Function (and size)
    wrong_ref = pendulum(N=12, noise=0.1)
    wrong_ref.stages, wrong_ref.terminal = ocp.stages, ocp.terminal
    wrong_ref.refs[5] = np.zeros(4)
    wrong_x0 = OCP(ocp.stages, ocp.terminal, np.zeros(3), params=ocp.params, refs=ocp.refs)
    cases = [
        (pendulum(N=10, noise=0.1), "the OCP has horizon N = 10, the solver was built for N = 12"),
        (OCP([stage] * 12, ocp.terminal, ocp.x0, params=ocp.params, refs=ocp.refs),
         r"stage 0 of the OCP has other model Functions than the solver was built for \(dynamics 'F', output 'y', "
         r"but other Function objects\)"),
        (OCP([*ocp.stages[:3], *mixed.stages[3:]], ocp.terminal, ocp.x0, params=ocp.params, refs=mixed.refs),
         "stage 3 of the OCP has other model Functions"),
        (OCP(ocp.stages, term, ocp.x0, params=ocp.params, refs=ocp.refs),
         r"the OCP's terminal has another model Function than the solver was built for \(output 'yN', but other"),
        (wrong_ref, r"the OCP's refs\[5\] has 4 entries, its model has 3 outputs"),
        (wrong_x0, "the OCP's x0 has 3 entries, the models' state 2"),
    ]
    for bad, message in cases:
        with pytest.raises(ValueError, match=f"^{who}: {message}"):
            solver.set_problem(bad)
        assert solver.ocp is ocp  # refused: the solver keeps its OCP
    ocp.stages[7] = stage  # a stage replaced in place, behind set_problem's back: the solve refuses it
    with pytest.raises(ValueError, match=f"{type(solver).__name__}.solve: stage 7 of the OCP has other model"):
        solver.solve()


# ---------------------------------------------------------------- for_thread


@pytest.mark.parametrize("name", SOLVERS)
def test_for_thread_twins_solve_their_own_problems_on_other_threads(name):
    """A twin keeps the options and callbacks, takes its own OCP, and on another thread, at the same time as the
    original, solves as a solver built for that OCP does."""
    a, data = unicycle(noise=0.1, seed=1)[0], unicycle(noise=0.3, seed=4)[0]
    b = OCP(a.stages, a.terminal, data.x0, params=data.params, refs=data.refs)  # a's models, other data
    solver = build(a, name)
    log = CallbackLogger()
    solver.callbacks = [log]
    twin = solver.for_thread()
    assert type(twin) is type(solver) and twin.options is solver.options and twin.callbacks == solver.callbacks
    twin.set_problem(b)
    assert twin.ocp is b and solver.ocp is a
    expected = [build(o, name).solve(*infeasible_guess(o)) for o in (a, b)]
    got: dict[int, Solution] = {}

    def run(i: int, s: Solver, o: OCP) -> None:
        got[i] = s.solve(*infeasible_guess(o))

    threads = [threading.Thread(target=run, args=(i, s, o)) for i, (s, o) in enumerate(((solver, a), (twin, b)))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for i in range(2):
        assert_identical(got[i], expected[i])
    assert len(log.records) == got[0].iterations + got[1].iterations  # both threads reported to the callback


# ---------------------------------------------------------------- callbacks


PROBLEMS = {"pendulum": lambda: pendulum(noise=0.3), "unicycle": lambda: unicycle()[0],
            "mixed": lambda: pendulum(noise=0.1, mixed=True)}


@pytest.mark.parametrize("problem", sorted(PROBLEMS))
@pytest.mark.parametrize("name", SOLVERS)
def test_callbacks_are_called_once_per_iteration_with_the_solution_figures(name, problem):
    """Iterations 1 .. n, one call each; the last carries the Solution's cost and defect; times are those of the
    solve; and the solve is bit for bit the one without callbacks."""
    ocp = PROBLEMS[problem]()
    solver = build(ocp, name)
    guess = infeasible_guess(ocp)
    plain = solver.solve(*guess)
    sol, log = logged(solver, *guess)
    assert_identical(sol, plain)
    assert sol.converged and sol.iterations >= 2
    assert np.array_equal(log.iterations, np.arange(1, sol.iterations + 1))
    assert all(r.solver == name for r in log.records)
    rel = PRINTED if name == "fatrop" else 0.0
    assert log.costs[-1] == pytest.approx(sol.cost, rel=rel, abs=0.0)
    assert log.defects[-1] == pytest.approx(sol.max_defect, rel=1e-2 if name == "fatrop" else 0.0, abs=1e-15)
    assert np.all(log.steps > 0.0) and np.all(log.steps <= 1.0)
    assert np.all(np.diff(log.times) >= 0.0) and 0.0 < log.times[-1] <= sol.time_s
    if name in DDPS:
        assert np.array_equal(log.steps, sol.info["alphas"])
        assert log.stationarities[-1] == sol.info["stationarity"] and log.regularizations[-1] == sol.info["mu"]


@pytest.mark.parametrize("name", SOLVERS)
def test_the_logged_figures_are_those_of_the_iterates(name):
    """The figures of iteration k are those of the iterate a solve stopped after k iterations returns, measured
    independently: its cost and max |defect| by the OCP's numpy functions. (FATROP's max_iter = m >= 1 stops after
    m + 1 iterations, 0 after none: its first iterate cannot be had alone.)"""
    ocp = unicycle()[0]
    solver = build(ocp, name)
    guess = infeasible_guess(ocp)
    sol, log = logged(solver, *guess)
    rel = PRINTED if name == "fatrop" else 1e-12
    fatrop = name == "fatrop"
    for k in range(1 + fatrop, sol.iterations + 1):
        stop = solver.solve(*guess, max_iter=k - fatrop)
        assert stop.iterations == k
        assert log.costs[k - 1] == pytest.approx(ocp.cost(stop.xs, stop.us), rel=rel)
        defect = np.abs(ocp.defects(stop.xs, stop.us)).max()
        assert log.defects[k - 1] == pytest.approx(defect, rel=1e-2 if fatrop else 1e-9, abs=1e-12)


@pytest.mark.parametrize("case", ["final_expansion_off", "line_search_fails", "backtracking"])
def test_cddp_reports_what_ddp_reports(case):
    """The C solver calls back with the figures of the Python one (to round-off) on every way an iteration ends:
    a step that keeps the last backward pass (no final expansion), rejected steps up to line_search_failed
    (an acceptance ratio no step meets), halved steps."""
    ocp = unicycle(noise=0.5, seed=0)[0] if case == "backtracking" else unicycle()[0]
    xs0, us0 = infeasible_guess(ocp, seed=0)
    guess = (3.0 * xs0, us0) if case == "backtracking" else (xs0, us0)
    options = {"final_expansion_off": {"final_expansion": False}, "line_search_fails": {"accept_ratio": 1e6},
               "backtracking": {}}[case]
    limits = {"max_iter": 3} if case == "final_expansion_off" else {}
    (a, log_a), (b, log_b) = (logged(build(ocp, n, **options), *guess, **limits) for n in DDPS)
    assert a.info["status"] == b.info["status"] and a.iterations == b.iterations == len(log_a.records) > 0
    assert np.array_equal(log_a.iterations, log_b.iterations) and np.array_equal(log_a.steps, log_b.steps)
    assert np.array_equal(log_a.regularizations, log_b.regularizations)
    for column in ("costs", "defects", "stationarities"):
        assert np.allclose(getattr(log_a, column), getattr(log_b, column), rtol=1e-9, atol=1e-12, equal_nan=True)
    assert log_a.costs[-1] == a.cost and log_b.costs[-1] == b.cost
    if case == "final_expansion_off":
        assert a.info["status"] == "max_iter" and np.isnan(log_a.stationarities[-1])
    if case == "line_search_fails":
        assert a.info["status"] == "line_search_failed" and np.all(log_a.steps == 0.0)
        assert np.all(log_a.costs == log_a.costs[0]) and log_a.regularizations[-1] > DDPOptions().mu_max
    if case == "backtracking":
        assert a.converged and 0.0 < log_a.steps.min() < 1.0


@pytest.mark.parametrize("name", SOLVERS)
def test_a_failing_callback_is_raised_after_the_solve_and_the_solver_stays_usable(name):
    ocp = pendulum(noise=0.3)
    solver = build(ocp, name)
    calls = []

    def failing(it: Iteration) -> None:
        calls.append(it.iteration)
        if it.iteration == 2:
            raise KeyError("from the callback")

    solver.callbacks = [failing]
    with pytest.raises(KeyError, match="from the callback"):
        solver.solve()
    assert calls == [1, 2]  # no call after the failure
    solver.callbacks = []
    assert solver.solve().converged
    with pytest.raises(TypeError, match="callable"):
        solver.callbacks = [42]


def test_the_verbose_printer_prints_one_aligned_line_per_iteration(capsys):
    printer = CallbackVerbose()
    for k, (cost, stat) in enumerate([(12.5, 0.25), (3.0, float("nan"))], start=1):
        printer(Iteration("ddp", k, cost, 1e-3 / k, stat, 1.0 / k, 1e-8 * k, 0.0125 * k))
    assert capsys.readouterr().out.splitlines() == [
        " iter              cost     defect  stationarity       step       reg  time [ms]  (ddp)",
        "    1  1.2500000000e+01  1.000e-03     2.500e-01  1.000e+00  1.00e-08     12.500",
        "    2  3.0000000000e+00  5.000e-04           nan  5.000e-01  2.00e-08     25.000",
    ]


@pytest.mark.parametrize("name", DDPS)
def test_ddp_verbose_option_prints_every_iteration(name, capsys):
    ocp = pendulum()
    solver = build(ocp, name, verbose=True)
    sol = solver.solve()
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == sol.iterations + 1 and lines[0].endswith(f"({name})")
    assert [int(line.split()[0]) for line in lines[1:]] == list(range(1, sol.iterations + 1))
    assert float(lines[-1].split()[1]) == pytest.approx(sol.cost, rel=1e-10)  # printed to 11 digits


def test_fatrop_output_stays_hidden_with_callbacks_and_other_output_passes(capsys):
    """Reading FATROP's table swallows its own text (it prints nothing without callbacks either); what the
    callbacks print passes."""
    ocp = pendulum(noise=0.3)
    solver = build(ocp, "fatrop")
    solver.callbacks = [CallbackVerbose()]
    sol = solver.solve()
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == sol.iterations + 1 and lines[0].endswith("(fatrop)")
