"""Solver back-ends of an hmpc `OCP`: our DDP (in Python and in C) and the multiple-shooting NLP (Ipopt, FATROP),
all implementing the `Solver` protocol (hmpc.solvers.base), with per-iteration callbacks (hmpc.solvers.callbacks)."""

from __future__ import annotations

from hmpc.ocp import OCP
from hmpc.solvers.base import Solver, SolverOptions, shift
from hmpc.solvers.callbacks import Callback, CallbackLogger, CallbackVerbose, Iteration
from hmpc.solvers.cddp import CDDP
from hmpc.solvers.ddp import DDP, DDPOptions
from hmpc.solvers.nlp import NLPOptions, NLPSolver

SOLVERS = ("ddp", "cddp", "ipopt", "fatrop")  # cddp: the DDP in C (same iterates, GIL released)


def make_solver(ocp: OCP, name: str, options: DDPOptions | NLPOptions | None = None) -> Solver:
    """The back-end `name` (one of SOLVERS) built for `ocp`'s models, with `options` (default: the back-end's)."""
    if name == "ddp":
        return DDP(ocp, options)
    if name == "cddp":
        return CDDP(ocp, options)
    if name in SOLVERS:
        return NLPSolver(ocp, name, options)
    raise ValueError(f"unknown solver {name!r}; expected one of {SOLVERS}")


__all__ = ["CDDP", "DDP", "SOLVERS", "Callback", "CallbackLogger", "CallbackVerbose", "DDPOptions", "Iteration",
           "NLPOptions", "NLPSolver", "Solver", "SolverOptions", "make_solver", "shift"]
