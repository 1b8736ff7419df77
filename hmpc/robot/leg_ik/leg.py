"""One leg of a robot for its inverse kinematics: the reduced pinocchio model (free flyer + its 6
joints), joint limits, nominal posture, the closed-form analysis and numpy chain where the leg has
them, and the evaluations on it: pinocchio forward kinematics and pose error, the leg's reach,
Newton (Levenberg-Marquardt by pinocchio) and the polish of closed-form answers (by the chain)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from hmpc.errors import InputError
from hmpc.robot.frames import frame_id, unique_body_names
from hmpc.robot.leg_ik.algebra import ARRAYS, Mat, Vec
from hmpc.robot.leg_ik.chain import Chain
from hmpc.robot.leg_ik.closed_form import ClosedForm, analyse
from hmpc.robot.leg_ik.numeric import Evaluate, levenberg_marquardt

if TYPE_CHECKING:  # a type only: importing the model would import MuJoCo
    from hmpc.robot.model import Robot

REACH_TOL = 1e-9  # [m] a foot this far beyond full stretch is still reachable (at full stretch)
LIMIT_TOL = 1e-9  # [rad] slack of `Leg.within_limits`
POLISH_STEPS = 3  # Levenberg-Marquardt steps of `Leg.polish`
STRETCHED = 0.05  # [rad] a nominal knee this close to 0 is stretched: `Leg.guess` bends it
KNEE_GUESS = 0.3  # [rad] how far


class Leg:
    """One leg: its reduced pinocchio model (free flyer + 6 joints), limits and analysis."""

    def __init__(self, robot: Robot, side: str):
        pm, meta = robot.pin_model, robot.meta
        self.names = list(meta.legs[side])
        self.index = np.array([robot.index[n] for n in self.names])
        ids = [pm.getJointId(n) for n in self.names]
        base_frame = pm.frames[frame_id(pm, meta.base_link)]
        sole_frame = pm.frames[frame_id(pm, meta.feet[side].frame, None)]
        chain_ok = len(ids) == 6 and [pm.parents[j] for j in ids] == [base_frame.parentJoint] + ids[:-1]
        if not chain_ok or sole_frame.parentJoint != ids[-1]:
            raise InputError(meta.path, f"the {side} leg is not a chain of 6 joints from the base link "
                                        f"{meta.base_link!r} to the sole frame {meta.feet[side].frame!r}")
        lock = [j for j in range(2, pm.njoints) if j not in ids]
        # pinocchio's reduction fails on a body frame named like a joint (issue #2313): rename those first
        self.model = pin.buildReducedModel(unique_body_names(pm, meta.base_link), lock, pin.neutral(pm))
        self.data = self.model.createData()
        self.sole_id = self.model.getFrameId(meta.feet[side].frame)
        base_reduced = self.model.frames[frame_id(self.model, meta.base_link)]
        if base_reduced.parentJoint != 1 or list(self.model.parents)[2:] != list(range(1, 7)):
            raise InputError(meta.path, f"the {side} leg does not hang from the base link {meta.base_link!r}")
        self.base_in_root = base_reduced.placement  # base link in the leg's parent (root) frame P
        lo, hi = robot.joint_limits
        self.lo, self.hi = lo[self.index], hi[self.index]
        self.limits = self.lo.tolist(), self.hi.tolist()
        self.nominal = robot.nominal_theta()[self.index]
        self.guess = self._bent(robot, side)
        self.chain: Chain | None = None  # numpy kinematics, where the closed form is available
        self.closed, self.why_not = self._analyse()

    def _bent(self, robot: Robot, side: str) -> np.ndarray:
        """The default guess of a solve [rad]: the nominal posture, but with a stretched knee (within `STRETCHED` of
        0) bent by `KNEE_GUESS` the way its range allows more of. At a stretched knee the two branches (knee forward
        or backward) meet, and Newton from there may take either: Unitree G1's URDF, stretched at 0, solved into a
        knee bent backward beyond its limits."""
        guess = self.nominal.copy()
        knee = robot.meta.role_joints.get(("l_" if side == "left" else "r_") + "knee")
        if knee in self.names:
            i = self.names.index(knee)
            if abs(guess[i]) < STRETCHED:
                guess[i] = KNEE_GUESS if self.hi[i] >= -self.lo[i] else -KNEE_GUESS
        return guess

    def _analyse(self) -> tuple[ClosedForm | None, str]:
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
        closed, why_not = analyse(origins, rots, np.array(axes), placements, d.oMf[self.sole_id], sole_placement)
        if closed is not None:
            self.chain = Chain.build(placements, np.array(axes), sole_placement, self.base_in_root)
        return closed, why_not

    # pinocchio evaluations -----------------------------------------------------------
    def root(self, base_pos, base_rot) -> pin.SE3:
        """World pose of the leg's parent joint frame from the base link's (position [m], rotation)."""
        base = pin.SE3(np.asarray(base_rot, dtype=float), np.asarray(base_pos, dtype=float))
        return base * self.base_in_root.inverse()

    def config(self, root: pin.SE3, theta: np.ndarray) -> np.ndarray:
        return np.concatenate([pin.SE3ToXYZQUAT(root), theta])

    def sole(self, root: pin.SE3, theta: np.ndarray) -> pin.SE3:
        """World pose of the sole frame (pinocchio forward kinematics)."""
        pin.forwardKinematics(self.model, self.data, self.config(root, theta))
        return pin.updateFramePlacement(self.model, self.data, self.sole_id)

    def error(self, root: pin.SE3, theta: np.ndarray, target: pin.SE3) -> tuple[np.ndarray, float]:
        """Sole pose error (6,): world position [m], log3(R^T R_target) [rad]; and its residual."""
        e, _ = _se3_error(self.sole(root, theta), target)
        return e, _residual(e)

    def evaluator(self, root: pin.SE3, target: pin.SE3) -> Evaluate:
        """`Evaluate` of one pose (rows ignored) by pinocchio: `error` and its LOCAL-frame A."""

        def evaluate(theta: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            pin.computeJointJacobians(self.model, self.data, self.config(root, theta[0]))  # and the kinematics
            achieved = pin.updateFramePlacement(self.model, self.data, self.sole_id)
            jac = pin.getFrameJacobian(self.model, self.data, self.sole_id, pin.LOCAL)
            e, x = _se3_error(achieved, target)
            a = np.vstack([achieved.rotation @ jac[:3, 6:], pin.Jlog3(x) @ x.T @ jac[3:, 6:]])
            return e[None], np.array([_residual(e)]), a[None]

        return evaluate

    def newton(self, root: pin.SE3, target: pin.SE3, theta: np.ndarray, steps: int) -> tuple[np.ndarray, float, int]:
        """Levenberg-Marquardt on the sole pose error from `theta` [rad]: (theta, residual, steps taken)."""
        theta, res, taken = levenberg_marquardt(self.evaluator(root, target), np.asarray(theta)[None], steps)
        return theta[0], float(res[0]), int(taken[0])

    def polish(self, base_rot: Mat, base_pos: Vec, foot_rot: Mat, foot_pos: Vec,
               theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Up to POLISH_STEPS Levenberg-Marquardt steps with the chain's world Jacobian on closed-form
        answers theta (m, 6) [rad] to world poses (base link, sole; components (m,)): (theta,
        residuals (m,), steps taken (m,)). The same for `LegIK.solve` (m = 1) and `LegIK.solve_batch`."""
        chain = self.chain
        evaluate = chain.evaluator(*chain.parent(base_rot, base_pos, ARRAYS), foot_rot, foot_pos)
        return levenberg_marquardt(evaluate, theta, POLISH_STEPS)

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


def _se3_error(achieved: pin.SE3, target: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
    """Error (6,) of a sole pose to its target: world position [m], log3(x) [rad]; and x = R^T R_target."""
    x = achieved.rotation.T @ target.rotation
    return np.concatenate([target.translation - achieved.translation, pin.log3(x)]), x


def _residual(e: np.ndarray) -> float:
    """max(|position error| [m], |orientation error| [rad]) of a pose error (6,)."""
    return math.sqrt(max(e[:3] @ e[:3], e[3:] @ e[3:]))
