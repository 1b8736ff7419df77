"""Contact wrench constraints: unilateral force, friction pyramid and CoP region on a contact surface (DESIGN §11).

A foot in contact touches a surface of unit normal n (world axes). Its contact frame C has the columns
(t_x, t_y, n): t_x the foot's forward axis projected on the surface, t_y = n × t_x. Where the centre of pressure
(CoP) may lie is a rectangle [x_lo, x_hi] × [y_lo, y_hi] in C's tangent axes about a point a of the sole, at the
world offset d = a − o from the sole frame's origin o (`contact_parameters`):

- flat: the sole rectangle about the sole centre (d = 0);
- toe / heel: the line across the sole at its front / back edge, d = R_foot (x_max, 0, 0) / R_foot (x_min, 0, 0),
  as a strip x_lo = −w, x_hi = w of half-width w = `LINE_HALF_WIDTH` (the reference controller's 0.15 m /
  −0.10 m are humanoid32's x_max / x_min). Why a strip, not x_lo = x_hi = 0: at one line the two CoP-x rows
  are exact opposites, both active at every solution, which no constraint qualification allows (the augmented
  Lagrangian's Gauss-Newton steps cycle between them, Ipopt's multipliers are not unique);
- free: no wrench at all.

For the wrench (f, η) on the foot, both in world axes and η about o, the moment about a is η_a = η − d × f; in C,
f_C = Cᵀ f and η_C = Cᵀ η_a. The CoP of the wrench on the surface plane through a is (−η_C,y, η_C,x) / f_C,z, so
for f_C,z > 0 every condition is linear in (f, η):

    f_z ≥ f_min,   μ f_z ± f_x ≥ 0,   μ f_z ± f_y ≥ 0            (unilateral, inner friction pyramid)
    −η_y − x_lo f_z ≥ 0,   x_hi f_z + η_y ≥ 0                    (CoP between x_lo and x_hi)
    η_x − y_lo f_z ≥ 0,    y_hi f_z − η_x ≥ 0                    (CoP between y_lo and y_hi)

(C's components written f_x … η_z). Torsional friction is not constrained. Each condition is multiplied by the
contact flag c (1 in contact), and six more rows (1 − c) (f, η) = 0 make a free foot's wrench zero, so one Function
serves every contact kind: the kinds and surfaces are parameters and change per solve without a rebuild. Rows are
normalized: forces by the weight W = m g [N], moments by W `MOMENT_LENGTH` [N m].
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import casadi as ca
import numpy as np

from formulations.common import Expr, Field, layout_slices, row_major_matrix

KINDS = ("free", "flat", "toe", "heel")
FRICTION = 2.0  # μ of the reference controller, every kind
MIN_FORCE_FRACTION = 0.01  # of the weight: the least normal force of a foot in contact
MOMENT_LENGTH = 0.1  # m, the length that normalizes moment rows (the order of a sole's half length)
LINE_HALF_WIDTH = 0.005  # m, of the strip a toe or heel line contact is (the module docstring)

# Parameters of one foot's contact, in this order (n_par = 18).
PARAM = layout_slices([Field(n, k, "") for n, k in (
    ("frame", 9), ("offset", 3), ("cop", 4), ("friction", 1), ("min_force", 1))])
N_PARAM = PARAM["min_force"].stop
N_CONTACT_ROWS = 9  # unilateral 1, friction 4, CoP 4
N_FREE_ROWS = 6
N_ROWS = N_CONTACT_ROWS + N_FREE_ROWS


class WrenchRows(NamedTuple):
    """Constraint rows lower <= h <= upper of one foot's wrench."""

    h: Expr  # (N_ROWS,)
    lower: np.ndarray
    upper: np.ndarray


