"""`hmpc bench peers`: hmpc's C DDP against Crocoddyl's SolverDDP and SolverFDDP (C++), on problems both state.

The problems, each stated once as an `hmpc.ocp.OCP` and once as a Crocoddyl shooting problem of the same cost:

* **unicycle-N** (N = 20, 100, 1000): Crocoddyl's own `ActionModelUnicycle` (x = (x, y, θ), u = (v, ω), dt = 0.1 s,
  cost 1/2 |(10 x, u)|², terminal 1/2 |10 x|²) from x0 = (-1, -1, 1);
* **dense-lq**: a linear-quadratic problem of the WB-MPC's size (nx 76, nu 44, N 10) whose matrices are dense: random
  dynamics x+ = A x + B u + f, and a stage cost 1/2 |L (x, u) − r|² with a dense square L (Crocoddyl's
  `ActionModelLQR` gets its expansion: Q, R, N = LᵀL's blocks, q, r = −Lᵀr's; the terminal the same model's
  1/2 xᵀQx + qᵀx, ours 1/2 |M x − r_N|² with MᵀM = Q).

Each solver starts from the same guess (x0 held, u = 0), runs to its own convergence (hmpc: |Q_u|∞ and the defects
≤ 1e-9; Crocoddyl: its stopping criterion ≤ 1e-12) on one thread, and is timed over `repeat` solves after one
warm-up (medians and maxima). The optimum is checked to be the same: the states within 1e-6 and the costs within 1e-7
relative, less the constant the two statements of the cost differ by (dense-lq: 1/2 |r|² a stage and 1/2 |r_N|²).
The dense LQ's flop count of one Riccati pass (the Gauss-Newton products LᵀL, Aᵀ V A, Bᵀ V A, Bᵀ V B, the
Cholesky of Q_uu, the gains and the value update) against numpy's GEMM rate on a 76 × 76 product gives the flop
bound: the time a pass would take at that rate. Targets (issue 14): hmpc at most 0.5 x Crocoddyl's time on each
problem, and the dense LQ within 2 x its flop bound.

Crocoddyl is an optional extra (`pip install -e '.[peers]'`); without it the command exits 2 saying so.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hmpc.errors import InputError
from hmpc.ocp import OCP, StageModel, TerminalModel
from hmpc.solvers import DDPOptions, make_solver

UNICYCLE_DT = 0.1  # s
UNICYCLE_X0 = (-1.0, -1.0, 1.0)
UNICYCLE_WEIGHTS = (10.0, 1.0)  # Crocoddyl's ActionModelUnicycle: state, input
LQ_SIZE = (76, 44, 10)  # nx, nu, N: the WB-MPC's
SEED = 14
TOL = 1e-9  # hmpc's |Q_u|_inf and defect tolerance
CROCODDYL_TH_STOP = 1e-12  # Crocoddyl's stopping criterion (squared gradient norms)
STATE_TOL, COST_RTOL = 1e-6, 1e-7  # the same optimum
RATIO_TARGET, FLOP_TARGET = 0.5, 2.0
MAX_ITER = 200


@dataclass
class PeerProblem:
    """One problem in both statements: our OCP, a builder of Crocoddyl's (its `crocoddyl` module -> shooting
    problem), the constant by which our cost exceeds Crocoddyl's, and the flops of one dense Riccati pass (None
    where not counted)."""

    name: str
    ocp: OCP
    crocoddyl: Callable[[object], object]
    cost_offset: float = 0.0
    flops: float | None = None


def unicycle(n: int) -> PeerProblem:
    """Crocoddyl's unicycle over n stages (module docstring)."""
    x, u, p = ca.SX.sym("x", 3), ca.SX.sym("u", 2), ca.SX.sym("p", 0)
    dt = UNICYCLE_DT
    step = ca.vertcat(x[0] + ca.cos(x[2]) * u[0] * dt, x[1] + ca.sin(x[2]) * u[0] * dt, x[2] + u[1] * dt)
    wx, wu = UNICYCLE_WEIGHTS
    stage = StageModel(ca.Function("unicycle", [x, u, p], [step]), ca.Function("unicycle_y", [x, u, p],
                                                                               [ca.vertcat(x, u)]),
                       np.array([wx] * 3 + [wu] * 2))
    terminal = TerminalModel(ca.Function("unicycle_terminal", [x, p], [x]), np.full(3, wx))
    x0 = np.array(UNICYCLE_X0)
    ocp = OCP([stage] * n, terminal, x0, [np.zeros(0)] * (n + 1), [np.zeros(5)] * n + [np.zeros(3)])

    def peer(croc):
        model = croc.ActionModelUnicycle()
        model.costWeights = np.array(UNICYCLE_WEIGHTS)
        return croc.ShootingProblem(x0.copy(), [model] * n, model)

    return PeerProblem(f"unicycle-{n}", ocp, peer)


