"""An hmpc `OCP` as a multiple-shooting NLP solved by CasADi `nlpsol` (back-ends "ipopt" and "fatrop").

Decision variables w = (x_0, u_0, x_1, u_1, ..., x_N); constraints, stage by stage,
g = (x_0 - x0, x_1 - F_0(x_0, u_0, p_0), h_0(x_0, u_0, p_0), x_2 - F_1(...), h_1, ..., x_N - F_{N-1}(...),
h_{N-1}, h_N(x_N, p_N)): the gaps = 0, and each model's `Constraint` rows h_k in [lower_k, upper_k] (where it
has one) right after the gap that leaves its stage. That is the order and the sign (x_{k+1} - F, not
F - x_{k+1}) that FATROP's structure detection needs (`structure_detection="auto"`, the gaps and the rows with
lower == upper flagged as equalities): with the other sign it stops with "gap-closing constraints must be like
this: x_{k+1}-F(xk,uk)", and with h_k before the gap it fails too (CasADi documents the order [gap0 lincon0
gap1 lincon1 ...]). The multipliers of the rows h_k are lam_g's (CasADi's sign: > 0 at an active upper bound,
< 0 at a lower one). Cost: sum_k 1/2 |w_k * (y_k - r_k)|^2, as `OCP.cost`. The OCP's data (x0, params, refs,
weights) are NLP parameters, so one built solver serves every solve of an MPC; the models' x/u box bounds
become variable bounds, read at every solve (so stage models that differ only in their bounds share one
solver). The graph is MX with one call node per stage (compact to build); `expand=True` (default) turns it
into SX inside nlpsol, which evaluates faster (measured about 2x on small models).

Hessian: "exact" (default; the Lagrangian Hessian by AD) or, for Ipopt only, "gauss-newton"
(J_r' J_r of the stacked residuals passed as nlpsol's `hess_lag`, constraint curvature dropped:
cheaper and convex, same optimum, linear convergence on large-residual problems). CasADi's FATROP
interface has no `hess_lag` option. All solver output is off unless `verbose`; the default
settings are max_iter 500, tol 1e-8 (the back-end's own `tol`), print_level 0.

Callbacks (hmpc.solvers.callbacks) are served by an nlpsol instance of their own, built on the first solve
with callbacks: Ipopt's with CasADi's `iteration_callback`; FATROP's with print_level 5, whose iteration table
is read, while it solves, from what it writes to sys.stdout (its output is not shown unless it would be
without callbacks; other threads' output, and the callbacks', pass through).

Two measured FATROP properties (casadi 3.8.2, FATROP 1.1.8): a solve starts from internal state that the
previous solve of the same nlpsol instance left (on tests/test_solver_protocol.py's pendulum, 13 iterations
against 14 for a first solve), and max_iter = m >= 1 stops after m + 1 iterations (0: after none).
"""

from __future__ import annotations

import copy
import string
import sys
import threading
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hmpc.ocp import OCP, Solution, StageModel, TerminalModel
from hmpc.solvers.base import Solver
from hmpc.solvers.callbacks import Reporter

# CasADi's nlpsol construction is not thread-safe: two for_thread twins building theirs at once segfaulted in a fresh
# process (tests/test_solver_protocol.py). Building is serialized; solves, each on its own instance, run in parallel.
_BUILD_LOCK = threading.Lock()

BACKENDS = ("ipopt", "fatrop")
FATROP_TABLE_LEVEL = 5  # the lowest FATROP print_level that prints its iteration table


