"""An hmpc `OCP` as a multiple-shooting NLP solved by CasADi `nlpsol` (back-ends "ipopt" and "fatrop").

Decision variables w = (x_0, u_0, x_1, u_1, ..., x_N); constraints, stage by stage,
g = (x_0 - x0, x_1 - F_0(x_0, u_0, p_0), ..., x_N - F_{N-1}(...)) = 0: the order and the sign
(x_{k+1} - F, not F - x_{k+1}) that FATROP's structure detection needs (`structure_detection="auto"`
with every constraint flagged as an equality; with the other sign it stops with "gap-closing
constraints must be like this: x_{k+1}-F(xk,uk)"). Cost: sum_k 1/2 |w_k * (y_k - r_k)|^2, as
`OCP.cost`. The OCP's data (x0, params, refs, weights) are NLP parameters, so one built solver
serves every solve of an MPC; the models' x/u box bounds become variable bounds. The graph is MX
with one call node per stage (compact to build); `expand=True` (default) turns it into SX inside
nlpsol, which evaluates faster (measured about 2x on small models).

Hessian: "exact" (default; the Lagrangian Hessian by AD) or, for Ipopt only, "gauss-newton"
(J_r' J_r of the stacked residuals passed as nlpsol's `hess_lag`, constraint curvature dropped:
cheaper and convex, same optimum, linear convergence on large-residual problems). CasADi's FATROP
interface has no `hess_lag` option. All solver output is off unless `verbose`; the default
settings are max_iter 500, tol 1e-8 (the back-end's own `tol`), print_level 0.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hmpc.ocp import OCP, Solution

BACKENDS = ("ipopt", "fatrop")


@dataclass
class NLPOptions:
    """Settings of `NLPSolver`; `plugin_options` are merged into the back-end's own dict (e.g. {"mu_init": 0.1})."""

    max_iter: int = 500
    tol: float = 1e-8
    hessian: str = "exact"  # "exact" | "gauss-newton"
    expand: bool = True
    verbose: bool = False
    plugin_options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class _Transcription:
    """The symbolic NLP and the fixed numeric data of its structure."""

    nlp: dict  # x, p, f, g
    lbw: np.ndarray
    ubw: np.ndarray
    ng: int
    residuals: ca.MX  # all weighted residuals stacked, for a Gauss-Newton Hessian


def _box(bounds: tuple[np.ndarray, np.ndarray] | None, n: int) -> tuple[np.ndarray, np.ndarray]:
    if bounds is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    return np.broadcast_to(np.asarray(bounds[0], float), (n,)), np.broadcast_to(np.asarray(bounds[1], float), (n,))


def transcribe(ocp: OCP) -> _Transcription:
    """The multiple-shooting NLP of `ocp` with variables and constraints ordered stage by stage."""
    N, nx = ocp.N, ocp.nx
    x = [ca.MX.sym(f"x{k}", nx) for k in range(N + 1)]
    u = [ca.MX.sym(f"u{k}", s.nu) for k, s in enumerate(ocp.stages)]
    x0 = ca.MX.sym("x0", nx)
    models = [*ocp.stages, ocp.terminal]
    par = [ca.MX.sym(f"p{k}", m.npar) for k, m in enumerate(models)]
    ref = [ca.MX.sym(f"r{k}", m.ny) for k, m in enumerate(models)]
    wgt = [ca.MX.sym(f"w{k}", m.ny) for k, m in enumerate(models)]
    w, lb, ub, g, res = [], [], [], [x[0] - x0], []
    for k, s in enumerate(ocp.stages):
        w += [x[k], u[k]]
        for lo, hi in (_box(s.x_bounds, nx), _box(s.u_bounds, s.nu)):
            lb.append(lo)
            ub.append(hi)
        g.append(x[k + 1] - s.dynamics(x[k], u[k], par[k]))  # FATROP requires this sign
        res.append(wgt[k] * (s.output(x[k], u[k], par[k]) - ref[k]))
    w.append(x[N])
    lo, hi = _box(ocp.terminal.x_bounds, nx)
    lb.append(lo)
    ub.append(hi)
    res.append(wgt[N] * (ocp.terminal.output(x[N], par[N]) - ref[N]))
    r = ca.vertcat(*res)
    p = ca.vertcat(x0, *[ca.vertcat(par[k], ref[k], wgt[k]) for k in range(N + 1)])
    nlp = {"x": ca.vertcat(*w), "p": p, "f": 0.5 * ca.sumsqr(r), "g": ca.vertcat(*g)}
    return _Transcription(nlp, np.concatenate(lb), np.concatenate(ub), (N + 1) * nx, r)


def parameters(ocp: OCP) -> np.ndarray:
    """The NLP parameter vector of the OCP's current data (the order of `transcribe`)."""
    data = [np.r_[ocp.params[k], ocp.refs[k], ocp.weights[k]] for k in range(ocp.N + 1)]
    return np.concatenate([np.asarray(ocp.x0, float), *data])