class _ContactWrench(NamedTuple):
    """A wrench in a contact's frame C, with the contact's parameters (`PARAM`)."""

    frame: Expr  # C (3, 3), columns t_x, t_y, n (world)
    arm: Expr  # d = a − o [m], world
    force: Expr  # Cᵀ f [N]
    moment: Expr  # Cᵀ (η − d × f) [N m]: about the region's point a
    region: tuple  # (x_lo, x_hi, y_lo, y_hi) [m]
    friction: Expr
    min_force: Expr


def _in_contact_frame(force: Expr, moment: Expr, par: Expr) -> _ContactWrench:
    """The wrench (force [N], moment [N m] about the sole origin, world axes) in the frame of the contact `par`."""
    frame = row_major_matrix(par[PARAM["frame"]])
    arm = par[PARAM["offset"]]
    return _ContactWrench(frame, arm, ca.mtimes(frame.T, force), ca.mtimes(frame.T, moment - ca.cross(arm, force)),
                          tuple(par[PARAM["cop"]][i] for i in range(4)), par[PARAM["friction"]],
                          par[PARAM["min_force"]])


def wrench_rows(force: Expr, moment: Expr, flag: Expr, par: Expr, weight: float) -> WrenchRows:
    """The rows of the module docstring for the wrench (force [N], moment [N m] about the sole origin, world axes)
    of a foot with contact flag `flag` and contact parameters `par` (`PARAM`); `weight` = m g [N]."""
    c = _in_contact_frame(force, moment, par)
    f, eta, mu, f_min = c.force, c.moment, c.friction, c.min_force
    x_lo, x_hi, y_lo, y_hi = c.region
    fz = f[2]
    moment_scale = weight * MOMENT_LENGTH
    contact = ca.vertcat((fz - f_min) / weight,
                         (mu * fz - f[0]) / weight, (mu * fz + f[0]) / weight,
                         (mu * fz - f[1]) / weight, (mu * fz + f[1]) / weight,
                         (-eta[1] - x_lo * fz) / moment_scale, (x_hi * fz + eta[1]) / moment_scale,
                         (eta[0] - y_lo * fz) / moment_scale, (y_hi * fz - eta[0]) / moment_scale)
    free = ca.vertcat(force / weight, moment / moment_scale)
    h = ca.vertcat(flag * contact, (1 - flag) * free)
    lower = np.zeros(N_ROWS)
    upper = np.concatenate([np.full(N_CONTACT_ROWS, np.inf), np.zeros(N_FREE_ROWS)])
    return WrenchRows(h, lower, upper)


def contact_parameter_function() -> ca.Function:
    """The `PARAM` vector of one foot's contact, the one definition `contact_parameters` evaluates:
    (kind: its index in KINDS, normal (3, world, any length), rotation (9: the sole frame's, row-major), sole (4:
    x_min, x_max, y_min, y_max [m], sole frame), min_force [N], friction μ) -> PARAM (N_PARAM).

    The frame C has the columns t_x, t_y, n: n the unit normal, t_x the foot's x axis projected on the surface (the
    world x or y axis projected, where the foot's is along n). The offset d and the CoP region are those of the
    module docstring; a free foot gets a valid frame and a zero region (its rows are masked)."""
    kind, normal, rot9 = ca.SX.sym("kind"), ca.SX.sym("normal", 3), ca.SX.sym("rotation", 9)
    sole, min_force, friction = ca.SX.sym("sole", 4), ca.SX.sym("min_force"), ca.SX.sym("friction")
    is_free, is_toe, is_heel = (kind == KINDS.index(k) for k in ("free", "toe", "heel"))
    axis = row_major_matrix(rot9)[:, 0]
    n = normal / ca.norm_2(normal)
    fallback = ca.if_else(ca.fabs(n[0]) < 0.9, ca.DM([1.0, 0.0, 0.0]), ca.DM([0.0, 1.0, 0.0]))
    x = ca.if_else(ca.norm_2(ca.cross(axis, n)) < 1e-9, fallback, axis)
    tx = x - ca.dot(x, n) * n
    tx = tx / ca.norm_2(tx)
    frame = ca.horzcat(tx, ca.cross(n, tx), n)
    edge = ca.if_else(is_toe, sole[1], ca.if_else(is_heel, sole[0], 0.0))
    strip = ca.vertcat(-LINE_HALF_WIDTH, LINE_HALF_WIDTH, sole[2], sole[3])
    cop = ca.if_else(is_free, ca.DM.zeros(4), ca.if_else(ca.logic_or(is_toe, is_heel), strip, sole))
    par = ca.vertcat(ca.reshape(frame.T, 9, 1), axis * edge, cop, friction, min_force)
    return ca.Function("contact_parameters", [kind, normal, rot9, sole, min_force, friction], [par],
                       ["kind", "normal", "rotation", "sole", "min_force", "friction"], ["par"], {"cse": True})


