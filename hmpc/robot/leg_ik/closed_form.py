"""The closed form of a 6-joint leg: detecting it from the leg's zero-angle geometry (`analyse`)
and solving it near a reference (`closed_form_angles`), on components (`algebra`: floats for one
pose, arrays for N).

The closed form exists where the first three axes meet in one point (the hip), the last two meet
in one point (the ankle) and the fourth (knee) changes the hip-ankle distance (it need not be
parallel to a hip axis; link offsets and frame rotations are read from the joint placements).
Then

1. the hip-ankle distance gives the knee (law of cosines about the knee axis, any offsets): two
   branches, one at full stretch. Within STRETCH_SNAP of full stretch the knee is exactly
   stretched (the caller decides how far beyond it a pose is still reachable);
2. the ankle-to-hip vector, seen from the foot and from the shank, gives the two ankle angles
   (Paden-Kahan subproblem 2: two branches);
3. the remaining rotation G = R_P^T R_foot (R_knee_to_foot)^T (R1 R2 R3)^T gives the three hip
   angles for whatever axes the hip has: subproblem 2 taking the third axis w3 to G w3 gives the
   first two (two branches), subproblem 1 the third.

Of the up to 8 candidates (each angle also shifted by 2 pi) the one taken is solvable, then least
out of the joint limits (LIMIT_WEIGHT), then nearest the reference: branch choice (e.g. knee >= 0
for a knee range [0, 140 deg]) and continuity in one rule; at a singularity (an axis aligned with
its vector) the free angle stays at the reference. Nothing is clipped.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from hmpc.robot.leg_ik.algebra import TWO_PI, Mat, Ops, Vec, add, mat, sub, unit, vec
from hmpc.robot.leg_ik.axes import Axis, AxisPair

GEOMETRY_TOL = 1e-9  # [m] axes nearer than this meet; unit axes whose cross product is below 1e-6 are parallel
DEFICIT_TOL = 1e-12  # [squared unit length] a subproblem-2 deficit above this is out of the axes' reach
STRETCH_SNAP = 1e-14  # [m] this close to full stretch the knee is taken as exactly stretched
LIMIT_WEIGHT = 1e3  # [rad of distance per rad of limit violation] in the choice among candidates (must be > 1)


def _lines_meet(origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, float]:
    """The point nearest to the lines (origin, unit direction) and its largest distance [m]
    to them (inf where they are all parallel)."""
    projs = [np.eye(3) - np.outer(d, d) for d in dirs]
    a, b = sum(projs), sum(pr @ o for pr, o in zip(projs, origins))
    if np.linalg.matrix_rank(a, tol=1e-9) < 3:
        return np.zeros(3), np.inf
    x = np.linalg.solve(a, b)
    return x, max(float(np.linalg.norm(pr @ (x - o))) for pr, o in zip(projs, origins))


@dataclass(eq=False)
class ClosedForm:
    """Constants of an analytic 6-joint leg. Frames: P is the leg's parent joint frame,
    k the frame of leg joint k after its rotation, F the sole frame; points are [m].
    The hip rotation is R1 X1 R2 X2 R3 X3 = exp(w1 h1) exp(w2 h2) exp(w3 h3) R1 R2 R3 (hip
    axes w in P at zero angles) and the knee-to-foot one M = R4 X4 R5 X5 X6' R6 Rf with
    X6' = R6 X6 R6^T (Rk: joint placements, Xk: joint rotations, Rf: the sole frame's)."""

    hip: AxisPair  # w1, w2
    hip_last: Axis  # w3
    hip_knee_rot: Mat  # R1 R2 R3 R4
    hip_last_3: Vec  # R4^T (R1 R2 R3)^T w3: the third hip axis in the knee's placement frame
    hip_p: Vec  # hip point in P
    knee: Axis  # knee axis in frame 4
    hip_k: Vec  # R4^T (hip - knee origin): hip point in frame 4 at knee 0
    ankle_k: Vec  # ankle point in frame 4
    ankle: AxisPair  # axis 5 in its joint frame, axis 6 turned by R6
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


def analyse(origins: np.ndarray, rots: np.ndarray, axes: np.ndarray, placements: list[pin.SE3],
            sole: pin.SE3, sole_placement: pin.SE3) -> tuple[ClosedForm | None, str]:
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
    return ClosedForm(
        hip=AxisPair(Axis(dirs[0]), Axis(dirs[1])), hip_last=Axis(dirs[2]), hip_knee_rot=mat(rots[2] @ knee_rot),
        hip_last_3=vec(knee_rot.T @ rots[2].T @ dirs[2]), hip_p=vec(hip), knee=Axis(knee_axis),
        hip_k=vec(knee_rot.T @ (hip_3 - placements[3].translation)), ankle_k=vec(ankle_k),
        ankle=AxisPair(Axis(axes[4]), Axis(rot6 @ axes[5])), ankle_rot5=mat(rot5),
        foot_rot6=mat(rot6 @ sole_placement.rotation), ankle_f=vec(sole.rotation.T @ (ankle - sole.translation)),
        cos_k=float(c @ c + w @ w + 2 * (d @ c) * (d @ w)), rho=rho, phi=float(np.arctan2(b_sin, a_cos)),
    ), ""


def _knee_angles(cf: ClosedForm, dist, xp: Ops) -> tuple[list[tuple], object]:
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


def _ankle_branches(cf: ClosedForm, xp: Ops, r_p: Mat, p_p: Vec, r_f: Mat,
                    p_f: Vec, ref: tuple) -> tuple[list[_Group], tuple, object, object]:
    """Steps 1 and 2 of the closed form for the leg's parent frame P at (r_p, p_p [m]) and the
    sole frame F at (r_f, p_f [m]) in the world (`ref` (6) [rad] for singular angles): the 4
    (knee, ankle) branches, what the hip step needs of the poses (R_P^T R_F, the first hip axis
    seen from the foot), the hip-ankle distance [m] and whether the knee is stretched."""
    v_w = sub(add(p_p, xp.mv(r_p, cf.hip_p)), add(p_f, xp.mv(r_f, cf.ankle_f)))  # ankle to hip
    dist = xp.sqrt(xp.dot3(v_w, v_w))
    knees, stretched = _knee_angles(cf, dist, xp)
    foot_hip = unit(xp.mv(cf.foot_rot6, xp.mtv(r_f, v_w)), xp)  # the ankle-to-hip direction seen from the foot
    foot_w1 = xp.mv(cf.foot_rot6, xp.mtv(r_f, xp.mv(r_p, cf.hip.first.w)))  # the first hip axis seen from the foot
    r_pf = tuple(tuple(xp.dot3(col_p, col_f) for col_f in zip(*r_f)) for col_p in zip(*r_p))  # R_P^T R_F
    groups = []
    for knee, c4, s4 in knees:
        # ankle: the ankle-to-hip vector seen from the foot equals the one seen from the shank
        shank_hip = unit(xp.mtv(cf.ankle_rot5, sub(xp.rotate(cf.knee, c4, -s4, cf.hip_k), cf.ankle_k)), xp)
        ankles, deficit = cf.ankle.solve(foot_hip, shank_hip, ref[4], ref[5], xp)
        w3_5 = xp.mtv(cf.ankle_rot5, xp.rotate(cf.knee, c4, -s4, cf.hip_last_3))
        groups += [_Group(knee, c4, s4, w3_5, *a5, *a6, deficit) for a5, a6 in ankles]
    return groups, (r_pf, foot_w1), dist, stretched


def _hip_candidates(cf: ClosedForm, xp: Ops, shared: tuple, group: _Group, ref: tuple, limits: tuple) -> tuple:
    """Step 3 for one (knee, ankle) branch (`shared`, `limits` as in `closed_form_angles`): its 2
    candidates' angles (6 each, in joint order, shifted by `_nearest_turn`), their costs (of
    `closed_form_angles`'s choice) and the branch's deficit."""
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


def _pick(xp: Ops, which, options: list):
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


def _nearest_turn(angle, joint: int, ref: tuple, limits: tuple, xp: Ops) -> tuple:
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


def closed_form_angles(cf: ClosedForm, xp: Ops, r_p: Mat, p_p: Vec, r_f: Mat, p_f: Vec, ref: tuple,
                       lo: list[float], hi: list[float]) -> tuple[list, object, object, object]:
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
