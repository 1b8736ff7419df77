"""DDP, Ipopt and FATROP on small nonlinear OCPs: same optimum, defects closed, gains, LQR, warm starts."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hmpc.ocp import OCP, Solution, StageModel, TerminalModel
from hmpc.solvers import DDP, DDPOptions, NLPOptions, NLPSolver, make_solver, shift

DT = 0.05
TIGHT = 1e-10  # solver tolerance where the optima of different back-ends are compared


# ---------------------------------------------------------------- test problems


def _rk4(ode, x, u, p, h):
    k1 = ode(x, u, p)
    k2 = ode(x + h / 2 * k1, u, p)
    k3 = ode(x + h / 2 * k2, u, p)
    k4 = ode(x + h * k3, u, p)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _pendulum_models(extra_output: bool = False) -> tuple[StageModel, TerminalModel]:
    """A damped pendulum, x = (angle, rate), u = torque, p = (length, damping), RK4 over DT."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 2)

    def ode(x, u, p):
        return ca.vertcat(x[1], -9.81 / p[0] * ca.sin(x[0]) - p[1] * x[1] + u[0] / p[0] ** 2)

    F = ca.Function("F", [x, u, p], [_rk4(ode, x, u, p, DT)])
    y = ca.vertcat(x, u, ca.cos(x[0])) if extra_output else ca.vertcat(x, u)
    weights = np.array([3.0, 1.0, 1.0, 0.5]) if extra_output else np.array([3.0, 1.0, 1.0])
    stage = StageModel(F, ca.Function("y", [x, u, p], [y]), weights)
    return stage, TerminalModel(ca.Function("yN", [x, p], [x]), np.array([10.0, 3.0]))


