"""Multiple-shooting Gauss-Newton DDP for an hmpc `OCP` (the readable reference implementation).

Iterate (xs, us); states are decision variables, so the iterate may violate the dynamics. Its
defects are d_0 = x_0 - x0 and d_{k+1} = F_k(x_k, u_k, p_k) - x_{k+1}. One iteration:

1. Linearize (one mapped CasADi call per stage model): [A_k B_k] = dF/dz (z = (x, u)), and the
   weighted residuals r_k with their Jacobian R_z (sparse: most outputs are single components).
   Gauss-Newton cost expansion: l_z = R_z' r, l_zz = R_z' R_z (second derivatives of F and y are
   dropped, so the expansion is convex). Each Jacobian block is built by CasADi's `jacobian` or by
   reverse sweeps, whichever has fewer instructions (`_jacobian`).
2. Backward pass on the linear model dx_{k+1} = A dx + B du + d_{k+1}, dx_0 = -d_0 (the defects
   enter as V_x + V_xx d, as in Crocoddyl's FDDP / multiple-shooting iLQR). Levenberg-Marquardt
   regularization mu on Q_uu gives the policy du = k + K dx; the value function is that of the policy
   under the unregularized Q (Tassa et al. 2012, eq. 11), in the form that the Cholesky factor
   L L' = Q_uu + mu I gives: with g = L^-1 Q_u and G = L^-1 Q_ux (so k = -L'^-1 g, K = -L'^-1 G),
   V_x = Q_x - G'g - mu K'k and V_xx = Q_xx - G'G - mu K'K (eq. 11 expanded: exactly equal).
3. Stop when max |defect| <= tol and max_k |Q_u,k|_inf <= tol max(1, cost) (stationarity: with the
   defects closed Q_u,k is the gradient of the cost w.r.t. u_k along the dynamics; relative to the cost,
   whose round-off bounds how far a gradient can be resolved: on a WB-MPC problem with cost 3.8e4,
   Gauss-Newton steps at round-off level of the cost leave |Q_u| cycling between 1e-7 and 4e-6).
   A solve that reaches its iteration count stops after the last step, without expanding there,
   if `final_expansion` is off.
4. Forward pass: the nonlinear rollout x^_0 = x_0 - a d_0, u^_k = u_k + a k_k + K_k (x^_k - x_k),
   x^_{k+1} = F_k(x^_k, u^_k) - (1 - a) d_{k+1}: a step a scales every defect by (1 - a) and the
   full step closes them (one accumulated CasADi call per run of stages). Backtracking
   a = 1, 1/2, ..., alpha_min on the l1 merit phi = cost + nu ||d||_1;
   a step is accepted when the actual merit decrease is at least `accept_ratio` times the decrease
   predicted by the quadratic model, m(a) = a g'dw + a^2/2 dw'H dw - a nu ||d||_1 (dw the linear
   rollout of the policy, the derivative of the nonlinear rollout at a = 0). nu is raised so that
   the model predicts a decrease (Nocedal & Wright eq. 18.36; it never decreases within a solve);
   a step whose predicted change is at round-off level is taken as is. Why this test rather than FDDP's
   cost-only expected improvement: the merit weighs cost against feasibility in one number, so a
   step that trades cost for closing defects is judged consistently, and on a linear-quadratic
   problem model and merit agree exactly, so the full step is always taken (one iteration).

Regularization schedule: mu starts at `mu0` (0: a pure Gauss-Newton step). A failed Cholesky of
Q_uu + mu I, or a failed line search, raises mu to max(mu_min, mu * mu_factor) and repeats the
backward pass; every accepted step lowers it to mu / mu_factor, and to 0 below mu_min. Above
mu_max the solve stops unconverged. Box bounds of the models are not enforced by this solver.

Constraints (`hmpc.ocp.Constraint`, lower <= h(x, u, p) <= upper): an augmented Lagrangian, the
Powell-Hestenes-Rockafellar form as ALTRO uses it (Howell, Jackson, Manchester 2019, "ALTRO: a fast solver
for constrained trajectory optimization"; Nocedal & Wright 2006, §17.4 for inequalities). For multipliers
lambda (signed) and a penalty rho > 0, each constrained model's output gains the rows

    r_c = sqrt(rho) * ( max(0, h - upper + lambda/rho) + min(0, h - lower + lambda/rho) )

(a term of an infinite bound absent; an equality: sqrt(rho) (h - b + lambda/rho)), with weight 1 and
reference 0: the penalty 1/2 |r_c|^2 is the PHR augmented Lagrangian up to a constant, and its Gauss-Newton
Hessian rho h_z' h_z is exact on the active set. lambda and rho are appended to the model's parameters
(`augmented`, built once per model and cached like `compiled`), so the DDP above runs unchanged as the inner
solver, in Python and in C. Outer loop (`AugmentedLagrangian.solve`; codegen/ddp.c hmpc_ddp_solve_al):
solve the inner problem from the last iterate; v = max violation of h; stop if v <= constraint_tol and the
inner solve converged; else lambda <- rho (max(0, h - upper + lambda/rho) + min(0, h - lower + lambda/rho))
and, if the inner solve converged and v > max(0.25 v_prev, constraint_tol), rho <- min(rho rho_factor, rho_max)
(a truncated inner solve, as in the real-time variant, keeps rho: the multipliers carry the constraint across
solves); at most `max_outer` times. Why this method:
(1) the least-squares structure that the whole solver is built on stays (an interior point or a barrier would
add non-quadratic terms and a second line-search criterion); (2) it is exact after convergence, not a
relaxation: the multipliers absorb the constraint forces, so rho stays moderate (1e3..1e4 on the tests) and
the result agrees with Ipopt's and FATROP's to 1e-9 (tests/test_constraints.py); (3) the multipliers warm
start: an MPC solve can start from the last solve's (`warm_start_shift` shifts them by one stage, or pass
`multipliers=` and `rho=`), and `max_outer=1` is the real-time variant, one multiplier update per MPC solve,
whose violation falls solve after solve. The reported cost is the OCP's (the inner cost less the penalty);
the multipliers (info["multipliers"]) are the updated lambda at the result, the first-order estimate
lambda+ = rho e whose sign convention is Ipopt's (> 0 at an active upper bound). Without constraints nothing
of this runs: the iterates are those of the plain DDP, bit for bit.
"""

