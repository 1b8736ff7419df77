"""Per-iteration callbacks of the solvers, after Crocoddyl's (CallbackAbstract, CallbackLogger, CallbackVerbose).

A callback is any callable taking one `Iteration`: every back-end calls each of its `Solver.callbacks` once per
iteration, at the end of that iteration, with the figures of the iterate it produced. A solve of n iterations
makes n calls (iteration 1 .. n; the initial guess, iteration 0, is not reported, as in Crocoddyl), and the last
call carries the cost and defect of the returned `Solution`. Where each figure comes from:

- ddp, cddp: the figures the DDP's stopping test and line search use (hmpc.solvers.ddp); cddp runs its
  iterations in C and calls back into Python through ctypes only when callbacks are set;
- ipopt: CasADi's `iteration_callback` (Ipopt's intermediate callback): cost and defects of the iterate exactly,
  dual infeasibility, step and regularization from the solver's statistics of that iteration;
- fatrop: CasADi's FATROP interface has no iteration callback and no per-iteration statistics, so the figures are
  read from the iteration table FATROP prints (its own per-iteration report, at print precision: 9 significant
  digits for the cost, 3 for the others), as it prints it.

With constraints (`hmpc.ocp.Constraint`) every back-end also reports the iterate's constraint violation (max over
the rows of how far h lies outside its bounds): ddp, cddp and ipopt exactly; fatrop its printed primal
infeasibility, which bounds it. The ddp's and cddp's cost is then that of the inner problem of the augmented
Lagrangian (the OCP's cost plus the penalty rows), and iterations count on across its outer iterations.
Without constraints the violation is NaN (not evaluated) and CallbackVerbose prints no column for it.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Protocol, TextIO

import numpy as np


@dataclass(frozen=True)
class Iteration:
    """The figures of one solver iteration (NaN where a back-end does not evaluate a figure)."""

    solver: str  # the back-end's name
    iteration: int  # 1, 2, ...: the iterate after this many iterations
    cost: float  # objective of the iterate (the OCP's cost)
    defect: float  # max |dynamics defect| of the iterate (fatrop: its primal infeasibility)
    stationarity: float  # ddp: max_k |Q_u,k|_inf at the iterate; ipopt, fatrop: dual infeasibility
    step: float  # step length of the iteration (0: its step was rejected)
    regularization: float  # ddp: mu of Q_uu + mu I; ipopt, fatrop: the Hessian regularization (0: none)
    time_s: float  # wall time since the solve started [s], when the callback is called
    constraint_violation: float = float("nan")  # max bound violation of h at the iterate (NaN: no constraints)


class Callback(Protocol):
    """What a solver calls once per iteration."""

    def __call__(self, it: Iteration) -> None: ...


def _column(name: str, dtype: type = float, doc: str = "") -> property:
    """A CallbackLogger property: the figure `name` of every record, as an array."""
    return property(lambda self: np.array([getattr(r, name) for r in self.records], dtype=dtype), doc=doc)


@dataclass
class CallbackLogger:
    """Keeps every iteration it is called with; the figures as arrays over all the solves it saw."""

    records: list[Iteration] = field(default_factory=list)

    def __call__(self, it: Iteration) -> None:
        self.records.append(it)

    def clear(self) -> None:
        self.records.clear()

    iterations = _column("iteration", int)
    costs = _column("cost")
    defects = _column("defect")
    stationarities = _column("stationarity")
    steps = _column("step")
    regularizations = _column("regularization")
    times = _column("time_s", doc="Wall time since the start of its solve [s] at each call.")
    violations = _column("constraint_violation")


COLUMNS = (("iter", 5), ("cost", 17), ("defect", 10), ("stationarity", 13), ("step", 10), ("reg", 9),
           ("time [ms]", 10))
VIOLATION = ("violation", 10)  # printed where the solve has constraints


@dataclass
class CallbackVerbose:
    """Prints one aligned line per iteration, under a header at the first iteration of each solve (to `file`,
    default the current sys.stdout)."""

    file: TextIO | None = None
    _violation: bool = False  # this solve prints a violation column (its first iteration had one)

    def _print(self, text: str) -> None:
        print(text, file=self.file or sys.stdout)

    def __call__(self, it: Iteration) -> None:
        columns = COLUMNS
        if it.iteration == 1:
            self._violation = not np.isnan(it.constraint_violation)
        if self._violation:
            columns = (*COLUMNS, VIOLATION)
        if it.iteration == 1:
            self._print(" ".join(f"{name:>{width}}" for name, width in columns) + f"  ({it.solver})")
        values = (f"{it.iteration:d}", f"{it.cost:.10e}", f"{it.defect:.3e}", f"{it.stationarity:.3e}",
                  f"{it.step:.3e}", f"{it.regularization:.2e}", f"{1e3 * it.time_s:.3f}",
                  f"{it.constraint_violation:.3e}")
        self._print(" ".join(f"{v:>{width}}" for v, (_, width) in zip(values, columns)))


class Reporter:
    """Calls a solve's callbacks; the first exception one raises stops further calls and is raised again by
    `finish` (so that a failing callback in a C or CasADi call-back is not lost)."""

    def __init__(self, solver: str, callbacks: tuple[Callback, ...], t0: float) -> None:
        """`t0`: time.perf_counter() at the start of the solve."""
        self.solver, self.callbacks, self.t0 = solver, callbacks, t0
        self.error: BaseException | None = None

    def __call__(self, iteration: int, cost: float, defect: float, stationarity: float, step: float,
                 regularization: float, violation: float = float("nan")) -> None:
        """Report iteration `iteration` (0, the initial guess, is not reported)."""
        if not self.callbacks or iteration == 0 or self.error is not None:
            return
        it = Iteration(self.solver, int(iteration), float(cost), float(defect), float(stationarity), float(step),
                       float(regularization), time.perf_counter() - self.t0, float(violation))
        try:
            for cb in self.callbacks:
                cb(it)
        except BaseException as err:  # noqa: BLE001 - kept and raised again by finish()
            self.error = err

    def finish(self) -> None:
        if self.error is not None:
            raise self.error

