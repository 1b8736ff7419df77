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
stays at the reference. Every answer is checked by pinocchio forward kinematics and
polished by up to POLISH_STEPS damped Newton (Levenberg-Marquardt) steps where its residual
exceeds TOL; other chains use Newton alone. Nothing is clipped: unreachable poses and limit
violations are reported. The hot path uses 3-vectors of plain floats (quicker than numpy
calls for single vectors) and pinocchio; no CasADi.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from hmpc.errors import InputError
from hmpc.robot import Robot
from hmpc.robot_meta import SIDES

TOL = 1e-12  # [m | rad] Newton's target residual
REACH_TOL = 1e-9  # [m] a foot this far beyond full stretch is still reachable (at full stretch)
STRETCH_SNAP = 1e-14  # [m] this close to full stretch the knee is taken as exactly stretched
LIMIT_TOL = 1e-9  # [rad] slack of `within_limits`
GEOMETRY_TOL = 1e-9  # [m] axes nearer than this meet; unit axes whose cross product is below 1e-6 are parallel
MAX_ITER = 100
POLISH_STEPS = 3
LIMIT_WEIGHT = 1e3  # [rad of distance per rad of limit violation] in the choice among candidates
METHODS = ("auto", "closed_form", "newton")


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


# ---- 3-vectors as tuples of floats (for single 3-vectors far quicker than numpy calls) -----
Vec = tuple[float, float, float]
Mat = tuple[Vec, Vec, Vec]  # rows
_SHIFTS = np.array([-2 * np.pi, 0.0, 2 * np.pi])


def _vec(a) -> Vec:
    return tuple(np.asarray(a, dtype=float).tolist())


def _mat(a) -> Mat:
    return tuple(tuple(row) for row in np.asarray(a, dtype=float).tolist())


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _add(a: Vec, b: Vec) -> Vec:
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


def _sub(a: Vec, b: Vec) -> Vec:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _unit(a: Vec) -> Vec:
    """a / |a| (a itself where it is 0)."""
    n = math.sqrt(_dot(a, a)) or 1.0
    return a[0] / n, a[1] / n, a[2] / n


def _mv(m: Mat, v: Vec) -> Vec:
    """m v."""
    (a, b, c), (d, e, f), (g, h, i) = m
    return a * v[0] + b * v[1] + c * v[2], d * v[0] + e * v[1] + f * v[2], g * v[0] + h * v[1] + i * v[2]


def _mtv(m: Mat, v: Vec) -> Vec:
    """m^T v."""
    (a, b, c), (d, e, f), (g, h, i) = m
    return a * v[0] + d * v[1] + g * v[2], b * v[0] + e * v[1] + h * v[2], c * v[0] + f * v[1] + i * v[2]


class _Axis:
    """A fixed unit rotation axis w with a right-handed basis (e1, e2) of the plane normal to it."""

    def __init__(self, w):
        w = np.asarray(w, dtype=float) / np.linalg.norm(w)
        e1 = pin.skew(w) @ np.eye(3)[int(np.argmin(np.abs(w)))]
        e1 /= np.linalg.norm(e1)
        self.w, self.e1, self.e2 = _vec(w), _vec(e1), _vec(pin.skew(w) @ e1)

    def rotate(self, c: float, s: float, v: Vec) -> Vec:
        """v turned about w by the angle of cosine c and sine s (Rodrigues)."""
        w = self.w
        d = (1.0 - c) * _dot(w, v)
        return (c * v[0] + s * (w[1] * v[2] - w[2] * v[1]) + d * w[0],
                c * v[1] + s * (w[2] * v[0] - w[0] * v[2]) + d * w[1],
                c * v[2] + s * (w[0] * v[1] - w[1] * v[0]) + d * w[2])

    def coords(self, v: Vec) -> tuple[float, float]:
        """v's coordinates in the plane normal to w (a turn about w rotates them)."""
        return _dot(self.e1, v), _dot(self.e2, v)

    @staticmethod
    def turn(u: tuple[float, float], v: tuple[float, float], ref: float) -> float:
        """The angle [rad] turning plane coordinates u to v; `ref` where u or v is ~0 (a vector
        on the axis: the singular case, where any angle would do)."""
        s, c = u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1]
        return ref if s * s + c * c < 1e-24 else math.atan2(s, c)

    def angle(self, u: Vec, v: Vec, ref: float) -> float:
        """Subproblem 1: the angle [rad] turning the unit vector u onto v about w."""
        return self.turn(self.coords(u), self.coords(v), ref)