from __future__ import annotations

import copy
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hmpc.ocp import OCP, Solution, StageModel, TerminalModel
from hmpc.solvers.base import Recent, Solver, content_key, model_key


@dataclass
class DDPOptions:
    """Settings of `DDP` (see the module docstring for their role)."""

    max_iter: int = 100
    tol: float = 1e-8  # on max |defect| and on max |Q_u|_inf
    mu0: float = 0.0
    mu_min: float = 1e-8
    mu_max: float = 1e10
    mu_factor: float = 10.0
    alpha_min: float = 2.0**-10
    accept_ratio: float = 0.1
    merit_rho: float = 0.5  # the penalty nu keeps this fraction of the feasibility decrease
    # When a solve ends on its iteration count: True linearizes the last iterate and runs its backward
    # pass (its cost, defects, stationarity and gains); False returns the gains of the last backward pass,
    # which define the same affine policy around the accepted step, with the cost of its rollout and its
    # defects (1 - alpha) d (stationarity not evaluated: NaN), as Crocoddyl's solvers do. False saves one
    # linearization and backward pass per solve: a third of a 2-iteration WB-MPC solve.
    final_expansion: bool = True
    parallelization: str = "serial"  # Function.map mode for the linearization ("serial" | "openmp" | "thread")
    verbose: bool = False  # print every iteration (a CallbackVerbose beside the solver's callbacks)
    # the augmented Lagrangian of an OCP with constraints (module docstring); ignored without constraints
    constraint_tol: float = 1e-8  # on the max bound violation of h (its units), with the inner solve converged
    rho0: float = 10.0  # the first penalty of a solve that is not warm-started
    rho_factor: float = 10.0  # rho grows by this factor when an outer iteration reduces the violation less than 4x
    rho_max: float = 1e8
    max_outer: int = 30  # outer iterations (multiplier updates) per solve; 1: the real-time MPC variant


# ---------------------------------------------------------------- compiled model functions


@dataclass(frozen=True)
class _StageFunctions:
    """The CasADi functions of one stage model; `rollout` is one forward-pass stage (see `_rollout`).

    Outputs are dense but for the Jacobians: F_z = [F_x F_u] (nx x nz) and r_zT = R_z' (nz x ny, column t
    the gradient of r_t) keep CasADi's sparsity, without its structural zeros."""

    linearization: ca.Function  # (x, u, p, ref, w) -> F, F_z, r, r_zT
    rollout: ca.Function  # (x^, x, u, k, K row by row, d+, p, ref, w, alpha) -> x^+, u^, 1/2 |r(x^, u^)|^2
    maps: dict = field(default_factory=dict)  # (kind, n) -> map / mapaccum of the above over n stages


@dataclass(frozen=True)
class _TerminalFunctions:
    linearization: ca.Function  # (x, p, ref, w) -> r, r_xT (= R_x', sparse)
    cost: ca.Function  # (x, p, ref, w) -> 1/2 |r|^2


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # model -> its compiled functions (`compiled`)
_RECENT = Recent(6)  # `content_key` -> the compiled functions of the last models built (the WB-MPC's: about 50 MB)


def _symbols(sym: type, model: StageModel | TerminalModel) -> tuple:
    """Symbols x, u, p, ref, w of a model (u is empty for a terminal)."""
    nu = model.nu if isinstance(model, StageModel) else 0
    return tuple(sym.sym(name, n) for name, n in zip("xupry", (model.nx, nu, model.npar, model.ny, model.ny)))


def _jacobian(e, wrt: list, inputs: list):
    """de/d(wrt...) (horizontally stacked, sparse, no structural zeros), by CasADi's `jacobian` per block or,
    for SX, by one reverse sweep per entry of e, whichever makes the function of (e, de) shorter (in
    instructions: the CD-MPC step has 25 outputs and 50 inputs, and reverse sweeps halve its Jacobian)."""
    fwd = ca.horzcat(*(ca.jacobian(e, v) for v in wrt))
    if not isinstance(e, ca.SX):
        return fwd
    fwd, rev = ca.sparsify(fwd), ca.sparsify(ca.jtimes(e, ca.vertcat(*wrt), ca.SX.eye(e.numel()), True).T)
    return min((fwd, rev), key=lambda jac: ca.Function("ddp_jacobian", inputs, [e, jac]).n_instructions())


