"""Small-vector algebra on "components", the one language the leg IK's closed form, forward
kinematics and joint rates are written in.

A 3-vector (`Vec`) is a tuple of 3 components, a matrix (`Mat`) a tuple of 3 rows. A component is
a float (one sample: plain floats are far quicker than numpy calls on tiny arrays) or an array (N,)
over samples (contiguous: numpy's quickest layout). Constants are floats; with arrays, the products
and sums skip exact 0 and +-1 constants (no rounding changes: the same result). `Ops` holds the
operations that differ between the two modes: `FLOATS` for one pose, `ARRAYS` for N poses.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

TWO_PI = 2.0 * math.pi

Vec = tuple
Mat = tuple


class UnitAxis(Protocol):
    """What a turn about a fixed axis needs (`hmpc.robot.leg_ik.axes.Axis` has it)."""

    w: Vec  # the unit axis
    cross: Mat  # cross v = w x v


def _product(x, y):
    """x y, or None where a float factor is exactly 0; no multiplication by a float +-1."""
    if isinstance(x, float):
        if x == 0.0:
            return None
        if not isinstance(y, float):
            return y if x == 1.0 else -y if x == -1.0 else x * y
    elif isinstance(y, float):
        if y == 0.0:
            return None
        return x if y == 1.0 else -x if y == -1.0 else x * y
    return x * y


def sparse_dot(a, b):
    """sum_i a_i b_i, left to right, without the exactly-zero terms."""
    total = None
    for x, y in zip(a, b):
        term = _product(x, y)
        if term is not None:
            total = term if total is None else total + term
    return 0.0 if total is None else total


def _sparse_det2(u, v):
    """u_0 v_1 - u_1 v_0 without the exactly-zero terms."""
    a, b = _product(u[0], v[1]), _product(u[1], v[0])
    if b is None:
        return 0.0 if a is None else a
    return -b if a is None else a - b


def _sparse_mv(m: Mat, v: Vec) -> Vec:
    return sparse_dot(m[0], v), sparse_dot(m[1], v), sparse_dot(m[2], v)


def _sparse_mtv(m: Mat, v: Vec) -> Vec:
    return tuple(sparse_dot(col, v) for col in zip(*m))


def _sparse_rotate(axis: UnitAxis, c, s, v: Vec) -> Vec:
    """v turned about axis.w by the angle of cosine c and sine s (Rodrigues: c v + s w x v + (1 - c) (w.v) w)."""
    wxv, d = _sparse_mv(axis.cross, v), sparse_dot((1.0 - c,), (sparse_dot(axis.w, v),))
    return tuple(sparse_dot((c, s, d), terms) for terms in zip(v, wxv, axis.w))


# the same sums of products on plain floats, written out (and summed in the same order)
def _float_dot2(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1]


def float_dot3(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _float_mv(m: Mat, v: Vec) -> Vec:
    (a, b, c), (d, e, f), (g, h, i) = m
    return a * v[0] + b * v[1] + c * v[2], d * v[0] + e * v[1] + f * v[2], g * v[0] + h * v[1] + i * v[2]


def _float_mtv(m: Mat, v: Vec) -> Vec:
    (a, b, c), (d, e, f), (g, h, i) = m
    return a * v[0] + d * v[1] + g * v[2], b * v[0] + e * v[1] + h * v[2], c * v[0] + f * v[1] + i * v[2]


def _float_rotate(axis: UnitAxis, c: float, s: float, v: Vec) -> Vec:
    w = axis.w
    d = (1.0 - c) * (w[0] * v[0] + w[1] * v[1] + w[2] * v[2])
    return (c * v[0] + s * (w[1] * v[2] - w[2] * v[1]) + d * w[0],
            c * v[1] + s * (w[2] * v[0] - w[0] * v[2]) + d * w[1],
            c * v[2] + s * (w[0] * v[1] - w[1] * v[0]) + d * w[2])


def _tan_cos_sin(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of angles from t = tan(theta / 2) (numpy's tan is far quicker than its cos and sin)."""
    t = np.tan(0.5 * theta)
    inv = 1.0 / (1.0 + t * t)
    return (1.0 - t * t) * inv, 2.0 * t * inv


def _pick_arrays(which: np.ndarray, options: list):
    """Per sample, option `which` (N,) of 4 arrays (N,) or constants (kept where all are the same)."""
    if all(isinstance(o, float) and o == options[0] for o in options):
        return options[0]
    if options[0] is options[1] and options[2] is options[3]:  # a knee's, shared by its two ankle branches
        return np.where(which >= 2, options[2], options[0])
    return np.choose(which, options)


def take_rows(x, rows: np.ndarray):
    """Nested components (Vecs, Mats, named tuples, lists) taken at the sample indices `rows` (floats: constants)."""
    if isinstance(x, (tuple, list)):
        taken = [take_rows(c, rows) for c in x]
        return type(x)(*taken) if hasattr(x, "_fields") else type(x)(taken)
    return x if isinstance(x, float) else x[rows]


