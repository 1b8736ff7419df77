"""Symbolic (CasADi SX) kinematics of a robot, built recursively from its pinocchio tree.

The PyPI pinocchio wheel has no CasADi bindings, so hmpc builds its own: link
rotations are composed from joint rotations about fixed axes, link angular
velocities as omega_i = omega_parent + a_i dtheta_i, positions by composition. Nothing
differentiates a rotation matrix, which keeps expressions (and their AD derivatives)
small.

Conventions (see hmpc.robot.model): the base pose is (p, quaternion (w, x, y, z), unit),
base velocities v, omega are world-frame, theta and dtheta in hmpc joint order. Every
output is in world axes unless its name says `base`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from hmpc.robot.meta import SIDES

if TYPE_CHECKING:  # a type only: importing the model would import MuJoCo
    from hmpc.robot.model import Robot

_PRINCIPAL = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2,
              "JointModelRUBX": 0, "JointModelRUBY": 1, "JointModelRUBZ": 2}


@dataclass(frozen=True)
class _Body:
    """One pinocchio joint with the inertia it carries (all numeric, joint frame)."""

    parent: int  # pinocchio joint index of the parent (0: world)
    rot: np.ndarray  # placement in the parent joint frame
    pos: np.ndarray
    axis: np.ndarray | None  # unit revolute axis; None for the free flyer
    mass: float
    lever: np.ndarray  # CoM in the joint frame
    inertia: np.ndarray  # rotational inertia about the CoM, joint-frame axes


@dataclass
class Frames:
    """World poses and velocities of every pinocchio joint frame (index 0 unused)."""

    pos: list
    rot: list
    vel: list | None = None  # velocity of the frame origin
    omega: list | None = None


def quat_to_matrix(quat) -> ca.SX:
    """Rotation matrix of a unit quaternion (w, x, y, z) (symbolic or numeric)."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def _axis_rotation(axis: np.ndarray, angle) -> ca.SX:
    """Rotation by `angle` about the numeric unit `axis`; sparse for principal axes."""
    return axis_rotation_cs(axis, ca.cos(angle), ca.sin(angle))


def axis_rotation_cs(axis: np.ndarray, c, s) -> ca.SX:
    """Rotation about the numeric unit `axis` by the angle of cosine `c` and sine `s` (symbolic);
    sparse for principal axes."""
    k = int(np.flatnonzero(np.abs(axis) > 0.5)[0]) if np.sum(np.abs(axis) > 1e-15) == 1 else -1
    if k >= 0:
        s = s * float(np.sign(axis[k]))
        i, j = (k + 1) % 3, (k + 2) % 3
        r = ca.SX.eye(3)
        r[i, i], r[j, j], r[i, j], r[j, i] = c, c, -s, s
        return r
    skew = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return ca.SX.eye(3) + s * ca.DM(skew) + (1 - c) * ca.DM(skew @ skew)


def _then(x, r_num: np.ndarray):
    """x @ r_num for a numeric rotation r_num, skipping the identity."""
    return x if np.array_equal(r_num, np.eye(3)) else ca.mtimes(x, ca.DM(r_num))