def dense_lq(nx: int = LQ_SIZE[0], nu: int = LQ_SIZE[1], n: int = LQ_SIZE[2], seed: int = SEED) -> PeerProblem:
    """A dense linear-quadratic problem (module docstring), seeded."""
    rng = np.random.default_rng(seed)
    nz = nx + nu
    a = np.eye(nx) + 0.3 * rng.normal(size=(nx, nx)) / np.sqrt(nx)
    b = rng.normal(size=(nx, nu)) / np.sqrt(nx)
    f = 0.1 * rng.normal(size=nx)
    lmat = np.eye(nz) + rng.normal(size=(nz, nz)) / np.sqrt(nz)
    ref = rng.normal(size=nz)
    hess, grad = lmat.T @ lmat, -lmat.T @ ref
    q_xx, q = hess[:nx, :nx], grad[:nx]
    m = np.linalg.cholesky(q_xx).T  # mᵀm = q_xx
    ref_n = np.linalg.solve(m.T, -q)
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", 0)
    stage = StageModel(ca.Function("lq", [x, u, p], [ca.mtimes(ca.DM(a), x) + ca.mtimes(ca.DM(b), u) + ca.DM(f)]),
                       ca.Function("lq_y", [x, u, p], [ca.mtimes(ca.DM(lmat), ca.vertcat(x, u))]), np.ones(nz))
    terminal = TerminalModel(ca.Function("lq_terminal", [x, p], [ca.mtimes(ca.DM(m), x)]), np.ones(nx))
    x0 = rng.normal(size=nx)
    ocp = OCP([stage] * n, terminal, x0, [np.zeros(0)] * (n + 1), [ref.copy() for _ in range(n)] + [ref_n])

    def peer(croc):
        model = croc.ActionModelLQR(a, b, q_xx, hess[nx:, nx:], hess[:nx, nx:], f, q, grad[nx:])
        return croc.ShootingProblem(x0.copy(), [model] * n, model)

    offset = 0.5 * n * float(ref @ ref) + 0.5 * float(ref_n @ ref_n)
    return PeerProblem(f"dense-lq-{nx}x{nu}x{n}", ocp, peer, offset, riccati_flops(nx, nu, nz, n))


def riccati_flops(nx: int, nu: int, ny: int, n: int) -> float:
    """Flops of one dense Gauss-Newton Riccati pass over n stages (output ny, Jacobian dense in z = (x, u)): LᵀL
    (2 ny nz²), V A and Aᵀ(V A) (4 nx³), Bᵀ(V A) (2 nu nx²), V B and Bᵀ(V B) (2 nx² nu + 2 nu² nx), the Cholesky
    of Q_uu (nu³/3), the gains K = Q_uu⁻¹ Q_ux (2 nu² nx) and V = Q_xx − Q_xu K (2 nx² nu)."""
    nz = nx + nu
    per_stage = (2 * ny * nz**2 + 4 * nx**3 + 2 * nu * nx**2 + 2 * nx**2 * nu + 2 * nu**2 * nx + nu**3 / 3
                 + 2 * nu**2 * nx + 2 * nx**2 * nu)
    return float(n * per_stage)


def gemm_gflops(size: int = LQ_SIZE[0], repeat: int = 2000) -> float:
    """numpy's rate [GFLOP/s] on a size x size matrix product (2 size³ flops), the best of 5 runs of `repeat`."""
    rng = np.random.default_rng(0)
    a, b, out = rng.normal(size=(size, size)), rng.normal(size=(size, size)), np.empty((size, size))
    best = np.inf
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeat):
            np.matmul(a, b, out=out)
        best = min(best, (time.perf_counter() - start) / repeat)
    return 2.0 * size**3 / best / 1e9


def _timed(solve: Callable[[], tuple], repeat: int) -> dict:
    """Median and max [ms] of `repeat` calls of solve() -> (xs, cost, iterations, converged), after one warm-up."""
    solve()
    times, out = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        out = solve()
        times.append(1e3 * (time.perf_counter() - start))
    xs, cost, iterations, converged = out
    return {"median_ms": float(np.median(times)), "max_ms": float(np.max(times)), "iterations": int(iterations),
            "cost": float(cost), "converged": bool(converged), "xs": np.asarray(xs)}


def _ours(problem: PeerProblem, repeat: int) -> dict:
    ocp = problem.ocp
    solver = make_solver(ocp, "cddp", DDPOptions(max_iter=MAX_ITER, tol=TOL))
    xs0, us0 = np.tile(ocp.x0, (ocp.N + 1, 1)), np.zeros((ocp.N, ocp.stages[0].nu))

    def solve():
        sol = solver.solve(xs0, us0, max_iter=MAX_ITER, tol=TOL)
        return sol.xs, sol.cost, sol.iterations, sol.converged

    return _timed(solve, repeat)


def _peer(croc, problem: PeerProblem, kind: str, repeat: int) -> dict:
    shooting = problem.crocoddyl(croc)
    shooting.nthreads = 1
    solver = getattr(croc, kind)(shooting)
    solver.th_stop = CROCODDYL_TH_STOP
    ocp = problem.ocp
    xs0 = [ocp.x0.copy() for _ in range(ocp.N + 1)]
    us0 = [np.zeros(ocp.stages[0].nu) for _ in range(ocp.N)]

    def solve():
        converged = solver.solve(xs0, us0, MAX_ITER, False)
        return np.array(solver.xs), solver.cost, solver.iter, converged

    return _timed(solve, repeat)


