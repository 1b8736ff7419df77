"""Leg inverse kinematics: the six leg joint angles from the base-link pose and the sole pose.

Poses are world poses: ``base_pos`` [m] and ``base_rot`` (3x3) of the base link
(``meta.base_link``), ``foot_pos`` [m] and ``foot_rot`` of the sole frame
(``meta.feet[side].frame``). Angles are rad, in ``meta.legs[side]`` order (hip to ankle).

Closed form where the chain allows it, detected from the pinocchio model: the first
three axes meet in one point (the hip), the last two meet in one point (the ankle) and
the fourth (knee) changes the hip-ankle distance (it need not be parallel to a hip axis;
link offsets and frame rotations are read from the joint placements). Then

1. the hip-ankle distance gives the knee (law of cosines about the knee axis, any
   offsets): two branches, one at full stretch. Within STRETCH_SNAP of full stretch the
   knee is exactly stretched; up to REACH_TOL beyond it the pose is reachable at full
   stretch (residual = the excess); further out it is reported unreachable;
2. the ankle-to-hip vector, seen from the foot and from the shank, gives the two ankle
   angles (Paden-Kahan subproblem 2: two branches);
3. the remaining rotation G = R_P^T R_foot (R_knee_to_foot)^T (R1 R2 R3)^T gives the three
   hip angles for whatever axes the hip has: subproblem 2 taking the third axis w3 to
   G w3 gives the first two (two branches), subproblem 1 the third.

Of the up to 8 candidates (each angle also shifted by 2 pi) the one taken is solvable, then
least out of the joint limits (LIMIT_WEIGHT), then nearest the reference (``guess``, else
the nominal posture): branch choice (e.g. knee >= 0 for a knee range [0, 140 deg]) and
continuity in one rule; at a singularity (an axis aligned with its vector) the free angle
stays at the reference. Nothing is clipped: unreachable poses and limit violations are
reported; other chains use Newton (Levenberg-Marquardt) alone.

The closed form is written once, on "components" (see `_Ops`): plain floats for one pose
(``LegIK.solve``, its answer checked by pinocchio forward kinematics) or numpy arrays over N
poses (``LegIK.solve_batch``, for sampled trajectories: a few microseconds a pose, checked by
a numpy forward kinematics of the 6-joint chain, `_Chain`, read once from the reduced
pinocchio model). Both choose by the same branch and bound (`_closed_form`: the hip step only
for the branches that can win) and polish answers whose residual exceeds TOL by the same
POLISH_STEPS Levenberg-Marquardt steps on `_Chain` (analytic world Jacobian), so a batch
sample equals the single solve with the same guess. No CasADi.

`LegIK.rates_batch` gives the joint rates [rad/s] of moving poses, the exact derivative of
the IK solution: the leg's 6x6 world Jacobian solved against the sole's twist relative to
the base link (vectorized on `_Chain`: block elimination at the hip point, two 3x3 solves).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from hmpc.errors import InputError
from hmpc.robot.meta import SIDES

if TYPE_CHECKING:  # a type only: importing the model would import MuJoCo
    from hmpc.robot.model import Robot

TOL = 1e-12  # [m | rad] Newton's target residual
REACH_TOL = 1e-9  # [m] a foot this far beyond full stretch is still reachable (at full stretch)
STRETCH_SNAP = 1e-14  # [m] this close to full stretch the knee is taken as exactly stretched
LIMIT_TOL = 1e-9  # [rad] slack of `within_limits`
GEOMETRY_TOL = 1e-9  # [m] axes nearer than this meet; unit axes whose cross product is below 1e-6 are parallel
DEFICIT_TOL = 1e-12  # [squared unit length] a subproblem-2 deficit above this is out of the axes' reach
SINGULAR = 1e-24  # [squared unit length] plane vectors shorter than this leave a turn free (singular)
RATE_SINGULAR = 1e-9  # |det| / product of column norms of a Jacobian block below this: singular (`rates_batch`)
MAX_ITER = 100
POLISH_STEPS = 3
LIMIT_WEIGHT = 1e3  # [rad of distance per rad of limit violation] in the choice among candidates (must be > 1)
CHUNK = 12288  # most samples per block of `solve_batch` (blocks of equal size)
METHODS = ("auto", "closed_form", "newton")
TWO_PI = 2.0 * math.pi


@dataclass
class LegIKResult:
    """One leg IK answer.

    theta: (6,) joint angles [rad] in ``meta.legs[side]`` order.
    residual: max of the achieved sole position error [m] and orientation error [rad]
        (pinocchio forward kinematics).
    reachable: the pose is in the leg's reach (``message`` says how far out otherwise).
    within_limits: theta is within ``robot.joint_limits`` (+- LIMIT_TOL); never clipped.
    method: "closed_form" or "newton".
    """

    theta: np.ndarray
    residual: float
    reachable: bool
    within_limits: bool
    method: str
    message: str = ""
    newton_steps: int = 0


# ---- components: floats (one sample) or numpy arrays (N,) (N samples) ----------------------
# A 3-vector is a tuple of 3 components, a matrix a tuple of 3 rows. A component is a float
# (one sample: plain floats are far quicker than numpy calls on tiny arrays) or an array (N,)
# over samples (contiguous: numpy's quickest layout). Constants are floats; with arrays, the
# products and sums skip exact 0 and +-1 constants (no rounding changes: the same result).
# `xp` holds the operations that differ between the two modes (`_FLOATS`, `_ARRAYS`).
Vec = tuple
Mat = tuple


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


def _sparse_dot(a, b):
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
    return _sparse_dot(m[0], v), _sparse_dot(m[1], v), _sparse_dot(m[2], v)


def _sparse_mtv(m: Mat, v: Vec) -> Vec:
    return tuple(_sparse_dot(col, v) for col in zip(*m))


def _sparse_rotate(axis: _Axis, c, s, v: Vec) -> Vec:
    """v turned about axis.w by the angle of cosine c and sine s (Rodrigues: c v + s w x v + (1 - c) (w.v) w)."""
    wxv, d = _sparse_mv(axis.cross, v), _sparse_dot((1.0 - c,), (_sparse_dot(axis.w, v),))
    return tuple(_sparse_dot((c, s, d), terms) for terms in zip(v, wxv, axis.w))


# the same sums of products on plain floats, written out (and summed in the same order)
def _float_dot2(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1]


def _float_dot3(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _float_mv(m: Mat, v: Vec) -> Vec:
    (a, b, c), (d, e, f), (g, h, i) = m
    return a * v[0] + b * v[1] + c * v[2], d * v[0] + e * v[1] + f * v[2], g * v[0] + h * v[1] + i * v[2]


def _float_mtv(m: Mat, v: Vec) -> Vec:
    (a, b, c), (d, e, f), (g, h, i) = m
    return a * v[0] + d * v[1] + g * v[2], b * v[0] + e * v[1] + h * v[2], c * v[0] + f * v[1] + i * v[2]


def _float_rotate(axis: _Axis, c: float, s: float, v: Vec) -> Vec:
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


@dataclass(frozen=True)
class _Ops:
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


_FLOATS = _Ops(
    dot2=_float_dot2, dot3=_float_dot3, det2=lambda u, v: u[0] * v[1] - u[1] * v[0], mv=_float_mv, mtv=_float_mtv,
    rotate=_float_rotate, sqrt=math.sqrt, atan2=math.atan2, acos=math.acos,
    cos_sin=lambda a: (math.cos(a), math.sin(a)), floor=math.floor, maximum=max, minimum=min, least=lambda x: x,
    any=bool, select=lambda c, a, b: a if c else b, rint=round,
    argmin=lambda xs: min(range(len(xs)), key=xs.__getitem__), pick=lambda which, options: options[which],
    nonzero=lambda mask: None, take=lambda x, rows: x, put=lambda x, rows, mask, value: value if mask else x)
_ARRAYS = _Ops(
    dot2=_sparse_dot, dot3=_sparse_dot, det2=_sparse_det2, mv=_sparse_mv, mtv=_sparse_mtv, rotate=_sparse_rotate,
    sqrt=np.sqrt, atan2=np.arctan2, acos=np.arccos, cos_sin=_tan_cos_sin, floor=np.floor, maximum=np.maximum,
    minimum=np.minimum, least=np.min, any=np.any, select=np.where, rint=np.rint,
    argmin=lambda xs: np.argmin(np.array(np.broadcast_arrays(*xs)), 0), pick=_pick_arrays, nonzero=np.flatnonzero,
    take=lambda x, rows: _rows(x, rows), put=lambda x, rows, mask, value: _put(x, rows, mask, value))


def _vec(a) -> Vec:
    return tuple(np.asarray(a, dtype=float).tolist())


def _mat(a) -> Mat:
    return tuple(tuple(row) for row in np.asarray(a, dtype=float).tolist())


def _columns(a) -> tuple:
    """Samples (N, ...) as nested tuples of contiguous arrays (N,): a Vec of (N, 3), a Mat of (N, 3, 3)."""
    a = np.ascontiguousarray(np.moveaxis(np.asarray(a, dtype=float), 0, -1))
    return tuple(a) if a.ndim == 2 else tuple(_columns(np.moveaxis(row, -1, 0)) for row in a)


def _rows(x, rows: np.ndarray):
    """Nested components (Vec, Mat, `_Group`, lists) taken at the sample indices `rows` (floats: constants)."""
    if isinstance(x, (tuple, list)):
        taken = [_rows(c, rows) for c in x]
        return type(x)(*taken) if hasattr(x, "_fields") else type(x)(taken)
    return x if isinstance(x, float) else x[rows]


def _put(x: np.ndarray, rows: np.ndarray, mask: np.ndarray, value) -> np.ndarray:
    """x (an array (N,), changed) with value (at the samples rows) at the samples rows[mask]."""
    x[rows[mask]] = np.broadcast_to(value, mask.shape)[mask]
    return x


def _stack(v: Vec, n: int) -> np.ndarray:
    """A Vec of components as an array (n, len(v))."""
    return np.stack([np.broadcast_to(c, (n,)) for c in v], 1)


def _add(a: Vec, b: Vec) -> Vec:
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


def _sub(a: Vec, b: Vec) -> Vec:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _unit(a: Vec, xp: _Ops) -> Vec:
    """a / |a| (0 where a is 0)."""
    n = xp.maximum(xp.sqrt(xp.dot3(a, a)), 1e-300)
    return a[0] / n, a[1] / n, a[2] / n


def _mm(a: Mat, b: Mat, xp: _Ops) -> Mat:
    """a b."""
    cols = tuple(zip(*b))
    return tuple(tuple(xp.dot3(row, col) for col in cols) for row in a)


class _Axis:
    """A fixed unit rotation axis w with a right-handed basis (e1, e2) of the plane normal to it."""

    def __init__(self, w):
        w = np.asarray(w, dtype=float) / np.linalg.norm(w)
        e1 = pin.skew(w) @ np.eye(3)[int(np.argmin(np.abs(w)))]
        e1 /= np.linalg.norm(e1)
        self.w, self.e1, self.e2 = _vec(w), _vec(e1), _vec(pin.skew(w) @ e1)
        self.cross = _mat(pin.skew(w))  # cross v = w x v

    def coords(self, v: Vec, xp: _Ops) -> tuple:
        """v's coordinates in the plane normal to w (a turn about w rotates them)."""
        return xp.dot3(self.e1, v), xp.dot3(self.e2, v)

    @staticmethod
    def turn(u: tuple, v: tuple, ref, xp: _Ops, trig: bool = True) -> tuple:
        """The angle [rad] turning plane coordinates u to v, with its cosine and sine (None
        without `trig`); `ref` where u or v is ~0 (a vector on the axis: the singular case,
        where any angle would do)."""
        s, c = xp.det2(u, v), xp.dot2(u, v)
        r2 = s * s + c * c
        angle, cos, sin = xp.atan2(s, c), None, None
        if trig:
            r = 1.0 / xp.sqrt(xp.maximum(r2, SINGULAR))
            cos, sin = c * r, s * r
        if xp.least(r2) < SINGULAR:
            singular = r2 < SINGULAR
            angle = xp.select(singular, xp.wrap(ref), angle)
            if trig:
                free_cos, free_sin = xp.cos_sin(ref)
                cos, sin = xp.select(singular, free_cos, cos), xp.select(singular, free_sin, sin)
        return angle, cos, sin

    def angle(self, u: Vec, v: Vec, ref, xp: _Ops) -> object:
        """Subproblem 1: the angle [rad] turning the unit vector u onto v about w."""
        return self.turn(self.coords(u, xp), self.coords(v, xp), ref, xp, trig=False)[0]