@dataclass
class NLPOptions:
    """Settings of `NLPSolver`; `plugin_options` are merged into the back-end's own dict (e.g. {"mu_init": 0.1})."""

    max_iter: int = 500
    tol: float = 1e-8
    hessian: str = "exact"  # "exact" | "gauss-newton"
    expand: bool = True
    verbose: bool = False  # the back-end's own output (print_level 5)
    plugin_options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class _Transcription:
    """The symbolic NLP of an OCP's models."""

    nlp: dict  # x, p, f, g
    ng: int
    residuals: ca.MX  # all weighted residuals stacked, for a Gauss-Newton Hessian
    lbg: np.ndarray  # (ng,) bounds of g: 0 for the gaps, the constraints' bounds for their rows
    ubg: np.ndarray
    rows: list  # N+1: the rows of g (a slice) of each model's constraint, None without one

    @property
    def gaps(self) -> np.ndarray:
        """(ng,) True at the rows of g that are x_0 - x0 or a gap, False at the constraints' rows."""
        mask = np.ones(self.ng, dtype=bool)
        for rows in self.rows:
            if rows is not None:
                mask[rows] = False
        return mask

    def violation(self, g: np.ndarray) -> float:
        """max over the constraints' rows of g of the distance to their bounds (0: none)."""
        gaps = self.gaps
        return float(np.max(np.maximum(self.lbg - g, g - self.ubg)[~gaps], initial=0.0))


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
    w, g, res = [], [x[0] - x0], []
    bounds, rows, ng = [(np.zeros(nx), np.zeros(nx))], [], nx

    def constrain(model: StageModel | TerminalModel, *args: ca.MX) -> None:
        """The rows of the model's constraint at args, if it has one."""
        nonlocal ng
        c = model.constraint
        rows.append(None if c is None else slice(ng, ng + c.nc))
        if c is not None:
            g.append(c.function(*args))
            bounds.append((c.lower, c.upper))
            ng += c.nc

    for k, s in enumerate(ocp.stages):
        w += [x[k], u[k]]
        g.append(x[k + 1] - s.dynamics(x[k], u[k], par[k]))  # FATROP requires this sign
        bounds.append((np.zeros(nx), np.zeros(nx)))
        ng += nx
        constrain(s, x[k], u[k], par[k])
        res.append(wgt[k] * (s.output(x[k], u[k], par[k]) - ref[k]))
    w.append(x[N])
    constrain(ocp.terminal, x[N], par[N])
    res.append(wgt[N] * (ocp.terminal.output(x[N], par[N]) - ref[N]))
    r = ca.vertcat(*res)
    p = ca.vertcat(x0, *[ca.vertcat(par[k], ref[k], wgt[k]) for k in range(N + 1)])
    nlp = {"x": ca.vertcat(*w), "p": p, "f": 0.5 * ca.sumsqr(r), "g": ca.vertcat(*g)}
    lbg, ubg = (np.concatenate([b[i] for b in bounds]) for i in (0, 1))
    return _Transcription(nlp, ng, r, lbg, ubg, rows)


def variable_bounds(ocp: OCP) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (lbw, ubw) of the NLP variables (the order of `transcribe`): the x/u boxes of the OCP's models."""
    lb, ub = [], []
    for s in ocp.stages:
        for lo, hi in (_box(s.x_bounds, ocp.nx), _box(s.u_bounds, s.nu)):
            lb.append(lo)
            ub.append(hi)
    lo, hi = _box(ocp.terminal.x_bounds, ocp.nx)
    return np.concatenate([*lb, lo]), np.concatenate([*ub, hi])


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


def _plugin_options(backend: str, o: NLPOptions, max_iter: int, tol: float, t: _Transcription) -> dict:
    """nlpsol options for a back-end: common settings, then the back-end's own dict."""
    common = {"max_iter": max_iter, "tol": tol, "print_level": 5 if o.verbose else 0}
    if backend == "ipopt":
        plugin = {**common, "sb": "yes"}
        extra = {}
    else:
        plugin = common
        extra = {"structure_detection": "auto", "equality": (t.lbg == t.ubg).tolist()}
    return {"expand": o.expand, "print_time": o.verbose, backend: {**plugin, **o.plugin_options}, **extra}


# ---------------------------------------------------------------- per-iteration figures of the back-ends


class _IpoptIterations(ca.Callback):
    """CasADi's `iteration_callback` of an Ipopt instance (Ipopt's intermediate callback, once per iteration): the
    iterate's cost and max |g| exactly, and from the solver's statistics of that iteration its dual infeasibility,
    primal step and regularization, to the reporter of the running solve."""

    def __init__(self, t: _Transcription) -> None:
        ca.Callback.__init__(self)
        nw, n_p = t.nlp["x"].numel(), t.nlp["p"].numel()
        self._sizes = {"x": nw, "f": 1, "g": t.ng, "lam_x": nw, "lam_g": t.ng, "lam_p": n_p}
        self._t, self._gaps, self._constrained = t, t.gaps, not t.gaps.all()
        self.solver: ca.Function | None = None  # the nlpsol instance it observes
        self.report: Reporter | None = None  # set for the duration of a solve
        self.construct("hmpc_ipopt_iterations", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._sizes[ca.nlpsol_out(i)], 1)

    def eval(self, arg: list) -> list:
        if self.report is not None and self.solver is not None:
            stats = self.solver.stats()["iterations"]
            g = arg[2].full().ravel()
            defect = float(np.abs(g[self._gaps]).max(initial=0.0))
            violation = self._t.violation(g) if self._constrained else float("nan")
            self.report(len(stats["obj"]) - 1, float(arg[1]), defect, stats["inf_du"][-1], stats["alpha_pr"][-1],
                        stats["regularization_size"][-1], violation)
        return [0]