def problems() -> list[PeerProblem]:
    """The problems of the bench (module docstring)."""
    return [unicycle(20), unicycle(100), unicycle(1000), dense_lq()]


def import_crocoddyl():
    """Crocoddyl's module, or InputError (exit 2) saying how to install the optional extra."""
    try:
        import crocoddyl
    except ImportError:
        raise InputError(None, "hmpc bench peers needs Crocoddyl, an optional extra: pip install -e '.[peers]'") \
            from None
    return crocoddyl


def bench_peers(repeat: int = 20, only: list[PeerProblem] | None = None) -> dict:
    """Time hmpc's C DDP and Crocoddyl's SolverDDP and SolverFDDP on `only` (default `problems()`); the figures
    and whether the targets hold (module docstring)."""
    croc = import_crocoddyl()
    rate = gemm_gflops()
    rows = []
    for problem in only or problems():
        n_repeat = max(3, repeat // 10) if problem.ocp.N >= 1000 else repeat
        ours = _ours(problem, n_repeat)
        row = {"problem": problem.name, "nx": problem.ocp.stages[0].nx, "nu": problem.ocp.stages[0].nu,
               "N": problem.ocp.N, "repeat": n_repeat, "hmpc": ours}
        for kind in ("SolverDDP", "SolverFDDP"):
            peer = _peer(croc, problem, kind, n_repeat)
            peer["same_optimum"] = bool(
                np.abs(peer["xs"] - ours["xs"]).max() <= STATE_TOL
                and abs(ours["cost"] - problem.cost_offset - peer["cost"]) <= COST_RTOL * max(1.0, abs(peer["cost"])))
            peer["ratio"] = ours["median_ms"] / peer["median_ms"]
            row[kind] = peer
        if problem.flops is not None:
            row["flops_per_pass"] = problem.flops
            row["flop_bound_ms"] = 1e3 * problem.flops / (rate * 1e9)
            row["ms_per_iteration"] = ours["median_ms"] / max(ours["iterations"], 1)
            row["to_flop_bound"] = row["ms_per_iteration"] / row["flop_bound_ms"]
        rows.append(row)
    for row in rows:
        for key in ("hmpc", "SolverDDP", "SolverFDDP"):
            row[key].pop("xs")
    passed_ratio = all(r[k]["ratio"] <= RATIO_TARGET for r in rows for k in ("SolverDDP", "SolverFDDP"))
    passed_flops = all(r["to_flop_bound"] <= FLOP_TARGET for r in rows if "to_flop_bound" in r)
    same = all(r[k]["same_optimum"] and r[k]["converged"] and r["hmpc"]["converged"] for r in rows
               for k in ("SolverDDP", "SolverFDDP"))
    return {"crocoddyl": getattr(croc, "__version__", "unknown"), "gemm_gflops": rate, "problems": rows,
            "targets": {"ratio": RATIO_TARGET, "flop_bound": FLOP_TARGET},
            "same_optimum": same, "ratio_target_met": passed_ratio, "flop_target_met": passed_flops}


def peers_text(result: dict) -> str:
    """The table of `bench_peers` for a terminal."""
    lines = [f"hmpc cddp against Crocoddyl {result['crocoddyl']} (C++, one thread); medians over the repeats [ms]",
             f"{'problem':<22}{'hmpc':>9}{'DDP':>9}{'FDDP':>9}{'its':>10}  ratio DDP/FDDP  same optimum"]
    for r in result["problems"]:
        h, d, f = r["hmpc"], r["SolverDDP"], r["SolverFDDP"]
        its = f"{h['iterations']}/{d['iterations']}/{f['iterations']}"
        lines.append(f"{r['problem']:<22}{h['median_ms']:>9.3f}{d['median_ms']:>9.3f}{f['median_ms']:>9.3f}"
                     f"{its:>10}  {d['ratio']:>5.2f} / {f['ratio']:<5.2f}   "
                     f"{'yes' if d['same_optimum'] and f['same_optimum'] else 'NO'}")
    for r in result["problems"]:
        if "flop_bound_ms" in r:
            lines.append(f"{r['problem']}: {r['flops_per_pass'] / 1e6:.1f} Mflop a Riccati pass, "
                         f"{r['flop_bound_ms']:.3f} ms at numpy's {result['gemm_gflops']:.1f} GFLOP/s; hmpc "
                         f"{r['ms_per_iteration']:.3f} ms an iteration = {r['to_flop_bound']:.2f} x the bound")
    t = result["targets"]
    met = "met" if result["ratio_target_met"] else "NOT met"
    lines.append(f"targets: hmpc <= {t['ratio']:g} x Crocoddyl on each: {met}; dense LQ within "
                 f"{t['flop_bound']:g} x the flop bound: "
                 f"{'met' if result['flop_target_met'] else 'NOT met'}; the same optimum: "
                 f"{'yes' if result['same_optimum'] else 'NO'}")
    return "\n".join(lines)
