"""The kinematic chain of one leg in components (`algebra`: floats for one pose, arrays for N):
forward kinematics from the leg's parent joint frame to the sole frame, the joint origins and axes
in the world, the sole pose error to a target and the analytic world Jacobian (for `numeric`).
Read once from the reduced pinocchio model; no pinocchio calls per pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hmpc.robot.leg_ik.algebra import ARRAYS, Mat, Ops, Vec, add, mat, mm, sparse_dot, stack, sub, take_rows, vec
from hmpc.robot.leg_ik.axes import Axis
from hmpc.robot.leg_ik.numeric import Evaluate


@dataclass(eq=False)
class Chain:
    """The 6-joint leg for forward kinematics in components (numpy over N samples at once).
    Frame k = frame k-1 (0: the leg's parent joint frame P) times its placement (rots[k],
    trans[k] [m]) times the turn about axes[k] (in frame k) by theta_k; the sole frame =
    frame 6 times (sole_rot, sole_trans [m])."""

    rots: list[Mat]
    trans: list[Vec]
    axes: list[Axis]
    sole_rot: Mat
    sole_trans: Vec
    root_rot: Mat  # P in the base link frame
    root_trans: Vec

    @classmethod
    def build(cls, placements: list[pin.SE3], axes: np.ndarray, sole: pin.SE3, base_in_root: pin.SE3) -> Chain:
        root = base_in_root.inverse()
        return cls([mat(pl.rotation) for pl in placements], [vec(pl.translation) for pl in placements],
                   [Axis(a) for a in axes], mat(sole.rotation), vec(sole.translation), mat(root.rotation),
                   vec(root.translation))

    def parent(self, base_rot: Mat, base_pos: Vec, xp: Ops) -> tuple[Mat, Vec]:
        """World pose of P from the base link's."""
        return mm(base_rot, self.root_rot, xp), add(base_pos, xp.mv(base_rot, self.root_trans))

    def forward(self, rot: Mat, pos: Vec, theta, xp: Ops) -> tuple[Mat, Vec, list[Vec], list[Vec]]:
        """From the world pose of P and the angles theta (6) [rad]: the world sole pose (rotation,
        position [m]), the joint origins [m] and the joint axes in the world."""
        rot, pos, origins, axes = self._walk(rot, pos, theta, xp)
        return mm(rot, self.sole_rot, xp), add(pos, xp.mv(rot, self.sole_trans)), origins, axes

    def joint_axes(self, rot: Mat, pos: Vec, theta, xp: Ops) -> tuple[Vec, list[Vec], list[Vec]]:
        """As `forward` but without the sole rotation: the world sole position [m], joint origins [m]
        and joint axes."""
        rot, pos, origins, axes = self._walk(rot, pos, theta, xp)
        return add(pos, xp.mv(rot, self.sole_trans)), origins, axes

    def _walk(self, rot: Mat, pos: Vec, theta, xp: Ops) -> tuple[Mat, Vec, list[Vec], list[Vec]]:
        """Down the chain from P: the last link's rotation and origin, the joint origins and axes (world);
        a principal axis's turn changes two columns only (`_turn_columns`)."""
        origins, axes = [], []
        for k, axis in enumerate(self.axes):
            pos = add(pos, xp.mv(rot, self.trans[k]))
            rot = mm(rot, self.rots[k], xp)
            origins.append(pos)
            axes.append(xp.mv(rot, axis.w))
            rot = _turn_columns(rot, axis, *xp.cos_sin(theta[k]), xp)
        return rot, pos, origins, axes

    def evaluator(self, rot: Mat, pos: Vec, target_rot: Mat, target_pos: Vec) -> Evaluate:
        """`Evaluate` of sole targets from poses of P (world, components (m,)), with the world
        Jacobian: columns axis x (sole - joint origin) and axis."""

        def evaluate(theta: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            n, xp = len(theta), ARRAYS
            sole_rot, sole_pos, origins, axes = self.forward(take_rows(rot, rows), take_rows(pos, rows),
                                                             np.ascontiguousarray(theta.T), xp)
            dp, dr, residual = pose_error(sole_rot, sole_pos, take_rows(target_rot, rows),
                                          take_rows(target_pos, rows), xp)
            sole, axes = stack(sole_pos, n), np.stack([stack(a, n) for a in axes], 2)
            arms = sole[:, :, None] - np.stack([stack(o, n) for o in origins], 2)
            jac = np.concatenate([np.cross(axes, arms, axis=1), axes], 1)
            return np.concatenate([stack(dp, n), stack(dr, n)], 1), np.broadcast_to(residual, (n,)).copy(), jac

        return evaluate


def pose_error(rot: Mat, pos: Vec, target_rot: Mat, target_pos: Vec, xp: Ops) -> tuple:
    """Error of a sole pose to its target (world): the position error (target - pos) [m], the
    rotation vector of R_target R^T [rad] and the residual max(|position error|, angle)."""
    dp = sub(target_pos, pos)
    trace = sparse_dot(sum(target_rot, ()), sum(rot, ()))  # of x = R_target R^T, x_ij = target row i . row j
    skew = [xp.dot3(target_rot[i], rot[j]) - xp.dot3(target_rot[j], rot[i]) for i, j in ((2, 1), (0, 2), (1, 0))]
    sin = 0.5 * xp.sqrt(xp.dot3(skew, skew))
    angle = xp.atan2(sin, 0.5 * (trace - 1.0))
    scale = 0.5 * angle / xp.maximum(sin, 1e-300)
    return dp, tuple(x * scale for x in skew), xp.maximum(xp.sqrt(xp.dot3(dp, dp)), angle)


def _turn_columns(rot: Mat, axis: Axis, c, s, xp: Ops) -> Mat:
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
