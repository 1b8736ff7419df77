"""The DDP of `hmpc.solvers.ddp` as one C call (codegen/ddp.c) that releases the GIL.

`CDDP` has the interface (the `Solver` protocol), options and results of `DDP` and produces the same iterates
(to round-off: the dense linear algebra is written out in C instead of numpy's). Staggered MPC threads overlap
for real because a whole solve runs in C. With callbacks set, the C solver calls back into Python once per
iteration (a ctypes function pointer, which takes the GIL for the call); without, it gets a NULL pointer and
runs as before, the GIL released for the whole solve.

Build and cache (two shared libraries, both content-hashed, so a second process compiles nothing):

- the model functions: for each distinct stage model, the very CasADi Functions the Python DDP uses
  (`compiled(model).linearization` and `.rollout`, renamed per model; the Jacobians sparse) and the
  terminal's `linearization` and `cost`, generated to C in one library by `hmpc.native.build.compile_functions`;
- the solver: codegen/ddp.c, compiled on its own once per machine (key: its source, header, compiler,
  flags), which receives the generated functions as C function pointers in a problem struct, with the
  sparsity patterns of their Jacobians (the generated `*_sparsity_out`), and calls them through the
  CasADi C API.

Stage models that share their dynamics and output Functions (they differ only in bounds, which the DDP
ignores, e.g. the CD-MPC's contact modes) share one pair of generated functions.

Both are compiled with -ffp-contract=off so no fused multiply-add changes the rounding of the reference.
Each thread has its own workspace, so one `CDDP` may be used by several threads at once. Models that
CasADi cannot generate C for (e.g. integrators) are not supported; box bounds are not enforced (as `DDP`).

Constraints: the generated functions are those of the inner models of `DDP`'s augmented Lagrangian
(`hmpc.solvers.ddp.augmented`), beside each constraint's h, and the outer loop runs in C too
(`hmpc_ddp_solve_al` in codegen/ddp.c, calling `hmpc_ddp_solve`), so a constrained solve is one C call with
the iterates of the Python `DDP` to round-off (measured 1e-14 on tests/test_constraints.py's problems).
"""

from __future__ import annotations

import copy
import ctypes as ct
import hashlib
import os
import subprocess
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np

from hmpc.native.build import DEFAULT_FLAGS, c_sources, cache_root, compile_functions, compiler, machine_tag
from hmpc.ocp import OCP, Solution, StageModel, TerminalModel
from hmpc.solvers.base import Solver, model_key
from hmpc.solvers.ddp import AugmentedLagrangian, DDPOptions, compiled
from hmpc.timing import threads_speedup as measure

FLAGS = (*DEFAULT_FLAGS, "-ffp-contract=off")  # generated model functions
SOLVER_FLAGS = ("-O3", "-fPIC", "-shared", "-march=native", "-ffp-contract=off", "-std=c99", "-Wall", "-Wextra")
SOURCE_DIR = c_sources()  # codegen/ddp.c, ddp.h
STATUS = {0: "converged", 1: "max_iter", 2: "regularization_exceeded", 3: "line_search_failed", 4: "max_outer"}

_fn = ct.c_void_p  # a C function pointer (hmpc_casadi_fn)
_ptr = ct.c_void_p
# hmpc_ddp_callback: (user, figures) with the HMPC_DDP_FIGURES = 6 figures of an iteration (codegen/ddp.h)
_CALLBACK = ct.CFUNCTYPE(None, ct.c_void_p, ct.POINTER(ct.c_double))


class _Model(ct.Structure):
    _fields_ = [("lin", _fn), ("roll", _fn), ("sp_Fz", _ptr), ("sp_rzT", _ptr)]


class _Problem(ct.Structure):
    _fields_ = [("N", ct.c_int), ("nx", ct.c_int), ("nu", ct.c_int), ("ny_max", ct.c_int), ("n_models", ct.c_int),
                ("models", ct.POINTER(_Model)), ("stage_model", ct.POINTER(ct.c_int)),
                ("term_lin", _fn), ("term_sp_rxT", _ptr), ("term_cost", _fn),
                ("p_offset", ct.POINTER(ct.c_longlong)), ("y_offset", ct.POINTER(ct.c_longlong)),
                ("sz_arg", ct.c_longlong), ("sz_res", ct.c_longlong), ("sz_iw", ct.c_longlong),
                ("sz_w", ct.c_longlong)]