def _put(x: np.ndarray, rows: np.ndarray, mask: np.ndarray, value) -> np.ndarray:
    """x (an array (N,), changed) with value (at the samples rows) at the samples rows[mask]."""
    x[rows[mask]] = np.broadcast_to(value, mask.shape)[mask]
    return x


@dataclass(frozen=True)
class Ops:
    """Operations on components: floats or arrays (N,)."""

    dot2: Callable  # dot2(a, b): a_0 b_0 + a_1 b_1
    dot3: Callable  # dot3(a, b): a_0 b_0 + a_1 b_1 + a_2 b_2
    det2: Callable  # det2(u, v): u_0 v_1 - u_1 v_0
    mv: Callable  # mv(m, v): m v
    mtv: Callable  # mtv(m, v): m^T v
    rotate: Callable  # rotate(axis, c, s, v): v turned about axis.w by the angle of cosine c, sine s (Rodrigues)
    sqrt: Callable
    atan2: Callable
    acos: Callable
    cos_sin: Callable  # cos_sin(angle) -> (cos, sin)
    floor: Callable
    maximum: Callable
    minimum: Callable
    least: Callable  # least(x): x for a float, its least element for an array
    any: Callable
    select: Callable  # select(condition, if_true, if_false)
    rint: Callable
    argmin: Callable  # argmin(list of components): the index of the first least (per sample)
    pick: Callable  # pick(which, options): per sample, option `which` (from argmin)
    nonzero: Callable  # nonzero(mask): the samples where mask holds (None for floats)
    take: Callable  # take(nested components, rows): those at the samples `rows`
    put: Callable  # put(x, rows, mask, value): x with value at the samples rows[mask]

    def clip(self, x, lo, hi):
        return self.minimum(self.maximum(x, lo), hi)

    def wrap(self, angle):
        """angle [rad] wrapped to [-pi, pi)."""
        return angle - TWO_PI * self.floor((angle + math.pi) * (1.0 / TWO_PI))


FLOATS = Ops(
    dot2=_float_dot2, dot3=float_dot3, det2=lambda u, v: u[0] * v[1] - u[1] * v[0], mv=_float_mv, mtv=_float_mtv,
    rotate=_float_rotate, sqrt=math.sqrt, atan2=math.atan2, acos=math.acos,
    cos_sin=lambda a: (math.cos(a), math.sin(a)), floor=math.floor, maximum=max, minimum=min, least=lambda x: x,
    any=bool, select=lambda c, a, b: a if c else b, rint=round,
    argmin=lambda xs: min(range(len(xs)), key=xs.__getitem__), pick=lambda which, options: options[which],
    nonzero=lambda mask: None, take=lambda x, rows: x, put=lambda x, rows, mask, value: value if mask else x)
ARRAYS = Ops(
    dot2=sparse_dot, dot3=sparse_dot, det2=_sparse_det2, mv=_sparse_mv, mtv=_sparse_mtv, rotate=_sparse_rotate,
    sqrt=np.sqrt, atan2=np.arctan2, acos=np.arccos, cos_sin=_tan_cos_sin, floor=np.floor, maximum=np.maximum,
    minimum=np.minimum, least=np.min, any=np.any, select=np.where, rint=np.rint,
    argmin=lambda xs: np.argmin(np.array(np.broadcast_arrays(*xs)), 0), pick=_pick_arrays, nonzero=np.flatnonzero,
    take=take_rows, put=_put)


def vec(a) -> Vec:
    return tuple(np.asarray(a, dtype=float).tolist())


def mat(a) -> Mat:
    return tuple(tuple(row) for row in np.asarray(a, dtype=float).tolist())


def columns(a) -> tuple:
    """Samples (N, ...) as nested tuples of contiguous arrays (N,): a Vec of (N, 3), a Mat of (N, 3, 3)."""
    a = np.ascontiguousarray(np.moveaxis(np.asarray(a, dtype=float), 0, -1))
    return tuple(a) if a.ndim == 2 else tuple(columns(np.moveaxis(row, -1, 0)) for row in a)


def stack(v: Vec, n: int) -> np.ndarray:
    """A Vec of components as an array (n, len(v))."""
    return np.stack([np.broadcast_to(c, (n,)) for c in v], 1)


def add(a: Vec, b: Vec) -> Vec:
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


def sub(a: Vec, b: Vec) -> Vec:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def unit(a: Vec, xp: Ops) -> Vec:
    """a / |a| (0 where a is 0)."""
    n = xp.maximum(xp.sqrt(xp.dot3(a, a)), 1e-300)
    return a[0] / n, a[1] / n, a[2] / n


def mm(a: Mat, b: Mat, xp: Ops) -> Mat:
    """a b."""
    cols = tuple(zip(*b))
    return tuple(tuple(xp.dot3(row, col) for col in cols) for row in a)


def cross(a: Vec, b: Vec) -> Vec:
    """a x b."""
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
