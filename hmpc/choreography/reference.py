"""The reference motion of a choreography at any time (paper §IV-A), vectorized.

Between key frames every quantity is interpolated linearly in time: positions and
joint angles linearly, rotations by slerp, within the last `transition` seconds of
each interval (before that the pose of the previous key frame holds). A sole that rolls
onto (or off) its toe or heel line (a toe or heel interval, `Choreography.rolls`) turns
about that line instead: its rotation is the same slerp, its position the one that keeps
the line's centre in place (plus, linearly, what rounding leaves of the step), so the line
does not slide. Velocities are
the exact derivatives of that interpolation, piecewise constant, so the reference
angular momentum jumps at key frames as the paper's Fig. 9 shows. What a key interval
changes (position steps, slerp rotation vectors) is computed once per interval.

Leg joints are not interpolated: at every sample they are solved by leg inverse
kinematics from the interpolated base and sole poses, so a stance foot stays exactly
where it is while the base moves over it (interpolating leg angles between key frames
would make stance feet slide). Their rates are the exact derivative of that IK
solution: since the legs reach the soles exactly, J(theta) dtheta is the sole's twist
relative to the base link (`LegIK.rates_batch`: the 6x6 leg Jacobian solved per sample,
vectorized); 0 where base and feet hold. Only where a leg Jacobian is singular (a
stretched knee) is the rate a central difference of the IK (step FD_STEP, kept inside
the moving segment).

From the whole-body reference the centroidal references follow by the robot model:
CoM p and velocity v, angular momentum L about the CoM, composite inertia I(theta)
about the CoM (world) and local angular momentum L_hat(theta, dtheta) (base frame).
One compiled C function (hmpc.native.build, batched) gives them all: the base-frame CoM c,
its velocity dc, I_b and L_hat by a composite-body recursion from the leaves to the base
(each subtree's mass, first moment, inertia and momenta moved to its parent's frame: no
world poses of the links, no trigonometry, the joints enter as tan(theta / 2)), then
the world ones from the base pose and twist: p = p_b + R c, v = v_b + omega x (R c) +
R dc, I = R I_b R^T, L = R L_hat + I omega.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from hmpc.choreography.model import Choreography, rolled_position
from hmpc.errors import InputError
from hmpc.native.build import BatchFunction
from hmpc.robot.kinematics import SymbolicKinematics, axis_rotation_cs
from hmpc.robot.kinematics import quat_to_matrix as quat_to_matrix_sx
from hmpc.robot.leg_ik import LegIK
from hmpc.robot.meta import SIDES
from hmpc.robot.model import Robot
from hmpc.rotations import quat_log, quat_multiply, quat_to_matrix

FD_STEP = 1e-5  # s, central-difference step of the leg joint rates where a leg Jacobian is singular
CONJUGATE = np.array([1.0, -1.0, -1.0, -1.0])


@dataclass
class Segments:
    """Where samples fall: interval index k (key k to k+1), interpolation parameter s in
    [0, 1] and its rate ds/dt [1/s]."""

    k: np.ndarray
    s: np.ndarray
    ds: np.ndarray


@dataclass
class _Slerps:
    """Slerps of rotation stacks q_k to q_k+1 (leading axes: interval k, ...): q(s) = cos(s a / 2) q_k
    + sin(s a / 2) q_k (0, u) for the turn a [rad] about the unit axis u (key k's frame) of
    log(q_k^-1 q_k+1) (the shorter way round, as `rotations.slerp`); its angular velocity is ds/dt
    times a u in world axes [rad]."""

    start: np.ndarray  # (..., 4) q_k
    quarter: np.ndarray  # (...) a / 4 [rad]
    ortho: np.ndarray  # (..., 4) q_k (0, u)
    turn_world: np.ndarray  # (..., 3) R(q_k) a u [rad]

    @classmethod
    def of(cls, quats: np.ndarray) -> _Slerps:
        start, turn = quats[:-1], quat_log(quat_multiply(quats[:-1] * CONJUGATE, quats[1:]))
        angle = np.linalg.norm(turn, axis=-1)
        axis = turn / np.where(angle > 0.0, angle, 1.0)[..., None]
        ortho = quat_multiply(start, np.concatenate([np.zeros_like(angle)[..., None], axis], -1))
        turn_world = np.einsum("...ij,...j->...i", quat_to_matrix(start), turn)
        return cls(start, 0.25 * angle, ortho, turn_world)

    def at(self, k: np.ndarray, s: np.ndarray, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Quaternions and world angular velocities [rad/s] of samples in intervals k (n,) at s with
        rate ds [1/s] ((n,), or (n, 1) for stacks (K-1, 2, 4))."""
        x = np.tan(s * self.quarter[k])  # cos and sin of the half angle from tan of the quarter
        inv = 1.0 / (1.0 + x * x)
        return ((1.0 - x * x) * inv)[..., None] * self.start[k] + (2.0 * x * inv)[..., None] * self.ortho[k], \
            ds[..., None] * self.turn_world[k]


@dataclass
class _Intervals:
    """What each key interval k (key k to k+1) changes: base and sole positions [m] (world), their
    slerps, and all joint angles [rad] (hmpc order; the leg joints 0: IK decides them) with their
    values at the key frames."""

    base_step: np.ndarray  # (K-1, 3)
    base_slerp: _Slerps
    foot_step: np.ndarray  # (K-1, 2, 3)
    foot_slerp: _Slerps
    theta_key: np.ndarray  # (K, n_dof)
    theta_step: np.ndarray  # (K-1, n_dof)
    rolling: np.ndarray  # (K-1, 2) bool: the sole rolls about its toe or heel line (Choreography.rolls)
    pivot: np.ndarray  # (K-1, 2, 3) the line's centre [m]
    residual: np.ndarray  # (K-1, 2, 3) the position step the roll leaves [m]

    @classmethod
    def of(cls, c: Choreography, n_dof: int, upper: np.ndarray) -> _Intervals:
        theta = np.zeros((c.n_keyframes, n_dof))
        theta[:, upper] = c.joints
        return cls(np.diff(c.base_pos, axis=0), _Slerps.of(c.base_quat), np.diff(c.foot_pos, axis=0),
                   _Slerps.of(c.foot_quat), theta, np.diff(theta, axis=0), *c.rolls())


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
        return np.minimum(np.maximum(i, 0), len(self.wb.t) - 1)  # np.clip: 5x slower on a few times

    def at(self, t) -> tuple[WholeBodyReference, CentroidalReference]:
        """The rows of the grid times nearest to t [s] (clamped to the table)."""
        i = self.index(t)
        return _rows(self.wb, i), _rows(self.cen, i)


def _columns(index: np.ndarray) -> np.ndarray | slice:
    """Column indices as a slice where they are consecutive (quicker to assign), else as they are."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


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
        self._leg_columns = {side: _columns(idx) for side, idx in self.legs.items()}
        self.key_legs = self._key_frame_legs()
        self._intervals = _Intervals.of(choreo, robot.n_dof, self.upper)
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
        c, iv, k, s, ds = self.choreo, self._intervals, seg.k, seg.s, seg.ds
        base_step, foot_step = iv.base_step[k], iv.foot_step[k]
        base_pos = c.base_pos[k] + s[:, None] * base_step
        base_vel = ds[:, None] * base_step
        base_quat, base_omega = iv.base_slerp.at(k, s, ds)
        foot_pos = c.foot_pos[k] + s[:, None, None] * foot_step
        foot_vel = ds[:, None, None] * foot_step
        foot_quat, foot_omega = iv.foot_slerp.at(k, s[:, None], ds[:, None])
        rows, feet = np.nonzero(iv.rolling[k])
        if rows.size:  # soles rolling about a toe or heel line: the line stays in place
            kr, sr, dsr = k[rows], s[rows, None], ds[rows, None]
            pivot, residual = iv.pivot[kr, feet], iv.residual[kr, feet]
            foot_pos[rows, feet] = rolled_position(c.foot_pos[kr, feet], c.foot_quat[kr, feet],
                                                   foot_quat[rows, feet], pivot) + sr * residual
            arm = foot_pos[rows, feet] - sr * residual - pivot
            foot_vel[rows, feet] = dsr * (np.cross(iv.foot_slerp.turn_world[kr, feet], arm) + residual)
        return base_pos, base_quat, base_vel, base_omega, foot_pos, foot_quat, foot_vel, foot_omega

    def whole_body(self, t) -> WholeBodyReference:
        """Whole-body reference at times t [s] (clipped to the choreography)."""
        c, iv = self.choreo, self._intervals
        t = np.atleast_1d(np.asarray(t, dtype=float))
        seg = self.segments(t)
        base_pos, base_quat, base_vel, base_omega, foot_pos, foot_quat, foot_vel, foot_omega = \
            self.interpolate_poses(seg)
        n = len(t)
        dtheta = np.take(iv.theta_step, seg.k, axis=0)
        theta = np.take(iv.theta_key, seg.k, axis=0)
        theta += seg.s[:, None] * dtheta
        dtheta *= seg.ds[:, None]
        base_rot = quat_to_matrix(base_quat)
        residual = np.zeros((n, 2))
        for i, side in enumerate(SIDES):
            legs, residual[:, i] = self._legs(side, seg, base_pos, base_rot, foot_pos[:, i], foot_quat[:, i])
            cols = self._leg_columns[side]
            theta[:, cols] = legs
            dtheta[:, cols] = self._leg_rates(side, t, seg, legs, base_pos, base_rot, base_vel, base_omega,
                                              foot_vel[:, i], foot_omega[:, i])
        stance = c.stance()[seg.k]
        return WholeBodyReference(t, base_pos, base_quat, base_vel, base_omega, theta, dtheta, foot_pos, foot_quat,
                                  foot_vel, foot_omega, stance, residual)

    def _legs(self, side, seg: Segments, base_pos, base_rot, foot_pos, foot_quat):
        """Leg IK at the samples, near the linear interpolation of the key-frame solutions."""
        key = self.key_legs[side]
        guess = key[seg.k] + seg.s[:, None] * (key[seg.k + 1] - key[seg.k])
        theta, residual, ok = self.ik.solve_batch(side, base_pos, base_rot, foot_pos, quat_to_matrix(foot_quat),
                                                  guess)
        if not np.all(ok):
            bad = int(np.flatnonzero(~ok)[0])
            raise InputError(self.choreo.source, f"between key frames {seg.k[bad]} and {seg.k[bad] + 1}: "
                                                 f"the {side} leg cannot reach its foot")
        return theta, residual

    def _leg_rates(self, side: str, t: np.ndarray, seg: Segments, legs: np.ndarray, base_pos, base_rot, base_vel,
                   base_omega, foot_vel, foot_omega) -> np.ndarray:
        """d(leg IK)/dt [rad/s] at the samples: the leg Jacobian solved against the sole's twist
        relative to the base (0 where nothing moves), central differences where it is singular."""
        moving = seg.ds > 0.0
        if not np.any(moving):
            return np.zeros((len(t), len(self.legs[side])))
        rates, singular = self.ik.rates_batch(side, base_pos, base_rot, base_vel, base_omega, foot_vel, foot_omega,
                                              legs)
        rates[~moving] = 0.0
        rows = np.flatnonzero(singular & moving)
        if rows.size:
            rates[rows] = self._leg_rates_fd(side, t[rows], Segments(seg.k[rows], seg.s[rows], seg.ds[rows]))
        return rates

    def _leg_rates_fd(self, side: str, t: np.ndarray, seg: Segments) -> np.ndarray:
        """d(leg IK)/dt [rad/s] by central differences at samples inside moving segments (the
        step kept inside the segment)."""
        c = self.choreo
        lo, hi = c.times[seg.k + 1] - c.transition[seg.k + 1], c.times[seg.k + 1]
        t0, t1 = np.maximum(t - FD_STEP, lo), np.minimum(t + FD_STEP, hi)
        ends = []
        for te in (t0, t1):
            s = Segments(seg.k, np.clip((te - lo) / c.transition[seg.k + 1], 0.0, 1.0), np.ones_like(te))
            bp, bq, _, _, fp, fq, _, _ = self.interpolate_poses(s)
            i = SIDES.index(side)
            ends.append(self._legs(side, s, bp, quat_to_matrix(bq), fp[:, i], fq[:, i])[0])
        return (ends[1] - ends[0]) / (t1 - t0)[:, None]

    # ---- a precomputed table -------------------------------------------------------------
    def grid(self, dt: float = 0.001, extra: float = 1.0) -> np.ndarray:
        """The sample times [s] of `table`: step dt [s] from the first key frame, over the
        choreography and `extra` seconds of hold after it."""
        c = self.choreo
        return c.times[0] + dt * np.arange(int(round((c.duration + extra) / dt)) + 1)

    def table(self, dt: float = 0.001, extra: float = 1.0) -> ReferenceTable:
        """The whole-body and centroidal reference on `grid(dt, extra)`, computed once (vectorized)
        and looked up by time after."""
        key = (dt, extra)
        if key not in self._tables:
            wb = self.whole_body(self.grid(dt, extra))
            self._tables[key] = ReferenceTable(self.choreo.times[0], dt, wb, self.centroidal(wb))
        return self._tables[key]

    # ---- centroidal ---------------------------------------------------------------------
    @cached_property
    def _centroidal_function(self) -> BatchFunction:
        fn = centroidal_function(SymbolicKinematics(self.robot))
        return BatchFunction(fn, name=f"{self.robot.name}_{fn.name()}_batch")

    def centroidal(self, wb: WholeBodyReference) -> CentroidalReference:
        """Centroidal references of whole-body samples (see the module docstring)."""
        out = self._centroidal_function(wb.base_pos, wb.base_quat, wb.base_vel, wb.base_omega,
                                        np.tan(0.5 * wb.theta), wb.dtheta)
        return CentroidalReference(*out)


# ---- base-frame centroidal quantities: a composite-body recursion in CasADi SX ---------------------
def _point_inertia(mass: float, r: np.ndarray) -> np.ndarray:
    """Inertia [kg m^2] of a point mass [kg] at r [m] about the origin."""
    return mass * (r @ r * np.eye(3) - np.outer(r, r))


def centroidal_function(kin: SymbolicKinematics) -> ca.Function:
    """centroidal(p, quat, v, omega, tan_half, dtheta) -> com, com_vel, L, I, L_hat: the
    `CentroidalReference` of one sample from the base pose (p [m], unit quaternion (w, x, y, z)),
    its twist (v [m/s] of its origin, omega [rad/s], world), tan(theta / 2) and dtheta [rad/s]
    (n_dof each): kinematics' com, centroidal_momentum (h_lin / mass, L), composite_inertia and
    local_angular_momentum, by `_base_frame_centroidal` and the base pose and twist."""
    n = kin.n_dof
    p, quat, v, omega = ca.SX.sym("p", 3), ca.SX.sym("quat", 4), ca.SX.sym("v", 3), ca.SX.sym("omega", 3)
    tan_half, dtheta = ca.SX.sym("tan_half", n), ca.SX.sym("dtheta", n)
    com, inertia, l_hat, com_vel = _base_frame_centroidal(kin, tan_half, dtheta)
    rot = quat_to_matrix_sx(quat)
    arm = ca.mtimes(rot, com)  # base origin to CoM [m], world
    inertia_w = ca.mtimes([rot, inertia, rot.T])
    return ca.Function("centroidal", [p, quat, v, omega, tan_half, dtheta],
                       [p + arm, v + ca.cross(omega, arm) + ca.mtimes(rot, com_vel),
                        ca.mtimes(rot, l_hat) + ca.mtimes(inertia_w, omega), inertia_w, l_hat],
                       ["p", "quat", "v", "omega", "tan_half", "dtheta"], ["com", "com_vel", "L", "I", "L_hat"])


def _base_frame_centroidal(kin: SymbolicKinematics, tan_half: ca.SX, dtheta: ca.SX) -> tuple[ca.SX, ...]:
    """The CoM c [m], the composite inertia I_b [kg m^2] about the CoM, the angular momentum L_hat
    [kg m^2/s] about the CoM and the CoM velocity dc [m/s], in the base frame with the base at rest
    (kinematics' com_base, composite_inertia in base axes, local_angular_momentum, linear momentum /
    mass), of tan(theta / 2) and dtheta [rad/s] (no trigonometry).

    Per subtree, in the frame of its root joint j and about its origin: the mass, the first moment
    h = sum m r, the rotational inertia J, the linear momentum p and the angular momentum k of the
    joints inside it. Joint j's own rate turns the subtree about its axis a (through the origin):
    p += dtheta a x h, k += dtheta J a; then the subtree moves to its parent's frame (the joint's
    rotation Q and placement d: h -> Q h + m d, J -> Q J Q^T + 2 (d.h) E - d h^T - h d^T + m
    (|d|^2 E - d d^T), p -> Q p, k -> Q k + d x Q p) and adds to the parent's."""
    bodies = kin.bodies
    inv = 1.0 / (1.0 + tan_half * tan_half)
    cos, sin = (1.0 - tan_half * tan_half) * inv, 2.0 * tan_half * inv
    mass, moment, inertia, lin, ang = {}, {}, {}, {}, {}
    for j in range(1, len(bodies)):
        b = bodies[j]
        mass[j], moment[j] = b.mass, ca.SX(ca.DM(b.mass * b.lever))
        inertia[j] = ca.SX(ca.DM(b.inertia + _point_inertia(b.mass, b.lever)))
        lin[j], ang[j] = ca.SX.zeros(3), ca.SX.zeros(3)
    for j in range(len(bodies) - 1, 1, -1):  # children before parents (pinocchio's order)
        b, q = bodies[j], j - 2
        axis = ca.DM(b.axis)
        p_j = lin[j] + dtheta[q] * ca.cross(axis, moment[j])
        k_j = ang[j] + dtheta[q] * ca.mtimes(inertia[j], axis)
        rot = axis_rotation_cs(b.axis, cos[q], sin[q])
        if not np.array_equal(b.rot, np.eye(3)):
            rot = ca.mtimes(ca.DM(b.rot), rot)
        h, p = ca.mtimes(rot, moment[j]), ca.mtimes(rot, p_j)
        d, parent = ca.DM(b.pos), b.parent
        dh = ca.mtimes(d, h.T)
        inertia[parent] = (inertia[parent] + ca.mtimes([rot, inertia[j], rot.T]) + 2 * ca.dot(d, h) * ca.SX.eye(3)
                           - dh - dh.T + ca.DM(_point_inertia(mass[j], b.pos)))
        moment[parent] = moment[parent] + h + mass[j] * d
        lin[parent] = lin[parent] + p
        ang[parent] = ang[parent] + ca.mtimes(rot, k_j) + ca.cross(d, p)
        mass[parent] += mass[j]
    c = moment[1] / kin.mass
    inertia_c = inertia[1] - kin.mass * (ca.dot(c, c) * ca.SX.eye(3) - ca.mtimes(c, c.T))
    return c, inertia_c, ang[1] - ca.cross(c, lin[1]), lin[1] / kin.mass
