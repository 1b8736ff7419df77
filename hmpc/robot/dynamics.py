"""Symbolic (CasADi SX) rigid-body dynamics: the recursive Newton-Euler algorithm (RNEA) and the
floating-base block of the joint-space inertia matrix (the CRBA's top-left 6x6), in pinocchio's
conventions, built from the same pinocchio tree as `hmpc.robot.kinematics`.

The PyPI pinocchio wheel has no `pinocchio.casadi`, so these are our own (Featherstone's
algorithms in local joint frames, as pinocchio runs them); tests/test_cycle.py checks them against
pinocchio's `rnea` and `crba`.

Conventions (pinocchio's): the free flyer's velocity v = (linear velocity of the base origin,
angular velocity), both in **base** axes, and its acceleration a_b the time derivative of that
local twist (a spatial acceleration); spatial vectors are (linear; angular), forces (force [N];
moment [N m]); external forces act on joints and are given in the joint's frame about its origin.
The joint-space force of the free flyer is the base wrench in base axes about the base origin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from hmpc.robot.kinematics import SymbolicKinematics, axis_rotation_cs

if TYPE_CHECKING:  # a type only: importing the model would import MuJoCo
    from hmpc.robot.model import Robot

Vec = ca.SX


@dataclass
class _Motion:
    """A spatial motion vector: linear part v, angular part w (3-vectors, SX)."""

    v: Vec
    w: Vec

    def cross(self, other: _Motion) -> _Motion:
        """self x other (motion cross product)."""
        return _Motion(ca.cross(self.w, other.v) + ca.cross(self.v, other.w), ca.cross(self.w, other.w))

    def cross_force(self, f: Vec, n: Vec) -> tuple[Vec, Vec]:
        """self x* (f, n) (the dual cross product on a force)."""
        return ca.cross(self.w, f), ca.cross(self.w, n) + ca.cross(self.v, f)

    def __add__(self, other: _Motion) -> _Motion:
        return _Motion(self.v + other.v, self.w + other.w)


def _act_inv(rot, pos, m: _Motion) -> _Motion:
    """A motion given in the parent frame, expressed in the child frame placed at (rot, pos) in the parent."""
    w = ca.mtimes(rot.T, m.w)
    return _Motion(ca.mtimes(rot.T, m.v - ca.cross(pos, m.w)), w)


def _act_force(rot, pos, f: Vec, n: Vec) -> tuple[Vec, Vec]:
    """A force given in the child frame placed at (rot, pos), expressed in the parent frame."""
    f_p = ca.mtimes(rot, f)
    return f_p, ca.mtimes(rot, n) + ca.cross(pos, f_p)


def _inertia_times(mass: float, lever: np.ndarray, inertia: np.ndarray, m: _Motion) -> tuple[Vec, Vec]:
    """The spatial inertia (mass [kg], CoM `lever` [m] and rotational inertia about the CoM [kg m^2], joint
    frame) times the motion m: (m (v - c x w), I_c w + c x f)."""
    c = ca.DM(lever)
    f = mass * (m.v - ca.cross(c, m.w))
    return f, ca.mtimes(ca.DM(inertia), m.w) + ca.cross(c, f)


class SymbolicDynamics:
    """RNEA and the floating-base inertia block of a Robot in CasADi SX (pinocchio's conventions)."""

    def __init__(self, robot: Robot, kin: SymbolicKinematics | None = None):
        self.kin = kin or SymbolicKinematics(robot)
        self.bodies = self.kin.bodies
        self.n_dof = self.kin.n_dof
        self.gravity = np.array(robot.pin_model.gravity.linear, dtype=float)  # m/s^2, world
        self.armature = np.array(robot.pin_model.armature[6:], dtype=float)  # kg m^2, rotor inertias (pinocchio's rnea)

    def placements(self, base_pos, base_rot, theta) -> list:
        """(rotation, translation) of every joint frame in its parent's frame (index 1: the base in the world)."""
        out = [None, (base_rot, base_pos)]
        for j in range(2, len(self.bodies)):
            b = self.bodies[j]
            r_axis = axis_rotation_cs(b.axis, ca.cos(theta[j - 2]), ca.sin(theta[j - 2]))
            rot = r_axis if np.array_equal(b.rot, np.eye(3)) else ca.mtimes(ca.DM(b.rot), r_axis)
            out.append((rot, ca.DM(b.pos)))
        return out

    def rnea(self, placements: list, base_vel: Vec, dtheta: Vec, base_acc: Vec, ddtheta: Vec,
             fext: dict[int, tuple[Vec, Vec]] | None = None) -> Vec:
        """Joint-space forces (6 + n): the base wrench (base axes) and the joint torques [N m] that give the base
        twist `base_vel` (6, local) and its rate `base_acc` (6), joint rates and accelerations, under gravity and
        the external forces `fext` {joint index: (force, moment)} (joint frame, about its origin); the rotor
        inertias (armature) act on the joint accelerations as in pinocchio's `rnea`."""
        fext = fext or {}
        zero = ca.SX.zeros(3)
        gravity = _Motion(ca.DM(-self.gravity), zero)  # a_0 = -g: gravity as an acceleration of the world
        vel: list = [None, _Motion(base_vel[:3], base_vel[3:])]
        acc: list = [None, _act_inv(*placements[1], gravity) + _Motion(base_acc[:3], base_acc[3:])]
        for j in range(2, len(self.bodies)):
            b, (rot, pos) = self.bodies[j], placements[j]
            s = _Motion(zero, ca.DM(b.axis))
            joint_vel = _Motion(zero, ca.DM(b.axis) * dtheta[j - 2])
            vel.append(_act_inv(rot, pos, vel[b.parent]) + joint_vel)
            acc.append(_act_inv(rot, pos, acc[b.parent]) + _Motion(zero, s.w * ddtheta[j - 2])
                       + vel[j].cross(joint_vel))
        forces: list = [None]
        for j in range(1, len(self.bodies)):
            b = self.bodies[j]
            f, n = _inertia_times(b.mass, b.lever, b.inertia, acc[j])
            h_f, h_n = _inertia_times(b.mass, b.lever, b.inertia, vel[j])
            c_f, c_n = vel[j].cross_force(h_f, h_n)
            e_f, e_n = fext.get(j, (0, 0))
            forces.append([f + c_f - e_f, n + c_n - e_n])
        tau = [None] * len(self.bodies)
        for j in range(len(self.bodies) - 1, 0, -1):
            b, (f, n) = self.bodies[j], forces[j]
            if j == 1:
                tau[j] = ca.vertcat(f, n)
                continue
            tau[j] = ca.dot(ca.DM(b.axis), n)
            p_f, p_n = _act_force(*placements[j], f, n)
            forces[b.parent][0] = forces[b.parent][0] + p_f
            forces[b.parent][1] = forces[b.parent][1] + p_n
        return ca.vertcat(tau[1], ca.vertcat(*tau[2:]) + ca.DM(self.armature) * ddtheta)

    def base_inertia(self, theta: Vec) -> tuple[ca.SX, Vec, ca.SX]:
        """The whole robot's mass [kg], CoM [m] and rotational inertia about the CoM [kg m^2], base axes and
        origin: the parameters of the 6x6 floating-base block M_bb = [[m 1, -m [c]x], [m [c]x, I_c - m [c]x^2]]."""
        kin = self.kin
        fr = kin.frames(ca.SX.zeros(3), ca.SX.eye(3), theta)
        com = kin.com(fr)
        return kin.mass, com, kin.composite_inertia(fr, com)

    @staticmethod
    def base_block(mass: float, com: Vec, inertia: ca.SX) -> ca.SX:
        """M_bb (6x6) of `base_inertia`'s parameters."""
        c = ca.skew(com)
        return ca.blockcat([[mass * ca.SX.eye(3), -mass * c], [mass * c, inertia - mass * ca.mtimes(c, c)]])

    @staticmethod
    def solve_base(mass: float, com: Vec, inertia: ca.SX, rhs: Vec) -> Vec:
        """a with M_bb a = rhs (6) by the block structure: w = I_c^-1 (r_n - c x r_f), v = r_f / m + c x w."""
        r_f, r_n = rhs[:3], rhs[3:]
        w = ca.solve(inertia, r_n - ca.cross(com, r_f))
        return ca.vertcat(r_f / mass + ca.cross(com, w), w)