class _AxisPair:
    """Two fixed non-parallel unit axes w1, w2 through one point (subproblem 2)."""

    def __init__(self, first: _Axis, second: _Axis):
        self.first, self.second = first, second
        w1, w2 = first.w, second.w
        self.cos = _float_dot3(w1, w2)
        self.den = self.cos**2 - 1.0  # -|w1 x w2|^2
        normal = _vec(pin.skew(np.array(w1)) @ np.array(w2))
        # plane coordinates of z = alpha w1 + beta w2 + gamma w1 x w2 about each axis
        self.z_in_2 = tuple(zip(second.coords(w1, _FLOATS), second.coords(normal, _FLOATS)))
        self.z_in_1 = tuple(zip(first.coords(w2, _FLOATS), first.coords(normal, _FLOATS)))

    def solve(self, p: Vec, q: Vec, ref1, ref2, xp: _Ops, trig1: bool = True) -> tuple[list, object]:
        """Angles (t1, t2) with exp(w1 t1) exp(w2 t2) p = q for unit vectors p, q: both
        branches, each ((t1, cos, sin), (t2, cos, sin)) (t1's cos, sin only with `trig1`), and
        the deficit >= 0 (0 when solvable, else how far, in squared unit length, q is out of
        the two axes' reach; the branches then are the nearest turn)."""
        p2, q1 = xp.dot3(p, self.second.w), xp.dot3(q, self.first.w)
        inv = 1.0 / self.den
        alpha = xp.dot2((self.cos * inv, -inv), (p2, q1))  # z = exp(w2 t2) p = exp(-w1 t1) q
        beta = xp.dot2((-inv, self.cos * inv), (p2, q1))
        gamma2 = 1.0 - alpha * alpha - beta * beta
        if self.cos != 0.0:
            gamma2 = gamma2 - 2.0 * self.cos * alpha * beta
        gamma2 = gamma2 * -inv
        gamma = xp.sqrt(xp.maximum(gamma2, 0.0))
        p_in_2, q_in_1 = self.second.coords(p, xp), self.first.coords(q, xp)
        out = []
        for g in (gamma, -gamma):
            a, b = (alpha, g), (beta, g)
            z_in_2 = xp.dot2(a, self.z_in_2[0]), xp.dot2(a, self.z_in_2[1])
            z_in_1 = xp.dot2(b, self.z_in_1[0]), xp.dot2(b, self.z_in_1[1])
            out.append((_Axis.turn(z_in_1, q_in_1, ref1, xp, trig1), _Axis.turn(p_in_2, z_in_2, ref2, xp)))
        return out, xp.maximum(-gamma2, 0.0)


def _lines_meet(origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, float]:
    """The point nearest to the lines (origin, unit direction) and its largest distance [m]
    to them (inf where they are all parallel)."""
    projs = [np.eye(3) - np.outer(d, d) for d in dirs]
    a, b = sum(projs), sum(pr @ o for pr, o in zip(projs, origins))
    if np.linalg.matrix_rank(a, tol=1e-9) < 3:
        return np.zeros(3), np.inf
    x = np.linalg.solve(a, b)
    return x, max(float(np.linalg.norm(pr @ (x - o))) for pr, o in zip(projs, origins))


