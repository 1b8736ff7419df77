"""Inequality and equality constraints of an OCP (hmpc.ocp.Constraint) on every back-end: the DDP's augmented
Lagrangian (Python and C) against Ipopt and FATROP, which take them natively, on problems whose constraints bind
(tests/constrained_problems.py); the reported violation against OCP.constraint_violation; the multipliers against
Ipopt's; the real-time variant (one multiplier update per solve, warm-started)."""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest
from constrained_problems import double_integrator, point_mass

from hmpc.ocp import OCP, Constraint, StageModel
from hmpc.solvers import CallbackLogger, DDPOptions, NLPOptions, make_solver
from hmpc.solvers.ddp import shift_multipliers

PROBLEMS = {"double_integrator": double_integrator, "point_mass": point_mass}
# the DDP's outer loop to 1e-10 in h, its inner solves to 1e-10: the optimum to about 1e-9 (measured 1e-10 .. 1e-9
# against Ipopt below), well inside the 1e-6 asked
DDP_TIGHT = DDPOptions(tol=1e-10, max_iter=200, constraint_tol=1e-10)
# Ipopt without its default relaxation of the bounds by 1e-8 (bound_relax_factor), so that it lands on them
IPOPT_TIGHT = NLPOptions(tol=1e-12, plugin_options={"bound_relax_factor": 0.0})
# FATROP relaxes its bounds by about 1e-8 (it has no option to turn that off) and stalls at a dual infeasibility
# of ~3e-8 on the point mass: its optimum is off by up to 4e-7 in cost and 2e-7 in the inputs (measured)
FATROP = NLPOptions(tol=1e-9)
SAME = 1e-6  # cost, trajectories (absolute; they are of order 1)
VIOLATION = 1e-7


def _solve(name: str, ocp: OCP):
    if name in ("ipopt", "fatrop") and not ca.has_nlpsol(name):
        pytest.skip(f"casadi {ca.__version__} has no {name} plugin")
    options = {"ddp": DDP_TIGHT, "cddp": DDP_TIGHT, "ipopt": IPOPT_TIGHT, "fatrop": FATROP}[name]
    return make_solver(ocp, name, options).solve()


@pytest.fixture(scope="module", params=sorted(PROBLEMS))
def solved(request) -> tuple[OCP, dict]:
    """A problem and its solutions by the four back-ends (from the default guess: x0 everywhere, zero inputs)."""
    ocp = PROBLEMS[request.param]()
    return ocp, {name: _solve(name, ocp) for name in ("ipopt", "fatrop", "ddp", "cddp")}


def _active(ocp: OCP, sol) -> int:
    """How many rows of h lie on a bound at the solution with a multiplier above 1e-3 (their constraints bind)."""
    n = 0
    for m, h, lam in zip([*ocp.stages, ocp.terminal], ocp.constraint_values(sol.xs, sol.us), sol.info["multipliers"]):
        on = (np.abs(h - m.constraint.lower) < 1e-6) | (np.abs(h - m.constraint.upper) < 1e-6)
        n += int(np.sum(on & (np.abs(lam) > 1e-3)))
    return n


def test_the_constraints_bind_at_ipopts_optimum(solved):
    ocp, sols = solved
    ip = sols["ipopt"]
    assert ip.converged and _active(ocp, ip) >= 5
    # the same problem without its constraints has another optimum: they matter
    free = OCP([StageModel(s.dynamics, s.output, s.weights) for s in ocp.stages],
               type(ocp.terminal)(ocp.terminal.output, ocp.terminal.weights), ocp.x0, params=ocp.params,
               refs=ocp.refs)
    loose = make_solver(free, "ipopt", IPOPT_TIGHT).solve()
    assert loose.cost < ip.cost - 0.1 and ocp.constraint_violation(loose.xs, loose.us) > 0.01


@pytest.mark.parametrize("name", ["ddp", "cddp", "fatrop"])
def test_every_back_end_reaches_ipopts_optimum(solved, name):
    ocp, sols = solved
    ip, sol = sols["ipopt"], sols[name]
    assert name == "fatrop" or sol.converged
    assert abs(sol.cost - ip.cost) <= SAME
    assert np.abs(sol.xs - ip.xs).max() <= SAME and np.abs(sol.us - ip.us).max() <= SAME
    assert sol.cost == pytest.approx(ocp.cost(sol.xs, sol.us), rel=1e-12)  # the OCP's cost, not the inner one
    assert sol.max_defect <= 1e-8


@pytest.mark.parametrize("name", ["ipopt", "fatrop", "ddp", "cddp"])
def test_each_reports_its_violation(solved, name):
    ocp, sols = solved
    sol = sols[name]
    reported = sol.info["constraint_violation"]
    assert reported == pytest.approx(ocp.constraint_violation(sol.xs, sol.us), abs=1e-12) and reported <= VIOLATION


