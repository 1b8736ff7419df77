"""CDDP (the DDP solve in C) equals the Python DDP iterate by iterate; its libraries are cached; it is thread safe."""

from __future__ import annotations

import gc
import subprocess
import sys
import threading
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from test_solvers import (
    _pendulum_models,
    infeasible_guess,
    linear_quadratic,
    pendulum,
    receding_horizon,
    riccati,
    unicycle,
)

from hmpc.ocp import OCP, Constraint, Solution, StageModel
from hmpc.solvers.cddp import CDDP
from hmpc.solvers.ddp import DDP, DDPOptions

TIGHT = 1e-10
SAME = 1e-9  # CDDP vs DDP: the same algorithm, different round-off in the dense linear algebra


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """One compile cache for the module (the libraries are built once per problem)."""
    return tmp_path_factory.mktemp("cddp_cache")


def singular_input() -> OCP:
    """The pendulum with a second input that acts on nothing and costs nothing: Q_uu is singular."""
    stage, term = _pendulum_models()
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 2)
    F = ca.Function("F", [x, u, p], [stage.dynamics(x, u[0], p)])
    y = ca.Function("y", [x, u, p], [stage.output(x, u[0], p)])
    base = pendulum(noise=0.1)
    return OCP([StageModel(F, y, stage.weights)] * base.N, term, base.x0, params=base.params, refs=base.refs)


def far_unicycle() -> OCP:
    return unicycle(noise=0.5, seed=0)[0]


PROBLEMS = {
    "pendulum": lambda: pendulum(noise=0.3),
    "pendulum_mixed_models": lambda: pendulum(noise=0.1, mixed=True),
    "unicycle": lambda: unicycle()[0],
    "linear_quadratic": lambda: linear_quadratic()[0],
    "singular_input": singular_input,
    "far_unicycle": far_unicycle,
}


def guess(name: str, ocp: OCP, kind: str) -> tuple:
    if kind == "default":
        return None, None
    xs0, us0 = infeasible_guess(ocp, seed=0 if name == "far_unicycle" else 5)
    return (3.0 * xs0 if name == "far_unicycle" else xs0), us0


def assert_same(a: Solution, b: Solution, tol: float = SAME) -> None:
    """Same iterations, decisions and status; trajectories, gains and cost within tol."""
    assert a.iterations == b.iterations and a.converged == b.converged
    assert a.info["status"] == b.info["status"] and a.info["alphas"] == b.info["alphas"]
    assert a.info["mu"] == b.info["mu"]
    assert a.info["merit_nu"] == pytest.approx(b.info["merit_nu"], rel=tol, abs=tol)
    assert np.abs(a.xs - b.xs).max() <= tol and np.abs(a.us - b.us).max() <= tol
    assert (a.gains is None) == (b.gains is None)
    if a.gains is not None:
        assert a.gains.shape == b.gains.shape and np.abs(a.gains - b.gains).max() <= tol
    assert abs(a.cost - b.cost) <= tol * max(1.0, abs(b.cost))
    assert abs(a.max_defect - b.max_defect) <= tol
    if a.info["stationarity"] is not None:  # NaN when not evaluated (DDPOptions.final_expansion)
        sa, sb = a.info["stationarity"], b.info["stationarity"]
        assert abs(sa - sb) <= tol or (np.isnan(sa) and np.isnan(sb))


# ---------------------------------------------------------------- the same iterates as the Python DDP


@pytest.mark.parametrize("start", ["default", "infeasible"])
@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_cddp_equals_ddp_after_every_iteration_count(name, start, cache):
    ocp = PROBLEMS[name]()
    options = DDPOptions(tol=TIGHT)
    ddp, cddp = DDP(ocp, options), CDDP(ocp, options, cache=cache)
    init = guess(name, ocp, start)
    final = ddp.solve(*init)
    assert final.converged
    for max_iter in sorted({1, 2, 3, final.iterations}):
        a, b = cddp.solve(*init, max_iter=max_iter), ddp.solve(*init, max_iter=max_iter)
        assert a.solver == "cddp" and a.iterations == min(max_iter, final.iterations)
        assert_same(a, b)
    assert_same(cddp.solve(*init), final)
    if name == "far_unicycle" and start == "infeasible":
        assert min(final.info["alphas"]) < 1.0  # the line search backtracks on this one
    if name == "singular_input":
        assert final.info["mu"] == DDPOptions().mu_min  # the Cholesky failed at mu = 0


