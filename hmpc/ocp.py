"""The optimal control problem description every hmpc solver consumes.

An OCP over N stages is

    minimize    sum_k  1/2 || w_k * (y_k(x_k, u_k, p_k) - r_k) ||^2
                     + 1/2 || w_N * (y_N(x_N, p_N) - r_N) ||^2
    subject to  x_0 = x0,   x_{k+1} = F_k(x_k, u_k, p_k),   k = 0 .. N-1
                lower_k <= h_k(x_k, u_k, p_k) <= upper_k,   lower_N <= h_N(x_N, p_N) <= upper_N
                lbx <= x_k <= ubx,  lbu <= u_k <= ubu       (where a back-end supports bounds)

with diagonal weights w, references r and parameters p. The *models*
(`StageModel`, `TerminalModel`: CasADi Functions, their `Constraint` and sizes) are
the structure and are fixed when a solver is built; the *data* of an `OCP` (x0,
parameters, references, weights) may change between solves, as in MPC: what a
constraint depends on per solve (a contact's kind or surface) enters through p. A
formulation builds models; it never knows which solver runs them. Every back-end
honours the constraints (hmpc.solvers); the box bounds are enforced by the NLP
back-ends only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np


@dataclass(frozen=True, eq=False)
class Constraint:
    """lower <= h(x, u, p) <= upper, componentwise (terminal: h(x, p)); ±inf where unbounded, lower == upper an
    equality. Units and frames: those of the Function's output."""

    function: ca.Function  # stage: (x, u, p) -> h (nc,); terminal: (x, p) -> h (nc,)
    lower: np.ndarray  # (nc,)
    upper: np.ndarray  # (nc,)

    @property
    def nc(self) -> int:
        return self.function.size1_out(0)

    def __post_init__(self) -> None:
        f = self.function
        if f.n_out() != 1 or f.size2_out(0) != 1 or f.n_in() not in (2, 3):
            raise ValueError("Constraint: the function takes (x, u, p) or (x, p) and returns one vector")
        for name in ("lower", "upper"):
            value = np.array(getattr(self, name), dtype=float).reshape(-1)
            if value.shape != (self.nc,) or np.isnan(value).any():
                raise ValueError(f"Constraint {f.name()!r}: {name} must be {self.nc} numbers (±inf where unbounded)")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if np.any(self.lower > self.upper) or np.any(self.lower == np.inf) or np.any(self.upper == -np.inf):
            raise ValueError(f"Constraint {f.name()!r}: needs lower <= upper, each finite on its side")

    def violation(self, h: np.ndarray) -> float:
        """max over the rows of how far h lies outside [lower, upper] (0 inside), in the units of h."""
        h = np.asarray(h, dtype=float).ravel()
        return float(np.max(np.maximum(self.lower - h, h - self.upper), initial=0.0))


def _check_constraint(model: StageModel | TerminalModel, inputs: tuple[int, ...]) -> None:
    """ValueError unless the model's constraint (if any) takes the model's (x, u, p) or (x, p) sizes."""
    c = model.constraint
    if c is None:
        return
    sizes = tuple(c.function.size1_in(i) for i in range(c.function.n_in()))
    if sizes != inputs or any(c.function.size2_in(i) != 1 for i in range(c.function.n_in())):
        raise ValueError(f"{type(model).__name__}: the constraint {c.function.name()!r} takes inputs of sizes "
                         f"{sizes}, the model's are {inputs}")


@dataclass(frozen=True, eq=False)
class StageModel:
    """x+ = dynamics(x, u, p);  y = output(x, u, p);  default diagonal weights (ny,). Immutable: its sizes are read
    from CasADi once (a getter takes a microsecond, and every OCP checks them)."""

    dynamics: ca.Function
    output: ca.Function
    weights: np.ndarray
    x_bounds: tuple[np.ndarray, np.ndarray] | None = None
    u_bounds: tuple[np.ndarray, np.ndarray] | None = None
    constraint: Constraint | None = None  # lower <= h(x, u, p) <= upper

    @cached_property
    def nx(self) -> int:
        return self.dynamics.size1_in(0)

    @cached_property
    def nu(self) -> int:
        return self.dynamics.size1_in(1)

    @cached_property
    def npar(self) -> int:
        return self.dynamics.size1_in(2)

    @cached_property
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
        _check_constraint(self, (self.nx, self.nu, self.npar))

    @property
    def nc(self) -> int:
        """Rows of the constraint (0: none)."""
        return 0 if self.constraint is None else self.constraint.nc


@dataclass(frozen=True, eq=False)
class TerminalModel:
    """y = output(x, p) with default diagonal weights (ny,). Immutable, its sizes read once (as StageModel's)."""

    output: ca.Function
    weights: np.ndarray
    x_bounds: tuple[np.ndarray, np.ndarray] | None = None
    constraint: Constraint | None = None  # lower <= h(x, p) <= upper

    def __post_init__(self) -> None:
        _check_constraint(self, (self.nx, self.npar))

    @property
    def nc(self) -> int:
        """Rows of the constraint (0: none)."""
        return 0 if self.constraint is None else self.constraint.nc

    @cached_property
    def nx(self) -> int:
        return self.output.size1_in(0)

    @cached_property
    def npar(self) -> int:
        return self.output.size1_in(1)

    @cached_property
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

    def constraint_values(self, xs: np.ndarray, us: np.ndarray) -> list[np.ndarray | None]:
        """h_k of every stage and the terminal at (xs, us) (None where a model has no constraint)."""
        out: list[np.ndarray | None] = []
        for k, s in enumerate(self.stages):
            c = s.constraint
            out.append(None if c is None else np.asarray(c.function(xs[k], us[k], self.params[k])).ravel())
        c = self.terminal.constraint
        out.append(None if c is None else np.asarray(c.function(xs[self.N], self.params[self.N])).ravel())
        return out

    def constraint_violation(self, xs: np.ndarray, us: np.ndarray) -> float:
        """max over the stages and the terminal of how far h lies outside its bounds (0: satisfied, or none)."""
        models = [*self.stages, self.terminal]
        values = self.constraint_values(xs, us)
        return max((m.constraint.violation(h) for m, h in zip(models, values) if h is not None), default=0.0)

    @property
    def has_constraints(self) -> bool:
        return any(m.constraint is not None for m in [*self.stages, self.terminal])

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
    # every back-end sets info["constraint_violation"] (`OCP.constraint_violation` of xs, us; 0.0 without
    # constraints) and info["multipliers"]: N+1 arrays (nc_k,), None for a model without constraint, signed
    # (> 0 where the upper bound is active, < 0 at the lower: the Lagrangian is cost + sum_k lambda_k' h_k)
    info: dict = field(default_factory=dict)