# ---- the closed form ------------------------------------------------------------------
@dataclass(eq=False)
class _ClosedForm:
    """Constants of an analytic 6-joint leg. Frames: P is the leg's parent joint frame,
    k the frame of leg joint k after its rotation, F the sole frame; points are [m].
    The hip rotation is R1 X1 R2 X2 R3 X3 = exp(w1 h1) exp(w2 h2) exp(w3 h3) R1 R2 R3 (hip
    axes w in P at zero angles) and the knee-to-foot one M = R4 X4 R5 X5 X6' R6 Rf with
    X6' = R6 X6 R6^T (Rk: joint placements, Xk: joint rotations, Rf: the sole frame's)."""

    hip: _AxisPair  # w1, w2
    hip_last: _Axis  # w3
    hip_knee_rot: Mat  # R1 R2 R3 R4
    hip_last_3: Vec  # R4^T (R1 R2 R3)^T w3: the third hip axis in the knee's placement frame
    hip_p: Vec  # hip point in P
    knee: _Axis  # knee axis in frame 4
    hip_k: Vec  # R4^T (hip - knee origin): hip point in frame 4 at knee 0
    ankle_k: Vec  # ankle point in frame 4
    ankle: _AxisPair  # axis 5 in its joint frame, axis 6 turned by R6
    ankle_rot5: Mat  # R5
    foot_rot6: Mat  # R6 Rf
    ankle_f: Vec  # ankle point in F
    cos_k: float  # hip-ankle distance^2 = cos_k + 2 rho cos(knee - phi)
    rho: float
    phi: float

    @cached_property
    def reach(self) -> tuple[float, float]:
        """Least and largest hip-ankle distance [m]."""
        return math.sqrt(max(self.cos_k - 2 * self.rho, 0.0)), math.sqrt(self.cos_k + 2 * self.rho)


def _analyse(origins: np.ndarray, rots: np.ndarray, axes: np.ndarray, placements: list[pin.SE3],
             sole: pin.SE3, sole_placement: pin.SE3) -> tuple[_ClosedForm | None, str]:
    """The closed-form constants of a leg from its zero-angle joint frames in P
    (origins (6, 3), rotations (6, 3, 3), axes (6, 3) in each joint frame), the joint
    placements, the zero-angle sole frame in P and its placement in the last joint's
    frame; or None and why not."""
    dirs = np.einsum("kij,kj->ki", rots, axes)
    hip, hip_miss = _lines_meet(origins[:3], dirs[:3])
    if hip_miss > GEOMETRY_TOL:
        return None, f"the first three axes do not meet in one point (miss by {hip_miss:.3g} m)"
    ankle, ankle_miss = _lines_meet(origins[4:], dirs[4:])
    if ankle_miss > GEOMETRY_TOL:
        return None, f"the last two axes do not meet in one point (miss by {ankle_miss:.3g} m)"
    rot5, rot6 = placements[4].rotation, placements[5].rotation
    pairs = {"first and second hip": (dirs[0], dirs[1]), "second and third hip": (dirs[1], dirs[2]),
             "ankle": (axes[4], rot6 @ axes[5])}
    for what, (u, v) in pairs.items():
        if np.linalg.norm(pin.skew(u) @ v) < 1e-6:
            return None, f"the {what} axes are parallel"
    knee_rot, knee_axis = placements[3].rotation, axes[3]
    hip_3 = rots[2].T @ (hip - origins[2])
    ankle_k = rots[3].T @ (ankle - origins[3])
    d, w, c = knee_rot @ knee_axis, knee_rot @ ankle_k, placements[3].translation - hip_3
    c_perp, w_perp = c - d * (d @ c), w - d * (d @ w)
    a_cos, b_sin = float(c_perp @ w_perp), float(c @ (pin.skew(d) @ w))
    rho = float(np.hypot(a_cos, b_sin))
    if rho < 1e-6:
        return None, "the knee does not change the hip-ankle distance"
    return _ClosedForm(
        hip=_AxisPair(_Axis(dirs[0]), _Axis(dirs[1])), hip_last=_Axis(dirs[2]), hip_knee_rot=_mat(rots[2] @ knee_rot),
        hip_last_3=_vec(knee_rot.T @ rots[2].T @ dirs[2]), hip_p=_vec(hip), knee=_Axis(knee_axis),
        hip_k=_vec(knee_rot.T @ (hip_3 - placements[3].translation)), ankle_k=_vec(ankle_k),
        ankle=_AxisPair(_Axis(axes[4]), _Axis(rot6 @ axes[5])), ankle_rot5=_mat(rot5),
        foot_rot6=_mat(rot6 @ sole_placement.rotation), ankle_f=_vec(sole.rotation.T @ (ankle - sole.translation)),
        cos_k=float(c @ c + w @ w + 2 * (d @ c) * (d @ w)), rho=rho, phi=float(np.arctan2(b_sin, a_cos)),
    ), ""


def _knee_angles(cf: _ClosedForm, dist, xp: _Ops) -> tuple[list[tuple], object]:
    """Both knee branches (angle [rad] in [-pi, pi], cosine, sine) for a hip-ankle distance [m],
    and whether the knee is at full stretch (within STRETCH_SNAP of it or beyond: then both are
    exactly `phi`; fully folded, `phi + pi`)."""
    d_min, d_max = cf.reach
    stretched = dist >= d_max - STRETCH_SNAP
    x = xp.clip((dist * dist - cf.cos_k) / (2 * cf.rho), -1.0, 1.0)  # cos(knee - phi)
    x = xp.select(stretched, 1.0, xp.select(dist <= d_min + STRETCH_SNAP, -1.0, x))
    rel, sin_rel = xp.acos(x), xp.sqrt(1.0 - x * x)
    plus, minus = cf.phi + rel, cf.phi - rel
    if cf.phi != 0.0:  # else both are in [-pi, pi] already
        plus, minus = xp.wrap(plus), xp.wrap(minus)
    cs = math.cos(cf.phi), math.sin(cf.phi)
    return [(plus, xp.det2(cs, (sin_rel, x)), xp.dot2(cs, (sin_rel, x))),
            (minus, xp.dot2(cs, (x, sin_rel)), xp.det2((x, sin_rel), cs))], stretched


class _Group(NamedTuple):
    """One (knee, ankle) branch: the knee angle [rad], cosine, sine, the third hip axis in the
    ankle's frame 5 at ankle angles 0, both ankle angles [rad] with cosines and sines, and the
    ankle subproblem's deficit."""

    knee: object
    c4: object
    s4: object
    w3_5: Vec
    a5: object
    c5: object
    s5: object
    a6: object
    c6: object
    s6: object
    deficit: object


def _ankle_branches(cf: _ClosedForm, xp: _Ops, r_p: Mat, p_p: Vec, r_f: Mat,
                    p_f: Vec, ref: tuple) -> tuple[list[_Group], tuple, object, object]:
    """Steps 1 and 2 of the closed form for the leg's parent frame P at (r_p, p_p [m]) and the
    sole frame F at (r_f, p_f [m]) in the world (`ref` (6) [rad] for singular angles): the 4
    (knee, ankle) branches, what the hip step needs of the poses (R_P^T R_F, the first hip axis
    seen from the foot), the hip-ankle distance [m] and whether the knee is stretched."""
    v_w = _sub(_add(p_p, xp.mv(r_p, cf.hip_p)), _add(p_f, xp.mv(r_f, cf.ankle_f)))  # ankle to hip
    dist = xp.sqrt(xp.dot3(v_w, v_w))
    knees, stretched = _knee_angles(cf, dist, xp)
    foot_hip = _unit(xp.mv(cf.foot_rot6, xp.mtv(r_f, v_w)), xp)  # the ankle-to-hip direction seen from the foot
    foot_w1 = xp.mv(cf.foot_rot6, xp.mtv(r_f, xp.mv(r_p, cf.hip.first.w)))  # the first hip axis seen from the foot
    r_pf = tuple(tuple(xp.dot3(col_p, col_f) for col_f in zip(*r_f)) for col_p in zip(*r_p))  # R_P^T R_F
    groups = []
    for knee, c4, s4 in knees:
        # ankle: the ankle-to-hip vector seen from the foot equals the one seen from the shank
        shank_hip = _unit(xp.mtv(cf.ankle_rot5, _sub(xp.rotate(cf.knee, c4, -s4, cf.hip_k), cf.ankle_k)), xp)
        ankles, deficit = cf.ankle.solve(foot_hip, shank_hip, ref[4], ref[5], xp)
        w3_5 = xp.mtv(cf.ankle_rot5, xp.rotate(cf.knee, c4, -s4, cf.hip_last_3))
        groups += [_Group(knee, c4, s4, w3_5, *a5, *a6, deficit) for a5, a6 in ankles]
    return groups, (r_pf, foot_w1), dist, stretched