class SymbolicKinematics:
    """Forward kinematics, CoM, composite inertia and momenta of a Robot in CasADi SX."""

    def __init__(self, robot: Robot):
        pm = robot.pin_model
        self.robot = robot
        self.n_dof = robot.n_dof
        self.mass = robot.mass
        self.bodies: list[_Body | None] = [None]
        for j in range(1, pm.njoints):
            joint = pm.joints[j]
            name = joint.shortname()
            if j == 1:
                axis = None
            elif name in _PRINCIPAL:
                axis = np.eye(3)[_PRINCIPAL[name]]
            elif hasattr(joint, "axis"):
                axis = np.asarray(joint.axis, dtype=float).ravel()
            else:
                raise ValueError(f"joint {pm.names[j]!r}: unsupported type {name}")
            placement, inertia = pm.jointPlacements[j], pm.inertias[j]
            self.bodies.append(_Body(
                parent=pm.parents[j], rot=np.array(placement.rotation), pos=np.array(placement.translation),
                axis=axis, mass=float(inertia.mass), lever=np.array(inertia.lever),
                inertia=np.array(inertia.inertia),
            ))
        self.feet = {}
        for side in SIDES:
            frame = pm.frames[pm.getFrameId(robot.meta.feet[side].frame)]
            self.feet[side] = (frame.parentJoint, np.array(frame.placement.rotation),
                               np.array(frame.placement.translation))

    # ---- building blocks (SX in, SX out) --------------------------------------------
    def frames(self, base_pos, base_rot, theta, base_vel=None, base_omega=None, dtheta=None) -> Frames:
        """World pose (and, given velocities, twist) of every joint frame."""
        with_vel = base_vel is not None
        out = Frames([None, base_pos], [None, base_rot],
                     [None, base_vel] if with_vel else None, [None, base_omega] if with_vel else None)
        for j in range(2, len(self.bodies)):
            b = self.bodies[j]
            p_par, r_par = out.pos[b.parent], out.rot[b.parent]
            r_place = _then(r_par, b.rot)
            offset = ca.mtimes(r_par, ca.DM(b.pos)) if np.any(b.pos) else None
            out.pos.append(p_par + offset if offset is not None else p_par)
            out.rot.append(ca.mtimes(r_place, _axis_rotation(b.axis, theta[j - 2])))
            if with_vel:
                w_par = out.omega[b.parent]
                axis_world = ca.mtimes(r_place, ca.DM(b.axis))
                out.omega.append(w_par + axis_world * dtheta[j - 2])
                out.vel.append(out.vel[b.parent] + (ca.cross(w_par, offset) if offset is not None else 0))
        return out

    def com(self, f: Frames):
        """Centre of mass [m]."""
        acc = 0
        for j in range(1, len(self.bodies)):
            b = self.bodies[j]
            acc = acc + b.mass * (f.pos[j] + ca.mtimes(f.rot[j], ca.DM(b.lever)))
        return acc / self.mass

    def composite_inertia(self, f: Frames, com):
        """Composite rigid-body inertia [kg m^2] about the CoM, world axes."""
        acc = ca.SX.zeros(3, 3)
        for j in range(1, len(self.bodies)):
            b = self.bodies[j]
            d = f.pos[j] + ca.mtimes(f.rot[j], ca.DM(b.lever)) - com
            acc = acc + ca.mtimes([f.rot[j], ca.DM(b.inertia), f.rot[j].T])
            acc = acc + b.mass * (ca.dot(d, d) * ca.SX.eye(3) - ca.mtimes(d, d.T))
        return acc

    def angular_momentum(self, f: Frames, com):
        """Angular momentum [kg m^2/s] about the CoM, world axes (needs velocities)."""
        acc = 0
        for j in range(1, len(self.bodies)):
            b = self.bodies[j]
            lever = ca.mtimes(f.rot[j], ca.DM(b.lever))
            v_com = f.vel[j] + ca.cross(f.omega[j], lever)
            spin = ca.mtimes(f.rot[j], ca.mtimes(ca.DM(b.inertia), ca.mtimes(f.rot[j].T, f.omega[j])))
            acc = acc + spin + b.mass * ca.cross(f.pos[j] + lever - com, v_com)
        return acc

    def linear_momentum(self, f: Frames):
        """Linear momentum m v_com [kg m/s] (needs velocities)."""
        acc = 0
        for j in range(1, len(self.bodies)):
            b = self.bodies[j]
            acc = acc + b.mass * (f.vel[j] + ca.cross(f.omega[j], ca.mtimes(f.rot[j], ca.DM(b.lever))))
        return acc

    def foot_pose(self, f: Frames, side: str):
        """Sole frame position [m] and rotation of one foot."""
        joint, rot, pos = self.feet[side]
        return f.pos[joint] + ca.mtimes(f.rot[joint], ca.DM(pos)), _then(f.rot[joint], rot)

    def foot_velocity(self, f: Frames, side: str):
        """Sole frame origin velocity [m/s] and angular velocity [rad/s] (needs velocities)."""
        joint, _, pos = self.feet[side]
        return f.vel[joint] + ca.cross(f.omega[joint], ca.mtimes(f.rot[joint], ca.DM(pos))), f.omega[joint]

    # ---- CasADi Functions -----------------------------------------------------------
    def functions(self) -> dict[str, ca.Function]:
        """Named CasADi Functions of the quantities above (inputs in hmpc convention)."""
        n = self.n_dof
        p, quat, theta = ca.SX.sym("p", 3), ca.SX.sym("quat", 4), ca.SX.sym("theta", n)
        v, w, dtheta = ca.SX.sym("v", 3), ca.SX.sym("omega", 3), ca.SX.sym("dtheta", n)
        rot = quat_to_matrix(quat)
        fr = self.frames(p, rot, theta, v, w, dtheta)
        com = self.com(fr)
        fr_local = self.frames(ca.SX.zeros(3), ca.SX.eye(3), theta, ca.SX.zeros(3), ca.SX.zeros(3), dtheta)
        com_local = self.com(fr_local)
        fr_rot = self.frames(ca.SX.zeros(3), rot, theta)  # I(theta) does not depend on p
        fns = {
            "com": ca.Function("com", [p, quat, theta], [com], ["p", "quat", "theta"], ["com"]),
            "com_base": ca.Function("com_base", [theta], [com_local], ["theta"], ["com"]),
            "composite_inertia": ca.Function(
                "composite_inertia", [quat, theta], [self.composite_inertia(fr_rot, self.com(fr_rot))],
                ["quat", "theta"], ["I"]),
            "local_angular_momentum": ca.Function(
                "local_angular_momentum", [theta, dtheta], [self.angular_momentum(fr_local, com_local)],
                ["theta", "dtheta"], ["L_hat"]),
            "centroidal_momentum": ca.Function(
                "centroidal_momentum", [p, quat, theta, v, w, dtheta],
                [self.linear_momentum(fr), self.angular_momentum(fr, com)],
                ["p", "quat", "theta", "v", "omega", "dtheta"], ["h_lin", "L"]),
        }
        poses, twists = [], []
        for side in SIDES:
            poses += list(self.foot_pose(fr, side))
            twists += list(self.foot_velocity(fr, side))
        fns["foot_pose"] = ca.Function(
            "foot_pose", [p, quat, theta], poses, ["p", "quat", "theta"], ["p_l", "R_l", "p_r", "R_r"])
        fns["foot_velocity"] = ca.Function(
            "foot_velocity", [p, quat, theta, v, w, dtheta], twists,
            ["p", "quat", "theta", "v", "omega", "dtheta"], ["v_l", "omega_l", "v_r", "omega_r"])
        # derivatives by AD: joint-space Jacobians of the CoM and of the sole positions
        jac = [ca.jacobian(com, theta)] + [ca.jacobian(poses[2 * i], theta) for i in range(len(SIDES))]
        fns["jacobians"] = ca.Function(
            "jacobians", [p, quat, theta], jac, ["p", "quat", "theta"], ["J_com", "J_l", "J_r"])
        return fns
