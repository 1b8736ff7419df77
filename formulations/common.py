"""Shared pieces of the formulations (centroidal and whole-body): constants, physical scales, layouts, switched
series of smooth functions, 3-vector and SO(3) helpers.

Units SI (m, s, kg, N, rad). Everything builds CasADi expressions (SX, MX or numeric DM); nothing imports
MuJoCo or pinocchio.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from hmpc.robot.meta import SIDES

Expr = Any  # ca.SX | ca.MX | ca.DM, or a number / numpy array where a constant is meant
STANDARD_GRAVITY = 9.80665  # |g| [m/s²]
GRAVITY = np.array([0.0, 0.0, -STANDARD_GRAVITY])  # m/s², world frame (read-only)
GRAVITY.flags.writeable = False
FEET = SIDES  # ("left", "right")


def as_casadi(a: Expr) -> Expr:
    """A CasADi value: symbols pass through, numbers and arrays become DM."""
    return a if isinstance(a, ca.SX | ca.MX | ca.DM) else ca.DM(np.asarray(a, dtype=float))


# ---------------------------------------------------------------------------------------------
# Smooth functions at 0: Taylor series below a switch, closed form above
# ---------------------------------------------------------------------------------------------


def horner(x: Expr, coeffs: Sequence[float]) -> Expr:
    """Σ_k coeffs[k] x^k."""
    out = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        out = out * x + c
    return out


def switched(x: Expr, coeffs: Sequence[float], closed: Callable[[Expr], Expr], x_switch: float) -> Expr:
    """Series Σ coeffs[k] x^k for x ≤ x_switch, closed(x) above.

    Each branch sees a clamped argument that is never tied at the switch (fmin/fmax have derivative
    1/2 at a tie): the closed form never sees x < x_switch/2, so its square roots and divisions stay
    finite in the discarded branch (values and AD sensitivities alike, no 0·∞), and the series never
    sees x > 2 x_switch, so it cannot overflow. For x < 0 the series is the analytic continuation.
    """
    series = horner(ca.fmin(x, 2.0 * x_switch), coeffs)
    return ca.if_else(x <= x_switch, series, closed(ca.fmax(x, 0.5 * x_switch)))


# ---------------------------------------------------------------------------------------------
# 3-vectors and SO(3)
# ---------------------------------------------------------------------------------------------

ROTATION_SWITCH = 1.0  # series in θ² for θ ≤ 1 rad, closed form above
# 10 terms: 1/(2k+1)! < 1e-19 at k = 10, so the series is exact to rounding at the switch
_SIN_1 = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(10))  # sin θ / θ
_COS_2 = tuple((-1) ** k / math.factorial(2 * k + 2) for k in range(10))  # (1 − cos θ) / θ²
_LOG_SWITCH = 1e-2  # θ/sin θ by its series in sin²θ below (θ < 0.1 rad), atan2 above
_ASIN_S1 = tuple(math.comb(2 * k, k) / (4**k * (2 * k + 1)) for k in range(9))  # asin(s)/s in s²; 9 terms: < 1e-18


def skew(w: Expr) -> Expr:
    """[w]×, so that skew(w) @ a = w × a."""
    w = as_casadi(w)
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]), ca.horzcat(-w[1], w[0], 0))


def skew_part(m: Expr) -> Expr:
    """½ vee(M − Mᵀ) of a 3x3 M (sin θ · axis for a rotation matrix)."""
    return 0.5 * ca.vertcat(m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1])


def row_major_matrix(p: Expr) -> Expr:
    """The 3x3 matrix of 9 row-major entries."""
    return ca.reshape(p, 3, 3).T


def rotation_exp(w: Expr) -> Expr:
    """Rotation matrix of the rotation vector w [rad]: I + A [w]× + B [w]×², A = sin θ/θ, B = (1 − cos θ)/θ².

    A and B are series in θ² = w·w below θ = 1 rad (`ROTATION_SWITCH`), so Exp is smooth (all
    derivatives) at w = 0.
    """
    w = as_casadi(w)
    z = ca.dot(w, w)
    a = switched(z, _SIN_1, lambda s: ca.sin(ca.sqrt(s)) / ca.sqrt(s), ROTATION_SWITCH)
    b = switched(z, _COS_2, lambda s: 2.0 * ca.sin(0.5 * ca.sqrt(s)) ** 2 / s, ROTATION_SWITCH)
    k = skew(w)
    return ca.DM.eye(3) + a * k + b * ca.mtimes(k, k)


def rotation_log(R: Expr) -> Expr:
    """Rotation vector [rad] of a rotation matrix: (θ / sin θ) v with v = vee(R − Rᵀ)/2 = sin θ · axis.

    θ/sin θ is the series of asin(s)/s in s² = v·v near the identity (θ < 0.1 rad), else
    atan2(|v|, (tr R − 1)/2)/|v|: smooth with finite derivatives at R = I. Valid for θ < π; within
    ~1e-6 rad of π the antisymmetric part loses the axis (the inherent cut of the principal log).
    """
    R = as_casadi(R)
    v = skew_part(R)
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    s2 = ca.dot(v, v)
    series = horner(ca.fmin(s2, 2.0 * _LOG_SWITCH), _ASIN_S1)
    s = ca.sqrt(ca.fmax(s2, 1e-20))
    factor = ca.if_else(ca.logic_and(s2 <= _LOG_SWITCH, c > 0), series, ca.atan2(s, c) / s)
    return factor * v


# ---------------------------------------------------------------------------------------------
# Layouts and physical scales
# ---------------------------------------------------------------------------------------------


class Field(NamedTuple):
    """One named block of a vector layout."""

    name: str
    size: int
    scale: str  # attribute of Scales
    weight: str = ""  # key of a weight table, where the layout names it


def layout_slices(fields: Sequence[Field]) -> dict[str, slice]:
    """name -> slice of the consecutive blocks."""
    out, i = {}, 0
    for f in fields:
        out[f.name] = slice(i, i + f.size)
        i += f.size
    return out


def complete_weights(weights: Mapping[str, float] | None, table: Mapping[str, float], what: str) -> dict[str, float]:
    """The weights of a model by name, in the order of `table`: `table` itself (the paper's) when `weights` is None,
    else `weights`, which must name every key of `table` and no other, each a finite number ≥ 0 (ValueError)."""
    if weights is None:
        return dict(table)
    unknown, missing = sorted(set(weights) - set(table)), sorted(set(table) - set(weights))
    if unknown or missing:
        problems = ([f"unknown {unknown}"] if unknown else []) + ([f"missing {missing}"] if missing else [])
        raise ValueError(f"{what} weights: {'; '.join(problems)} (a complete mapping of {sorted(table)})")
    bad = {k: v for k, v in weights.items()
           if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v < 0}
    if bad:
        raise ValueError(f"{what} weights: not finite numbers ≥ 0: {bad}")
    return {k: float(weights[k]) for k in table}


def field_vector(fields: Sequence[Field], value: Callable[[Field], Any]) -> np.ndarray:
    """One float entry per layout entry: value(f) (a number, or an array of f.size) repeated over each block."""
    return np.concatenate([np.broadcast_to(np.asarray(value(f), dtype=float), (f.size,)) for f in fields])


@dataclass(frozen=True)
class Scales:
    """Physical normalization: length l [m] (nominal CoM height), time T = √(l/g) [s], mass m [kg].

    l defaults to 0.9 m (the CD-MPC default); the whole-body layout passes the CoM height of the robot's
    nominal posture.
    """

    mass: float
    length: float = 0.9
    gravity: float = STANDARD_GRAVITY  # |g| [m/s²]

    @property
    def time(self) -> float:
        return math.sqrt(self.length / self.gravity)

    @property
    def velocity(self) -> float:
        return self.length / self.time

    @property
    def angle(self) -> float:
        return 1.0

    @property
    def angular_velocity(self) -> float:
        return 1.0 / self.time

    @property
    def angular_acceleration(self) -> float:
        return 1.0 / self.time**2

    @property
    def stiffness(self) -> float:  # λ: λ² ~ g/l
        return 1.0 / self.time

    @property
    def force(self) -> float:
        return self.mass * self.gravity

    @property
    def moment(self) -> float:
        return self.mass * self.gravity * self.length

    @property
    def angular_momentum(self) -> float:
        return self.mass * self.length**2 / self.time

    def vector(self, fields: Sequence[Field]) -> np.ndarray:
        """The scale of every entry of a layout."""
        return field_vector(fields, lambda f: getattr(self, f.scale))