def _hip_candidates(cf: _ClosedForm, xp: _Ops, shared: tuple, group: _Group, ref: tuple, limits: tuple) -> tuple:
    """Step 3 for one (knee, ankle) branch (`shared`, `limits` as in `_closed_form`): its 2
    candidates' angles (6 each, in joint order, shifted by `_nearest_turn`), their costs (of
    `_closed_form`'s choice) and the branch's deficit."""
    r_pf, foot_w1 = shared
    w1, g = cf.hip.first.w, group
    # hip rotation G = R_P^T R_F M^T (R1 R2 R3)^T, applied to w3 and (transposed) to w1
    w3_6 = xp.rotate(cf.ankle.second, g.c6, -g.s6, xp.rotate(cf.ankle.first, g.c5, -g.s5, g.w3_5))
    g_w3 = xp.mv(r_pf, xp.mtv(cf.foot_rot6, w3_6))
    u = xp.rotate(cf.ankle.first, g.c5, g.s5, xp.rotate(cf.ankle.second, g.c6, g.s6, foot_w1))
    gt_w1 = xp.mv(cf.hip_knee_rot, xp.rotate(cf.knee, g.c4, g.s4, xp.mv(cf.ankle_rot5, u)))
    hips, hip_def = cf.hip.solve(cf.hip_last.w, g_w3, ref[0], ref[1], xp, trig1=False)
    deficit = xp.maximum(hip_def, g.deficit)
    lower = [_nearest_turn(a, j, ref, limits, xp) for a, j in ((g.knee, 3), (g.a5, 4), (g.a6, 5))]
    angles, costs = [], []
    for (h1, _, _), (h2, c2, s2) in hips:  # exp(w3 h3) G^T w1 = exp(-w2 h2) w1
        h3 = cf.hip_last.angle(gt_w1, xp.rotate(cf.hip.second, c2, -s2, w1), ref[2], xp)
        turns = [_nearest_turn(a, j, ref, limits, xp) for j, a in enumerate((h1, h2, h3))] + lower
        cost = turns[0][1]
        for _, c in turns[1:]:
            cost = cost + c
        angles.append([x for x, _ in turns])
        costs.append(cost + _penalty(deficit))
    return angles, costs, deficit


def _pick(xp: _Ops, which, options: list):
    """Per sample, the component of option `which` (an index, or indices (N,)) of nested
    options (Vecs, `_Group`s)."""
    if not isinstance(which, np.ndarray):
        return options[which]
    if isinstance(options[0], tuple):
        picked = [_pick(xp, which, parts) for parts in zip(*options)]
        return type(options[0])(*picked) if hasattr(options[0], "_fields") else tuple(picked)
    return xp.pick(which, options)


def _penalty(deficit):
    """The cost of an unsolvable candidate (deficit > DEFICIT_TOL)."""
    return (deficit > DEFICIT_TOL) * (1e9 + deficit)


def _nearest_turn(angle, joint: int, ref: tuple, limits: tuple, xp: _Ops) -> tuple:
    """Of `angle` [rad] (in [-pi, pi]) of joint `joint` shifted by -2 pi, 0, 2 pi, the one of
    least cost |x - ref| + LIMIT_WEIGHT * (its violation of [lo, hi]), and that cost (limits:
    lo, hi and clip(ref, lo, hi) per joint). The cost is convex with its minimum at
    clip(ref, lo, hi) (LIMIT_WEIGHT > 1): only the two shifts around it are compared (the
    lower one where they cost the same)."""
    r, (lo, hi, bounded) = ref[joint], limits[joint]
    x0 = angle + TWO_PI * xp.clip(xp.floor((bounded - angle) * (1.0 / TWO_PI)), -1.0, 0.0)
    x1 = x0 + TWO_PI
    c0 = abs(x0 - r) + LIMIT_WEIGHT * xp.maximum(xp.maximum(lo - x0, x0 - hi), 0.0)
    c1 = abs(x1 - r) + LIMIT_WEIGHT * xp.maximum(xp.maximum(lo - x1, x1 - hi), 0.0)
    return x0 + TWO_PI * (c1 < c0), xp.minimum(c0, c1)


def _closed_form(cf: _ClosedForm, xp: _Ops, r_p: Mat, p_p: Vec, r_f: Mat, p_f: Vec, ref: tuple, lo: list[float],
                 hi: list[float]) -> tuple[list, object, object, object]:
    """The closed-form solution near `ref` (6 components) [rad] within the limits [lo, hi] (6
    floats each; see `_ankle_branches` for the poses): its 6 angles [rad] and deficit, the
    hip-ankle distance [m] and whether the knee is stretched.

    Of the 8 candidates (knee, ankle, hip branch; in that order, and each angle shifted by a
    multiple of 2 pi) the one taken is solvable (deficit <= DEFICIT_TOL), then least out of the
    limits, then nearest `ref`; the first such. Exactly that, by branch and bound: the hip step
    is taken first for the (knee, ankle) branch of least lower bound of the cost (its knee and
    ankle distances to `ref` modulo 2 pi, its ankle deficit), then for the other branches only
    where their bound does not exceed the cost found (by more than 1e-9: far above rounding)."""
    groups, shared, dist, stretched = _ankle_branches(cf, xp, r_p, p_p, r_f, p_f, ref)
    limits = [(a, b, xp.clip(r, a, b)) for r, a, b in zip(ref, lo, hi)]

    def gap(angle, joint: int):  # the distance to ref modulo 2 pi
        d = angle - ref[joint]
        return abs(d - TWO_PI * xp.rint(d * (1.0 / TWO_PI)))

    bound = [_penalty(g.deficit) + gap(g.knee, 3) + gap(g.a5, 4) + gap(g.a6, 5) for g in groups]
    first = xp.argmin(bound)
    x, c, deficit = _hip_candidates(cf, xp, shared, _pick(xp, first, groups), ref, limits)
    second = c[1] < c[0]
    theta, cost, index = [xp.select(second, b, a) for a, b in zip(*x)], xp.minimum(c[0], c[1]), 2 * first + second
    for g, group in enumerate(groups):
        need = (bound[g] <= cost + 1e-9) & (first != g)
        if not xp.any(need):
            continue
        rows = xp.nonzero(need)
        take = functools.partial(xp.take, rows=rows)
        x, c, d = _hip_candidates(cf, xp, take(shared), take(group), take(ref), take(limits))
        for h in (0, 1):  # the first of the least cost in the candidates' order
            better = (c[h] < take(cost)) | ((c[h] == take(cost)) & (2 * g + h < take(index)))
            theta = [xp.put(t, rows, better, v) for t, v in zip(theta, x[h])]
            cost, index = xp.put(cost, rows, better, c[h]), xp.put(index, rows, better, 2 * g + h)
            deficit = xp.put(deficit, rows, better, d)
    return theta, deficit, dist, stretched