def _options(sym: type) -> dict:
    """Function options: SX functions merge their common subexpressions (the same values, fewer operations)."""
    return {"cse": True} if sym is ca.SX else {}


def _build_stage(model: StageModel, sym: type) -> _StageFunctions:
    x, u, p, ref, w = _symbols(sym, model)
    xn = model.dynamics(x, u, p)
    r = w * (model.output(x, u, p) - ref)
    inputs, opts = [x, u, p, ref, w], _options(sym)
    lin = ca.Function("ddp_lin", inputs,
                      [ca.densify(xn), _jacobian(xn, [x, u], inputs), ca.densify(r), _jacobian(r, [x, u], inputs).T],
                      ["x", "u", "p", "ref", "w"], ["F", "F_z", "r", "r_zT"], opts)
    xt, k, d, alpha = sym.sym("xt", model.nx), sym.sym("k", model.nu), sym.sym("d", model.nx), sym.sym("alpha")
    K = sym.sym("K", model.nu * model.nx)
    ut = u + alpha * k + ca.mtimes(ca.reshape(K, model.nx, model.nu).T, xt - x)  # K: its rows one after the other
    rt = w * (model.output(xt, ut, p) - ref)
    xt_next = model.dynamics(xt, ut, p) - (1 - alpha) * d
    roll = ca.Function("ddp_roll", [xt, x, u, k, K, d, p, ref, w, alpha],
                       [ca.densify(v) for v in (xt_next, ut, 0.5 * ca.sumsqr(rt))],
                       ["x_hat", "x", "u", "k", "K", "d_next", "p", "ref", "w", "alpha"],
                       ["x_hat_next", "u_hat", "cost"], opts)
    return _StageFunctions(lin, roll)


def _build_terminal(model: TerminalModel, sym: type) -> _TerminalFunctions:
    x, _, p, ref, w = _symbols(sym, model)
    r = w * (model.output(x, p) - ref)
    inputs, names, opts = [x, p, ref, w], ["x", "p", "ref", "w"], _options(sym)
    return _TerminalFunctions(
        linearization=ca.Function("ddp_lin_N", inputs, [ca.densify(r), _jacobian(r, [x], inputs).T], names,
                                  ["r", "r_xT"], opts),
        cost=ca.Function("ddp_cost_N", inputs, [ca.densify(0.5 * ca.sumsqr(r))], names, ["cost"], opts),
    )


def _functions_key(model: StageModel | TerminalModel) -> tuple:
    return model_key(model) if isinstance(model, StageModel) else (id(model.output),)


def compiled(model: StageModel | TerminalModel) -> _StageFunctions | _TerminalFunctions:
    """The DDP functions of a model (SX where the model expands, else MX), built once for all the models that
    share its Functions (`model_key`), and for those rebuilt alike since (`content_key`, the last few)."""
    if model not in _CACHE:
        key = _functions_key(model)  # the Functions of a cached model are alive: their ids are theirs
        twin = next((f for m, f in list(_CACHE.items()) if type(m) is type(model) and _functions_key(m) == key), None)
        if twin is None:
            content = content_key(model)
            twin = _RECENT.get(content)
            if twin is None:
                build = _build_stage if isinstance(model, StageModel) else _build_terminal
                try:
                    twin = build(model, ca.SX)
                except (RuntimeError, NotImplementedError):  # a model that does not expand to SX (an integrator)
                    twin = build(model, ca.MX)
            _RECENT.put(content, twin)
        _CACHE[model] = twin
    return _CACHE[model]


def _mapped(fns: _StageFunctions, kind: str, n: int, mode: str) -> ca.Function:
    """The linearization mapped over n stages, or the rollout accumulated over n stages; built once."""
    key = (kind, n, mode)
    if key not in fns.maps:
        f = fns.linearization.map(n, mode) if kind == "linearization" else fns.rollout.mapaccum("ddp_rollacc", n)
        fns.maps[key] = f
    return fns.maps[key]


def _segments(stages: list[StageModel]) -> list[tuple[_StageFunctions, int, int]]:
    """Runs [start, stop) of consecutive stages sharing one `model_key`, with that model's functions."""
    out: list[tuple[_StageFunctions, int, int]] = []
    for k, s in enumerate(stages):
        if out and model_key(stages[out[-1][1]]) == model_key(s):
            out[-1] = (out[-1][0], out[-1][1], k + 1)
        else:
            out.append((compiled(s), k, k + 1))
    return out


def _cols(a) -> np.ndarray:
    """Stack per-stage vectors as the columns of one matrix."""
    a = np.asarray(a, dtype=float)
    return a.reshape(len(a), -1).T