_STDOUT = threading.Lock()  # one FATROP table read at a time (it swaps sys.stdout)


class _FatropTable:
    """sys.stdout for the duration of a FATROP solve with callbacks: the rows of FATROP's iteration table (iter,
    objective, inf_pr, inf_du, lg(mu), ||d||, lg(rg), alpha_du, alpha_pr, ls) go to the reporter as FATROP writes
    them; FATROP's text goes on to the real stdout only if `forward`; other threads' writes, and the callbacks'
    own, go there unchanged."""

    def __init__(self, report: Reporter, forward: bool, constrained: bool) -> None:
        self._report, self._forward, self._constrained = report, forward, constrained
        self._thread = threading.get_ident()
        self._line, self._in_callback = "", False
        self._real = sys.stdout

    def __getattr__(self, name: str):
        return getattr(self._real, name)  # encoding, isatty, ...: the real stream's

    def __enter__(self) -> _FatropTable:
        _STDOUT.acquire()
        self._real, sys.stdout = sys.stdout, self
        return self

    def __exit__(self, *exc) -> None:
        sys.stdout = self._real
        _STDOUT.release()
        self._row(self._line)

    def write(self, text: str) -> int:
        if threading.get_ident() != self._thread or self._in_callback:
            return self._real.write(text)
        if self._forward:
            self._real.write(text)
        self._line += text
        while "\n" in self._line:
            line, self._line = self._line.split("\n", 1)
            self._row(line)
        return len(text)

    def flush(self) -> None:
        self._real.flush()

    def _row(self, line: str) -> None:
        """Report `line` if it is a row of the iteration table (restoration rows end their number in r)."""
        cols = line.split()
        if len(cols) != 10 or not cols[0].rstrip("r").isdigit():
            return
        try:
            cost, inf_pr, inf_du = map(float, cols[1:4])
            reg = 0.0 if cols[6] == "-" else 10.0 ** float(cols[6])
            step = float(cols[8].rstrip(string.ascii_letters))  # the letter: the kind of step
        except ValueError:
            return
        self._in_callback = True
        try:
            self._report(int(cols[0].rstrip("r")), cost, inf_pr, inf_du, step, reg,
                         inf_pr if self._constrained else float("nan"))
        finally:
            self._in_callback = False


# ---------------------------------------------------------------- the solver