class _Options(ct.Structure):
    _fields_ = [("max_iter", ct.c_int), *((n, ct.c_double) for n in (
        "tol", "mu0", "mu_min", "mu_max", "mu_factor", "alpha_min", "accept_ratio", "merit_rho")),
                ("final_expansion", ct.c_int), ("callback", _CALLBACK), ("user", _ptr)]


class _Constraint(ct.Structure):
    _fields_ = [("nc", ct.c_int), ("h", _fn), ("lower", _ptr), ("upper", _ptr)]


class _ALProblem(ct.Structure):
    _fields_ = [("inner", ct.POINTER(_Problem)), ("constraints", ct.POINTER(_Constraint)), ("terminal", _Constraint),
                *((n, ct.c_longlong) for n in ("sz_arg", "sz_res", "sz_iw", "sz_w"))]


class _ALOptions(ct.Structure):
    _fields_ = [("constraint_tol", ct.c_double), ("rho_factor", ct.c_double), ("rho_max", ct.c_double),
                ("max_outer", ct.c_int)]


class _ALResult(ct.Structure):
    _fields_ = [("status", ct.c_int), ("outer_iterations", ct.c_int),
                *((n, ct.c_double) for n in ("violation", "cost", "rho"))]


class _Result(ct.Structure):
    _fields_ = [*((n, ct.c_int) for n in ("status", "iterations", "has_policy", "n_alphas")),
                *((n, ct.c_double) for n in ("cost", "max_defect", "stationarity", "mu", "merit_nu")),
                ("alphas", _ptr)]


# ---------------------------------------------------------------- the two libraries

_SOLVER_LIBS: dict[Path, ct.CDLL] = {}
_LOCK = threading.Lock()


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def solver_library(cache: Path | None = None) -> tuple[ct.CDLL, float]:
    """codegen/ddp.c compiled (or fetched from the cache) and loaded; (library, compile time [s], 0: cached)."""
    source, header = ((SOURCE_DIR / n).read_text() for n in ("ddp.c", "ddp.h"))
    cc = compiler()
    key = hashlib.sha256("\n".join([source, header, cc, *SOLVER_FLAGS, machine_tag()]).encode()).hexdigest()[:20]
    folder = (cache or cache_root()) / "codegen" / f"hmpc_ddp-{key}"
    library = folder / "libhmpc_ddp.so"
    elapsed = 0.0
    with _LOCK:
        if library in _SOLVER_LIBS:
            return _SOLVER_LIBS[library], 0.0
        if not library.is_file():
            folder.mkdir(parents=True, exist_ok=True)
            _atomic_write(folder / "ddp.h", header)
            _atomic_write(folder / "ddp.c", source)
            tmp = folder / f".libhmpc_ddp.{os.getpid()}.so"
            start = time.perf_counter()
            proc = subprocess.run([cc, *SOLVER_FLAGS, str(folder / "ddp.c"), "-o", str(tmp), "-lm"],
                                  capture_output=True, text=True)
            elapsed = time.perf_counter() - start
            if proc.returncode != 0:
                raise RuntimeError(f"compiling {folder / 'ddp.c'} failed: {proc.stderr.strip()[:2000]}")
            os.replace(tmp, library)
        lib = ct.CDLL(str(library))
        lib.hmpc_ddp_work_size.argtypes = [ct.POINTER(_Problem)]
        lib.hmpc_ddp_work_size.restype = ct.c_size_t
        lib.hmpc_ddp_solve.argtypes = [ct.POINTER(_Problem), ct.POINTER(_Options), *[_ptr] * 7,
                                       ct.POINTER(_Result), _ptr]
        lib.hmpc_ddp_solve.restype = ct.c_int
        lib.hmpc_ddp_al_work_size.argtypes = [ct.POINTER(_ALProblem)]
        lib.hmpc_ddp_al_work_size.restype = ct.c_size_t
        lib.hmpc_ddp_solve_al.argtypes = [ct.POINTER(_ALProblem), ct.POINTER(_Options), ct.POINTER(_ALOptions),
                                          *[_ptr] * 5, ct.c_double,
                                          *[_ptr] * 3, ct.POINTER(_Result), ct.POINTER(_ALResult), _ptr]
        lib.hmpc_ddp_solve_al.restype = ct.c_int
        _SOLVER_LIBS[library] = lib
    return lib, elapsed