def _unstack(m: ca.DM, n: int) -> np.ndarray:
    """The dense (n, rows, cols) stack of a mapped output horzcat(M_0, ..., M_{n-1}) (M_i sparse or dense)."""
    a = m.full()
    return a.reshape(a.shape[0], n, -1).transpose(1, 0, 2)


# ---------------------------------------------------------------- the quadratic model of one iterate


@dataclass
class _Expansion:
    """Defects and Gauss-Newton expansion at an iterate, in blocks z = (x, u) of each stage."""

    d: np.ndarray  # (N+1, nx) defects
    AB: np.ndarray  # (N, nx, nx+nu) [A_k B_k]
    cost: float
    lz: np.ndarray  # (N, nx+nu) cost gradient (l_x, l_u)
    lzz: np.ndarray  # (N, nx+nu, nx+nu) Gauss-Newton cost Hessian [[l_xx, l_xu], [l_ux, l_uu]]
    lxN: np.ndarray  # (nx,) terminal gradient
    lxxN: np.ndarray  # (nx, nx) terminal Hessian


@dataclass
class _Run:
    """What the DDP iterations of one (inner) solve produced."""

    xs: np.ndarray
    us: np.ndarray
    cost: float
    iterations: int
    max_defect: float
    gains: np.ndarray | None
    info: dict

    def solution(self, name: str, time_s: float, ocp: OCP) -> Solution:
        """The Solution of an OCP without constraints."""
        info = {**self.info, "constraint_violation": 0.0, "multipliers": [None] * (ocp.N + 1)}
        return Solution(self.xs, self.us, self.cost, self.iterations, self.max_defect,
                        self.info["status"] == "converged", name, time_s, self.gains, info)


@dataclass
class _Policy:
    k: np.ndarray  # (N, nu) feedforward
    K: np.ndarray  # (N, nu, nx) feedback
    stationarity: float  # max_k |Q_u,k|_inf


# ---------------------------------------------------------------- the augmented Lagrangian


def penalty_rows(h, lower: np.ndarray, upper: np.ndarray, lam, rho):
    """The rows r_c = sqrt(rho) * (max(0, h - upper + lam/rho) + min(0, h - lower + lam/rho)) of a constraint
    (symbolic; a term of an infinite bound absent, an equality sqrt(rho) (h - b + lam/rho))."""
    rows = []
    for i in range(h.numel()):
        lo, hi, s = float(lower[i]), float(upper[i]), lam[i] / rho
        if lo == hi:
            e = h[i] - lo + s
        else:
            e = (ca.fmax(0, h[i] - hi + s) if hi < np.inf else 0) + (ca.fmin(0, h[i] - lo + s) if lo > -np.inf else 0)
        rows.append(ca.sqrt(rho) * e)
    return ca.vertcat(*rows)