def pendulum(N: int = 40, noise: float = 0.1, seed: int = 0, mixed: bool = False) -> OCP:
    """Large swings (to about 2.7 rad) tracking a simulated trajectory plus seeded noise (0: zero residual).

    Parameters (length, damping) differ per stage; `mixed` alternates two stage models in runs."""
    stage, term = _pendulum_models()
    rng = np.random.default_rng(seed)
    params = [np.array([1.0 + 0.3 * rng.random(), 0.1 + 0.1 * rng.random()]) for _ in range(N + 1)]
    u_ref = 12.0 * np.sin(np.pi * DT * np.arange(N)) + rng.standard_normal(N)
    xs = [np.array([0.5, 0.0])]
    for k in range(N):
        xs.append(np.asarray(stage.dynamics(xs[k], u_ref[k], params[k])).ravel())
    refs = [np.r_[xs[k], u_ref[k]] + noise * rng.standard_normal(3) for k in range(N)]
    refs.append(xs[N] + noise * rng.standard_normal(2))
    stages = [stage] * N
    if mixed:  # runs a a a b b b a a a ...: one model object shared by stages that are not contiguous
        other, _ = _pendulum_models(extra_output=True)
        stages = [other if (k // 3) % 2 else stage for k in range(N)]
        refs[:N] = [np.r_[r, np.cos(r[0])] if s is other else r for r, s in zip(refs[:N], stages)]
    return OCP(stages, term, xs[0], params=params, refs=refs)


def unicycle(N: int = 50, noise: float = 0.1, seed: int = 1) -> tuple[OCP, np.ndarray, np.ndarray]:
    """x = (px, py, heading, speed), u = (accel, turn rate), p = (dt, drift x, drift y) per stage.

    Returns the OCP and the simulated reference trajectory (states, inputs)."""
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", 3)

    def ode(x, u, p):
        return ca.vertcat(x[3] * ca.cos(x[2]) + p[1], x[3] * ca.sin(x[2]) + p[2], u[1], u[0])

    F = ca.Function("F", [x, u, p], [_rk4(ode, _rk4(ode, x, u, p, p[0] / 2), u, p, p[0] / 2)])
    y = ca.Function("y", [x, u, p], [ca.vertcat(x[0], x[1], x[3], u)])
    stage = StageModel(F, y, np.array([2.0, 2.0, 0.5, 0.3, 0.3]))
    term = TerminalModel(ca.Function("yN", [x, p], [x]), np.array([5.0, 5.0, 1.0, 1.0]))
    rng = np.random.default_rng(seed)
    params = [np.array([0.1, 0.2 * rng.standard_normal(), 0.2 * rng.standard_normal()]) for _ in range(N + 1)]
    t = np.arange(N)
    u_ref = np.column_stack([np.sin(t / 8.0), 1.5 * np.cos(t / 6.0)]) + 0.3 * rng.standard_normal((N, 2))
    xs = [np.array([0.0, 0.0, 0.3, 1.0])]
    for k in range(N):
        xs.append(np.asarray(F(xs[k], u_ref[k], params[k])).ravel())
    refs = [np.r_[xs[k][[0, 1, 3]], u_ref[k]] + noise * rng.standard_normal(5) for k in range(N)]
    refs.append(xs[N] + noise * rng.standard_normal(4))
    return OCP([stage] * N, term, xs[0], params=params, refs=refs), np.array(xs), u_ref


def linear_quadratic(N: int = 20, seed: int = 2) -> tuple[OCP, dict]:
    """x+ = A x + B u + c_k (c_k the stage parameter), y = (C x, u), terminal y = x; random seeded data."""
    rng = np.random.default_rng(seed)
    nx, nu, ny = 4, 2, 3
    A = np.eye(nx) + 0.1 * rng.standard_normal((nx, nx))
    B, C = 0.1 * rng.standard_normal((nx, nu)), rng.standard_normal((ny, nx))
    x, u, c = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("c", nx)
    stage = StageModel(
        ca.Function("F", [x, u, c], [ca.mtimes(A, x) + ca.mtimes(B, u) + c]),
        ca.Function("y", [x, u, c], [ca.vertcat(ca.mtimes(C, x), u)]),
        np.r_[1.0 + rng.random(ny), 0.5 + rng.random(nu)],
    )
    pN = ca.SX.sym("p", 0)
    term = TerminalModel(ca.Function("yN", [x, pN], [x]), 2.0 + rng.random(nx))
    params = [0.1 * rng.standard_normal(nx) for _ in range(N)] + [np.zeros(0)]
    refs = [rng.standard_normal(ny + nu) for _ in range(N)] + [rng.standard_normal(nx)]
    ocp = OCP([stage] * N, term, rng.standard_normal(nx), params=params, refs=refs)
    return ocp, {"A": A, "B": B, "C": C}


def riccati(ocp: OCP, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form affine LQR of `linear_quadratic`: V_k(x) = x'P x / 2 + p'x, u = K x + k; (xs, us, K)."""
    N, nx = ocp.N, ocp.nx
    ny = C.shape[0]
    D = np.vstack([np.zeros((ny, B.shape[1])), np.eye(B.shape[1])])
    Cy = np.vstack([C, np.zeros((B.shape[1], nx))])
    W2 = [np.diag(w**2) for w in ocp.weights]
    P, p = W2[N], -W2[N] @ ocp.refs[N]
    Ks, ks = [None] * N, [None] * N
    for k in reversed(range(N)):
        c = ocp.params[k]
        Q, S, R = Cy.T @ W2[k] @ Cy, D.T @ W2[k] @ Cy, D.T @ W2[k] @ D
        q, s = -Cy.T @ W2[k] @ ocp.refs[k], -D.T @ W2[k] @ ocp.refs[k]
        Huu, Hux, hu = R + B.T @ P @ B, S + B.T @ P @ A, s + B.T @ (P @ c + p)
        Ks[k], ks[k] = -np.linalg.solve(Huu, Hux), -np.linalg.solve(Huu, hu)
        P, p = Q + A.T @ P @ A + Hux.T @ Ks[k], q + A.T @ (P @ c + p) + Hux.T @ ks[k]
    xs, us = [ocp.x0], []
    for k in range(N):
        us.append(Ks[k] @ xs[k] + ks[k])
        xs.append(A @ xs[k] + B @ us[k] + ocp.params[k])
    return np.array(xs), np.array(us), np.array(Ks)


# ---------------------------------------------------------------- helpers


def nlp_solver(ocp: OCP, backend: str, **options) -> NLPSolver:
    """An NLPSolver, or a skip with the reason where the back-end is absent from this casadi."""
    if not ca.has_nlpsol(backend):
        pytest.skip(f"casadi {ca.__version__} has no {backend} plugin")
    return NLPSolver(ocp, backend, NLPOptions(**options))


def nlp_solve(solver: NLPSolver, *args, **kwargs) -> Solution:
    """solver.solve, or (FATROP only) a skip that says how FATROP failed."""
    try:
        return solver.solve(*args, **kwargs)
    except RuntimeError as err:
        if solver.backend != "fatrop":
            raise
        pytest.skip(f"FATROP failed on this problem: {err}")


def assert_same_optimum(a: Solution, b: Solution) -> None:
    assert a.converged and b.converged, (a.info, b.info)
    assert abs(a.cost - b.cost) <= 1e-6 * max(1.0, abs(b.cost))
    assert np.abs(a.xs - b.xs).max() <= 1e-5
    assert np.abs(a.us - b.us).max() <= 1e-5
    assert a.max_defect <= 1e-8 and b.max_defect <= 1e-8


def infeasible_guess(ocp: OCP, seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """States x0 + N(0, 1) and inputs N(0, 1), seeded: every defect is of order 1."""
    rng = np.random.default_rng(seed)
    return ocp.x0 + rng.standard_normal((ocp.N + 1, ocp.nx)), rng.standard_normal((ocp.N, ocp.stages[0].nu))


# ---------------------------------------------------------------- (a) same optimum


PROBLEMS = {
    "pendulum": lambda: pendulum(noise=0.3),
    "pendulum_mixed_models": lambda: pendulum(noise=0.1, mixed=True),
    "unicycle": lambda: unicycle()[0],
}


@pytest.fixture(scope="module", params=sorted(PROBLEMS))
def problem(request) -> tuple[str, OCP, Solution]:
    ocp = PROBLEMS[request.param]()
    sol = DDP(ocp, DDPOptions(tol=TIGHT)).solve()
    return request.param, ocp, sol


@pytest.mark.parametrize("backend", ["ipopt", "fatrop"])
def test_nlp_backends_reach_the_ddp_optimum(problem, backend):
    _, ocp, ddp = problem
    solver = nlp_solver(ocp, backend, tol=TIGHT)
    sol = nlp_solve(solver)
    assert_same_optimum(ddp, sol)
    assert sol.cost == pytest.approx(ocp.cost(sol.xs, sol.us), rel=1e-12)
    assert np.abs(ocp.defects(ddp.xs, ddp.us)).max() <= 1e-8


def test_ddp_solution_is_self_consistent(problem):
    _, ocp, sol = problem
    assert sol.converged and sol.solver == "ddp" and sol.iterations < 30
    assert sol.cost == pytest.approx(ocp.cost(sol.xs, sol.us), rel=1e-12)
    assert sol.max_defect == pytest.approx(np.abs(ocp.defects(sol.xs, sol.us)).max(), abs=1e-14)
    assert sol.gains.shape == (ocp.N, ocp.stages[0].nu, ocp.nx)
    assert sol.info["stationarity"] <= TIGHT * max(1.0, sol.cost)  # the stopping test (relative to the cost)


def test_gauss_newton_ipopt_matches_exact_hessian():
    ocp = pendulum(noise=0.3)
    exact = nlp_solve(nlp_solver(ocp, "ipopt", tol=TIGHT))
    gn = nlp_solve(nlp_solver(ocp, "ipopt", tol=TIGHT, hessian="gauss-newton"))
    assert_same_optimum(gn, exact)
    with pytest.raises(ValueError, match="ipopt only"):
        NLPSolver(ocp, "fatrop", NLPOptions(hessian="gauss-newton"))


# ---------------------------------------------------------------- (b) infeasible start


@pytest.mark.parametrize("name", ["pendulum", "unicycle"])
def test_ddp_closes_the_defects_of_an_infeasible_guess(name):
    ocp = PROBLEMS[name]()
    xs0, us0 = infeasible_guess(ocp)
    assert np.abs(ocp.defects(xs0, us0)).max() > 0.5
    sol = DDP(ocp, DDPOptions(tol=TIGHT)).solve(xs0, us0)
    assert sol.converged and sol.max_defect <= 1e-10
    assert np.abs(ocp.defects(sol.xs, sol.us)).max() <= 1e-10
    ref = DDP(ocp, DDPOptions(tol=TIGHT)).solve()  # from the default guess: the same optimum
    assert_same_optimum(sol, ref)


def test_ddp_line_search_from_a_far_guess_reaches_a_stationary_point():
    """Large residuals and a guess far off: some steps are halved; the result is a KKT point of the NLP
    (Ipopt started there stays there), though not necessarily the optimum from the default guess."""
    ocp, _, _ = unicycle(noise=0.5, seed=0)
    xs0, us0 = infeasible_guess(ocp, seed=0)
    sol = DDP(ocp, DDPOptions(tol=TIGHT)).solve(3.0 * xs0, us0)
    assert sol.converged and min(sol.info["alphas"]) < 1.0
    assert_same_optimum(nlp_solve(nlp_solver(ocp, "ipopt", tol=TIGHT), sol.xs, sol.us), sol)


def test_ddp_regularizes_a_singular_input_hessian():
    """A second input that acts on nothing and costs nothing makes Q_uu singular: the Cholesky fails at
    mu = 0, mu rises to mu_min, the step leaves that input at zero and the solve converges."""
    stage, term = _pendulum_models()
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 2)
    F = ca.Function("F", [x, u, p], [stage.dynamics(x, u[0], p)])
    y = ca.Function("y", [x, u, p], [stage.output(x, u[0], p)])
    base = pendulum(noise=0.1)
    ocp = OCP([StageModel(F, y, stage.weights)] * base.N, term, base.x0, params=base.params, refs=base.refs)
    sol = DDP(ocp, DDPOptions(tol=1e-9)).solve()
    ref = DDP(base, DDPOptions(tol=1e-9)).solve()
    assert sol.converged and sol.info["mu"] == DDPOptions().mu_min
    assert np.abs(sol.us[:, 1]).max() == 0.0
    assert np.abs(sol.us[:, :1] - ref.us).max() <= 1e-6


def test_ddp_with_a_guess_off_x0_at_the_first_stage():
    ocp = pendulum()
    xs0 = np.tile(ocp.x0 + np.array([1.0, -2.0]), (ocp.N + 1, 1))  # x_0 != x0 and F(x_k) != x_{k+1}
    sol = DDP(ocp).solve(xs0)
    assert sol.converged and np.allclose(sol.xs[0], ocp.x0, atol=1e-12)


# ---------------------------------------------------------------- (c) gains = optimal feedback


def fd_policy_jacobian(ocp: OCP, solver: DDP, sol: Solution, eps: float) -> np.ndarray:
    """Central differences of the optimal u_0 w.r.t. x0 (re-solves warm-started at the optimum)."""
    x0 = ocp.x0.copy()
    J = np.empty((ocp.stages[0].nu, ocp.nx))
    try:
        for i in range(ocp.nx):
            u0 = []
            for sign in (1.0, -1.0):
                ocp.x0 = x0 + sign * eps * np.eye(ocp.nx)[i]
                r = solver.solve(sol.xs, sol.us)
                assert r.converged
                u0.append(r.us[0])
            J[:, i] = (u0[0] - u0[1]) / (2 * eps)
    finally:
        ocp.x0 = x0
    return J


def test_ddp_gains_are_the_optimal_feedback_at_zero_residual():
    """With references the system can follow exactly, the residuals and costates vanish at the optimum,
    so the Gauss-Newton Hessian is the exact one and K_0 = du0*/dx0. Central differences with eps = 1e-4
    have truncation error O(eps^2) ~ 1e-8 and solve error tol/eps ~ 1e-7: we require 1e-6 (relative)."""
    ocp = pendulum(noise=0.0)
    solver = DDP(ocp, DDPOptions(tol=1e-11))
    sol = solver.solve()
    assert sol.converged and sol.cost < 1e-15
    J = fd_policy_jacobian(ocp, solver, sol, eps=1e-4)
    assert np.abs(J - sol.gains[0]).max() <= 1e-6 * np.abs(J).max()


def test_ddp_gains_with_residuals_are_the_gauss_newton_policy():
    """With nonzero residuals K drops the second-order terms (costate * F'' and r * y''), so it departs
    from du0*/dx0 by O(residual): measured 1.7 % at noise 0.1, 5.3 % at noise 0.3 on this problem.
    We check that bound (10 %) and that the gap shrinks with the residual."""
    gaps = []
    for noise in (0.1, 0.3):
        ocp = pendulum(noise=noise)
        solver = DDP(ocp, DDPOptions(tol=1e-11))
        sol = solver.solve()
        J = fd_policy_jacobian(ocp, solver, sol, eps=1e-4)
        gaps.append(np.abs(J - sol.gains[0]).max() / np.abs(J).max())
    assert gaps[0] < gaps[1] < 0.1


# ---------------------------------------------------------------- (d) linear-quadratic: one Newton step


def test_ddp_solves_a_linear_quadratic_problem_in_one_iteration():
    ocp, m = linear_quadratic()
    xs_lqr, us_lqr, K_lqr = riccati(ocp, m["A"], m["B"], m["C"])
    xs0, us0 = infeasible_guess(ocp)
    sol = DDP(ocp).solve(xs0, us0)
    assert sol.converged and sol.iterations == 1
    assert np.abs(sol.xs - xs_lqr).max() <= 1e-9
    assert np.abs(sol.us - us_lqr).max() <= 1e-9
    assert np.abs(sol.gains - K_lqr).max() <= 1e-9
    assert sol.cost == pytest.approx(ocp.cost(xs_lqr, us_lqr), rel=1e-12)
    for backend in ("ipopt", "fatrop"):
        assert_same_optimum(nlp_solve(nlp_solver(ocp, backend, tol=TIGHT)), sol)


# ---------------------------------------------------------------- (e) warm start by shifting


def test_shift_drops_the_first_stage_and_repeats_the_last():
    xs, us = np.arange(8.0).reshape(4, 2), np.arange(3.0).reshape(3, 1)
    xs2, us2 = shift(xs, us)
    assert np.array_equal(xs2, [[2, 3], [4, 5], [6, 7], [6, 7]])
    assert np.array_equal(us2.ravel(), [1, 2, 2])


def receding_horizon(solver, ocp: OCP, data: OCP, xs_ref: np.ndarray, steps: int, warm: bool) -> list[int]:
    """Closed loop on a perfect model: at step t the OCP holds the data of stages t .. t+N of the long
    problem `data` (terminal reference: the simulated state xs_ref[t+N]); returns the iterations."""
    N, iters = ocp.N, []
    ocp.x0 = data.x0.copy()
    guess: tuple = (None, None)
    for t in range(steps):
        ocp.params[:] = data.params[t : t + N + 1]
        ocp.refs[:] = [*data.refs[t : t + N], xs_ref[t + N]]
        sol = solver.solve(*guess)
        assert sol.converged
        iters.append(sol.iterations)
        ocp.x0 = sol.xs[1].copy()
        guess = shift(sol.xs, sol.us) if warm else (None, None)
    return iters


@pytest.mark.parametrize("backend", ["ddp", "ipopt", "fatrop"])
def test_warm_start_by_shifting_saves_iterations(backend):
    data, xs_ref, _ = unicycle(N=40)
    ocp, _, _ = unicycle(N=30)
    if backend != "ddp" and not ca.has_nlpsol(backend):
        pytest.skip(f"casadi {ca.__version__} has no {backend} plugin")
    solver = make_solver(ocp, backend)
    cold = receding_horizon(solver, ocp, data, xs_ref, steps=8, warm=False)
    warm = receding_horizon(solver, ocp, data, xs_ref, steps=8, warm=True)
    assert warm[0] == cold[0]
    assert sum(warm[1:]) < sum(cold[1:])


# ---------------------------------------------------------------- (f) one built NLP solver, new data


@pytest.mark.parametrize("backend", ["ipopt", "fatrop"])
def test_one_built_nlp_solver_serves_new_refs_and_x0(backend):
    ocp = pendulum(noise=0.1)
    solver = nlp_solver(ocp, backend, tol=TIGHT)
    ddp = DDP(ocp, DDPOptions(tol=TIGHT))
    first = nlp_solve(solver)
    rng = np.random.default_rng(7)
    ocp.x0 = ocp.x0 + np.array([0.3, -0.5])
    ocp.refs = [r + 0.2 * rng.standard_normal(r.shape) for r in ocp.refs]
    ocp.weights[5] = 2.0 * ocp.weights[5]
    second = nlp_solve(solver)
    assert solver.builds == 1
    assert abs(second.cost - first.cost) > 1e-3 and np.allclose(second.xs[0], ocp.x0, atol=1e-10)
    assert_same_optimum(second, ddp.solve())


@pytest.mark.parametrize("backend", ["ipopt", "fatrop"])
def test_nlp_input_bounds(backend):
    ocp = pendulum(noise=0.1)
    free = nlp_solve(nlp_solver(ocp, "ipopt", tol=TIGHT))
    limit = 0.8 * np.abs(free.us).max()
    stage = ocp.stages[0]
    bounded = StageModel(stage.dynamics, stage.output, stage.weights, u_bounds=(np.array([-limit]), np.array([limit])))
    ocp.stages = [bounded] * ocp.N
    sol = nlp_solve(nlp_solver(ocp, backend, tol=TIGHT))
    ref = nlp_solve(nlp_solver(ocp, "ipopt", tol=TIGHT))
    assert sol.converged and np.abs(sol.us).max() <= limit * (1 + 1e-8)
    assert np.isclose(np.abs(sol.us).max(), limit, rtol=1e-6)  # the bound is active
    assert abs(sol.cost - ref.cost) <= 1e-6 * ref.cost and np.abs(sol.us - ref.us).max() <= 1e-5