def _renamed(f: ca.Function, name: str) -> ca.Function:
    """f under another name (one library holds the functions of several models), with its sparsity."""
    sym = f.sx_in() if f.is_a("SXFunction") else f.mx_in()
    return ca.Function(name, sym, f.call(sym), f.name_in(), f.name_out())


def _work_sizes(lib: ct.CDLL, name: str) -> tuple[int, ...]:
    sizes = [ct.c_longlong() for _ in range(4)]
    getattr(lib, f"{name}_work")(*(ct.byref(s) for s in sizes))
    return tuple(s.value for s in sizes)


def _address(lib: ct.CDLL, name: str) -> int:
    return ct.cast(getattr(lib, name), ct.c_void_p).value


def _sparsity_out(lib: ct.CDLL, name: str, i: int) -> int:
    """Address of the pattern of output i of the generated function `name` (CasADi's compressed format)."""
    fn = getattr(lib, f"{name}_sparsity_out")
    fn.restype, fn.argtypes = ct.c_void_p, [ct.c_longlong]
    return fn(i)


def _flat(values: list, sizes: list[int], what: str) -> np.ndarray:
    """The per-stage vectors `values` concatenated, after checking their sizes."""
    try:
        flat = np.concatenate(values)  # the usual case: 1-D arrays (fast)
    except ValueError:
        flat = None
    if flat is not None and flat.ndim == 1:
        ok = list(map(len, values)) == sizes
    else:
        parts = [np.ravel(v) for v in values]
        ok, flat = [p.size for p in parts] == sizes, np.concatenate(parts)
    if not ok:
        raise ValueError(f"CDDP: the OCP's {what} do not have the sizes of its models")
    return np.ascontiguousarray(flat, dtype=float)


# ---------------------------------------------------------------- the solver