class _AxisPair:
    """Two fixed non-parallel unit axes w1, w2 through one point (subproblem 2)."""

    def __init__(self, first: _Axis, second: _Axis):
        self.first, self.second = first, second
        w1, w2 = first.w, second.w
        self.cos = _dot(w1, w2)
        self.den = self.cos**2 - 1.0  # -|w1 x w2|^2
        normal = _vec(pin.skew(np.array(w1)) @ np.array(w2))
        # plane coordinates of z = alpha w1 + beta w2 + gamma w1 x w2 about each axis
        self.w1_in_2, self.n_in_2 = second.coords(w1), second.coords(normal)
        self.w2_in_1, self.n_in_1 = first.coords(w2), first.coords(normal)

    def solve(self, p: Vec, q: Vec, ref1: float, ref2: float) -> tuple[list[tuple[float, float]], float]:
        """Angles (t1, t2) with exp(w1 t1) exp(w2 t2) p = q for unit vectors p, q: both
        branches, and the deficit >= 0 (0 when solvable, else how far, in squared unit
        length, q is out of the two axes' reach; the branches then are the nearest turn)."""
        p2, q1 = _dot(p, self.second.w), _dot(q, self.first.w)
        alpha = (self.cos * p2 - q1) / self.den  # z = exp(w2 t2) p = exp(-w1 t1) q
        beta = (self.cos * q1 - p2) / self.den
        gamma2 = (1.0 - alpha * alpha - beta * beta - 2.0 * alpha * beta * self.cos) / -self.den
        gamma = math.sqrt(max(gamma2, 0.0))
        p_in_2, q_in_1 = self.second.coords(p), self.first.coords(q)
        out = []
        for g in (gamma, -gamma):
            z_in_2 = alpha * self.w1_in_2[0] + g * self.n_in_2[0], alpha * self.w1_in_2[1] + g * self.n_in_2[1]
            z_in_1 = beta * self.w2_in_1[0] + g * self.n_in_1[0], beta * self.w2_in_1[1] + g * self.n_in_1[1]
            out.append((_Axis.turn(z_in_1, q_in_1, ref1), _Axis.turn(p_in_2, z_in_2, ref2)))
        return out, max(-gamma2, 0.0)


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
    hip_rot0: Mat  # R1 R2 R3
    hip_last_3: Vec  # R4^T (R1 R2 R3)^T w3: the third hip axis in the knee's placement frame
    hip_p: Vec  # hip point in P
    knee: _Axis  # knee axis in frame 4
    knee_rot: Mat  # R4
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
        hip=_AxisPair(_Axis(dirs[0]), _Axis(dirs[1])), hip_last=_Axis(dirs[2]), hip_rot0=_mat(rots[2]),
        hip_last_3=_vec(knee_rot.T @ rots[2].T @ dirs[2]), hip_p=_vec(hip), knee=_Axis(knee_axis),
        knee_rot=_mat(knee_rot), hip_k=_vec(knee_rot.T @ (hip_3 - placements[3].translation)),
        ankle_k=_vec(ankle_k), ankle=_AxisPair(_Axis(axes[4]), _Axis(rot6 @ axes[5])), ankle_rot5=_mat(rot5),
        foot_rot6=_mat(rot6 @ sole_placement.rotation), ankle_f=_vec(sole.rotation.T @ (ankle - sole.translation)),
        cos_k=float(c @ c + w @ w + 2 * (d @ c) * (d @ w)), rho=rho, phi=float(np.arctan2(b_sin, a_cos)),
    ), ""


def _knee_angles(cf: _ClosedForm, dist: float) -> tuple[list[float], bool]:
    """The knee angles [rad] (both branches) for a hip-ankle distance [m], and whether the
    knee is at full stretch (within STRETCH_SNAP of it or beyond: then a single angle)."""
    d_min, d_max = cf.reach
    if dist >= d_max - STRETCH_SNAP:
        return [cf.phi], True
    if dist <= d_min + STRETCH_SNAP:
        return [cf.phi + math.pi], False
    alpha = math.acos(min(max((dist * dist - cf.cos_k) / (2 * cf.rho), -1.0), 1.0))
    return [cf.phi + alpha, cf.phi - alpha], False


