"""The leg IK solver: `LegIK`, the public facade over both legs (`Leg`), with single solves
(closed form checked by pinocchio, else Newton), batch solves of N samples (the vectorized closed
form), forward kinematics and joint rates (`rates`); and its answer `LegIKResult`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from hmpc.robot.leg_ik.algebra import ARRAYS, FLOATS, columns, mat, take_rows, vec
from hmpc.robot.leg_ik.chain import pose_error
from hmpc.robot.leg_ik.closed_form import DEFICIT_TOL, closed_form_angles
from hmpc.robot.leg_ik.leg import REACH_TOL, Leg
from hmpc.robot.leg_ik.numeric import TOL
from hmpc.robot.leg_ik.rates import rates_block, rates_each
from hmpc.robot.meta import SIDES

if TYPE_CHECKING:  # a type only: importing the model would import MuJoCo
    from hmpc.robot.model import Robot

MAX_ITER = 100  # Newton's most steps
CHUNK = 12288  # most samples per block of `solve_batch` and `rates_batch` (blocks of equal size)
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


class LegIK:
    """Inverse kinematics of both legs of a robot (see the package docstring, `hmpc.robot.leg_ik`)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.legs = {side: Leg(robot, side) for side in SIDES}

    def closed_form_available(self, side: str) -> tuple[bool, str]:
        """Whether the leg has the closed form, and why not."""
        leg = self._leg(side)
        return leg.closed is not None, leg.why_not

    def forward(self, side: str, base_pos, base_rot, theta) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and rotation of the sole frame for leg angles theta (6,) [rad]."""
        leg = self._leg(side)
        m = leg.sole(leg.root(base_pos, base_rot), np.asarray(theta, dtype=float))
        return m.translation.copy(), m.rotation.copy()

    def solve(self, side: str, base_pos, base_rot, foot_pos, foot_rot, guess=None,
              method: str = "auto") -> LegIKResult:
        """Leg angles putting the sole frame at (foot_pos [m], foot_rot) in the world with the
        base link at (base_pos [m], base_rot). `guess` (6,) [rad]: the solution to stay near
        (default `Leg.guess`: the nominal posture, a stretched knee bent). `method`: "auto" (closed form where the
        leg has it, else Newton), "closed_form" or "newton" (Levenberg-Marquardt from the guess only).
        Never raises for an unreachable pose: reports it in the result."""
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, not {method!r}")
        leg = self._leg(side)
        base = np.asarray(base_rot, dtype=float), np.asarray(base_pos, dtype=float)
        root = leg.root(base[1], base[0])
        target = pin.SE3(np.asarray(foot_rot, dtype=float), np.asarray(foot_pos, dtype=float))
        ref = leg.guess if guess is None else np.asarray(guess, dtype=float)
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
        interpolation of key-frame solutions; default: `Leg.guess`). Returns theta
        (N, 6) [rad], the residual (N,) (max of sole position [m] and orientation [rad] error,
        by a numpy forward kinematics) and ok (N,): reachable, within the limits (+- LIMIT_TOL)
        and residual <= REACH_TOL. With the closed form: vectorized, and each sample as `solve`
        with its guess (the same branch; samples the polish leaves above REACH_TOL are solved
        by `solve`); else `solve` per sample (slow)."""
        leg = self._leg(side)
        base_pos, base_rot, foot_pos, foot_rot = _samples(base_pos, base_rot, foot_pos, foot_rot)
        n = len(foot_pos)
        ref = np.broadcast_to(leg.guess if guess is None else np.asarray(guess, dtype=float), (n, 6))
        theta, residual, ok = np.empty((n, 6)), np.empty(n), np.empty(n, dtype=bool)
        for rows in _blocks(n):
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
            return rates_each(leg, *args)
        n = len(args[-1])
        rates, singular = np.empty((n, 6)), np.empty(n, dtype=bool)
        for rows in _blocks(n):
            rates[rows], singular[rows] = rates_block(leg, *(a[rows] for a in args))
        return rates, singular

    # ---- internals ---------------------------------------------------------------------
    def _leg(self, side: str) -> Leg:
        if side not in self.legs:
            raise ValueError(f"side must be one of {SIDES}, not {side!r}")
        return self.legs[side]

    def _solve_closed_form(self, leg: Leg, base: tuple[np.ndarray, np.ndarray], root: pin.SE3, target: pin.SE3,
                           ref: np.ndarray) -> LegIKResult:
        """The closed form on floats (base: rotation, position [m] of the base link), checked by pinocchio."""
        parent = leg.chain.parent(mat(base[0]), vec(base[1]), FLOATS)
        theta, deficit, dist, stretched = closed_form_angles(leg.closed, FLOATS, *parent, mat(target.rotation),
                                                             vec(target.translation), tuple(ref.tolist()), *leg.limits)
        theta = np.array(theta)
        message = leg.reach_message(dist)
        _, residual = leg.error(root, theta, target)
        if not message and deficit > DEFICIT_TOL:
            message = f"foot orientation out of the ankle's reach (closest posture: residual {residual:.3g})"
        reachable, steps, method = not message, 0, "closed_form"
        if reachable and not stretched and residual > TOL:  # solve_batch's polish, checked by pinocchio
            poses = (columns(a[None]) for a in (*base, target.rotation, target.translation))
            polished, _, taken = leg.polish(*poses, theta[None])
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

    def _solve_newton(self, leg: Leg, root: pin.SE3, target: pin.SE3, ref: np.ndarray) -> LegIKResult:
        theta, residual, steps = leg.newton(root, target, ref, MAX_ITER)
        message = leg.reach_message(leg.hip_ankle_distance(root, target)) if leg.closed is not None else ""
        if not message and residual > REACH_TOL:
            message = f"Newton stopped at residual {residual:.3g} after {steps} steps (out of reach or guess too far)"
        return LegIKResult(theta, residual, not message, bool(leg.within_limits(theta)), "newton", message, steps)

    def _solve_each(self, side: str, base_pos, base_rot, foot_pos, foot_rot,
                    ref) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`solve` per sample, as solve_batch's (theta, residual, ok)."""
        out = [self.solve(side, *args) for args in zip(base_pos, base_rot, foot_pos, foot_rot, ref)]
        return (np.array([r.theta for r in out]).reshape(-1, 6), np.array([r.residual for r in out]),
                np.array([r.reachable and r.within_limits and r.residual <= REACH_TOL for r in out], dtype=bool))

    def _solve_block(self, side: str, base_pos, base_rot, foot_pos, foot_rot,
                     ref) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """solve_batch's closed form on one block of samples."""
        leg, xp = self._leg(side), ARRAYS
        chain, n = leg.chain, len(ref)
        poses = base_r, base_p, foot_r, foot_p = [columns(a) for a in (base_rot, base_pos, foot_rot, foot_pos)]
        parent_r, parent_p = chain.parent(base_r, base_p, xp)
        theta, deficit, dist, stretched = closed_form_angles(leg.closed, xp, parent_r, parent_p, foot_r, foot_p,
                                                             columns(ref), *leg.limits)
        theta = np.array(np.broadcast_arrays(*theta))  # (6, N)
        sole_r, sole_p, _, _ = chain.forward(parent_r, parent_p, theta, xp)
        residual = np.broadcast_to(pose_error(sole_r, sole_p, foot_r, foot_p, xp)[2], (n,)).copy()
        theta = theta.T.copy()
        beyond, short = leg.reach_excess(dist)
        reachable = (beyond <= REACH_TOL) & (short <= REACH_TOL) & (deficit <= DEFICIT_TOL)
        bent = reachable & ~stretched
        todo = np.flatnonzero(bent & (residual > TOL))
        if todo.size:
            polished, res, _ = leg.polish(*(take_rows(x, todo) for x in poses), theta[todo])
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


def _blocks(n: int) -> list[slice]:
    """The blocks of `solve_batch` and `rates_batch` over n samples: at most CHUNK samples each, of
    equal size (the last one shorter)."""
    size = max(1, -(-n // max(1, -(-n // CHUNK))))  # ceil(n / number of blocks)
    return [slice(start, start + size) for start in range(0, n, size)]
