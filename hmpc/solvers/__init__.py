"""Solver back-ends of an hmpc `OCP`: our DDP and the multiple-shooting NLP (Ipopt, FATROP)."""

from __future__ import annotations

from hmpc.ocp import OCP
from hmpc.solvers.cddp import CDDP
from hmpc.solvers.ddp import DDP, DDPOptions, shift
from hmpc.solvers.nlp import NLPOptions, NLPSolver

SOLVERS = ("ddp", "cddp", "ipopt", "fatrop")  # cddp: the DDP in C (same iterates, GIL released)


def make_solver(ocp: OCP, name: str, options: DDPOptions | NLPOptions | None = None) -> DDP | CDDP | NLPSolver:
    """The back-end `name` (one of SOLVERS) built for `ocp`."""
    if name == "ddp":
        return DDP(ocp, options)
    if name == "cddp":
        return CDDP(ocp, options)
    if name in SOLVERS:
        return NLPSolver(ocp, name, options)
    raise ValueError(f"unknown solver {name!r}; expected one of {SOLVERS}")


__all__ = ["CDDP", "DDP", "DDPOptions", "NLPOptions", "NLPSolver", "SOLVERS", "make_solver", "shift"]