# ---- forward kinematics in components, Levenberg-Marquardt -----------------------------------
# evaluate(theta (m, 6), rows (m,)) -> errors e (m, 6), residuals (m,), A (m, 6, 6) with
# e(theta + dq) ~ e - A dq, for those rows of a set of poses
Evaluate = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def _levenberg_marquardt(evaluate: Evaluate, theta: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray,
                                                                                      np.ndarray]:
    """Damped Newton on n pose errors from angles theta (n, 6) [rad], each until its residual is
    <= TOL or it took `steps` steps (accepted or not): (theta, residuals (n,), steps taken (n,))."""
    theta = np.array(theta, dtype=float)
    e, res, a = evaluate(theta, np.arange(len(theta)))
    damping, taken = np.full(len(theta), 1e-6), np.zeros(len(theta), dtype=int)
    for _ in range(steps):
        act = np.flatnonzero(res > TOL)
        if not act.size:
            break
        taken[act] += 1
        at = a[act].transpose(0, 2, 1)
        step = np.linalg.solve(at @ a[act] + damping[act, None, None] * np.eye(6), at @ e[act, :, None])[..., 0]
        e_new, res_new, a_new = evaluate(theta[act] + step, act)
        better = np.einsum("ni,ni->n", e_new, e_new) < np.einsum("ni,ni->n", e[act], e[act])
        up = act[better]
        theta[up] += step[better]
        e[up], res[up], a[up] = e_new[better], res_new[better], a_new[better]
        damping[up] = np.maximum(damping[up] / 10.0, 1e-12)
        damping[act[~better]] *= 10.0
    return theta, res, taken


def _pose_error(rot: Mat, pos: Vec, target_rot: Mat, target_pos: Vec, xp: _Ops) -> tuple:
    """Error of a sole pose to its target (world): the position error (target - pos) [m], the
    rotation vector of R_target R^T [rad] and the residual max(|position error|, angle)."""
    dp = _sub(target_pos, pos)
    trace = _sparse_dot(sum(target_rot, ()), sum(rot, ()))  # of x = R_target R^T, x_ij = target row i . row j
    skew = [xp.dot3(target_rot[i], rot[j]) - xp.dot3(target_rot[j], rot[i]) for i, j in ((2, 1), (0, 2), (1, 0))]
    sin = 0.5 * xp.sqrt(xp.dot3(skew, skew))
    angle = xp.atan2(sin, 0.5 * (trace - 1.0))
    scale = 0.5 * angle / xp.maximum(sin, 1e-300)
    return dp, tuple(x * scale for x in skew), xp.maximum(xp.sqrt(xp.dot3(dp, dp)), angle)


