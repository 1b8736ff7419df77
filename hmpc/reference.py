"""The reference motion of a choreography at any time (paper §IV-A), vectorized.

Between key frames every quantity is interpolated linearly in time: positions and
joint angles linearly, rotations by slerp, within the last `transition` seconds of
each interval (before that the pose of the previous key frame holds). Velocities are
the exact derivatives of that interpolation, piecewise constant, so the reference
angular momentum jumps at key frames as the paper's Fig. 9 shows.

Leg joints are not interpolated: at every sample they are solved by leg inverse
kinematics from the interpolated base and sole poses, so a stance foot stays exactly
where it is while the base moves over it (interpolating leg angles between key frames
would make stance feet slide). Their rates are the derivative of that IK solution,
by central differences inside each moving segment (0 where base and feet hold).

From the whole-body reference the centroidal references follow by the robot model:
CoM p and velocity v, angular momentum L about the CoM, composite inertia I(theta)
about the CoM (world) and local angular momentum L_hat(theta, dtheta) (base frame),
evaluated in batches by compiled C (hmpc.codegen).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from hmpc.choreography import Choreography
from hmpc.codegen import BatchFunction
from hmpc.errors import InputError
from hmpc.kinematics import SymbolicKinematics
from hmpc.leg_ik import LegIK
from hmpc.robot import Robot
from hmpc.robot_meta import SIDES
from hmpc.rotations import quat_to_matrix, slerp

FD_STEP = 1e-5  # s, central-difference step of the leg joint rates


@dataclass
class Segments:
    """Where samples fall: interval index k (key k to k+1), interpolation parameter s in
    [0, 1] and its rate ds/dt [1/s]."""

    k: np.ndarray
    s: np.ndarray
    ds: np.ndarray


@dataclass
class WholeBodyReference:
    """Reference samples (n of them). World frame; quaternions (w, x, y, z); hmpc joint order."""

    t: np.ndarray
    base_pos: np.ndarray  # (n, 3)
    base_quat: np.ndarray  # (n, 4)
    base_vel: np.ndarray  # (n, 3)
    base_omega: np.ndarray  # (n, 3)
    theta: np.ndarray  # (n, n_dof)
    dtheta: np.ndarray  # (n, n_dof)
    foot_pos: np.ndarray  # (n, 2, 3) sole frames
    foot_quat: np.ndarray  # (n, 2, 4)
    foot_vel: np.ndarray  # (n, 2, 3)
    foot_omega: np.ndarray  # (n, 2, 3)
    stance: np.ndarray  # (n, 2) bool: in stance over the interval the sample lies in
    ik_residual: np.ndarray  # (n, 2) max sole pose error of the leg IK [m | rad]


@dataclass
class CentroidalReference:
    """Centroidal states of reference samples: CoM p [m], v [m/s], L [kg m^2/s] about the
    CoM (world), composite inertia I [kg m^2] about the CoM (world), L_hat (base frame)."""

    com: np.ndarray  # (n, 3)
    com_vel: np.ndarray  # (n, 3)
    L: np.ndarray  # (n, 3)
    inertia: np.ndarray  # (n, 3, 3)
    L_hat: np.ndarray  # (n, 3)


@dataclass
class ReferenceTable:
    """Reference samples on a regular time grid t0 + i dt, looked up by the nearest grid time."""

    t0: float
    dt: float
    wb: WholeBodyReference
    cen: CentroidalReference

    def index(self, t) -> np.ndarray:
        i = np.rint((np.atleast_1d(np.asarray(t, dtype=float)) - self.t0) / self.dt).astype(int)
        return np.clip(i, 0, len(self.wb.t) - 1)

    def at(self, t) -> tuple[WholeBodyReference, CentroidalReference]:
        """The rows of the grid times nearest to t [s] (clamped to the table)."""
        i = self.index(t)
        return _rows(self.wb, i), _rows(self.cen, i)


def _rows(samples, i: np.ndarray):
    """The same dataclass of sample arrays, restricted to rows i."""
    return type(samples)(**{k: v[i] for k, v in vars(samples).items()})


class ReferenceMotion:
    """Interpolated whole-body and centroidal references of a choreography for a robot."""

    def __init__(self, choreo: Choreography, robot: Robot, ik: LegIK | None = None):
        self.choreo, self.robot = choreo, robot
        self.ik = ik or LegIK(robot)
        self.upper = np.array([robot.index[n] for n in choreo.joint_names])
        self.legs = {side: np.array([robot.index[n] for n in robot.meta.legs[side]]) for side in SIDES}
        self.key_legs = self._key_frame_legs()
        self._tables: dict[tuple[float, float], ReferenceTable] = {}

    # ---- time -------------------------------------------------------------------------
    def segments(self, t: np.ndarray) -> Segments:
        c = self.choreo
        t = np.clip(np.asarray(t, dtype=float), c.times[0], c.times[-1])
        k = np.clip(np.searchsorted(c.times, t, side="right") - 1, 0, c.n_keyframes - 2)
        end = c.times[k + 1]
        length = c.transition[k + 1]
        start = end - length
        s = np.clip((t - start) / length, 0.0, 1.0)
        moving = (t > start) & (t < end)
        return Segments(k, s, np.where(moving, 1.0 / length, 0.0))

    # ---- key frames ---------------------------------------------------------------------
    def _key_frame_legs(self) -> dict[str, np.ndarray]:
        """Leg angles at every key frame; an unreachable key frame is bad input."""
        c, out = self.choreo, {}
        rot_b = quat_to_matrix(c.base_quat)
        for i, side in enumerate(SIDES):
            rot_f = quat_to_matrix(c.foot_quat[:, i])
            results = self.ik.solve_many(side, c.base_pos, rot_b, c.foot_pos[:, i], rot_f)
            for k, res in enumerate(results):
                if not res.reachable or not res.within_limits:
                    why = res.message or ("the leg joints leave their limits" if res.reachable else "out of reach")
                    raise InputError(c.source, f"key frame {k} (t = {c.times[k]:g} s): the {side} leg cannot reach "
                                               f"its foot: {why}")
            out[side] = np.array([r.theta for r in results])
        return out

    # ---- whole body -------------------------------------------------------------------
    def interpolate_poses(self, seg: Segments):
        """Base and sole poses with their velocities at the samples."""
        c, k, s, ds = self.choreo, seg.k, seg.s, seg.ds
        base_pos = c.base_pos[k] + s[:, None] * (c.base_pos[k + 1] - c.base_pos[k])
        base_vel = ds[:, None] * (c.base_pos[k + 1] - c.base_pos[k])
        base_quat, base_omega = _slerp_with_rate(c.base_quat[k], c.base_quat[k + 1], s, ds)
        foot_pos = c.foot_pos[k] + s[:, None, None] * (c.foot_pos[k + 1] - c.foot_pos[k])
        foot_vel = ds[:, None, None] * (c.foot_pos[k + 1] - c.foot_pos[k])
        foot_quat, foot_omega = _slerp_with_rate(c.foot_quat[k], c.foot_quat[k + 1], s[:, None], ds[:, None])
        return base_pos, base_quat, base_vel, base_omega, foot_pos, foot_quat, foot_vel, foot_omega

    def whole_body(self, t) -> WholeBodyReference:
        """Whole-body reference at times t [s] (clipped to the choreography)."""
        c = self.choreo
        t = np.atleast_1d(np.asarray(t, dtype=float))
        seg = self.segments(t)
        base_pos, base_quat, base_vel, base_omega, foot_pos, foot_quat, foot_vel, foot_omega = \
            self.interpolate_poses(seg)
        n = len(t)
        theta, dtheta = np.zeros((n, self.robot.n_dof)), np.zeros((n, self.robot.n_dof))
        up = c.joints[seg.k] + seg.s[:, None] * (c.joints[seg.k + 1] - c.joints[seg.k])
        theta[:, self.upper] = up
        dtheta[:, self.upper] = seg.ds[:, None] * (c.joints[seg.k + 1] - c.joints[seg.k])
        residual = np.zeros((n, 2))
        for i, side in enumerate(SIDES):
            legs, res = self._legs(side, seg, base_pos, base_quat, foot_pos[:, i], foot_quat[:, i])
            theta[:, self.legs[side]] = legs
            residual[:, i] = res
            dtheta[:, self.legs[side]] = self._leg_rates(side, t, seg)
        stance = c.stance()[seg.k]
        return WholeBodyReference(t, base_pos, base_quat, base_vel, base_omega, theta, dtheta, foot_pos, foot_quat,
                                  foot_vel, foot_omega, stance, residual)

    def _legs(self, side, seg: Segments, base_pos, base_quat, foot_pos, foot_quat):
        """Leg IK at the samples, near the linear interpolation of the key-frame solutions."""
        key = self.key_legs[side]
        guess = key[seg.k] + seg.s[:, None] * (key[seg.k + 1] - key[seg.k])
        theta, residual, ok = self.ik.solve_batch(side, base_pos, quat_to_matrix(base_quat), foot_pos,
                                                  quat_to_matrix(foot_quat), guess)
        if not np.all(ok):
            bad = int(np.flatnonzero(~ok)[0])
            raise InputError(self.choreo.source, f"between key frames {seg.k[bad]} and {seg.k[bad] + 1}: "
                                                 f"the {side} leg cannot reach its foot")
        return theta, residual

    def _leg_rates(self, side: str, t: np.ndarray, seg: Segments) -> np.ndarray:
        """d(leg IK)/dt by central differences, kept inside each moving segment."""
        c = self.choreo
        moving = seg.ds > 0.0
        rates = np.zeros((len(t), len(self.legs[side])))
        if not np.any(moving):
            return rates
        tm, km = t[moving], seg.k[moving]
        lo = c.times[km + 1] - c.transition[km + 1]
        hi = c.times[km + 1]
        t0, t1 = np.maximum(tm - FD_STEP, lo), np.minimum(tm + FD_STEP, hi)
        ends = []
        for te in (t0, t1):
            s = Segments(km, np.clip((te - lo) / c.transition[km + 1], 0.0, 1.0), np.ones_like(te))
            bp, bq, _, _, fp, fq, _, _ = self.interpolate_poses(s)
            i = SIDES.index(side)
            ends.append(self._legs(side, s, bp, bq, fp[:, i], fq[:, i])[0])
        rates[moving] = (ends[1] - ends[0]) / (t1 - t0)[:, None]
        return rates

    # ---- a precomputed table -------------------------------------------------------------
    def table(self, dt: float = 0.001, extra: float = 1.0) -> ReferenceTable:
        """The whole-body and centroidal reference on a grid of step dt [s] over the choreography and
        `extra` seconds of hold after it, computed once (vectorized) and looked up by time after."""
        key = (dt, extra)
        if key not in self._tables:
            c = self.choreo
            t = c.times[0] + dt * np.arange(int(round((c.duration + extra) / dt)) + 1)
            wb = self.whole_body(t)
            self._tables[key] = ReferenceTable(c.times[0], dt, wb, self.centroidal(wb))
        return self._tables[key]

    # ---- centroidal ---------------------------------------------------------------------
    @cached_property
    def _centroidal_functions(self) -> dict[str, BatchFunction]:
        fns = SymbolicKinematics(self.robot).functions()
        return {name: BatchFunction(fns[name], name=f"{self.robot.name}_{name}_batch")
                for name in ("com", "centroidal_momentum", "composite_inertia", "local_angular_momentum")}

    def centroidal(self, wb: WholeBodyReference) -> CentroidalReference:
        f = self._centroidal_functions
        (com,) = f["com"](wb.base_pos, wb.base_quat, wb.theta)
        h_lin, ang = f["centroidal_momentum"](wb.base_pos, wb.base_quat, wb.theta, wb.base_vel, wb.base_omega,
                                              wb.dtheta)
        (inertia,) = f["composite_inertia"](wb.base_quat, wb.theta)
        (l_hat,) = f["local_angular_momentum"](wb.theta, wb.dtheta)
        return CentroidalReference(com, h_lin / self.robot.mass, ang, inertia, l_hat)


def _slerp_with_rate(q0, q1, s, ds):
    """Slerp between quaternion stacks and the world angular velocity [rad/s] along it."""
    quat, delta = slerp(q0, q1, s)
    omega = np.einsum("...ij,...j->...i", quat_to_matrix(q0), delta) * np.asarray(ds)[..., None]
    return quat, omega