@pytest.mark.parametrize("name", ["ddp", "cddp", "fatrop"])
def test_multipliers_agree_with_ipopts(solved, name):
    """Signed as Ipopt's lam_g (> 0 at an upper bound, < 0 at a lower one), equal to 1e-6 relative (FATROP: 1e-4,
    its relaxed bounds)."""
    ocp, sols = solved
    rel = 1e-4 if name == "fatrop" else 1e-6
    pairs = [(a, b) for a, b in zip(sols[name].info["multipliers"], sols["ipopt"].info["multipliers"])]
    assert len(pairs) == ocp.N + 1 and all((a is None) == (b is None) for a, b in pairs)
    scale = max(np.abs(b).max() for _, b in pairs if b is not None)
    for a, b in pairs:
        if b is not None:
            assert np.abs(a - b).max() <= rel * scale
            strong = np.abs(b) > 1e-3 * scale
            assert np.array_equal(np.sign(a[strong]), np.sign(b[strong]))


def test_python_and_c_ddp_make_the_same_iterates(solved):
    """The outer loop in C (hmpc_ddp_solve_al) repeats the Python one: the same inner and outer iterations, the
    same result to round-off; with callbacks, the same figures per iteration, the violation among them."""
    ocp, sols = solved
    a, b = sols["ddp"], sols["cddp"]
    assert (a.iterations, a.info["outer_iterations"], a.info["rho"]) == (b.iterations, b.info["outer_iterations"],
                                                                         b.info["rho"])
    assert a.info["outer_iterations"] > 1
    assert np.abs(a.xs - b.xs).max() <= 1e-12 and np.abs(a.us - b.us).max() <= 1e-12
    assert abs(a.cost - b.cost) <= 1e-12 * abs(a.cost)
    for la, lb in zip(a.info["multipliers"], b.info["multipliers"]):
        assert (la is None and lb is None) or np.abs(la - lb).max() <= 1e-9 * max(1.0, np.abs(la).max())
    logs = []
    for name in ("ddp", "cddp"):
        solver = make_solver(ocp, name, DDPOptions(tol=1e-10, max_iter=200, constraint_tol=1e-10, max_outer=3))
        solver.callbacks = [log := CallbackLogger()]
        sol = solver.solve()
        logs.append(log)
        assert log.iterations.tolist() == list(range(1, sol.iterations + 1))
        assert log.violations[-1] == pytest.approx(ocp.constraint_violation(sol.xs, sol.us), abs=1e-14)
    assert np.allclose(logs[0].costs, logs[1].costs, rtol=1e-11, atol=0)
    assert np.allclose(logs[0].violations, logs[1].violations, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("name", ["ddp", "cddp"])
def test_one_multiplier_update_per_warm_started_solve_closes_the_violation(name):
    """The real-time variant: max_outer = 1, at most 10 iterations per solve, each solve warm-started from the
    last one's trajectories, multipliers and penalty: the violation falls solve after solve (measured: 0.4, 0.3,
    0.05, 2e-3, 1e-4, 9e-6, 8e-7, 9e-8, 1.3e-8, 1.3e-8, 1e-9), and the solves reach the exact optimum."""
    ocp = double_integrator()
    solver = make_solver(ocp, name, DDPOptions(max_iter=10, max_outer=1))
    sol = solver.solve()
    violations = [sol.info["constraint_violation"]]
    for _ in range(10):
        sol = solver.solve(sol.xs, sol.us, multipliers=sol.info["multipliers"], rho=sol.info["rho"])
        violations.append(sol.info["constraint_violation"])
        assert sol.info["outer_iterations"] == 1
    assert violations[0] > 0.1 and violations[-1] < 1e-8 and sol.converged
    assert all(b <= a for a, b in zip(violations, violations[1:]))
    exact = make_solver(ocp, name, DDP_TIGHT).solve()
    assert abs(sol.cost - exact.cost) < SAME and np.abs(sol.us - exact.us).max() < SAME


def test_warm_start_shift_hands_the_shifted_multipliers_to_the_next_solve():
    ocp = double_integrator(N=10)
    solver = make_solver(ocp, "ddp", DDPOptions(max_iter=2, max_outer=1))
    sol = solver.solve()
    shifted = shift_multipliers(sol.info["multipliers"])
    assert np.array_equal(shifted[0], sol.info["multipliers"][1]) and np.array_equal(shifted[-2], shifted[-3])
    xs, us = solver.warm_start_shift(sol)
    warm = solver.solve(xs, us)
    explicit = make_solver(ocp, "ddp", DDPOptions(max_iter=2, max_outer=1)).solve(
        xs, us, multipliers=shifted, rho=sol.info["rho"])
    assert np.array_equal(warm.xs, explicit.xs) and warm.cost == explicit.cost
    cold = solver.solve(xs, us)  # armed for one solve only
    assert not np.array_equal(cold.xs, warm.xs)


@pytest.mark.parametrize("name", ["ipopt", "fatrop", "ddp", "cddp"])
def test_without_constraints_every_back_end_reports_none(name):
    ocp = double_integrator(N=5)
    free = OCP([StageModel(s.dynamics, s.output, s.weights) for s in ocp.stages],
               type(ocp.terminal)(ocp.terminal.output, ocp.terminal.weights), ocp.x0, params=ocp.params,
               refs=ocp.refs)
    if name in ("ipopt", "fatrop") and not ca.has_nlpsol(name):
        pytest.skip(f"no {name}")
    sol = make_solver(free, name).solve()
    assert sol.info["constraint_violation"] == 0.0 and sol.info["multipliers"] == [None] * 6
    assert free.constraint_violation(sol.xs, sol.us) == 0.0


def test_constraint_checks_its_input():
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 0)
    h = ca.Function("h", [x, u, p], [ca.vertcat(u, x[1])])
    c = Constraint(h, [-1.0, -np.inf], [1.0, 0.5])
    assert c.nc == 2 and c.violation(np.array([1.5, 0.0])) == 0.5 and c.violation(np.array([0.0, 0.7])) == \
        pytest.approx(0.2) and c.violation(np.array([-3.0, 0.0])) == 2.0 and c.violation(np.zeros(2)) == 0.0
    with pytest.raises(ValueError, match="lower <= upper"):
        Constraint(h, [1.0, 0.0], [0.0, 1.0])
    with pytest.raises(ValueError, match="upper must be 2 numbers"):
        Constraint(h, [0.0, 0.0], [1.0])
    F = ca.Function("F", [x, u, p], [x])
    with pytest.raises(ValueError, match="the constraint 'h2' takes inputs of sizes"):
        StageModel(F, F, np.ones(2), constraint=Constraint(ca.Function("h2", [x, p], [x]), [0, 0], [1, 1]))