def _polish(chain: _Chain, base_rot: Mat, base_pos: Vec, foot_rot: Mat, foot_pos: Vec,
            theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Up to POLISH_STEPS Levenberg-Marquardt steps with `_Chain`'s world Jacobian on closed-form
    answers theta (m, 6) [rad] to world poses (base link, sole; components (m,)): (theta,
    residuals (m,), steps taken (m,)). The same for `solve` (m = 1) and `solve_batch`."""
    evaluate = chain.evaluator(*chain.parent(base_rot, base_pos, _ARRAYS), foot_rot, foot_pos)
    return _levenberg_marquardt(evaluate, theta, POLISH_STEPS)


@dataclass(eq=False)
class _Chain:
    """The 6-joint leg for forward kinematics in components (numpy over N samples at once).
    Frame k = frame k-1 (0: the leg's parent joint frame P) times its placement (rots[k],
    trans[k] [m]) times the turn about axes[k] (in frame k) by theta_k; the sole frame =
    frame 6 times (sole_rot, sole_trans [m])."""

    rots: list[Mat]
    trans: list[Vec]
    axes: list[_Axis]
    sole_rot: Mat
    sole_trans: Vec
    root_rot: Mat  # P in the base link frame
    root_trans: Vec

    @classmethod
    def build(cls, placements: list[pin.SE3], axes: np.ndarray, sole: pin.SE3, base_in_root: pin.SE3) -> _Chain:
        root = base_in_root.inverse()
        return cls([_mat(pl.rotation) for pl in placements], [_vec(pl.translation) for pl in placements],
                   [_Axis(a) for a in axes], _mat(sole.rotation), _vec(sole.translation), _mat(root.rotation),
                   _vec(root.translation))

    def parent(self, base_rot: Mat, base_pos: Vec, xp: _Ops) -> tuple[Mat, Vec]:
        """World pose of P from the base link's."""
        return _mm(base_rot, self.root_rot, xp), _add(base_pos, xp.mv(base_rot, self.root_trans))

    def forward(self, rot: Mat, pos: Vec, theta, xp: _Ops) -> tuple[Mat, Vec, list[Vec], list[Vec]]:
        """From the world pose of P and the angles theta (6) [rad]: the world sole pose (rotation,
        position [m]), the joint origins [m] and the joint axes in the world."""
        rot, pos, origins, axes = self._walk(rot, pos, theta, xp)
        return _mm(rot, self.sole_rot, xp), _add(pos, xp.mv(rot, self.sole_trans)), origins, axes

    def joint_axes(self, rot: Mat, pos: Vec, theta, xp: _Ops) -> tuple[Vec, list[Vec], list[Vec]]:
        """As `forward` but without the sole rotation: the world sole position [m], joint origins [m]
        and joint axes."""
        rot, pos, origins, axes = self._walk(rot, pos, theta, xp)
        return _add(pos, xp.mv(rot, self.sole_trans)), origins, axes

    def _walk(self, rot: Mat, pos: Vec, theta, xp: _Ops) -> tuple[Mat, Vec, list[Vec], list[Vec]]:
        """Down the chain from P: the last link's rotation and origin, the joint origins and axes (world);
        a principal axis's turn changes two columns only (`_turn_columns`)."""
        origins, axes = [], []
        for k, axis in enumerate(self.axes):
            pos = _add(pos, xp.mv(rot, self.trans[k]))
            rot = _mm(rot, self.rots[k], xp)
            origins.append(pos)
            axes.append(xp.mv(rot, axis.w))
            rot = _turn_columns(rot, axis, *xp.cos_sin(theta[k]), xp)
        return rot, pos, origins, axes

    def evaluator(self, rot: Mat, pos: Vec, target_rot: Mat, target_pos: Vec) -> Evaluate:
        """`Evaluate` of sole targets from poses of P (world, components (m,)), with the world
        Jacobian: columns axis x (sole - joint origin) and axis."""

        def evaluate(theta: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            n, xp = len(theta), _ARRAYS
            sole_rot, sole_pos, origins, axes = self.forward(_rows(rot, rows), _rows(pos, rows),
                                                             np.ascontiguousarray(theta.T), xp)
            dp, dr, residual = _pose_error(sole_rot, sole_pos, _rows(target_rot, rows), _rows(target_pos, rows), xp)
            sole, axes = _stack(sole_pos, n), np.stack([_stack(a, n) for a in axes], 2)
            arms = sole[:, :, None] - np.stack([_stack(o, n) for o in origins], 2)
            jac = np.concatenate([np.cross(axes, arms, axis=1), axes], 1)
            return np.concatenate([_stack(dp, n), _stack(dr, n)], 1), np.broadcast_to(residual, (n,)).copy(), jac

        return evaluate


# ---- one leg ---------------------------------------------------------------------------
class _Leg:
    """One leg: its reduced pinocchio model (free flyer + 6 joints), limits and analysis."""

    def __init__(self, robot: Robot, side: str):
        pm, meta = robot.pin_model, robot.meta
        self.names = list(meta.legs[side])
        self.index = np.array([robot.index[n] for n in self.names])
        ids = [pm.getJointId(n) for n in self.names]
        base_frame = pm.frames[_frame_id(pm, meta.base_link, pin.FrameType.BODY)]
        sole_frame = pm.frames[_frame_id(pm, meta.feet[side].frame, None)]
        chain_ok = len(ids) == 6 and [pm.parents[j] for j in ids] == [base_frame.parentJoint] + ids[:-1]
        if not chain_ok or sole_frame.parentJoint != ids[-1]:
            raise InputError(meta.path, f"the {side} leg is not a chain of 6 joints from the base link "
                                        f"{meta.base_link!r} to the sole frame {meta.feet[side].frame!r}")
        lock = [j for j in range(2, pm.njoints) if j not in ids]
        self.model = pin.buildReducedModel(pm, lock, pin.neutral(pm))
        self.data = self.model.createData()
        self.sole_id = self.model.getFrameId(meta.feet[side].frame)
        base_reduced = self.model.frames[_frame_id(self.model, meta.base_link, pin.FrameType.BODY)]
        if base_reduced.parentJoint != 1 or list(self.model.parents)[2:] != list(range(1, 7)):
            raise InputError(meta.path, f"the {side} leg does not hang from the base link {meta.base_link!r}")
        self.base_in_root = base_reduced.placement  # base link in the leg's parent (root) frame P
        lo, hi = robot.joint_limits
        self.lo, self.hi = lo[self.index], hi[self.index]
        self.limits = self.lo.tolist(), self.hi.tolist()
        self.nominal = robot.nominal_theta()[self.index]
        self.chain: _Chain | None = None  # numpy kinematics, where the closed form is available
        self.closed, self.why_not = self._analyse()

    def _analyse(self) -> tuple[_ClosedForm | None, str]:
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, pin.neutral(m))  # the root at the origin: world = P
        pin.updateFramePlacements(m, d)
        joints = range(2, 8)
        axes = []
        for j in joints:
            s = pin.getJointJacobian(m, d, j, pin.LOCAL)[:, m.joints[j].idx_v]
            if np.linalg.norm(s[:3]) > 1e-12 or abs(np.linalg.norm(s[3:]) - 1.0) > 1e-12:
                return None, f"joint {m.names[j]!r} is not a revolute joint about an axis through its origin"
            axes.append(s[3:])
        origins = np.array([d.oMi[j].translation for j in joints])
        rots = np.array([d.oMi[j].rotation for j in joints])
        placements = [m.jointPlacements[j] for j in joints]
        sole_placement = m.frames[self.sole_id].placement
        closed, why_not = _analyse(origins, rots, np.array(axes), placements, d.oMf[self.sole_id], sole_placement)
        if closed is not None:
            self.chain = _Chain.build(placements, np.array(axes), sole_placement, self.base_in_root)
        return closed, why_not

    # pinocchio evaluations -----------------------------------------------------------
    def config(self, root: pin.SE3, theta: np.ndarray) -> np.ndarray:
        return np.concatenate([pin.SE3ToXYZQUAT(root), theta])

    def sole(self, root: pin.SE3, theta: np.ndarray) -> pin.SE3:
        """World pose of the sole frame (pinocchio forward kinematics)."""
        pin.forwardKinematics(self.model, self.data, self.config(root, theta))
        return pin.updateFramePlacement(self.model, self.data, self.sole_id)

    def error(self, root: pin.SE3, theta: np.ndarray, target: pin.SE3) -> tuple[np.ndarray, float]:
        """Sole pose error (6,): world position [m], log3(R^T R_target) [rad]; and its residual."""
        achieved = self.sole(root, theta)
        e = np.concatenate([target.translation - achieved.translation,
                            pin.log3(achieved.rotation.T @ target.rotation)])
        return e, _residual(e)

    def evaluator(self, root: pin.SE3, target: pin.SE3) -> Evaluate:
        """`Evaluate` of one pose (rows ignored) by pinocchio: `error` and its LOCAL-frame A."""

        def evaluate(theta: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            pin.computeJointJacobians(self.model, self.data, self.config(root, theta[0]))  # and the kinematics
            achieved = pin.updateFramePlacement(self.model, self.data, self.sole_id)
            jac = pin.getFrameJacobian(self.model, self.data, self.sole_id, pin.LOCAL)
            x = achieved.rotation.T @ target.rotation
            e = np.concatenate([target.translation - achieved.translation, pin.log3(x)])
            a = np.vstack([achieved.rotation @ jac[:3, 6:], pin.Jlog3(x) @ x.T @ jac[3:, 6:]])
            return e[None], np.array([_residual(e)]), a[None]

        return evaluate

    def newton(self, root: pin.SE3, target: pin.SE3, theta: np.ndarray, steps: int) -> tuple[np.ndarray, float, int]:
        """Levenberg-Marquardt on the sole pose error from `theta` [rad]: (theta, residual, steps taken)."""
        theta, res, taken = _levenberg_marquardt(self.evaluator(root, target), np.asarray(theta)[None], steps)
        return theta[0], float(res[0]), int(taken[0])

    def within_limits(self, theta: np.ndarray) -> np.ndarray:
        """Whether angles (..., 6) [rad] are within the limits (+- LIMIT_TOL) (...)."""
        return ((theta >= self.lo - LIMIT_TOL) & (theta <= self.hi + LIMIT_TOL)).all(-1)

    def reach_excess(self, dist):
        """How far [m] hip-ankle distances are beyond the largest and below the least one
        (out of reach where either exceeds REACH_TOL)."""
        d_min, d_max = self.closed.reach
        return dist - d_max, d_min - dist

    def reach_message(self, dist: float) -> str:
        """'' where a hip-ankle distance [m] is within reach, else how far it is out."""
        d_min, d_max = self.closed.reach
        beyond, short = self.reach_excess(dist)
        if beyond > REACH_TOL:
            return f"foot {beyond:.4g} m beyond the leg's reach (hip-ankle {dist:.4g} m > {d_max:.4g} m)"
        if short > REACH_TOL:
            return f"foot {short:.4g} m too close to the hip (hip-ankle {dist:.4g} m < {d_min:.4g} m)"
        return ""

    def hip_ankle_distance(self, parent: pin.SE3, target: pin.SE3) -> float:
        cf = self.closed
        return float(np.linalg.norm(parent.act(np.array(cf.hip_p)) - target.act(np.array(cf.ankle_f))))


def _frame_id(model: pin.Model, name: str, kind) -> int:
    """A frame by name, preferring the given type (a body frame rather than its joint's)."""
    if kind is not None and model.existFrame(name, kind):
        return model.getFrameId(name, kind)
    if not model.existFrame(name):
        raise InputError(None, f"no frame {name!r} in the pinocchio model")
    return model.getFrameId(name)


def _residual(e: np.ndarray) -> float:
    """max(|position error| [m], |orientation error| [rad]) of a pose error (6,)."""
    return math.sqrt(max(e[:3] @ e[:3], e[3:] @ e[3:]))


# ---- the solver --------------------------------------------------------------------------
class LegIK:
    """Inverse kinematics of both legs of a robot (see the module docstring)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.legs = {side: _Leg(robot, side) for side in SIDES}

    def closed_form_available(self, side: str) -> tuple[bool, str]:
        """Whether the leg has the closed form, and why not."""
        leg = self._leg(side)
        return leg.closed is not None, leg.why_not

    def forward(self, side: str, base_pos, base_rot, theta) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and rotation of the sole frame for leg angles theta (6,) [rad]."""
        leg = self._leg(side)
        m = leg.sole(self._root(leg, base_pos, base_rot), np.asarray(theta, dtype=float))
        return m.translation.copy(), m.rotation.copy()

    def solve(self, side: str, base_pos, base_rot, foot_pos, foot_rot, guess=None,
              method: str = "auto") -> LegIKResult:
        """Leg angles putting the sole frame at (foot_pos [m], foot_rot) in the world with the
        base link at (base_pos [m], base_rot). `guess` (6,) [rad]: the solution to stay near
        (default: the nominal posture). `method`: "auto" (closed form where the leg has it,
        else Newton), "closed_form" or "newton" (Levenberg-Marquardt from the guess only).
        Never raises for an unreachable pose: reports it in the result."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, not {method!r}")
        leg = self._leg(side)
        base = np.asarray(base_rot, dtype=float), np.asarray(base_pos, dtype=float)
        root = self._root(leg, base[1], base[0])
        target = pin.SE3(np.asarray(foot_rot, dtype=float), np.asarray(foot_pos, dtype=float))
        ref = leg.nominal if guess is None else np.asarray(guess, dtype=float)
        if method == "closed_form" and leg.closed is None:
            raise ValueError(f"no closed form for the {side} leg: {leg.why_not}")
        if method == "newton" or leg.closed is None:
            return self._solve_newton(leg, root, target, ref)
        return self._solve_closed_form(leg, base, root, target, ref)

    def solve_many(self, side: str, base_pos, base_rot, foot_pos, foot_rot, guess=None,
                   method: str = "auto") -> list[LegIKResult]:
        """`solve` over N time samples (arrays with a leading axis N; a base pose (3,), (3, 3)
        holds for all), each sample guessed from the previous solution (continuity)."""
        base_pos, base_rot, foot_pos, foot_rot = _samples(base_pos, base_rot, foot_pos, foot_rot)
        out: list[LegIKResult] = []
        for i in range(len(foot_pos)):
            out.append(self.solve(side, base_pos[i], base_rot[i], foot_pos[i], foot_rot[i], guess, method))
            guess = out[-1].theta
        return out

    def solve_batch(self, side: str, base_pos, base_rot, foot_pos, foot_rot,
                    guess=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`solve` of N independent samples at once: world poses as in `solve`, base_pos,
        foot_pos (N, 3) [m], base_rot, foot_rot (N, 3, 3) (a base pose (3,), (3, 3) or a foot
        rotation (3, 3) holds for all), each sample near its own guess (N, 6) [rad] (e.g. the
        interpolation of key-frame solutions; default: the nominal posture). Returns theta
        (N, 6) [rad], the residual (N,) (max of sole position [m] and orientation [rad] error,
        by a numpy forward kinematics) and ok (N,): reachable, within the limits (+- LIMIT_TOL)
        and residual <= REACH_TOL. With the closed form: vectorized, and each sample as `solve`
        with its guess (the same branch; samples the polish leaves above REACH_TOL are solved
        by `solve`); else `solve` per sample (slow)."""
        leg = self._leg(side)
        base_pos, base_rot, foot_pos, foot_rot = _samples(base_pos, base_rot, foot_pos, foot_rot)
        n = len(foot_pos)
        ref = np.broadcast_to(leg.nominal if guess is None else np.asarray(guess, dtype=float), (n, 6))
        theta, residual, ok = np.empty((n, 6)), np.empty(n), np.empty(n, dtype=bool)
        size = max(1, -(-n // max(1, -(-n // CHUNK))))  # ceil(n / number of blocks)
        for start in range(0, n, size):
            rows = slice(start, start + size)
            args = base_pos[rows], base_rot[rows], foot_pos[rows], foot_rot[rows], ref[rows]
            if leg.closed is None:
                theta[rows], residual[rows], ok[rows] = self._solve_each(side, *args)
            else:
                theta[rows], residual[rows], ok[rows] = self._solve_block(side, *args)
        return theta, residual, ok

    def rates_batch(self, side: str, base_pos, base_rot, base_vel, base_omega, foot_vel, foot_omega,
                    theta) -> tuple[np.ndarray, np.ndarray]:
        """Leg joint rates [rad/s] of N samples at leg angles theta (N, 6) [rad] (e.g. from
        `solve_batch`): the solution of J dtheta = the sole's twist relative to the base link,
        with J the leg's world Jacobian (6x6). World frame: base_pos (N, 3) [m], base_rot
        (N, 3, 3), base_vel (N, 3) [m/s] of the base-link origin, base_omega (N, 3) [rad/s],
        foot_vel (N, 3) [m/s] of the sole-frame origin, foot_omega (N, 3) [rad/s]. Where the
        poses are the IK solution of a moving sole pose, that is the exact time derivative of
        the IK solution. Returns dtheta (N, 6) and singular (N,): J is (nearly) singular there
        (RATE_SINGULAR; e.g. a stretched knee) and dtheta is NaN. With the closed form:
        vectorized, by block elimination at the hip point (two 3x3 solves); else pinocchio per
        sample (slow)."""
        leg = self._leg(side)
        args = [np.asarray(a, dtype=float).reshape(-1, *shape) for a, shape in
                ((base_pos, (3,)), (base_rot, (3, 3)), (base_vel, (3,)), (base_omega, (3,)), (foot_vel, (3,)),
                 (foot_omega, (3,)), (theta, (6,)))]
        if leg.closed is None:
            return self._rates_each(leg, *args)
        n = len(args[-1])
        rates, singular = np.empty((n, 6)), np.empty(n, dtype=bool)
        size = max(1, -(-n // max(1, -(-n // CHUNK))))  # blocks of equal size, as solve_batch
        for start in range(0, n, size):
            rows = slice(start, start + size)
            rates[rows], singular[rows] = _rates_block(leg, *(a[rows] for a in args))
        return rates, singular

    # ---- internals ---------------------------------------------------------------------
    def _leg(self, side: str) -> _Leg:
        if side not in self.legs:
            raise ValueError(f"side must be one of {SIDES}, not {side!r}")
        return self.legs[side]

    @staticmethod
    def _root(leg: _Leg, base_pos, base_rot) -> pin.SE3:
        """World pose of the leg's parent joint frame from the base link's."""
        base = pin.SE3(np.asarray(base_rot, dtype=float), np.asarray(base_pos, dtype=float))
        return base * leg.base_in_root.inverse()

    def _solve_closed_form(self, leg: _Leg, base: tuple[np.ndarray, np.ndarray], root: pin.SE3, target: pin.SE3,
                           ref: np.ndarray) -> LegIKResult:
        """The closed form on floats (base: rotation, position [m] of the base link), checked by pinocchio."""
        parent = leg.chain.parent(_mat(base[0]), _vec(base[1]), _FLOATS)
        theta, deficit, dist, stretched = _closed_form(leg.closed, _FLOATS, *parent, _mat(target.rotation),
                                                       _vec(target.translation), tuple(ref.tolist()), *leg.limits)
        theta = np.array(theta)
        message = leg.reach_message(dist)
        _, residual = leg.error(root, theta, target)
        if not message and deficit > DEFICIT_TOL:
            message = f"foot orientation out of the ankle's reach (closest posture: residual {residual:.3g})"
        reachable, steps, method = not message, 0, "closed_form"
        if reachable and not stretched and residual > TOL:  # solve_batch's polish, checked by pinocchio
            poses = (_columns(a[None]) for a in (*base, target.rotation, target.translation))
            polished, _, taken = _polish(leg.chain, *poses, theta[None])
            res, steps = leg.error(root, polished[0], target)[1], int(taken[0])
            if res < residual:
                theta, residual = polished[0], res
        if reachable and not stretched and residual > REACH_TOL:  # should not happen: fall back
            theta, residual, more = leg.newton(root, target, theta, MAX_ITER)
            steps, method = steps + more, "newton"
            if residual > REACH_TOL:
                message = f"closed form and Newton stopped at residual {residual:.3g}"
                reachable = False
        return LegIKResult(theta, residual, reachable, bool(leg.within_limits(theta)), method, message, steps)

    def _solve_newton(self, leg: _Leg, root: pin.SE3, target: pin.SE3, ref: np.ndarray) -> LegIKResult:
        theta, residual, steps = leg.newton(root, target, ref, MAX_ITER)
        message = leg.reach_message(leg.hip_ankle_distance(root, target)) if leg.closed is not None else ""
        if not message and residual > REACH_TOL:
            message = f"Newton stopped at residual {residual:.3g} after {steps} steps (out of reach or guess too far)"
        return LegIKResult(theta, residual, not message, bool(leg.within_limits(theta)), "newton", message, steps)

    def _rates_each(self, leg: _Leg, base_pos, base_rot, base_vel, base_omega, foot_vel, foot_omega,
                    theta) -> tuple[np.ndarray, np.ndarray]:
        """`rates_batch` per sample by pinocchio (any leg): the sole's world-aligned Jacobian."""
        out, singular = np.full((len(theta), 6), np.nan), np.zeros(len(theta), dtype=bool)
        for i in range(len(theta)):
            pin.computeJointJacobians(leg.model, leg.data, leg.config(self._root(leg, base_pos[i], base_rot[i]),
                                                                      theta[i]))
            sole = pin.updateFramePlacement(leg.model, leg.data, leg.sole_id).translation
            jac = pin.getFrameJacobian(leg.model, leg.data, leg.sole_id, pin.LOCAL_WORLD_ALIGNED)[:, 6:]
            twist = np.concatenate([foot_vel[i] - base_vel[i] - np.cross(base_omega[i], sole - base_pos[i]),
                                    foot_omega[i] - base_omega[i]])
            singular[i] = _hadamard_ratio(jac[None])[0] < RATE_SINGULAR
            if not singular[i]:
                out[i] = np.linalg.solve(jac, twist)
        return out, singular

    def _solve_each(self, side: str, base_pos, base_rot, foot_pos, foot_rot,
                    ref) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`solve` per sample, as solve_batch's (theta, residual, ok)."""
        out = [self.solve(side, *args) for args in zip(base_pos, base_rot, foot_pos, foot_rot, ref)]
        return (np.array([r.theta for r in out]).reshape(-1, 6), np.array([r.residual for r in out]),
                np.array([r.reachable and r.within_limits and r.residual <= REACH_TOL for r in out], dtype=bool))

    def _solve_block(self, side: str, base_pos, base_rot, foot_pos, foot_rot,
                     ref) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """solve_batch's closed form on one block of samples."""
        leg, xp = self._leg(side), _ARRAYS
        chain, n = leg.chain, len(ref)
        poses = base_r, base_p, foot_r, foot_p = [_columns(a) for a in (base_rot, base_pos, foot_rot, foot_pos)]
        parent_r, parent_p = chain.parent(base_r, base_p, xp)
        theta, deficit, dist, stretched = _closed_form(leg.closed, xp, parent_r, parent_p, foot_r, foot_p,
                                                       _columns(ref), *leg.limits)
        theta = np.array(np.broadcast_arrays(*theta))  # (6, N)
        sole_r, sole_p, _, _ = chain.forward(parent_r, parent_p, theta, xp)
        residual = np.broadcast_to(_pose_error(sole_r, sole_p, foot_r, foot_p, xp)[2], (n,)).copy()
        theta = theta.T.copy()
        beyond, short = leg.reach_excess(dist)
        reachable = (beyond <= REACH_TOL) & (short <= REACH_TOL) & (deficit <= DEFICIT_TOL)
        bent = reachable & ~stretched
        todo = np.flatnonzero(bent & (residual > TOL))
        if todo.size:
            polished, res, _ = _polish(chain, *(_rows(x, todo) for x in poses), theta[todo])
            better = res < residual[todo]
            theta[todo[better]], residual[todo[better]] = polished[better], res[better]
        ok = reachable & leg.within_limits(theta) & (residual <= REACH_TOL)
        failed = np.flatnonzero(bent & (residual > REACH_TOL))  # should not happen: the scalar solve (Newton)
        if failed.size:
            args = base_pos[failed], base_rot[failed], foot_pos[failed], foot_rot[failed], ref[failed]
            theta[failed], residual[failed], ok[failed] = self._solve_each(side, *args)
        return theta, residual, ok


def _samples(base_pos, base_rot, foot_pos, foot_rot) -> tuple[np.ndarray, ...]:
    """Poses of N samples as float arrays (N, 3), (N, 3, 3), (N, 3), (N, 3, 3); a base pose
    (3,), (3, 3) and a foot rotation (3, 3) hold for all."""
    foot_pos = np.asarray(foot_pos, dtype=float).reshape(-1, 3)
    n = len(foot_pos)
    return (np.broadcast_to(np.asarray(base_pos, dtype=float), (n, 3)),
            np.broadcast_to(np.asarray(base_rot, dtype=float), (n, 3, 3)), foot_pos,
            np.broadcast_to(np.asarray(foot_rot, dtype=float), (n, 3, 3)))


# ---- joint rates ----------------------------------------------------------------------------
def _turn_columns(rot: Mat, axis: _Axis, c, s, xp: _Ops) -> Mat:
    """rot exp([w] theta) for the angle of cosine c and sine s about axis.w: about a principal
    axis e_a (+-), columns i, j = a + 1, a + 2 (mod 3) turn, c col_i + s col_j and c col_j - s col_i."""
    principal = [a for a, x in enumerate(axis.w) if x != 0.0]
    if len(principal) != 1:
        return tuple(xp.rotate(axis, c, -s, row) for row in rot)
    a = principal[0]
    s = s if axis.w[a] > 0.0 else -s
    i, j = (a + 1) % 3, (a + 2) % 3
    out = []
    for row in rot:
        turned = list(row)
        turned[i], turned[j] = c * row[i] + s * row[j], c * row[j] - s * row[i]
        out.append(tuple(turned))
    return tuple(out)


def _cross(a: Vec, b: Vec) -> Vec:
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def _combine(cols: list[Vec], x: tuple) -> Vec:
    """sum_k cols[k] x_k (3-vector components)."""
    return tuple(cols[0][i] * x[0] + cols[1][i] * x[1] + cols[2][i] * x[2] for i in range(3))


def _solve3(cols: list[Vec], rhs: list[Vec]) -> tuple[list[tuple], np.ndarray]:
    """Solutions x of [c0 c1 c2] x = b (3x3 of column components (N,)) for each b of rhs, by the
    inverse's rows c1 x c2, c2 x c0, c0 x c1 over the determinant; and the Hadamard ratio
    |det| / (|c0| |c1| |c2|) in [0, 1] (0: singular)."""
    rows = _cross(cols[1], cols[2]), _cross(cols[2], cols[0]), _cross(cols[0], cols[1])
    det = _float_dot3(cols[0], rows[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        ratio = np.abs(det) / np.sqrt(_float_dot3(cols[0], cols[0]) * _float_dot3(cols[1], cols[1])
                                      * _float_dot3(cols[2], cols[2]))
    return [tuple(_float_dot3(r, b) * inv for r in rows) for b in rhs], ratio


def _hadamard_ratio(jac: np.ndarray) -> np.ndarray:
    """|det J| / product of J's column norms (..., 6, 6): in [0, 1], 0 where J is singular."""
    return np.abs(np.linalg.det(jac)) / np.prod(np.linalg.norm(jac, axis=-2), axis=-1)


def _rates_block(leg: _Leg, base_pos, base_rot, base_vel, base_omega, foot_vel, foot_omega,
                 theta) -> tuple[np.ndarray, np.ndarray]:
    """`rates_batch` with `_Chain` (closed-form legs). At the hip point X, where the three hip
    axes meet, the world Jacobian is [[E, F], [G, K]]: E (linear, hip columns a_k x (X - o_k))
    vanishes up to GEOMETRY_TOL, F (linear, knee and ankle) and the axes G (hip), K (knee and
    ankle). Exact block elimination on F: x2 = F^-1 (b1 - E x1), (G - K F^-1 E) x1 = b2 - K F^-1 b1."""
    xp, chain, n = _ARRAYS, leg.chain, len(theta)
    rot_p, pos_p = chain.parent(_columns(base_rot), _columns(base_pos), xp)
    sole, origins, axes = chain.joint_axes(rot_p, pos_p, np.ascontiguousarray(theta.T), xp)
    hip = _add(pos_p, xp.mv(rot_p, leg.closed.hip_p))
    v_b, w_b, v_f, w_f, p_b = (_columns(a) for a in (base_vel, base_omega, foot_vel, foot_omega, base_pos))
    # the sole's twist relative to the base link, with the velocity at the hip point (world)
    b1 = _sub(_add(v_f, _cross(w_f, _sub(hip, sole))), _add(v_b, _cross(w_b, _sub(hip, p_b))))
    b2 = _sub(w_f, w_b)
    lin = [_cross(a, _sub(hip, o)) for a, o in zip(axes, origins)]
    solved, ratio_f = _solve3(lin[3:], [*lin[:3], b1])
    y_e, y_b = solved[:3], solved[3]
    schur = [_sub(g, _combine(axes[3:], y)) for g, y in zip(axes[:3], y_e)]
    (x1,), ratio_s = _solve3(schur, [_sub(b2, _combine(axes[3:], y_b))])
    x2 = tuple(y_b[i] - (y_e[0][i] * x1[0] + y_e[1][i] * x1[1] + y_e[2][i] * x1[2]) for i in range(3))
    singular = ~(np.minimum(ratio_f, ratio_s) >= RATE_SINGULAR)
    rates = _stack(x1 + x2, n)
    rates[singular] = np.nan
    return rates, singular