def _gauss_newton_hessian(t: _Transcription) -> ca.Function:
    """hess_lag(x, p, lam_f, lam_g) = lam_f * J_r' J_r (upper triangle), the Gauss-Newton Hessian."""
    w, p = t.nlp["x"], t.nlp["p"]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", t.ng)
    J = ca.jacobian(t.residuals, w)
    return ca.Function(
        "nlp_hess_l",
        [w, p, lam_f, lam_g],
        [ca.triu(lam_f * ca.mtimes(J.T, J))],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )


def _plugin_options(backend: str, o: NLPOptions, max_iter: int, tol: float, ng: int) -> dict:
    """nlpsol options for a back-end: common settings, then the back-end's own dict."""
    common = {"max_iter": max_iter, "tol": tol, "print_level": 5 if o.verbose else 0}
    if backend == "ipopt":
        plugin = {**common, "sb": "yes"}
        extra = {}
    else:
        plugin = common
        extra = {"structure_detection": "auto", "equality": [True] * ng}
    return {"expand": o.expand, "print_time": o.verbose, backend: {**plugin, **o.plugin_options}, **extra}


class NLPSolver:
    """Multiple-shooting NLP of an `OCP` through casadi.nlpsol; built once, solved with the OCP's current data."""

    def __init__(self, ocp: OCP, backend: str = "ipopt", options: NLPOptions | None = None) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"NLPSolver: backend must be one of {BACKENDS}, not {backend!r}")
        if not ca.has_nlpsol(backend):
            raise RuntimeError(f"NLPSolver: this casadi has no {backend!r} plugin")
        nus = {s.nu for s in ocp.stages}
        if len(nus) != 1:
            raise ValueError("NLPSolver: every stage must have the same input size")
        self.ocp, self.backend = ocp, backend
        self.options = options or NLPOptions()
        if self.options.hessian not in ("exact", "gauss-newton"):
            raise ValueError(f"NLPSolver: unknown hessian {self.options.hessian!r}")
        if self.options.hessian == "gauss-newton" and backend != "ipopt":
            raise ValueError("NLPSolver: a Gauss-Newton Hessian is available with ipopt only (no hess_lag in fatrop)")
        self.nx, self.nu = ocp.nx, nus.pop()
        self._t = transcribe(ocp)
        self._solvers: dict[tuple[int, float], ca.Function] = {}
        self.builds = 0  # how many nlpsol instances were built (one per (max_iter, tol))

    def _solver(self, max_iter: int, tol: float) -> ca.Function:
        key = (max_iter, tol)
        if key not in self._solvers:
            opts = _plugin_options(self.backend, self.options, max_iter, tol, self._t.ng)
            if self.options.hessian == "gauss-newton":
                opts["hess_lag"] = _gauss_newton_hessian(self._t)
            self._solvers[key] = ca.nlpsol(f"hmpc_{self.backend}", self.backend, self._t.nlp, opts)
            self.builds += 1
        return self._solvers[key]

    def _pack(self, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        return np.concatenate([np.concatenate([xs[:-1], us], axis=1).ravel(), xs[-1]])

    def _unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nx, N = self.nx, self.ocp.N
        z = w[: N * (nx + self.nu)].reshape(N, nx + self.nu)
        return np.vstack([z[:, :nx], w[None, N * (nx + self.nu) :]]), z[:, nx:].copy()

    def solve(self, xs_init=None, us_init=None, max_iter: int | None = None, tol: float | None = None) -> Solution:
        """Solve with the OCP's current data from (xs_init, us_init) (default: every state x0, every input 0)."""
        ocp, o = self.ocp, self.options
        xs = np.tile(np.asarray(ocp.x0, float), (ocp.N + 1, 1)) if xs_init is None else np.asarray(xs_init, float)
        us = np.zeros((ocp.N, self.nu)) if us_init is None else np.asarray(us_init, float)
        solver = self._solver(o.max_iter if max_iter is None else max_iter, o.tol if tol is None else tol)
        t0 = time.perf_counter()
        out = solver(
            x0=self._pack(xs.reshape(ocp.N + 1, self.nx), us.reshape(ocp.N, self.nu)),
            p=parameters(ocp),
            lbx=self._t.lbw,
            ubx=self._t.ubw,
            lbg=0.0,
            ubg=0.0,
        )
        elapsed = time.perf_counter() - t0
        stats = solver.stats()
        xs, us = self._unpack(np.asarray(out["x"]).ravel())
        return Solution(
            xs=xs,
            us=us,
            cost=float(out["f"]),
            iterations=int(stats.get("iter_count", -1)),
            max_defect=float(np.max(np.abs(np.asarray(out["g"])), initial=0.0)),
            converged=bool(stats.get("success", False)),
            solver=self.backend,
            time_s=elapsed,
            info={"return_status": stats.get("return_status"), "lam_g": np.asarray(out["lam_g"]).ravel()},
        )