def test_cddp_solves_a_linear_quadratic_problem_in_one_iteration(cache):
    ocp, m = linear_quadratic()
    xs_lqr, us_lqr, K_lqr = riccati(ocp, m["A"], m["B"], m["C"])
    sol = CDDP(ocp, cache=cache).solve(*infeasible_guess(ocp))
    assert sol.converged and sol.iterations == 1
    assert np.abs(sol.xs - xs_lqr).max() <= 1e-9 and np.abs(sol.us - us_lqr).max() <= 1e-9
    assert np.abs(sol.gains - K_lqr).max() <= 1e-9
    assert sol.cost == pytest.approx(ocp.cost(xs_lqr, us_lqr), rel=1e-12)


def test_cddp_reads_new_data_at_every_solve(cache):
    ocp = pendulum(noise=0.1)
    cddp, ddp = CDDP(ocp, DDPOptions(tol=TIGHT), cache=cache), DDP(ocp, DDPOptions(tol=TIGHT))
    first = cddp.solve()
    rng = np.random.default_rng(7)
    ocp.x0 = ocp.x0 + np.array([0.3, -0.5])
    ocp.refs = [r + 0.2 * rng.standard_normal(r.shape) for r in ocp.refs]
    ocp.weights[5] = 2.0 * ocp.weights[5]
    ocp.params[3] = ocp.params[3] * 1.1
    second = cddp.solve()
    assert abs(second.cost - first.cost) > 1e-3 and np.allclose(second.xs[0], ocp.x0, atol=1e-12)
    assert_same(second, ddp.solve())
    ocp.refs[2] = np.zeros(2)  # a stage reference of the wrong size
    with pytest.raises(ValueError, match="refs"):
        cddp.solve()


def test_cddp_warm_start_by_shifting_takes_the_ddp_iterations(cache):
    data, xs_ref, _ = unicycle(N=40)
    ocp_c, _, _ = unicycle(N=30)
    ocp_p, _, _ = unicycle(N=30)
    iters = [receding_horizon(solver, o, data, xs_ref, steps=6, warm=True)
             for solver, o in ((CDDP(ocp_c, cache=cache), ocp_c), (DDP(ocp_p), ocp_p))]
    assert iters[0] == iters[1]


def test_stage_models_that_differ_only_in_bounds_share_their_generated_functions(cache):
    """The CD-MPC's contact modes: one pair of dynamics and output Functions, other bounds. The DDP ignores
    bounds, so the C solver generates one model for them, and one CDDP serves any sequence of them."""
    base = pendulum(noise=0.2)
    stage = base.stages[0]
    boxed = StageModel(stage.dynamics, stage.output, stage.weights, u_bounds=(np.array([-1.0]), np.array([1.0])))
    ocp = OCP([boxed if k % 4 == 1 else stage for k in range(base.N)], base.terminal, base.x0, params=base.params,
              refs=base.refs)
    cddp = CDDP(ocp, DDPOptions(tol=TIGHT), cache=cache)
    assert cddp._problem.n_models == 1 and not cddp._stage_model.any()
    assert_same(cddp.solve(), DDP(ocp, DDPOptions(tol=TIGHT)).solve())
    assert_same(cddp.solve(), CDDP(base, DDPOptions(tol=TIGHT), cache=cache).solve(), tol=0.0)
    other = OCP([boxed] * base.N, base.terminal, base.x0, params=base.params, refs=base.refs)
    cddp.set_problem(other)  # another sequence of the same models, the same solver
    assert_same(cddp.solve(), DDP(other, DDPOptions(tol=TIGHT)).solve())


# ---------------------------------------------------------------- cache and threads


def test_a_second_cddp_on_the_same_models_compiles_nothing(tmp_path):
    ocp = pendulum(mixed=True)
    first = CDDP(ocp, cache=tmp_path)
    assert first.compile_s > 0.0
    second = CDDP(pendulum(mixed=True), cache=tmp_path)  # new OCP objects, the same model functions
    assert second.compile_s == 0.0 and second.library == first.library
    assert_same(second.solve(), first.solve(), tol=0.0)
    here = Path(__file__).parent
    script = (f"import sys; sys.path.insert(0, {str(here)!r}); from pathlib import Path; "
              "from test_solvers import pendulum; from hmpc.solvers.cddp import CDDP; "
              f"print(CDDP(pendulum(mixed=True), cache=Path({str(tmp_path)!r})).compile_s)")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
    assert float(out.split()[-1]) == 0.0  # a second process compiles nothing