def test_the_c_tree_of_a_constrained_ocp_checks_its_constraints_without_python(tmp_path):
    """write_ocp_tree of a constrained OCP: the tree carries NAME_constraint and NAME_terminal_constraint, and
    `make test` (plain C) checks them at recorded points and solves the OCP with hmpc_ddp_solve_al to the Python
    DDP's result; a wrong multiplier in reference.txt fails it."""
    from hmpc.deploy.ocp_tree import write_ocp_tree
    from hmpc.deploy.tree import build

    ocp = double_integrator(N=25)
    tree = write_ocp_tree(ocp, tmp_path / "tree", name="di", options=DDP_TIGHT, jobs=2)
    assert {"di_constraint", "di_terminal_constraint"} <= set(tree.functions)
    for check in ("di_constraint ", "di_terminal_constraint "):
        assert re.search(rf"^ok   {check}\s*3 cases, max error 0.0e\+00", tree.log, re.M), tree.log
    assert re.search(r"^ok   ddp_al di\s+N 25, converged \(expected converged\)", tree.log, re.M), tree.log
    assert "passed: 11 of 11 checks passed" in tree.log
    reference = (tmp_path / "tree" / "reference.txt").read_text().splitlines()
    row = next(i for i, ln in enumerate(reference) if ln.startswith("multipliers "))
    values = reference[row].split()
    k = next(i for i, v in enumerate(values[2:], start=2) if abs(float(v)) > 1e-3)  # an active row's multiplier
    values[k] = repr(float(values[k]) * (1 + 1e-6))
    reference[row] = " ".join(values)
    (tmp_path / "tree" / "reference.txt").write_text("\n".join(reference) + "\n")
    with pytest.raises(RuntimeError, match=r"FAIL ddp_al di"):
        build(tmp_path / "tree", jobs=2)


def test_the_verbose_printer_adds_a_violation_column_for_a_constrained_solve(capsys):
    from hmpc.solvers import CallbackVerbose, Iteration

    printer = CallbackVerbose()
    printer(Iteration("ddp", 1, 2.0, 1e-3, 0.5, 1.0, 0.0, 0.001, 2.5e-2))
    printer(Iteration("ddp", 2, 1.0, 0.0, 0.25, 1.0, 0.0, 0.002, 1.25e-9))
    printer(Iteration("ipopt", 1, 1.0, 0.0, 0.25, 1.0, 0.0, 0.001))  # a solve without constraints: no column
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[-2:] == ["violation", "(ddp)"] and lines[1].split()[-1] == "2.500e-02"
    assert lines[2].split()[-1] == "1.250e-09" and "violation" not in lines[3] and len(lines[4].split()) == 7