def _closed_form_candidates(cf: _ClosedForm, parent: pin.SE3, target: pin.SE3, ref: np.ndarray):
    """All closed-form solutions of one pose: candidates (n <= 8, 6) [rad], their deficit
    (n,) (> 0: orientation out of the ankle's or hip's reach), the hip-ankle distance [m]
    and whether the knee was taken at full stretch."""
    r_p, r_f = _mat(parent.rotation), _mat(target.rotation)
    v_w = _sub(_add(_vec(parent.translation), _mv(r_p, cf.hip_p)), _add(_vec(target.translation), _mv(r_f, cf.ankle_f)))
    dist = math.sqrt(_dot(v_w, v_w))
    knees, stretched = _knee_angles(cf, dist)
    ref = ref.tolist()
    w1 = cf.hip.first.w
    foot_hip = _unit(_mv(cf.foot_rot6, _mtv(r_f, v_w)))  # the ankle-to-hip direction seen from the foot
    foot_w1 = _mtv(r_f, _mv(r_p, w1))  # the first hip axis seen from the foot
    candidates, deficits = [], []
    for knee in knees:
        c4, s4 = math.cos(knee), math.sin(knee)
        # ankle: the ankle-to-hip vector seen from the foot equals the one seen from the shank
        shank_hip = _unit(_mtv(cf.ankle_rot5, _sub(cf.knee.rotate(c4, -s4, cf.hip_k), cf.ankle_k)))
        ankles, ankle_def = cf.ankle.solve(foot_hip, shank_hip, ref[4], ref[5])
        for a5, a6 in ankles:
            c5, s5, c6, s6 = math.cos(a5), math.sin(a5), math.cos(a6), math.sin(a6)
            # hip rotation G = R_P^T R_F M^T (R1 R2 R3)^T, applied to w3 and (transposed) to w1
            v = cf.ankle.first.rotate(c5, -s5, _mtv(cf.ankle_rot5, cf.knee.rotate(c4, -s4, cf.hip_last_3)))
            g_w3 = _mtv(r_p, _mv(r_f, _mtv(cf.foot_rot6, cf.ankle.second.rotate(c6, -s6, v))))
            u = cf.ankle.first.rotate(c5, s5, cf.ankle.second.rotate(c6, s6, _mv(cf.foot_rot6, foot_w1)))
            gt_w1 = _mv(cf.hip_rot0, _mv(cf.knee_rot, cf.knee.rotate(c4, s4, _mv(cf.ankle_rot5, u))))
            hips, hip_def = cf.hip.solve(cf.hip_last.w, g_w3, ref[0], ref[1])
            for h1, h2 in hips:  # exp(w3 h3) G^T w1 = exp(-w2 h2) w1
                h3 = cf.hip_last.angle(gt_w1, cf.hip.second.rotate(math.cos(h2), -math.sin(h2), w1), ref[2])
                candidates.append((h1, h2, h3, knee, a5, a6))
                deficits.append(max(hip_def, ankle_def))
    return np.array(candidates), np.array(deficits), dist, stretched


