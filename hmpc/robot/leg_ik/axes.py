"""Fixed rotation axes and the Paden-Kahan subproblems on components (`algebra`): the angle
turning one vector onto another about one axis (subproblem 1, `Axis`) or about two axes through
one point (subproblem 2, `AxisPair`). Angles are rad; at a singularity (a vector on the axis) the
free angle is the reference's."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hmpc.robot.leg_ik.algebra import FLOATS, Ops, Vec, float_dot3, mat, vec

SINGULAR = 1e-24  # [squared unit length] plane vectors shorter than this leave a turn free (singular)


class Axis:
    """A fixed unit rotation axis w with a right-handed basis (e1, e2) of the plane normal to it."""

    def __init__(self, w):
        w = np.asarray(w, dtype=float) / np.linalg.norm(w)
        e1 = pin.skew(w) @ np.eye(3)[int(np.argmin(np.abs(w)))]
        e1 /= np.linalg.norm(e1)
        self.w, self.e1, self.e2 = vec(w), vec(e1), vec(pin.skew(w) @ e1)
        self.cross = mat(pin.skew(w))  # cross v = w x v

    def coords(self, v: Vec, xp: Ops) -> tuple:
        """v's coordinates in the plane normal to w (a turn about w rotates them)."""
        return xp.dot3(self.e1, v), xp.dot3(self.e2, v)

    @staticmethod
    def turn(u: tuple, v: tuple, ref, xp: Ops, trig: bool = True) -> tuple:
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

    def angle(self, u: Vec, v: Vec, ref, xp: Ops) -> object:
        """Subproblem 1: the angle [rad] turning the unit vector u onto v about w."""
        return self.turn(self.coords(u, xp), self.coords(v, xp), ref, xp, trig=False)[0]


class AxisPair:
    """Two fixed non-parallel unit axes w1, w2 through one point (subproblem 2)."""

    def __init__(self, first: Axis, second: Axis):
        self.first, self.second = first, second
        w1, w2 = first.w, second.w
        self.cos = float_dot3(w1, w2)
        self.den = self.cos**2 - 1.0  # -|w1 x w2|^2
        normal = vec(pin.skew(np.array(w1)) @ np.array(w2))
        # plane coordinates of z = alpha w1 + beta w2 + gamma w1 x w2 about each axis
        self.z_in_2 = tuple(zip(second.coords(w1, FLOATS), second.coords(normal, FLOATS)))
        self.z_in_1 = tuple(zip(first.coords(w2, FLOATS), first.coords(normal, FLOATS)))

    def solve(self, p: Vec, q: Vec, ref1, ref2, xp: Ops, trig1: bool = True) -> tuple[list, object]:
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
            out.append((Axis.turn(z_in_1, q_in_1, ref1, xp, trig1), Axis.turn(p_in_2, z_in_2, ref2, xp)))
        return out, xp.maximum(-gamma2, 0.0)