def _bounded(stage: StageModel, limit: float) -> StageModel:
    """`stage` with its torque bounded to +-limit, the constraint's Function built anew."""
    x, u, p = (ca.SX.sym(n, stage.dynamics.size1_in(i)) for i, n in enumerate("xup"))
    h = Constraint(ca.Function("torque", [x, u, p], [u]), [-limit], [limit])
    return StageModel(stage.dynamics, stage.output, stage.weights, constraint=h)


def test_models_rebuilt_alike_share_their_built_functions():
    """Models rebuilt from the same expressions (new Function objects, equal content) get the DDP functions and the
    augmented Lagrangian's inner model built for the first, after the first is gone too; other content (another
    output, other bounds) gets its own."""
    from hmpc.solvers import ddp
    from hmpc.solvers.base import content_key, model_key

    (a, _), (b, _), (c, _) = _pendulum_models(), _pendulum_models(), _pendulum_models(extra_output=True)
    assert model_key(a) != model_key(b) and content_key(a) == content_key(b) != content_key(c)
    first = ddp.compiled(a)
    inner = ddp.augmented(_bounded(a, 5.0)).output
    del a
    gc.collect()
    assert ddp.compiled(b) is first and ddp.compiled(c) is not first
    assert ddp.augmented(_bounded(b, 5.0)).output is inner and ddp.augmented(_bounded(b, 4.0)).output is not inner


def test_two_threads_give_the_sequential_results(cache):
    problems = [pendulum(noise=0.3), unicycle()[0]]
    solvers = [CDDP(p, DDPOptions(tol=TIGHT), cache=cache) for p in problems]
    shared = solvers[1]  # one solver used by both threads at once, from two guesses
    jobs = [(solvers[0], (None, None)), (solvers[1], (None, None)),
            (shared, infeasible_guess(problems[1])), (shared, (None, None))]
    expected = [s.solve(*g) for s, g in jobs]

    def run(out: list, pair: list) -> None:
        out.extend(s.solve(*g) for s, g in pair)

    for _ in range(3):
        results: list[list[Solution]] = [[], []]
        threads = [threading.Thread(target=run, args=(results[i], jobs[2 * i : 2 * i + 2])) for i in range(2)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        got = results[0] + results[1]
        assert len(got) == len(expected)
        for a, b in zip(got, expected):
            assert_same(a, b, tol=0.0)  # bit for bit: a solve is deterministic whatever runs beside it


@pytest.mark.parametrize("name", ["unicycle", "far_unicycle", "pendulum_mixed_models"])
def test_without_final_expansion_a_solve_keeps_the_last_backward_pass(name, cache):
    """final_expansion=False: the iterate of the full solve, the gains of one iteration fewer, the cost and
    defects of the iterate (from the rollout), in C as in Python."""
    ocp = PROBLEMS[name]()
    init = guess(name, ocp, "infeasible")
    full = DDP(ocp, DDPOptions(tol=TIGHT))
    lean = DDPOptions(tol=TIGHT, final_expansion=False)
    for max_iter in (1, 2, 3):
        a = DDP(ocp, lean).solve(*init, max_iter=max_iter)
        b = CDDP(ocp, lean, cache=cache).solve(*init, max_iter=max_iter)
        assert_same(b, a)
        assert np.isnan(a.info["stationarity"]) and np.isnan(b.info["stationarity"])
        ref, before = full.solve(*init, max_iter=max_iter), full.solve(*init, max_iter=max_iter - 1)
        assert np.abs(a.xs - ref.xs).max() == 0.0 and np.abs(a.us - ref.us).max() == 0.0
        assert np.abs(a.gains - before.gains).max() == 0.0
        assert a.cost == pytest.approx(ref.cost, rel=1e-12)
        assert a.max_defect == pytest.approx(ref.max_defect, rel=1e-9, abs=1e-14)