class CDDP(Solver):
    """`DDP` of an `OCP` solved in C (see the module docstring); the OCP's data are read at every `solve`."""

    name = "cddp"

    def __init__(self, ocp: OCP, options: DDPOptions | None = None, cache: Path | None = None) -> None:
        super().__init__(ocp)
        self.options = options or DDPOptions()
        # with constraints: the inner problem's models, with the constraints' h beside them (the outer loop in C)
        self._al = AugmentedLagrangian(ocp) if ocp.has_constraints else None
        stages = ocp.stages if self._al is None else self._al.inner_stages
        terminal = ocp.terminal if self._al is None else self._al.inner_terminal
        models: list[StageModel] = []  # one per pair of dynamics and output Functions, by first use
        originals: list[StageModel] = []  # their models in the OCP (with the constraint)
        index: dict[tuple, int] = {}
        for s, original in zip(stages, ocp.stages):
            if model_key(s) not in index:
                index[model_key(s)] = len(models)
                models.append(s)
                originals.append(original)
        fns = []
        for i, m in enumerate(models):
            c = compiled(m)
            fns += [_renamed(c.linearization, f"cddp_lin_{i}"), _renamed(c.rollout, f"cddp_roll_{i}")]
        t = compiled(terminal)
        fns += [_renamed(t.linearization, "cddp_lin_N"), _renamed(t.cost, "cddp_cost_N")]
        constraints = [*originals, ocp.terminal] if self._al is not None else []
        h_names = [f"cddp_h_{i}" if i < len(models) else "cddp_h_N" for i in range(len(constraints))]
        fns += [_renamed(m.constraint.function, n) for m, n in zip(constraints, h_names) if m.constraint is not None]
        built = compile_functions(fns, "cddp_models", FLAGS, cache)
        self._models_lib = ct.CDLL(str(built.library))
        self._lib, solver_s = solver_library(cache)
        self.compile_s = built.compile_s + solver_s  # 0.0 when both libraries came from the cache
        self.library = built.library

        h_fns = {f.name() for f in fns if f.name().startswith("cddp_h_")}
        sizes = np.array([_work_sizes(self._models_lib, f.name()) for f in fns if f.name() not in h_fns]).max(axis=0)
        # arrays the problem struct points to: kept alive by this object
        lib = self._models_lib
        self._c_models = (_Model * len(models))(*(
            _Model(_address(lib, f"cddp_lin_{i}"), _address(lib, f"cddp_roll_{i}"),
                   _sparsity_out(lib, f"cddp_lin_{i}", 1), _sparsity_out(lib, f"cddp_lin_{i}", 3))
            for i in range(len(models))))
        self._stage_model = np.array([index[model_key(s)] for s in stages], dtype=np.intc)
        everything = [*stages, terminal]
        self._inner_npar, self._inner_ny = [m.npar for m in everything], [m.ny for m in everything]
        self._p_offset = np.concatenate([[0], np.cumsum(self._inner_npar)]).astype(np.longlong)
        self._y_offset = np.concatenate([[0], np.cumsum(self._inner_ny)]).astype(np.longlong)
        self._problem = _Problem(
            ocp.N, self.nx, self.nu, max(self._inner_ny), len(models), self._c_models,
            self._stage_model.ctypes.data_as(ct.POINTER(ct.c_int)),
            _address(lib, "cddp_lin_N"), _sparsity_out(lib, "cddp_lin_N", 1), _address(lib, "cddp_cost_N"),
            self._p_offset.ctypes.data_as(ct.POINTER(ct.c_longlong)),
            self._y_offset.ctypes.data_as(ct.POINTER(ct.c_longlong)),
            *(int(s) for s in sizes),
        )
        self.work_bytes = int(self._lib.hmpc_ddp_work_size(ct.byref(self._problem)))
        if self._al is not None:
            self._al_problem = self._constraint_problem(constraints, h_names, h_fns)
            self.work_bytes = int(self._lib.hmpc_ddp_al_work_size(ct.byref(self._al_problem)))
        self._local = threading.local()  # one workspace per thread, reused (no page faults per solve)

    def _inner_data(self, params: np.ndarray, refs: np.ndarray, weights: np.ndarray, lam: list,
                    rho: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The inner problem's parameters, references and weights (flat, `AugmentedLagrangian.inner_ocp`'s) from
        the OCP's (flat) and the multipliers and penalty: scattered by index arrays built once."""
        if not hasattr(self, "_scatter"):
            p_own, lam_at, rho_at, y_own = [], [], [], []
            for k, (n, npar, ny) in enumerate(zip(self._al.nc, self._npar, self._ny)):
                p0, y0 = int(self._p_offset[k]), int(self._y_offset[k])
                p_own.append(np.arange(p0, p0 + npar))
                lam_at.append(np.arange(p0 + npar, p0 + npar + n))
                rho_at.append(np.arange(p0 + npar + n, p0 + npar + n + (n > 0)))
                y_own.append(np.arange(y0, y0 + ny))
            self._scatter = tuple(np.concatenate(a) for a in (p_own, lam_at, rho_at, y_own))
        p_own, lam_at, rho_at, y_own = self._scatter
        inner_p, inner_r, inner_w = np.empty(self._p_offset[-1]), np.zeros(self._y_offset[-1]), np.ones(
            self._y_offset[-1])
        inner_p[p_own], inner_p[rho_at] = params, rho
        inner_p[lam_at] = np.concatenate([v for v in lam if v is not None])
        inner_r[y_own], inner_w[y_own] = refs, weights
        return inner_p, inner_r, inner_w

    def _constraint_problem(self, models: list, names: list[str], h_fns: set[str]) -> _ALProblem:
        """The hmpc_ddp_al_problem of the constraints of `models` (the stage models, then the terminal) whose
        generated h functions are `names`; the arrays it points to are kept by this object."""
        lib = self._models_lib
        self._bounds = [(np.ascontiguousarray(m.constraint.lower), np.ascontiguousarray(m.constraint.upper))
                        if m.constraint is not None else None for m in models]

        def entry(m, name: str, bounds) -> _Constraint:
            if bounds is None:
                return _Constraint(0, None, None, None)
            return _Constraint(m.nc, _address(lib, name), bounds[0].ctypes.data, bounds[1].ctypes.data)

        cs = [entry(m, n, b) for m, n, b in zip(models, names, self._bounds)]
        self._c_constraints = (_Constraint * (len(cs) - 1))(*cs[:-1])
        sizes = np.array([_work_sizes(lib, n) for n in sorted(h_fns)]).max(axis=0)
        return _ALProblem(ct.pointer(self._problem), self._c_constraints, cs[-1], *(int(s) for s in sizes))

    def for_thread(self) -> CDDP:
        """A solver of this one's models for another thread, built at no cost: it shares the loaded libraries and
        the problem description (read-only in a solve) and has its own OCP and workspace."""
        twin = copy.copy(self)
        twin._local = threading.local()
        if self._al is not None:
            twin._al = copy.copy(self._al)
            twin._al._armed = None
        return twin

    def solve(self, xs_init=None, us_init=None, max_iter: int | None = None, tol: float | None = None, *,
              multipliers: list | None = None, rho: float | None = None) -> Solution:
        """Solve from (xs_init, us_init) (default: every state x0, every input 0); as `DDP.solve`, callbacks and
        the multipliers' start included."""
        o = self.options
        max_iter, tol = self._limits(max_iter, tol)
        ocp = self._checked_ocp()
        t0 = time.perf_counter()
        report = self._reporter(t0)
        xs, us = (np.ascontiguousarray(a) for a in self.initial_guess(xs_init, us_init))
        x0 = np.ascontiguousarray(ocp.x0, dtype=float).ravel()
        if x0.size != self.nx:
            raise ValueError(f"CDDP: x0 must have {self.nx} entries")
        params = _flat(ocp.params, self._npar, "params")
        refs = _flat(ocp.refs, self._ny, "refs")
        weights = _flat(ocp.weights, self._ny, "weights")
        if self._al is not None:  # the inner problem's data: (p, lambda, rho), (r, 0), (w, 1) where constrained
            lam, rho = self._al.start(multipliers, rho, o.rho0)
            params, refs, weights = self._inner_data(params, refs, weights, lam, rho)
        gains = np.empty((ocp.N, self.nu, self.nx))
        alphas = np.empty(max(max_iter, 1) * (1 if self._al is None else max(o.max_outer, 1)))
        work = getattr(self._local, "work", None)
        if work is None:
            work = self._local.work = np.empty(-(-self.work_bytes // 8))
        opts = _Options(max_iter, tol, o.mu0, o.mu_min, o.mu_max, o.mu_factor, o.alpha_min, o.accept_ratio,
                        o.merit_rho, int(o.final_expansion))
        if report.callbacks and self._al is None:  # else NULL: the C solver calls nothing
            opts.callback = _CALLBACK(lambda _user, f: report(int(f[0]), f[1], f[2], f[3], f[4], f[5]))
        elif report.callbacks:
            opts.callback = _CALLBACK(lambda _user, f: report(int(f[0]), f[1], f[2], f[3], f[4], f[5], f[6]))
        res = _Result(alphas=alphas.ctypes.data)
        if self._al is None:
            buffers = (a.ctypes.data for a in (x0, params, refs, weights, xs, us, gains))
            status = self._lib.hmpc_ddp_solve(  # ctypes releases the GIL for the whole solve (but the callbacks)
                ct.byref(self._problem), ct.byref(opts), *buffers, ct.byref(res), work.ctypes.data)
        else:
            al, ares, c_rho = _ALOptions(o.constraint_tol, o.rho_factor, o.rho_max, o.max_outer), _ALResult(), \
                ct.c_double(rho)
            buffers = [a.ctypes.data for a in (x0, params, refs, weights)]
            status = self._lib.hmpc_ddp_solve_al(
                ct.byref(self._al_problem), ct.byref(opts), ct.byref(al), *buffers, ct.addressof(c_rho),
                ct.c_double(self._al.previous), *(a.ctypes.data for a in (xs, us, gains)), ct.byref(res),
                ct.byref(ares), work.ctypes.data)
            self._al.last_violation = ares.violation
        if status not in STATUS:
            raise RuntimeError(f"CDDP: a generated model function failed (status {status})")
        report.finish()
        info = {"status": STATUS[status], "mu": res.mu, "merit_nu": res.merit_nu,
                "alphas": alphas[: res.n_alphas].tolist(),
                "stationarity": res.stationarity if res.has_policy else None}
        cost = res.cost
        if self._al is None:
            info |= {"constraint_violation": 0.0, "multipliers": [None] * (ocp.N + 1)}
        else:
            cost = ares.cost
            info |= {"outer_iterations": ares.outer_iterations, "rho": ares.rho, "constraint_violation": ares.violation,
                     "multipliers": [None if n == 0 else params[end - 1 - n : end - 1].copy()
                                     for n, end in zip(self._al.nc, self._p_offset[1:].tolist())]}
        return Solution(
            xs=xs,
            us=us,
            cost=cost,
            iterations=res.iterations,
            max_defect=res.max_defect,
            converged=status == 0,
            solver=self.name,
            time_s=time.perf_counter() - t0,
            gains=gains if res.has_policy else None,
            info=info,
        )

    def warm_start_shift(self, solution: Solution) -> tuple[np.ndarray, np.ndarray]:
        """(xs, us) for the next receding-horizon solve; with constraints, the next solve also starts from the
        solution's multipliers shifted by one stage and its final penalty (as `DDP.warm_start_shift`)."""
        if self._al is not None:
            self._al.arm(solution)
        return super().warm_start_shift(solution)


# ---------------------------------------------------------------- timing


def chain_problem(links: int = 20, N: int = 10, seed: int = 0) -> OCP:
    """A benchmark: `links` coupled damped pendulums (nx = 2 links, nu = links), RK4, tracking a noisy
    reference; p = (gravity, coupling, damping) per stage."""
    n = links
    x, u, p = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n), ca.SX.sym("p", 3)
    dt = 0.05

    def ode(x):
        q, v = x[:n], x[n:]
        qp, qm = ca.vertcat(q[1:], q[-1]), ca.vertcat(q[0], q[:-1])
        return ca.vertcat(v, -p[0] * ca.sin(q) + p[1] * (qp - 2 * q + qm) - p[2] * v + u)

    k1 = ode(x)
    k2 = ode(x + dt / 2 * k1)
    k3 = ode(x + dt / 2 * k2)
    k4 = ode(x + dt * k3)
    F = ca.Function("F", [x, u, p], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    stage = StageModel(F, ca.Function("y", [x, u, p], [ca.vertcat(x, u)]), np.r_[np.full(2 * n, 2.0), np.ones(n)])
    xN, pN = ca.SX.sym("x", 2 * n), ca.SX.sym("p", 0)
    term = TerminalModel(ca.Function("yN", [xN, pN], [xN]), np.full(2 * n, 5.0))
    rng = np.random.default_rng(seed)
    params = [np.array([9.81, 2.0, 0.2]) + 0.1 * rng.random(3) for _ in range(N)] + [np.zeros(0)]
    refs = [rng.standard_normal(3 * n) for _ in range(N)] + [rng.standard_normal(2 * n)]
    return OCP([stage] * N, term, 0.5 * rng.standard_normal(2 * n), params=params, refs=refs)


def threads_speedup(ocp: OCP, n: int = 10, options: DDPOptions | None = None, repeat: int = 5) -> float:
    """Two-thread speed-up of CDDP solves of `ocp` (hmpc.timing.threads_speedup, one shared solver);
    print and return the ratio (2: perfect overlap on two cores). The printed CPU/wall ratio of the
    threaded round tells a busy machine (about 1) from a serialized solver."""
    solver = CDDP(ocp, options)
    r = measure(lambda: solver.solve, n, repeat)
    print(f"{r['solves']} solves (nx {ocp.nx}, nu {solver.nu}, N {ocp.N}): {r['sequential_ms']:.2f} ms a solve one "
          f"after the other, {r['threaded_ms']:.2f} ms on two threads (CPU/wall {r['cpu_per_wall']:.2f}), "
          f"speedup {r['speedup']:.2f}x")
    return r["speedup"]


if __name__ == "__main__":
    threads_speedup(chain_problem())