class NLPSolver(Solver):
    """Multiple-shooting NLP of an `OCP` through casadi.nlpsol (the `Solver` protocol); built once, solved with the
    OCP's current data and bounds."""

    prints_iterations = False  # options.verbose: the back-end's own output

    def __init__(self, ocp: OCP, backend: str = "ipopt", options: NLPOptions | None = None) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"NLPSolver: backend must be one of {BACKENDS}, not {backend!r}")
        if not ca.has_nlpsol(backend):
            raise RuntimeError(f"NLPSolver: this casadi has no {backend!r} plugin")
        super().__init__(ocp)
        self.backend = backend
        self.options = options or NLPOptions()
        if self.options.hessian not in ("exact", "gauss-newton"):
            raise ValueError(f"NLPSolver: unknown hessian {self.options.hessian!r}")
        if self.options.hessian == "gauss-newton" and backend != "ipopt":
            raise ValueError("NLPSolver: a Gauss-Newton Hessian is available with ipopt only (no hess_lag in fatrop)")
        self._t = transcribe(ocp)
        self._solvers: dict[tuple[int, float, bool], ca.Function] = {}
        self._observers: dict[tuple[int, float, bool], _IpoptIterations] = {}  # kept alive with their instance
        self.builds = 0  # how many nlpsol instances were built (one per (max_iter, tol, with callbacks))

    @property
    def name(self) -> str:
        return self.backend

    def for_thread(self) -> NLPSolver:
        """A solver of this one's models for another thread: it shares the transcription (symbolic, read-only) and
        builds its own nlpsol instances (an instance's memory and back-end state are not shared)."""
        twin = copy.copy(self)
        twin._solvers, twin._observers, twin.builds = {}, {}, 0
        return twin

    def _forwards_output(self, max_iter: int, tol: float) -> bool:
        """Whether the back-end prints at the settings of a solve without callbacks."""
        return _plugin_options(self.backend, self.options, max_iter, tol, self._t)[self.backend]["print_level"] > 0

    def _solver(self, max_iter: int, tol: float, observed: bool) -> ca.Function:
        """The nlpsol instance of (max_iter, tol), with the iteration figures read for callbacks if `observed`."""
        key = (max_iter, tol, observed)
        if key not in self._solvers:
            opts = _plugin_options(self.backend, self.options, max_iter, tol, self._t)
            if self.options.hessian == "gauss-newton":
                opts["hess_lag"] = _gauss_newton_hessian(self._t)
            if observed and self.backend == "ipopt":
                opts["iteration_callback"] = self._observers[key] = _IpoptIterations(self._t)
            elif observed:
                plugin = opts[self.backend]
                plugin["print_level"] = max(plugin["print_level"], FATROP_TABLE_LEVEL)
            with _BUILD_LOCK:
                self._solvers[key] = ca.nlpsol(f"hmpc_{self.backend}", self.backend, self._t.nlp, opts)
            if key in self._observers:
                self._observers[key].solver = self._solvers[key]
            self.builds += 1
        return self._solvers[key]

    def _pack(self, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        return np.concatenate([np.concatenate([xs[:-1], us], axis=1).ravel(), xs[-1]])

    def _unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nx, N = self.nx, self.ocp.N
        z = w[: N * (nx + self.nu)].reshape(N, nx + self.nu)
        return np.vstack([z[:, :nx], w[None, N * (nx + self.nu) :]]), z[:, nx:].copy()

    def _call(self, key: tuple[int, float, bool], args: dict, report: Reporter) -> dict:
        """One call of the nlpsol instance `key` (`_solver`), its iterations reported to `report` if observed."""
        solver = self._solvers[key]
        if not key[2]:
            return solver(**args)
        if self.backend == "fatrop":
            with _FatropTable(report, self._forwards_output(*key[:2]), not self._t.gaps.all()):
                return solver(**args)
        observer = self._observers[key]
        observer.report = report
        try:
            return solver(**args)
        finally:
            observer.report = None

    def solve(self, xs_init=None, us_init=None, max_iter: int | None = None, tol: float | None = None) -> Solution:
        """Solve with the OCP's current data from (xs_init, us_init) (default: every state x0, every input 0)."""
        ocp = self._checked_ocp()
        max_iter, tol = self._limits(max_iter, tol)
        xs, us = self.initial_guess(xs_init, us_init)
        lbw, ubw = variable_bounds(ocp)
        key = (max_iter, tol, bool(self.callbacks))
        solver = self._solver(*key)
        t0 = time.perf_counter()
        report = self._reporter(t0)
        t = self._t
        args = {"x0": self._pack(xs, us), "p": parameters(ocp), "lbx": lbw, "ubx": ubw, "lbg": t.lbg, "ubg": t.ubg}
        out = self._call(key, args, report)
        elapsed = time.perf_counter() - t0
        report.finish()
        stats = solver.stats()
        xs, us = self._unpack(np.asarray(out["x"]).ravel())
        g, lam_g = np.asarray(out["g"]).ravel(), np.asarray(out["lam_g"]).ravel()
        gaps = t.gaps
        return Solution(
            xs=xs,
            us=us,
            cost=float(out["f"]),
            iterations=int(stats.get("iter_count", -1)),
            max_defect=float(np.max(np.abs(g[gaps]), initial=0.0)),
            converged=bool(stats.get("success", False)),
            solver=self.backend,
            time_s=elapsed,
            info={"return_status": stats.get("return_status"), "lam_g": lam_g,
                  "constraint_violation": t.violation(g),
                  "multipliers": [None if rows is None else lam_g[rows].copy() for rows in t.rows]},
        )
