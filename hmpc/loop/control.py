"""Inverse-dynamics torque control (paper §IV-A): joint torques from desired joint
accelerations and contact wrenches.

Given the measured state, desired joint accelerations ddtheta [rad/s^2] and desired
contact wrenches on the feet, the base acceleration is the one the floating-base
rows of the equations of motion allow,

    M_bb a_b = J_b^T f - h_b - M_bj ddtheta          (6 equations: the centroidal dynamics)

so that it is consistent with the wrenches, and the joint torques are then the joint
rows of pinocchio's RNEA with the wrenches as external forces, plus the joint
damping of the model (known friction is compensated), clipped to the torque limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hmpc.robot.model import Robot
from hmpc.robot.state import RobotState
from hmpc.rotations import cross3


@dataclass
class Wrench:
    """Contact wrench on a foot: force f [N] and moment eta [N m] about the sole frame
    origin, both in world axes."""

    force: np.ndarray
    moment: np.ndarray


@dataclass
class TorqueCommand:
    tau: np.ndarray  # (n_dof,) N m, hmpc order, within the limits
    base_acc: np.ndarray  # (6,) pinocchio free-flyer acceleration (local frame) used
    saturated: bool  # some joint hit its torque limit
    joint_acc: np.ndarray  # (n_dof,) rad/s², the joint accelerations the torques were computed for


class InverseDynamics:
    """Torques for a desired motion and contact wrenches, by pinocchio RNEA."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.model = robot.pin_model
        self.data = self.model.createData()
        self.sole_frames = robot.sole_frames
        self.damping = robot.joint_damping
        self.limit = robot.torque_limit
        self.sole_joints = {side: self.model.frames[fid].parentJoint for side, fid in self.sole_frames.items()}
        self._fext = pin.StdVec_Force()  # reused every cycle: only the soles' joints ever carry a force
        self._fext.extend(pin.Force.Zero() for _ in range(self.model.njoints))

    def external_forces(self, wrenches: dict[str, Wrench]) -> pin.StdVec_Force:
        """pinocchio external forces (one per joint, joint frame) of the foot wrenches; the returned vector
        is overwritten by the next call. Needs the frame placements of the current configuration."""
        d, fext = self.data, self._fext
        for joint in self.sole_joints.values():
            fext[joint] = pin.Force.Zero()
        for side, w in wrenches.items():
            fid, joint = self.sole_frames[side], self.sole_joints[side]
            p = d.oMf[fid].translation
            world = pin.Force(np.asarray(w.force, float), np.asarray(w.moment, float) + cross3(p, w.force))
            fext[joint] = fext[joint] + d.oMi[joint].actInv(world)
        return fext

    def command(self, state: RobotState, ddtheta: np.ndarray, wrenches: dict[str, Wrench]) -> TorqueCommand:
        m, d = self.model, self.data
        q, v = self.robot.to_pinocchio(state)
        pin.framesForwardKinematics(m, d, q)
        fext = self.external_forces(wrenches)
        # floating-base rows: RNEA with zero base acceleration gives M_bj ddtheta + h_b - J_b^T f
        acc = np.concatenate([np.zeros(6), ddtheta])
        residual = pin.rnea(m, d, q, v, acc, fext)[:6]
        m_bb = pin.crba(m, d, q)[:6, :6]  # crba fills the upper triangle
        base_acc = np.linalg.solve(np.triu(m_bb) + np.triu(m_bb, 1).T, -residual)
        acc[:6] = base_acc
        tau = pin.rnea(m, d, q, v, acc, fext)[6:] + self.damping * state.dtheta
        clipped = np.clip(tau, -self.limit, self.limit)
        return TorqueCommand(clipped, base_acc, bool(np.any(clipped != tau)), np.array(ddtheta, dtype=float))