def _choose(candidates: np.ndarray, deficit: np.ndarray, ref: np.ndarray, lo: np.ndarray,
            hi: np.ndarray) -> tuple[np.ndarray, float]:
    """The candidate (each angle shifted by a multiple of 2 pi) that is solvable, then the
    least out of limits, then nearest `ref` [rad]; and its deficit."""
    shifted = (np.mod(candidates + np.pi, 2 * np.pi) - np.pi)[..., None] + _SHIFTS  # (n, 6, 3)
    violation = np.maximum(np.maximum(lo[:, None] - shifted, shifted - hi[:, None]), 0.0)
    cost = np.abs(shifted - ref[:, None]) + LIMIT_WEIGHT * violation
    best = cost.argmin(-1)
    total = cost.min(-1).sum(-1) + np.where(deficit > 1e-12, 1e9 + deficit, 0.0)
    pick = int(total.argmin())
    return shifted[pick, np.arange(6), best[pick]], float(deficit[pick])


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
        self.nominal = robot.nominal_theta()[self.index]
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
        return _analyse(origins, rots, np.array(axes), placements, d.oMf[self.sole_id],
                        m.frames[self.sole_id].placement)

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

    def error_jacobian(self, root: pin.SE3, theta: np.ndarray, target: pin.SE3) -> np.ndarray:
        """A (6, 6) with error(theta + dq) ~ error(theta) - A dq (LOCAL frame Jacobian)."""
        jac = pin.computeFrameJacobian(self.model, self.data, self.config(root, theta), self.sole_id, pin.LOCAL)
        rot = pin.updateFramePlacement(self.model, self.data, self.sole_id).rotation
        x = rot.T @ target.rotation
        return np.vstack([rot @ jac[:3, 6:], pin.Jlog3(x) @ x.T @ jac[3:, 6:]])

    def newton(self, root: pin.SE3, target: pin.SE3, theta: np.ndarray, steps: int) -> tuple[np.ndarray, float, int]:
        """Levenberg-Marquardt on the sole pose error from `theta` [rad]: (theta, residual, steps taken)."""
        theta = np.array(theta, dtype=float)
        e, res = self.error(root, theta, target)
        damping, taken = 1e-6, 0
        a = self.error_jacobian(root, theta, target)
        while res > TOL and taken < steps:
            taken += 1
            step = np.linalg.solve(a.T @ a + damping * np.eye(6), a.T @ e)
            e_new, res_new = self.error(root, theta + step, target)
            if e_new @ e_new < e @ e:
                theta, e, res, damping = theta + step, e_new, res_new, max(damping / 10.0, 1e-12)
                a = self.error_jacobian(root, theta, target)
            else:
                damping *= 10.0
        return theta, res, taken

    def within_limits(self, theta: np.ndarray) -> bool:
        return bool(((theta >= self.lo - LIMIT_TOL) & (theta <= self.hi + LIMIT_TOL)).all())

    def reach_message(self, dist: float) -> str:
        """'' where a hip-ankle distance [m] is within reach, else how far it is out."""
        d_min, d_max = self.closed.reach
        if dist > d_max + REACH_TOL:
            return f"foot {dist - d_max:.4g} m beyond the leg's reach (hip-ankle {dist:.4g} m > {d_max:.4g} m)"
        if dist < d_min - REACH_TOL:
            return f"foot {d_min - dist:.4g} m too close to the hip (hip-ankle {dist:.4g} m < {d_min:.4g} m)"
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
        root = self._root(leg, base_pos, base_rot)
        target = pin.SE3(np.asarray(foot_rot, dtype=float), np.asarray(foot_pos, dtype=float))
        ref = leg.nominal if guess is None else np.asarray(guess, dtype=float)
        if method == "closed_form" and leg.closed is None:
            raise ValueError(f"no closed form for the {side} leg: {leg.why_not}")
        if method == "newton" or leg.closed is None:
            return self._solve_newton(leg, root, target, ref)
        return self._solve_closed_form(leg, root, target, ref)

    def solve_many(self, side: str, base_pos, base_rot, foot_pos, foot_rot, guess=None,
                   method: str = "auto") -> list[LegIKResult]:
        """`solve` over N time samples (arrays with a leading axis N; a base pose (3,), (3, 3)
        holds for all), each sample guessed from the previous solution (continuity)."""
        foot_pos = np.asarray(foot_pos, dtype=float).reshape(-1, 3)
        n = len(foot_pos)
        foot_rot = np.broadcast_to(np.asarray(foot_rot, dtype=float), (n, 3, 3))
        base_pos = np.broadcast_to(np.asarray(base_pos, dtype=float), (n, 3))
        base_rot = np.broadcast_to(np.asarray(base_rot, dtype=float), (n, 3, 3))
        out: list[LegIKResult] = []
        for i in range(n):
            out.append(self.solve(side, base_pos[i], base_rot[i], foot_pos[i], foot_rot[i], guess, method))
            guess = out[-1].theta
        return out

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

    def _solve_closed_form(self, leg: _Leg, root: pin.SE3, target: pin.SE3, ref: np.ndarray) -> LegIKResult:
        candidates, deficit, dist, stretched = _closed_form_candidates(leg.closed, root, target, ref)
        theta, deficit = _choose(candidates, deficit, ref, leg.lo, leg.hi)
        message = leg.reach_message(dist)
        _, residual = leg.error(root, theta, target)
        if not message and deficit > 1e-12:
            message = f"foot orientation out of the ankle's reach (closest posture: residual {residual:.3g})"
        reachable, steps, method = not message, 0, "closed_form"
        if reachable and not stretched and residual > TOL:
            polished, res, steps = leg.newton(root, target, theta, POLISH_STEPS)
            if res < residual:
                theta, residual = polished, res
        if reachable and not stretched and residual > REACH_TOL:  # should not happen: fall back
            theta, residual, more = leg.newton(root, target, theta, MAX_ITER)
            steps, method = steps + more, "newton"
            if residual > REACH_TOL:
                message = f"closed form and Newton stopped at residual {residual:.3g}"
                reachable = False
        return LegIKResult(theta, residual, reachable, leg.within_limits(theta), method, message, steps)

    def _solve_newton(self, leg: _Leg, root: pin.SE3, target: pin.SE3, ref: np.ndarray) -> LegIKResult:
        theta, residual, steps = leg.newton(root, target, ref, MAX_ITER)
        message = leg.reach_message(leg.hip_ankle_distance(root, target)) if leg.closed is not None else ""
        if not message and residual > REACH_TOL:
            message = f"Newton stopped at residual {residual:.3g} after {steps} steps (out of reach or guess too far)"
        return LegIKResult(theta, residual, not message, leg.within_limits(theta), "newton", message, steps)