def kind_codes(kind) -> np.ndarray:
    """The indices in KINDS (as floats, the `kind` input of `contact_parameter_function`) of contact kinds (...);
    ValueError for an unknown kind."""
    kind = np.asarray(kind)
    try:
        return np.array([_CODES[k] for k in kind.ravel().tolist()], dtype=float).reshape(kind.shape)
    except KeyError as e:
        raise ValueError(f"unknown contact kind {e.args[0]!r} (one of {', '.join(KINDS)})") from None


_CODES = {k: i for i, k in enumerate(KINDS)}


def contact_parameter_inputs(kind, normal: np.ndarray, foot_rotation: np.ndarray, sole, min_force: float,
                             friction: float | np.ndarray = FRICTION) -> list[np.ndarray]:
    """The inputs of `contact_parameter_function` for feet's contacts (the arguments of `contact_parameters`), one
    row a foot: (m, 1), (m, 3), (m, 9), (m, 4), (m, 1), (m, 1) for m = kind.size; ValueError for an unknown kind."""
    kind = np.asarray(kind)
    code = kind_codes(kind).ravel()
    lead, m = kind.shape, kind.size

    def rows(value, *shape: int) -> np.ndarray:
        return np.broadcast_to(np.asarray(value, dtype=float), lead + shape).reshape(m, -1)

    return [code[:, None], rows(normal, 3), rows(foot_rotation, 3, 3), rows(sole, 4), rows(min_force),
            rows(friction)]


def contact_parameters(kind, normal: np.ndarray, foot_rotation: np.ndarray, sole, min_force: float,
                       friction: float | np.ndarray = FRICTION) -> np.ndarray:
    """The `PARAM` vectors (..., N_PARAM) of feet's contacts (`contact_parameter_function`, evaluated by CasADi):
    `kind` (...) of KINDS, the surface normals (..., 3, world), the feet's (sole frames') rotations (..., 3, 3), the
    sole rectangles (x_min, x_max, y_min, y_max) [m] in the sole frame ((4,), or (..., 4) per foot), the least
    normal force [N] and μ (a number, or (...) per foot)."""
    inputs = contact_parameter_inputs(kind, normal, foot_rotation, sole, min_force, friction)
    m = len(inputs[0])
    if m == 0:
        return np.zeros(np.shape(kind) + (N_PARAM,))
    out = np.asarray(_parameter_map(m)(*(a.T for a in inputs)))
    return out.T.reshape(np.shape(kind) + (N_PARAM,))


def contact_frame(normal: np.ndarray, foot_rotation: np.ndarray) -> np.ndarray:
    """C (..., 3, 3), columns t_x, t_y, n, of surfaces of normals (..., 3) under feet of rotations (..., 3, 3): the
    frame of `contact_parameter_function`."""
    rot = np.asarray(foot_rotation, dtype=float)
    lead = np.broadcast_shapes(np.shape(normal)[:-1], rot.shape[:-2])
    par = contact_parameters(np.full(lead, "flat"), normal, rot, np.zeros(4), 0.0)
    return par[..., PARAM["frame"]].reshape(lead + (3, 3))


