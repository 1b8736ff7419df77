"""The optimal control problem description every hmpc solver consumes.

An OCP over N stages is

    minimize    sum_k  1/2 || w_k * (y_k(x_k, u_k, p_k) - r_k) ||^2
                     + 1/2 || w_N * (y_N(x_N, p_N) - r_N) ||^2
    subject to  x_0 = x0,   x_{k+1} = F_k(x_k, u_k, p_k),   k = 0 .. N-1
                lbx <= x_k <= ubx,  lbu <= u_k <= ubu       (where a back-end supports bounds)

with diagonal weights w, references r and parameters p. The *models*
(`StageModel`, `TerminalModel`: CasADi Functions and sizes) are the structure and
are fixed when a solver is built; the *data* of an `OCP` (x0, parameters,
references, weights) may change between solves, as in MPC. A formulation builds
models; it never knows which solver runs them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass(frozen=True, eq=False)
class StageModel:
    """x+ = dynamics(x, u, p);  y = output(x, u, p);  default diagonal weights (ny,)."""

    dynamics: ca.Function
    output: ca.Function
    weights: np.ndarray
    x_bounds: tuple[np.ndarray, np.ndarray] | None = None
    u_bounds: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def nx(self) -> int:
        return self.dynamics.size1_in(0)

    @property
    def nu(self) -> int:
        return self.dynamics.size1_in(1)

    @property
    def npar(self) -> int:
        return self.dynamics.size1_in(2)

    @property
    def ny(self) -> int:
        return self.output.size1_out(0)

    def __post_init__(self) -> None:
        f, y = self.dynamics, self.output
        if f.n_in() != 3 or y.n_in() != 3 or f.n_out() != 1 or y.n_out() != 1:
            raise ValueError("StageModel: dynamics and output take (x, u, p) and return one vector")
        if f.size1_out(0) != self.nx or y.size1_in(0) != self.nx or y.size1_in(1) != self.nu:
            raise ValueError("StageModel: sizes of dynamics and output disagree")
        if np.shape(self.weights) != (self.ny,):
            raise ValueError(f"StageModel: weights must have shape ({self.ny},)")


@dataclass(frozen=True, eq=False)
class TerminalModel:
    """y = output(x, p) with default diagonal weights (ny,)."""

    output: ca.Function
    weights: np.ndarray
    x_bounds: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def nx(self) -> int:
        return self.output.size1_in(0)

    @property
    def npar(self) -> int:
        return self.output.size1_in(1)

    @property
    def ny(self) -> int:
        return self.output.size1_out(0)


@dataclass(eq=False)
class OCP:
    """Models of N stages and a terminal, with the data of one solve."""

    stages: list[StageModel]
    terminal: TerminalModel
    x0: np.ndarray
    params: list[np.ndarray] = field(default_factory=list)  # N+1, one per stage and the terminal
    refs: list[np.ndarray] = field(default_factory=list)  # N+1
    weights: list[np.ndarray] = field(default_factory=list)  # N+1, default: the models' weights

    def __post_init__(self) -> None:
        n = self.N
        models = [*self.stages, self.terminal]
        if not self.params:
            self.params = [np.zeros(m.npar) for m in models]
        if not self.refs:
            self.refs = [np.zeros(m.ny) for m in models]
        if not self.weights:
            self.weights = [np.asarray(m.weights, dtype=float).copy() for m in models]
        if not (len(self.params) == len(self.refs) == len(self.weights) == n + 1):
            raise ValueError("OCP: params, refs and weights need N+1 entries")
        if any(s.nx != self.terminal.nx for s in self.stages):
            raise ValueError("OCP: every stage must have the terminal's state size")

    @property
    def N(self) -> int:
        return len(self.stages)

    @property
    def nx(self) -> int:
        return self.terminal.nx

    def residuals(self, xs: np.ndarray, us: np.ndarray) -> list[np.ndarray]:
        """Weighted residuals w_k * (y_k - r_k) of every stage and the terminal."""
        out = []
        for k, s in enumerate(self.stages):
            y = np.asarray(s.output(xs[k], us[k], self.params[k])).ravel()
            out.append(self.weights[k] * (y - self.refs[k]))
        y = np.asarray(self.terminal.output(xs[self.N], self.params[self.N])).ravel()
        out.append(self.weights[self.N] * (y - self.refs[self.N]))
        return out

    def cost(self, xs: np.ndarray, us: np.ndarray) -> float:
        return float(sum(0.5 * r @ r for r in self.residuals(xs, us)))

    def defects(self, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
        """(N+1, nx): x_0 - x0, then F_k(x_k, u_k, p_k) - x_{k+1}."""
        d = [np.asarray(xs[0], dtype=float) - self.x0]
        for k, s in enumerate(self.stages):
            d.append(np.asarray(s.dynamics(xs[k], us[k], self.params[k])).ravel() - xs[k + 1])
        return np.array(d)

    def rollout(self, us: np.ndarray) -> np.ndarray:
        """States of a single-shooting simulation from x0 under the inputs us."""
        xs = [np.asarray(self.x0, dtype=float)]
        for k, s in enumerate(self.stages):
            xs.append(np.asarray(s.dynamics(xs[k], us[k], self.params[k])).ravel())
        return np.array(xs)


@dataclass
class Solution:
    """What a solver returns: trajectories, cost, and how it got there."""

    xs: np.ndarray  # (N+1, nx)
    us: np.ndarray  # (N, nu)
    cost: float
    iterations: int
    max_defect: float
    converged: bool
    solver: str
    time_s: float = 0.0
    gains: np.ndarray | None = None  # (N, nu, nx) feedback u = u* + K (x - x*), where the solver has them
    info: dict = field(default_factory=dict)