def shifted_residual(h: np.ndarray, lam: np.ndarray, rho: float, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """e = max(0, h - upper + lam/rho) + min(0, h - lower + lam/rho) (numeric; r_c = sqrt(rho) e, lam+ = rho e),
    evaluated as codegen/ddp.c does."""
    s = lam / rho
    return np.maximum(0.0, (h - upper) + s) + np.minimum(0.0, (h - lower) + s)


_AUGMENTED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # model -> its inner model (`augmented`)
_RECENT_AUGMENTED = Recent(6)  # `content_key` -> (dynamics, output) of the last inner models built


def _augmented_functions(model: StageModel | TerminalModel) -> tuple[ca.Function | None, ca.Function]:
    """(dynamics, output) of the inner model of a constrained model (terminal: no dynamics)."""
    c = model.constraint
    stage = isinstance(model, StageModel)
    fns = [model.output, c.function, *([model.dynamics] if stage else [])]
    sym = ca.SX if all(f.is_a("SXFunction") for f in fns) else ca.MX
    x, u, p = sym.sym("x", model.nx), sym.sym("u", model.nu if stage else 0), sym.sym("p", model.npar)
    lam, rho = sym.sym("lam", c.nc), sym.sym("rho")
    pa = ca.vertcat(p, lam, rho)
    args, inputs = ((x, u, p), [x, u, pa]) if stage else ((x, p), [x, pa])
    y = ca.vertcat(model.output(*args), penalty_rows(c.function(*args), c.lower, c.upper, lam, rho))
    output = ca.Function(f"{model.output.name()}_al", inputs, [y])
    dynamics = ca.Function(f"{model.dynamics.name()}_al", inputs, [model.dynamics(*args)]) if stage else None
    return dynamics, output


def augmented(model: StageModel | TerminalModel) -> StageModel | TerminalModel:
    """The inner model of the augmented Lagrangian of a model with a constraint (the model itself without):
    parameters (p, lambda (nc), rho), output (y, r_c), weights (w, 1), no constraint; built once for all the
    models that share its Functions and constraint, and for those rebuilt alike since, as `compiled`."""
    if model.constraint is None:
        return model
    if model not in _AUGMENTED:
        key = _functions_key(model)
        twin = next((a for m, a in list(_AUGMENTED.items()) if type(m) is type(model) and _functions_key(m) == key),
                    None)
        if twin is None:
            content = content_key(model)
            dynamics, output = _RECENT_AUGMENTED.get(content) or _augmented_functions(model)
            _RECENT_AUGMENTED.put(content, (dynamics, output))
        else:
            dynamics, output = getattr(twin, "dynamics", None), twin.output
        weights = np.r_[np.asarray(model.weights, dtype=float), np.ones(model.nc)]
        if isinstance(model, StageModel):
            _AUGMENTED[model] = StageModel(dynamics, output, weights, model.x_bounds, model.u_bounds)
        else:
            _AUGMENTED[model] = TerminalModel(output, weights, model.x_bounds)
    return _AUGMENTED[model]


def shift_multipliers(multipliers: Sequence) -> list:
    """Multipliers for the next receding-horizon solve: stage k gets stage k+1's (where their sizes agree, else
    zeros), the last stage keeps its own, the terminal its own."""
    stages, out = list(multipliers[:-1]), []
    for k, lam in enumerate(stages):
        nxt = stages[min(k + 1, len(stages) - 1)]
        out.append(None if lam is None else (nxt.copy() if nxt is not None and nxt.size == lam.size else
                                             np.zeros_like(lam)))
    return [*out, None if multipliers[-1] is None else np.array(multipliers[-1], dtype=float)]


@dataclass
class _Outer:
    """One outer iteration's figures at the inner solve's result: violation, the penalty part of its cost
    (1/2 |r_c|^2) and the updated multipliers lambda+ = rho e."""

    violation: float
    penalty: float
    multipliers: list


class AugmentedLagrangian:
    """The augmented Lagrangian of a constrained OCP's DDP (the module docstring), shared by `DDP` (which runs
    `solve`, the outer loop, in Python) and `CDDP` (in C): the inner models and the inner problem's data, the
    multipliers' start and warm start."""

    def __init__(self, ocp: OCP) -> None:
        self.models = [*ocp.stages, ocp.terminal]
        self.nc = [m.nc for m in self.models]
        self.inner_stages = [augmented(s) for s in ocp.stages]
        self.inner_terminal = augmented(ocp.terminal)
        self._armed: tuple[list, float] | None = None
        self.last_violation = self.previous = np.inf  # of the last solve; the one a solve starts from

    def inner_ocp(self, ocp: OCP, lam: list, rho: float) -> OCP:
        """The inner problem of `ocp`'s data: parameters (p, lambda, rho), references (r, 0), weights (w, 1)."""
        pad = [(np.zeros(n), np.ones(n)) for n in self.nc]
        return OCP(self.inner_stages, self.inner_terminal, ocp.x0, params=self.inner_params(ocp, lam, rho),
                   refs=[np.r_[r, z] if z.size else r for r, (z, _) in zip(ocp.refs, pad)],
                   weights=[np.r_[w, o] if o.size else w for w, (_, o) in zip(ocp.weights, pad)])

    def inner_params(self, ocp: OCP, lam: list, rho: float) -> list[np.ndarray]:
        return [p if n == 0 else np.r_[p, lam_k, rho] for p, lam_k, n in zip(ocp.params, lam, self.nc)]

    def start(self, multipliers: Sequence | None, rho: float | None, rho0: float) -> tuple[list, float]:
        """The multipliers and penalty a solve starts from: the arguments, else those `arm` left, else zeros, rho0.
        A warm start (multipliers given or armed) also takes the last solve's violation as the one its first
        outer iteration must reduce 4x to keep rho (`previous`; a cold start: inf)."""
        armed, self._armed = self._armed, None
        if multipliers is None and armed is not None:
            multipliers, rho = armed[0], armed[1] if rho is None else rho
        self.previous = np.inf if multipliers is None else self.last_violation
        if multipliers is None:
            multipliers = [None if n == 0 else np.zeros(n) for n in self.nc]
        if len(multipliers) != len(self.nc) or any(
                (n == 0) != (m is None) or (m is not None and np.size(m) != n) for m, n in zip(multipliers, self.nc)):
            raise ValueError(f"augmented Lagrangian: multipliers need N + 1 = {len(self.nc)} entries, of the sizes "
                             f"{self.nc} of the constraints (None where 0)")
        rho = rho0 if rho is None else float(rho)
        if not rho > 0.0:
            raise ValueError(f"augmented Lagrangian: the penalty rho must be > 0, not {rho}")
        return [None if m is None else np.array(m, dtype=float).ravel() for m in multipliers], rho

    def arm(self, solution: Solution) -> None:
        """The next `start` takes `solution`'s multipliers shifted by one stage and its final penalty."""
        self._armed = shift_multipliers(solution.info["multipliers"]), solution.info["rho"]

    def outer(self, ocp: OCP, xs: np.ndarray, us: np.ndarray, lam: list, rho: float) -> _Outer:
        """Violation, penalty and updated multipliers at (xs, us) of an inner solve with (lam, rho)."""
        violation = penalty = 0.0
        updated: list = []
        for m, h, lam_k in zip(self.models, ocp.constraint_values(xs, us), lam):
            if h is None:
                updated.append(None)
                continue
            c = m.constraint
            e = shifted_residual(h, lam_k, rho, c.lower, c.upper)
            r = np.sqrt(rho) * e
            violation, penalty = max(violation, c.violation(h)), penalty + 0.5 * float(r @ r)
            updated.append(rho * e)
        return _Outer(violation, penalty, updated)

    def solve(self, ddp: DDP, xs: np.ndarray, us: np.ndarray, lam: list, rho: float, max_iter: int, tol: float,
              report) -> Solution:
        """The outer loop (module docstring) with `ddp`'s inner solver from (xs, us), multipliers lam, penalty rho."""
        o, ocp, inner = ddp.options, ddp.ocp, ddp._inner
        inner._ocp = self.inner_ocp(ocp, lam, rho)
        iterations, outer, previous, alphas = 0, 0, self.previous, []

        def inner_report(it: int, cost: float, defect: float, stationarity: float, step: float, mu: float) -> None:
            if it and report.callbacks:
                report(iterations + it, cost, defect, stationarity, step, mu, ocp.constraint_violation(xs, us))

        while True:
            outer += 1
            run = inner._iterate(xs, us, max_iter, tol, inner_report)
            iterations += run.iterations
            alphas += run.info["alphas"]
            step = self.outer(ocp, xs, us, lam, rho)
            cost, lam = run.cost - step.penalty, step.multipliers
            status = run.info["status"]
            if status == "converged" and step.violation <= o.constraint_tol:
                break
            status = status if status in ("regularization_exceeded", "line_search_failed") else "max_outer"
            # (also after the last one: the penalty of a warm start); rho rises only after a converged inner solve (a
            # truncated one, as the real-time variant's, says nothing of the penalty) outside the tolerance
            if run.info["status"] == "converged" and step.violation > max(0.25 * previous, o.constraint_tol):
                rho = min(rho * o.rho_factor, o.rho_max)
            previous = step.violation
            if outer >= o.max_outer:
                break
            inner._ocp.params = self.inner_params(ocp, lam, rho)
        self.last_violation = step.violation
        info = {**run.info, "status": status, "alphas": alphas, "outer_iterations": outer, "rho": rho,
                "constraint_violation": step.violation, "multipliers": lam}
        return Solution(xs, us, cost, iterations, run.max_defect, status == "converged", ddp.name, 0.0, run.gains,
                        info)


class DDP(Solver):
    """Gauss-Newton multiple-shooting DDP of an `OCP` (the `Solver` protocol); the OCP's data are read at every
    `solve`. Stages of one `model_key` share their compiled functions and one mapped linearization call."""

    name = "ddp"

    def __init__(self, ocp: OCP, options: DDPOptions | None = None) -> None:
        super().__init__(ocp)
        self.options = options or DDPOptions()
        self._segments = _segments(ocp.stages)  # runs of consecutive stages with one model, for the rollout
        groups: dict[tuple[int, int], list[int]] = {}  # all stages of each model_key, for the linearization
        for k, s in enumerate(ocp.stages):
            groups.setdefault(model_key(s), []).append(k)
        self._groups = [(compiled(ocp.stages[idx[0]]), np.array(idx)) for idx in groups.values()]
        self._terminal = compiled(ocp.terminal)
        self._al: AugmentedLagrangian | None = None  # with constraints: the outer loop, and its inner solver
        if ocp.has_constraints:
            self._al = AugmentedLagrangian(ocp)
            self._inner = DDP(self._al.inner_ocp(ocp, *self._al.start(None, None, self.options.rho0)), self.options)

    @property
    def augmented_lagrangian(self) -> AugmentedLagrangian | None:
        """The outer loop of a constrained OCP (None without constraints): its `last_violation` is what the next
        warm-started solve's first outer iteration must reduce (set it to repeat a solver's sequence of solves)."""
        return self._al

    # -------------------------------------------------------- evaluation

    def _data(self, idx: Sequence[int]) -> list[np.ndarray]:
        """Parameters, references and weights of the stages idx, one column per stage."""
        ocp = self.ocp
        return [
            _cols([ocp.params[k] for k in idx]),
            _cols([ocp.refs[k] for k in idx]),
            _cols([ocp.weights[k] for k in idx]),
        ]

    def _terminal_args(self, xN: np.ndarray) -> list[np.ndarray]:
        n = self.ocp.N
        return [xN, self.ocp.params[n], self.ocp.refs[n], self.ocp.weights[n]]

    def _expand(self, xs: np.ndarray, us: np.ndarray) -> _Expansion:
        """Defects and Gauss-Newton expansion at (xs, us): one mapped call per stage model."""
        N, nx, nz = self.ocp.N, self.nx, self.nx + self.nu
        d, AB = np.empty((N + 1, nx)), np.empty((N, nx, nz))
        lz, lzz = np.empty((N, nz)), np.empty((N, nz, nz))
        d[0] = xs[0] - self.ocp.x0
        cost = 0.0
        for fns, idx in self._groups:
            f = _mapped(fns, "linearization", len(idx), self.options.parallelization)
            out = f(xs[idx].T, us[idx].T, *self._data(idx))
            d[idx + 1] = np.asarray(out[0]).T - xs[idx + 1]
            AB[idx] = _unstack(out[1], len(idx))
            r, rz_t = np.asarray(out[2]).T, _unstack(out[3], len(idx))  # rz_t: (n, nz, ny), R_z'
            cost += 0.5 * float(np.sum(r * r))
            lz[idx], lzz[idx] = (rz_t @ r[..., None])[..., 0], rz_t @ rz_t.transpose(0, 2, 1)  # matmul: BLAS
        r, rx_t = self._terminal.linearization(*self._terminal_args(xs[N]))
        r, rx_t = np.asarray(r).ravel(), rx_t.full()
        return _Expansion(d, AB, cost + 0.5 * float(r @ r), lz, lzz, rx_t @ r, rx_t @ rx_t.T)

    # -------------------------------------------------------- the algorithm

    def _backward(self, e: _Expansion, mu: float) -> _Policy | None:
        """Riccati recursion with the defects; None when Q_uu + mu I is not positive definite."""
        N, nx, nu = self.ocp.N, self.nx, self.nu
        k_ff, K = np.empty((N, nu)), np.empty((N, nu, nx))
        Vx, Vxx = e.lxN, e.lxxN
        eye = np.eye(nu)
        stationarity = 0.0
        for k in reversed(range(N)):
            AB = e.AB[k]
            q = e.lz[k] + AB.T @ (Vx + Vxx @ e.d[k + 1])  # (Q_x, Q_u)
            Q = e.lzz[k] + AB.T @ Vxx @ AB  # [[Q_xx, Q_xu], [Q_ux, Q_uu]]
            Qx, Qu, Qxx, Qux, Quu = q[:nx], q[nx:], Q[:nx, :nx], Q[nx:, :nx], Q[nx:, nx:]
            try:
                Linv = np.linalg.inv(np.linalg.cholesky(Quu + mu * eye))
            except np.linalg.LinAlgError:
                return None
            G = Linv @ np.column_stack([Qu, Qux])  # (g, G) = L^-1 (Q_u, Q_ux)
            sol = -Linv.T @ G
            k_ff[k], K[k] = kk, Kk = sol[:, 0], sol[:, 1:]
            stationarity = max(stationarity, float(np.abs(Qu).max()))
            # value of the policy under the unregularized Q (Tassa et al. 2012, eq. 11: V_x = Q_x + K'(Q_uu k + Q_u)
            # + Q_ux' k, V_xx = Q_xx + K'(Q_uu K + Q_ux) + Q_ux' K), with Q_uu = L L' - mu I: see the module docstring
            g, Gx = G[:, 0], G[:, 1:]
            Vx = Qx - Gx.T @ g - mu * (Kk.T @ kk)
            Vxx = Qxx - Gx.T @ Gx - mu * (Kk.T @ Kk)
            Vxx = 0.5 * (Vxx + Vxx.T)
        return _Policy(k_ff, K, stationarity)

    def _model(self, e: _Expansion, pol: _Policy) -> tuple[float, float]:
        """Slope g'dw and curvature dw'H dw of the cost along the linear rollout dw of the policy."""
        dx = -e.d[0]
        slope = curvature = 0.0
        for k in range(self.ocp.N):
            dz = np.concatenate([dx, pol.k[k] + pol.K[k] @ dx])
            slope += e.lz[k] @ dz
            curvature += dz @ e.lzz[k] @ dz
            dx = e.AB[k] @ dz + e.d[k + 1]
        return float(slope + e.lxN @ dx), float(curvature + dx @ e.lxxN @ dx)

    def _rollout(self, xs: np.ndarray, us: np.ndarray, e: _Expansion, pol: _Policy, alpha: float) -> tuple:
        """Nonlinear rollout of step alpha, one accumulated call per run of stages: (xs, us, cost).

        Every defect of the trial point is (1 - alpha) times the old one."""
        xt, ut = np.empty_like(xs), np.empty_like(us)
        xt[0] = xs[0] - alpha * e.d[0]
        cost = 0.0
        for fns, a, b in self._segments:
            policy = [pol.k[a:b].T, pol.K[a:b].reshape(b - a, -1).T, e.d[a + 1 : b + 1].T]
            out = _mapped(fns, "rollout", b - a, "")(
                xt[a], xs[a:b].T, us[a:b].T, *policy, *self._data(range(a, b)), alpha
            )
            xt[a + 1 : b + 1], ut[a:b] = np.asarray(out[0]).T, np.asarray(out[1]).T
            cost += float(np.sum(np.asarray(out[2])))
        cost += float(self._terminal.cost(*self._terminal_args(xt[-1])))
        return xt, ut, cost

    def _line_search(
        self, xs: np.ndarray, us: np.ndarray, e: _Expansion, pol: _Policy, nu_merit: float
    ) -> tuple | None:
        """Backtracking on the l1 merit; (xs, us, alpha, nu, cost) of the accepted step, or None."""
        o = self.options
        slope, curvature = self._model(e, pol)
        infeas = float(np.sum(np.abs(e.d)))
        if infeas > 0.0:  # nu such that the model predicts a decrease (N&W 18.36)
            nu_merit = max(nu_merit, (slope + 0.5 * curvature) / ((1.0 - o.merit_rho) * infeas))
        phi0 = e.cost + nu_merit * infeas
        noise = 1e-13 * (1.0 + abs(phi0))
        alpha = 1.0
        while alpha >= o.alpha_min:
            predicted = alpha * (slope + 0.5 * alpha * curvature - nu_merit * infeas)
            xt, ut, cost = self._rollout(xs, us, e, pol, alpha)
            actual = cost + nu_merit * (1.0 - alpha) * infeas - phi0
            # at round-off level the merit cannot tell a step apart: take it (a Newton step near the optimum)
            if abs(predicted) <= noise or (predicted < 0.0 and actual <= o.accept_ratio * predicted):
                return xt, ut, alpha, nu_merit, cost
            alpha *= 0.5
        return None

    def _raise_mu(self, mu: float) -> float:
        return max(self.options.mu_min, mu * self.options.mu_factor)

    def _lower_mu(self, mu: float) -> float:
        mu /= self.options.mu_factor
        return mu if mu >= self.options.mu_min else 0.0

    def for_thread(self) -> DDP:
        """A solver of this one's models for another thread (it shares the compiled functions)."""
        twin = copy.copy(self)
        if self._al is not None:
            twin._al, twin._inner = copy.copy(self._al), self._inner.for_thread()
            twin._al._armed = None
        return twin

    def solve(self, xs_init=None, us_init=None, max_iter: int | None = None, tol: float | None = None, *,
              multipliers: Sequence | None = None, rho: float | None = None) -> Solution:
        """Solve from (xs_init, us_init) (default: every state x0, every input 0). The callbacks get each iteration's
        iterate: cost, max |defect|, stationarity (NaN where no backward pass ran at it), the step's alpha (0:
        rejected) and mu (with constraints: also its violation; the cost is the inner problem's).

        With constraints, the augmented Lagrangian starts from `multipliers` (N+1 entries, as
        Solution.info["multipliers"]) and penalty `rho`, else from those `warm_start_shift` left for this solve,
        else from zeros and options.rho0."""
        max_iter, tol = self._limits(max_iter, tol)
        self._checked_ocp()
        t0 = time.perf_counter()
        report = self._reporter(t0)
        xs, us = self.initial_guess(xs_init, us_init)
        if self._al is None:
            run = self._iterate(xs, us, max_iter, tol, report)
            report.finish()
            return run.solution(self.name, time.perf_counter() - t0, self.ocp)
        lam, rho = self._al.start(multipliers, rho, self.options.rho0)
        sol = self._al.solve(self, xs, us, lam, rho, max_iter, tol, report)
        report.finish()
        sol.time_s = time.perf_counter() - t0
        return sol

    def warm_start_shift(self, solution: Solution) -> tuple[np.ndarray, np.ndarray]:
        """(xs, us) for the next receding-horizon solve (`shift` of the solution); with constraints, the next solve
        also starts from its multipliers shifted by one stage and its final penalty."""
        if self._al is not None:
            self._al.arm(solution)
        return super().warm_start_shift(solution)

    def _iterate(self, xs: np.ndarray, us: np.ndarray, max_iter: int, tol: float, report) -> _Run:
        """The DDP iterations on this solver's OCP (with constraints: the inner solver's, of the augmented models)
        from (xs, us), which are updated in place with every accepted step; report(it, cost, defect,
        stationarity, alpha, mu) at every iteration."""
        o = self.options
        mu, nu_merit, it, status, alphas, alpha = o.mu0, 0.0, 0, "max_iter", [], 0.0
        nan = float("nan")
        while True:
            e = self._expand(xs, us)
            pol = self._backward(e, mu)
            while pol is None and mu <= o.mu_max:
                mu = self._raise_mu(mu)
                pol = self._backward(e, mu)
            max_defect = float(np.max(np.abs(e.d)))
            if pol is None:
                status = "regularization_exceeded"
                report(it, e.cost, max_defect, nan, alpha, mu)
                break
            report(it, e.cost, max_defect, pol.stationarity, alpha, mu)
            if max_defect <= tol and pol.stationarity <= tol * max(1.0, abs(e.cost)):
                status = "converged"
                break
            if it >= max_iter:
                break
            it += 1
            alpha = 0.0  # until a step is accepted
            step = self._line_search(xs, us, e, pol, nu_merit)
            if step is None:
                mu = self._raise_mu(mu)
                if mu > o.mu_max:
                    status = "line_search_failed"
                    report(it, e.cost, max_defect, pol.stationarity, alpha, mu)
                    break
                continue
            xs[...], us[...] = step[0], step[1]
            alpha, nu_merit, cost = step[2:]
            alphas.append(alpha)
            mu = self._lower_mu(mu)
            if it >= max_iter and not o.final_expansion:  # the step's policy stands; no expansion at it
                e.cost, max_defect, pol.stationarity = cost, (1.0 - alpha) * max_defect, nan
                report(it, e.cost, max_defect, pol.stationarity, alpha, mu)
                break
        info = {"status": status, "mu": mu, "merit_nu": nu_merit, "alphas": alphas,
                "stationarity": None if pol is None else pol.stationarity}
        return _Run(xs, us, e.cost, it, max_defect, None if pol is None else pol.K, info)