@lru_cache(maxsize=16)
def _parameter_map(m: int) -> ca.Function:
    return contact_parameter_function().map(m)


def cop_region(kind: str, foot_rotation: np.ndarray, sole: tuple[float, float, float, float]) -> np.ndarray:
    """(x_lo, x_hi, y_lo, y_hi) [m]: where the CoP of `kind` lies about the sole origin, in the frame of the foot's
    heading (x its forward axis in the ground plane, z up): the horizontal projection of the flat region or of the
    toe / heel line. The CD-MPC bounds its CMP offsets with it; a free foot gets zeros."""
    if kind not in KINDS:
        raise ValueError(f"unknown contact kind {kind!r} (one of {', '.join(KINDS)})")
    if kind == "free":
        return np.zeros(4)
    rot = np.asarray(foot_rotation, dtype=float)
    heading = np.arctan2(rot[1, 0], rot[0, 0])
    c, s = np.cos(heading), np.sin(heading)
    to_heading = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    x_min, x_max, y_min, y_max = (float(v) for v in sole)
    w = LINE_HALF_WIDTH
    xs = {"toe": (x_max - w, x_max + w), "heel": (x_min - w, x_min + w)}.get(kind, (x_min, x_max))
    corners = np.array([to_heading @ rot @ np.array([x, y, 0.0]) for x in xs for y in (y_min, y_max)])
    return np.array([corners[:, 0].min(), corners[:, 0].max(), corners[:, 1].min(), corners[:, 1].max()])


def cmp_rows(offset: Expr, heading: Expr, flag: Expr, region: Expr, length: float) -> tuple[Expr, np.ndarray,
                                                                                            np.ndarray]:
    """CD-MPC rows: the CMP offset r (2,) [m, world] of a foot rotated into its heading frame (heading [rad])
    lies in region (x_lo, x_hi, y_lo, y_hi) (`cop_region`), multiplied by the contact flag; normalized by the
    length [m]. Returns (h (4,), lower 0, upper inf)."""
    c, s = ca.cos(heading), ca.sin(heading)
    rx, ry = c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]
    h = flag * ca.vertcat(rx - region[0], region[1] - rx, ry - region[2], region[3] - ry) / length
    return h, np.zeros(4), np.full(4, np.inf)


def saturate_wrench(force: Expr, moment: Expr, flag: Expr, par: Expr) -> tuple[Expr, Expr]:
    """The wrench (force [N], moment [N m] about the sole origin, world axes) brought into the contact's admissible
    set by saturation in the contact frame, in this order: f_z up to the least normal force, each tangential
    component into ±μ f_z, then the CoP into its region (the moment about the region's point a clamped); a free
    foot's wrench becomes zero. The result satisfies every row of `wrench_rows`; a wrench that does already is
    returned unchanged. The torque law applies it to the WB-MPC's feedback wrenches, which the constraints bound at
    the planned state only. CasADi expressions (SX, or DM for numbers)."""
    c = _in_contact_frame(force, moment, par)
    frame, arm, f, eta, mu, f_min = c.frame, c.arm, c.force, c.moment, c.friction, c.min_force
    x_lo, x_hi, y_lo, y_hi = c.region
    fz = ca.fmax(f[2], f_min)
    fx, fy = ca.fmin(ca.fmax(f[0], -mu * fz), mu * fz), ca.fmin(ca.fmax(f[1], -mu * fz), mu * fz)
    ex = ca.fmin(ca.fmax(eta[0], y_lo * fz), y_hi * fz)
    ey = ca.fmin(ca.fmax(eta[1], -x_hi * fz), -x_lo * fz)
    f_world = ca.mtimes(frame, ca.vertcat(fx, fy, fz))
    m_world = ca.mtimes(frame, ca.vertcat(ex, ey, eta[2])) + ca.cross(arm, f_world)
    return flag * f_world, flag * m_world
