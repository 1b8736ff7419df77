"""Whole-body model of WB-MPC: centroidal dynamics + full kinematics, explicit Euler (paper §IV-C, DESIGN §6).

State x (6 n + 12 = 76 for n = 32 joints), SI units, world axes unless said otherwise:

    p (3)  CoM position [m]           v (3)  CoM velocity [m/s]
    q (3)  base rotation in the tangent space [rad]: R = Exp(q) R̄, R̄ a per-solve parameter (the measured
           base rotation at solve time). q starts near 0 and only accumulates the rotation of one horizon, so
           the state never meets the π cut of a rotation vector: turns of any total angle are fine.
    omega (3)  base angular velocity ω [rad/s]    theta (n) [rad], dtheta (n) [rad/s]  (hmpc joint order)

Input u (n + 12 = 44): ddtheta θ̈ (n) [rad/s²], then per foot (left, right) the contact force f_l (3) [N] and
moment η_l (3) [N m] about the sole frame origin, both world axes. The paper counts 50 inputs without listing
them: 6 more than ours, most likely 3 per-foot residual (slack) terms of dymp's contact/foot model; ours has
none, the feet follow from θ by forward kinematics exactly.

Dynamics (step Δt, gravity g):

    p⁺ = p + Δt v,   v⁺ = v + Δt (Σ f_l / m + g),   θ⁺ = θ + Δt θ̇,   θ̇⁺ = θ̇ + Δt θ̈,   ω⁺ = ω + Δt ω̇
    q⁺ = q + Δt J_l(q)⁻¹ ω       (J_l the left Jacobian of SO(3): explicit Euler of q̇ = J_l⁻¹ ω, which is
                                  Ṙ = [ω]× R in the coordinates q; Exp(q⁺) R̄ = Exp(Δt ω) R + O(Δt²),
                                  smooth at q = 0, singular only at |q| = 2π)
    ω̇ = I⁻¹ ( −( İ ω + ω × (R L̂) + R dL̂/dt ) + Σ_l ( η_l + (p_l − p) × f_l ) )          (paper eq. 6)

with I = R I_b Rᵀ the composite inertia about the CoM, L̂ the local angular momentum (base axes, base at rest),
İ = [ω]× I − I [ω]× + R İ_b Rᵀ, and p_l the sole positions; the base pose follows from the CoM and θ:
base position = p − R c_b(θ). Everything is evaluated in base axes (`base_motion`) by one recursive pass
over the tree, base at the origin and at rest: link angular velocities w_i = w_parent + a_i θ̇_i and
accelerations ẇ_i = ẇ_parent + a_i θ̈_i + w_parent × a_i θ̇_i, origin and CoM velocities and accelerations by
composition; no derivative of a rotation matrix. With d_i = c_i − c_b and Ĵ_i the link inertia in base axes
(the ċ_i below may replace ḋ_i because Σ m_i d_i = 0):

    I_b     = Σ Ĵ_i + m_i (|d_i|² E − d_i d_iᵀ)
    İ_b     = Σ [w_i]× Ĵ_i − Ĵ_i [w_i]× + m_i (2 (d_iᵀ ċ_i) E − ċ_i d_iᵀ − d_i ċ_iᵀ)
    L̂       = Σ Ĵ_i w_i + m_i d_i × ċ_i
    dL̂/dt   = Σ Ĵ_i ẇ_i + w_i × (Ĵ_i w_i) + m_i d_i × c̈_i

Since İ ω = ω × (I ω) + R İ_b Rᵀ ω, eq. (6) in base axes (ω_b = Rᵀ ω, L_b = I_b ω_b + L̂ = Rᵀ L) reads
I_b Rᵀ ω̇ = Rᵀ Σ_l (…) − (ω_b × L_b + İ_b ω_b + dL̂/dt), solved by an LDLᵀ of the 3x3 I_b written out. The
step evaluates the bracket regrouped per link (`_momentum_rate_bias`, an exact identity, fewer instructions);
İ_b, L̂ and dL̂/dt themselves serve the outputs and the diagnostics (`WholeBodyModel.functions`).

Outputs (normalized by the `Scales`, weighted by a complete weight mapping, by default the paper's Table I(c),
`TABLE_1C_WEIGHTS`; the WB-MPC's effective weights are hmpc.mpc.weights.WB_WEIGHTS): CoM position, CoM
velocity, base rotation q, base angular velocity, angular momentum L = R L_b, per foot position, rotation error,
velocity, angular velocity, then joint angles and velocities (all joints, hmpc order; the leg entries weighted
apart, leg_joint_*, 0 in the paper), how far each joint
has entered the band `JOINT_LIMIT_MARGIN` inside its limits (reference 0; not in the paper), and, in the stage
output only, foot forces, foot moments and joint accelerations. The terminal output is the stage output
without those input entries (a prefix). The foot rotation error is the skew part ½ vee(M − Mᵀ) of
M = R_refᵀ R_foot (sin of the angle times the axis, in the reference's axes; equal to Log(M) to second
order, smooth everywhere, no branch); its reference is 0 and R_ref is a parameter.

Parameters p (65): R̄, then the left and the right foot reference rotation R_ref, each 3x3 row-major, then
the contact flags c_l of the left and right foot (1 in stance, 0 in swing): the wrench that acts in the
dynamics is c_l (f_l, η_l), so a swing foot carries none whatever its input, which the cost pulls to 0; then
per foot its contact (`formulations.contact`: contact frame, CoP region, μ, least normal force, 18 each), which the
stage's wrench constraint (`WholeBodyModel.wrench_constraint`: unilateral force, friction pyramid, CoP region,
zero wrench when free) reads, so contact kinds and surfaces change per solve without a rebuild. All stages and
the terminal of one solve must share the same R̄ (q is relative to it); a warm start shifted to a
new solve with a new R̄ must re-express q (`Layout.tangent`). Nothing here imports MuJoCo or pinocchio.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from formulations import contact as wrench_cone
from formulations.common import (
    FEET,
    GRAVITY,
    ROTATION_SWITCH,
    Expr,
    Field,
    Scales,
    complete_weights,
    field_vector,
    layout_slices,
    rotation_log,
    row_major_matrix,
    skew,
    skew_part,
    switched,
)
from formulations.common import rotation_exp as so3_exp
from hmpc import rotations
from hmpc.ocp import Constraint, StageModel, TerminalModel
from hmpc.robot.kinematics import SymbolicKinematics, quat_to_matrix
from hmpc.robot.state import RobotState, state_vector_size, state_vector_slices

if TYPE_CHECKING:  # a type only: importing the model would import MuJoCo
    from hmpc.robot.model import Robot

_CSE = {"cse": True}

TABLE_1C_WEIGHTS: dict[str, float] = {  # paper Table I(c), on normalized variables (the paper's values)
    "com_position": 5.0, "com_velocity": 5.0, "base_rotation": 5.0, "base_angular_velocity": 5.0,
    "angular_momentum": 5.0, "foot_position": 5.0, "foot_rotation": 5.0, "foot_velocity": 5.0,
    "foot_angular_velocity": 5.0, "foot_force": 200.0, "foot_moment": 200.0, "leg_joint_angle": 0.0,
    "leg_joint_velocity": 0.0, "other_joint_angle": 10.0, "other_joint_velocity": 10.0, "joint_acceleration": 100.0,
    "joint_limit": 0.0,  # ours, not in the paper (no joint limits there): see `JOINT_LIMIT_MARGIN`
}
# The joint-limit output: by how much each joint angle enters the band of this width inside its limits [rad],
# max(0, lo + m - θ) - max(0, θ - hi + m); weighted, it keeps the WB-MPC off its limits (a stretched knee
# past 0 is a second IK branch the model would otherwise take, and the simulator's limit stops).
JOINT_LIMIT_MARGIN = 0.03


# ---------------------------------------------------------------------------------------------
# Small symbolic helpers: constants, 3-vectors, SO(3) (Exp, skew, Scales: `formulations.common`)
# ---------------------------------------------------------------------------------------------


def _const(a) -> ca.DM:
    """A numeric constant with its zeros structural (SX products then skip them)."""
    return ca.sparsify(ca.DM(np.asarray(a, dtype=float)))


def _symmetric(a: Expr) -> Expr:
    """The symmetric matrix with the upper triangle of a (the lower entries of a are never evaluated)."""
    return ca.triu(a) + ca.triu(a, False).T


def _spd_solve3(a: Expr, b: Expr) -> Expr:
    """a⁻¹ b for a symmetric positive definite 3x3 a, by its LDLᵀ factorization written out."""
    d1 = a[0, 0]
    l21, l31 = a[1, 0] / d1, a[2, 0] / d1
    d2 = a[1, 1] - l21 * a[1, 0]
    e32 = a[2, 1] - l31 * a[1, 0]
    l32 = e32 / d2
    d3 = a[2, 2] - l31 * a[2, 0] - l32 * e32
    z2 = b[1] - l21 * b[0]
    x3 = (b[2] - l31 * b[0] - l32 * z2) / d3
    x2 = z2 / d2 - l32 * x3
    return ca.vertcat(b[0] / d1 - l21 * x2 - l31 * x3, x2, x3)


def _bernoulli_even(count: int) -> list[Fraction]:
    """B_2, B_4, …, B_2count (Bernoulli numbers, exact)."""
    b = [Fraction(1)]
    for n in range(1, 2 * count + 1):
        b.append(-sum(math.comb(n + 1, k) * b[k] for k in range(n)) / (n + 1))
    return b[2::2]


# series in z = θ² for z ≤ ROTATION_SWITCH = 1 (as Exp's); it has radius 4π², so 12 terms suffice
_JLINV_2 = tuple(float((-1) ** n * b / math.factorial(2 * n + 2))  # (1 − (θ/2) cot(θ/2)) / θ²
                 for n, b in enumerate(_bernoulli_even(12)))


def so3_left_jacobian_inverse_times(w: Expr, v: Expr) -> Expr:
    """J_l(w)⁻¹ v = v − ½ w × v + C(θ) w × (w × v), C = (1 − (θ/2) cot(θ/2))/θ², θ = |w| < 2π.

    d/dt Exp(w) = [J_l(w) ẇ]× Exp(w), so ẇ = J_l(w)⁻¹ ω for Ṙ = [ω]× R with R = Exp(w) R̄.
    """
    z = ca.dot(w, w)

    def closed(s: Expr) -> Expr:
        half = 0.5 * ca.sqrt(s)
        return (1.0 - half * ca.cos(half) / ca.sin(half)) / s

    wv = ca.cross(w, v)
    return v - 0.5 * wv + switched(z, _JLINV_2, closed, ROTATION_SWITCH) * ca.cross(w, wv)


# ---------------------------------------------------------------------------------------------
# The recursive pass in base axes (base at the origin, at rest)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrameMotion:
    """Position [m], rotation, velocity [m/s] and angular velocity [rad/s] of a frame."""

    pos: Expr
    rot: Expr
    vel: Expr
    omega: Expr


@dataclass(frozen=True)
class _Link:
    """One body in base axes: mass, CoM position / velocity / acceleration, inertia, angular velocity / acceleration."""

    mass: float
    com: Expr
    com_vel: Expr
    com_acc: Expr
    inertia: Expr
    omega: Expr
    alpha: Expr


@dataclass(frozen=True)
class BaseMotion:
    """Whole-body quantities in base axes with the base at the origin and at rest (functions of θ, θ̇, θ̈)."""

    com: Expr  # c_b [m]
    com_vel: Expr  # ċ_b [m/s]
    inertia: Expr  # I_b, about the CoM [kg m²]
    inertia_rate: Expr  # İ_b [kg m²/s]
    momentum: Expr  # L̂, about the CoM [kg m²/s]
    momentum_rate: Expr  # dL̂/dt [kg m²/s²], linear in θ̈
    feet: dict[str, FrameMotion]  # sole frames
    links: list[_Link]  # the bodies


def _joint_accelerations(kin: SymbolicKinematics, fr, dtheta: Expr, ddtheta: Expr) -> tuple[list, list]:
    """Angular acceleration and origin acceleration of every joint frame (base at rest, base axes)."""
    zero = ca.SX.zeros(3)
    alpha, acc = [None, zero], [None, zero]
    for j in range(2, len(kin.bodies)):
        b = kin.bodies[j]
        w_par = fr.omega[b.parent]
        axis = ca.mtimes(fr.rot[j], _const(b.axis))  # the joint rotation leaves its axis fixed
        offset = ca.mtimes(fr.rot[b.parent], _const(b.pos))
        alpha.append(alpha[b.parent] + axis * ddtheta[j - 2] + ca.cross(w_par, axis) * dtheta[j - 2])
        acc.append(acc[b.parent] + ca.cross(alpha[b.parent], offset) + ca.cross(w_par, ca.cross(w_par, offset)))
    return alpha, acc


def _links(kin: SymbolicKinematics, fr, alpha: list, acc: list) -> list[_Link]:
    """The bodies that carry mass or inertia, composed from their joint frames."""
    out = []
    for j in range(1, len(kin.bodies)):
        b = kin.bodies[j]
        if b.mass <= 0.0 and not np.any(b.inertia):
            continue
        rho = ca.mtimes(fr.rot[j], _const(b.lever))
        w_rho = ca.cross(fr.omega[j], rho)
        out.append(_Link(
            mass=b.mass, com=fr.pos[j] + rho, com_vel=fr.vel[j] + w_rho,
            com_acc=acc[j] + ca.cross(alpha[j], rho) + ca.cross(fr.omega[j], w_rho),
            inertia=_symmetric(ca.mtimes([fr.rot[j], _const(b.inertia), fr.rot[j].T])),
            omega=fr.omega[j], alpha=alpha[j],
        ))
    return out


def base_motion(kin: SymbolicKinematics, theta: Expr, dtheta: Expr, ddtheta: Expr) -> BaseMotion:
    """c_b, ċ_b, I_b, İ_b, L̂, dL̂/dt and the sole frames, base axes, by one recursive pass (module docstring)."""
    zero = ca.SX.zeros(3)
    fr = kin.frames(zero, ca.SX.eye(3), theta, zero, zero, dtheta)
    alpha, acc = _joint_accelerations(kin, fr, dtheta, ddtheta)
    links = _links(kin, fr, alpha, acc)
    mass = sum(link.mass for link in links)
    com = sum((link.mass * link.com for link in links), zero) / mass
    com_vel = sum((link.mass * link.com_vel for link in links), zero) / mass
    eye = ca.DM.eye(3)
    inertia, inertia_rate = ca.SX.zeros(3, 3), ca.SX.zeros(3, 3)
    momentum, momentum_rate = ca.SX.zeros(3), ca.SX.zeros(3)
    for link in links:
        m, d, dc = link.mass, link.com - com, link.com_vel
        spin = ca.mtimes(skew(link.omega), link.inertia)
        spin_momentum = ca.mtimes(link.inertia, link.omega)
        inertia += link.inertia + m * (ca.dot(d, d) * eye - ca.mtimes(d, d.T))
        inertia_rate += spin + spin.T + m * (2.0 * ca.dot(d, dc) * eye - ca.mtimes(dc, d.T) - ca.mtimes(d, dc.T))
        momentum += spin_momentum + m * ca.cross(d, dc)
        momentum_rate += (ca.mtimes(link.inertia, link.alpha) + ca.cross(link.omega, spin_momentum)
                          + m * ca.cross(d, link.com_acc))
    feet = {side: FrameMotion(*kin.foot_pose(fr, side), *kin.foot_velocity(fr, side)) for side in FEET}
    return BaseMotion(com, com_vel, _symmetric(inertia), _symmetric(inertia_rate), momentum, momentum_rate, feet,
                      links)


# ---------------------------------------------------------------------------------------------
# Layout
# ---------------------------------------------------------------------------------------------


def _slices(fields: Sequence[Field]) -> dict[str, slice]:
    out = layout_slices(fields)
    for f in fields:  # both feet of one quantity, adjacent: also by the quantity's name
        if f.name.endswith("_left") and f.name[:-5] + "_right" in out:
            out[f.name[:-5]] = slice(out[f.name].start, out[f.name[:-5] + "_right"].stop)
    return out


_FOOT_STATE = (("foot_position", "length"), ("foot_rotation", "angle"), ("foot_velocity", "velocity"),
               ("foot_angular_velocity", "angular_velocity"))
_FOOT_INPUT = (("foot_force", "force"), ("foot_moment", "moment"))


def _x_fields(n: int) -> list[Field]:
    return [Field("p", 3, "length"), Field("v", 3, "velocity"), Field("q", 3, "angle"),
            Field("omega", 3, "angular_velocity"), Field("theta", n, "angle"),
            Field("dtheta", n, "angular_velocity")]


def _u_fields(n: int) -> list[Field]:
    return [Field("ddtheta", n, "angular_acceleration"),
            *(Field(f"{name}_{side}", 3, scale) for side in FEET
              for name, scale in (("f", "force"), ("eta", "moment")))]


def _y_fields(n: int, terminal: bool) -> list[Field]:
    out = [Field("com_position", 3, "length"), Field("com_velocity", 3, "velocity"),
           Field("base_rotation", 3, "angle"), Field("base_angular_velocity", 3, "angular_velocity"),
           Field("angular_momentum", 3, "angular_momentum")]
    out += [Field(f"{name}_{side}", 3, scale) for name, scale in _FOOT_STATE for side in FEET]
    out += [Field("joint_angle", n, "angle"), Field("joint_velocity", n, "angular_velocity"),
            Field("joint_limit", n, "angle")]
    if not terminal:
        out += [Field(f"{name}_{side}", 3, scale) for name, scale in _FOOT_INPUT for side in FEET]
        out.append(Field("joint_acceleration", n, "angular_acceleration"))
    return out


_P_FIELDS = [Field("R_bar", 9, "angle"), *(Field(f"R_ref_{side}", 9, "angle") for side in FEET),
             Field("contact", 2, "length"),
             *(Field(f"surface_{side}", wrench_cone.N_PARAM, "length") for side in FEET)]  # scales unused


@dataclass(frozen=True, eq=False)
class Layout:
    """Index slices of x, u, p, y (and the terminal y, a prefix of y) by name, scales and state packing.

    x: p, v, q, omega, theta, dtheta.  u: ddtheta, f_left, eta_left, f_right, eta_right.
    p: R_bar, R_ref_left, R_ref_right (3x3 row-major each), contact (left, right: 1 stance, 0 swing),
       surface_left, surface_right (`formulations.contact.PARAM`: contact frame, CoP region, μ, least force).
    y: com_position, com_velocity, base_rotation, base_angular_velocity, angular_momentum,
       foot_{position,rotation,velocity,angular_velocity}_{left,right}, joint_angle, joint_velocity, joint_limit,
       foot_force_{left,right}, foot_moment_{left,right}, joint_acceleration; foot_position etc. (6) name
       both feet. y is normalized: y = (physical value) / y_scale.
    """

    n_dof: int
    dt: float
    scales: Scales
    gravity: np.ndarray
    x: dict[str, slice]
    u: dict[str, slice]
    p: dict[str, slice]
    y: dict[str, slice]
    y_terminal: dict[str, slice]
    y_scale: np.ndarray
    leg_joints: np.ndarray  # bool (n,): the joints of the leg groups
    base_com: ca.Function  # (theta, dtheta) -> (c_b, ċ_b), base axes
    joint_lower: np.ndarray  # (n,) rad, the joint limits moved inwards by JOINT_LIMIT_MARGIN
    joint_upper: np.ndarray
    soles: dict[str, tuple[float, float, float, float]]  # per foot (x_min, x_max, y_min, y_max) [m], sole frame
    weight: float  # m g [N]

    @property
    def nx(self) -> int:
        return self.x["dtheta"].stop

    @property
    def nu(self) -> int:
        return self.u["eta_right"].stop

    @property
    def npar(self) -> int:
        return self.p["surface_right"].stop

    @property
    def ny(self) -> int:
        return len(self.y_scale)

    @property
    def ny_terminal(self) -> int:
        return self.y_terminal["joint_limit"].stop

    def parameters(self, r_bar: np.ndarray, foot_rotations: Mapping[str, np.ndarray],
                   contact: np.ndarray | None = None, surfaces: np.ndarray | None = None) -> np.ndarray:
        """p from R̄ (the same for every stage of a solve), the foot reference rotations {side: (..., 3, 3)},
        the contact flags (..., 2) (left, right; default: both in stance) and the contact parameters
        (..., 2, wrench_cone.N_PARAM) (default: `surface_parameters` of flat contacts on the floor where in stance);
        (..., npar) for stacks."""
        feet = [np.asarray(foot_rotations[side], dtype=float) for side in FEET]
        lead = feet[0].shape[:-2]
        mats = [np.broadcast_to(np.asarray(r_bar, dtype=float), lead + (3, 3))] + feet
        flags = np.broadcast_to(np.ones(2) if contact is None else np.asarray(contact, dtype=float), lead + (2,))
        if surfaces is None:
            kinds = np.where(flags > 0.5, "flat", "free")
            surfaces = self.surface_parameters(kinds, np.broadcast_to([0.0, 0.0, 1.0], lead + (2, 3)),
                                               np.stack(feet, -3))
        surfaces = np.broadcast_to(np.asarray(surfaces, dtype=float), lead + (2, wrench_cone.N_PARAM))
        return np.concatenate([r.reshape(lead + (9,)) for r in mats] + [flags, surfaces.reshape(lead + (-1,))], -1)

    def surface_parameters(self, kinds: np.ndarray, normals: np.ndarray, foot_rotations: np.ndarray,
                           friction: float | np.ndarray = wrench_cone.FRICTION) -> np.ndarray:
        """(..., 2, N_PARAM): the contact parameters of each foot (`formulations.contact.contact_parameters`) from
        its kind (..., 2) (contact.KINDS), its surface's unit normal (..., 2, 3), its sole rotation (..., 2, 3, 3)
        and μ (a number or (..., 2)), with this robot's soles and the least normal force MIN_FORCE_FRACTION of the
        weight."""
        return wrench_cone.contact_parameters(kinds, normals, foot_rotations, [self.soles[side] for side in FEET],
                                              wrench_cone.MIN_FORCE_FRACTION * self.weight, friction)

    def reference(self, values: Mapping[str, np.ndarray], terminal: bool = False) -> np.ndarray:
        """Normalized y_ref from physical values by y name (SI; base_rotation as q = `tangent`(R_ref, R̄)); others 0.
        Values may carry leading axes (e.g. one row per stage): y_ref then has them too; CasADi SX values give an SX
        column."""
        slices = self.y_terminal if terminal else self.y
        if any(isinstance(v, ca.SX) for v in values.values()):  # one stage's, symbolic (a column)
            ref = ca.SX.zeros(self.ny_terminal if terminal else self.ny)
            for name, value in values.items():
                ref[slices[name]] = value / self.y_scale[slices[name]]
            return ref
        arrays = {name: np.asarray(value, dtype=float) for name, value in values.items()}
        lead = next(iter(arrays.values())).shape[:-1] if arrays else ()
        ref = np.zeros(lead + ((self.ny_terminal if terminal else self.ny),))
        for name, value in arrays.items():
            ref[..., slices[name]] = value / self.y_scale[slices[name]]
        return ref

    @staticmethod
    def tangent(rot: np.ndarray, r_bar: np.ndarray) -> np.ndarray:
        """q with Exp(q) R̄ = rot (the shorter way round) [rad]."""
        return rotations.quat_log(rotations.matrix_to_quat(np.asarray(rot) @ np.asarray(r_bar).T))

    def pack_state(self, s: RobotState, r_bar: np.ndarray) -> np.ndarray:
        """x of an hmpc RobotState relative to R̄ (3x3)."""
        rot = s.rot
        c_b, dc_b = (np.asarray(v).ravel() for v in self.base_com(s.theta, s.dtheta))
        arm = rot @ c_b
        return np.concatenate([s.pos + arm, s.vel + rotations.cross3(s.omega, arm) + rot @ dc_b,
                               self.tangent(rot, r_bar), s.omega, s.theta, s.dtheta])

    def state_function(self) -> ca.Function:
        """`pack_state` as a CasADi Function (state, r_bar) -> x: `state` the `RobotState.vector` (13 + 2n; the
        quaternion normalized here), `r_bar` R̄ᵀ (3x3: R̄ row-major read column-major); q = Log(R R̄ᵀ) by
        `rotation_log`, which agrees with `tangent` to rounding. Generated to C for the WB-MPC's initial state
        and inlined in the control cycle (`hmpc.loop.cycle`)."""
        n = self.n_dof
        state, r_bar_t = ca.SX.sym("state", state_vector_size(n)), ca.SX.sym("r_bar", 3, 3)
        pos, quat, theta, vel, omega, dtheta = (state[s] for s in state_vector_slices(n))
        rot = quat_to_matrix(quat / ca.norm_2(quat))
        c_b, dc_b = self.base_com(theta, dtheta)
        arm = ca.mtimes(rot, c_b)
        x = ca.vertcat(pos + arm, vel + ca.cross(omega, arm) + ca.mtimes(rot, dc_b),
                       rotation_log(ca.mtimes(rot, r_bar_t)), omega, theta, dtheta)
        return ca.Function("pack_state", [state, r_bar_t], [x], ["state", "r_bar"], ["x"], _CSE)

    def unpack_state(self, x: np.ndarray, r_bar: np.ndarray) -> RobotState:
        """The RobotState of x (base position p − R c_b(θ), base velocity v − ω × R c_b − R ċ_b)."""
        x = np.asarray(x, dtype=float)
        theta, dtheta, omega = x[self.x["theta"]], x[self.x["dtheta"]], x[self.x["omega"]]
        quat = rotations.quat_multiply(rotations.quat_exp(x[self.x["q"]]), rotations.matrix_to_quat(r_bar))
        rot = rotations.quat_to_matrix(quat)
        c_b, dc_b = (np.asarray(v).ravel() for v in self.base_com(theta, dtheta))
        arm = rot @ c_b
        return RobotState(x[self.x["p"]] - arm, quat, theta, x[self.x["v"]] - np.cross(omega, arm) - rot @ dc_b,
                          omega, dtheta)


def make_layout(robot: Robot, kin: SymbolicKinematics, dt: float = 0.02, length: float | None = None) -> Layout:
    """The layout of a robot; length scale l defaults to the CoM height of the nominal posture [m]."""
    n = robot.n_dof
    theta, dtheta = ca.SX.sym("theta", n), ca.SX.sym("dtheta", n)
    motion = base_motion(kin, theta, dtheta, ca.SX.zeros(n))
    base_com = ca.Function("base_com", [theta, dtheta], [motion.com, motion.com_vel], ["theta", "dtheta"],
                           ["c_b", "dc_b"], _CSE)
    if length is None:
        s = robot.nominal_state()
        length = float((s.pos + s.rot @ np.asarray(base_com(s.theta, s.dtheta)[0]).ravel())[2])
    scales = Scales(mass=robot.mass, length=length)
    legs = np.zeros(n, dtype=bool)
    legs[[robot.index[j] for side in FEET for j in robot.meta.legs[side]]] = True
    y_fields = _y_fields(n, terminal=False)
    return Layout(
        n_dof=n, dt=float(dt), scales=scales, gravity=GRAVITY.copy(), x=_slices(_x_fields(n)), u=_slices(_u_fields(n)),
        p=_slices(_P_FIELDS), y=_slices(y_fields), y_terminal=_slices(_y_fields(n, terminal=True)),
        y_scale=scales.vector(y_fields), leg_joints=legs, base_com=base_com,
        joint_lower=robot.joint_limits[0] + JOINT_LIMIT_MARGIN, joint_upper=robot.joint_limits[1] - JOINT_LIMIT_MARGIN,
        soles={side: tuple(float(v) for v in robot.meta.feet[side].sole) for side in FEET},
        weight=float(robot.mass * np.linalg.norm(GRAVITY)),
    )


# ---------------------------------------------------------------------------------------------
# The model at symbolic x, u, p
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WholeBodyExpressions:
    """Every quantity of the model at symbolic x, u, p (world axes, SI)."""

    x: ca.SX
    u: ca.SX
    p: ca.SX
    rot: Expr  # base rotation R
    motion: BaseMotion  # the base-axes quantities
    inertia: Expr  # I [kg m²]
    inertia_rate: Expr  # İ [kg m²/s]
    momentum: Expr  # L = I ω + R L̂ [kg m²/s]
    torque: Expr  # Σ η_l + (p_l − p) × f_l [N m]
    omega_dot: Expr  # ω̇ of eq. (6) [rad/s²]
    feet: dict[str, FrameMotion]  # sole frames
    x_next: Expr  # the Euler step
    y: Expr  # normalized stage output; the terminal output is its first ny_terminal entries
    wrench_rows: wrench_cone.WrenchRows  # both feet's contact wrench constraints (left rows, then right)


def _world_feet(motion: BaseMotion, rot: Expr, arms: Mapping[str, Expr], vel: Expr, omega: Expr,
                com: Expr) -> dict[str, FrameMotion]:
    """Sole frames in the world from the base-axes ones; arms[side] = p_l − p = R (p_l,b − c_b)."""
    out = {}
    for side, f in motion.feet.items():
        out[side] = FrameMotion(
            pos=com + arms[side], rot=ca.mtimes(rot, f.rot),
            vel=vel + ca.cross(omega, arms[side]) + ca.mtimes(rot, f.vel - motion.com_vel),
            omega=omega + ca.mtimes(rot, f.omega),
        )
    return out


def _momentum_rate_bias(motion: BaseMotion, omega_b: Expr) -> Expr:
    """ω_b × L_b + İ_b ω_b + dL̂/dt [N m, base axes] (Rᵀ dL/dt at ω̇ = 0), regrouped per link.

    By (tr J E − J)(a × b) = J a × b + a × J b (J symmetric) and Σ m_i d_i = 0, İ_b ω_b + ω_b × L̂ =
    Σ w_i × ((2 Ĵ_i − tr Ĵ_i E) ω_b) + 2 m_i d_i × (ω_b × ċ_i), hence
        bias = ω_b × (I_b ω_b) + Σ w_i × (Ĵ_i (2 ω_b + w_i) − tr Ĵ_i ω_b) + Ĵ_i ẇ_i + m_i d_i × (c̈_i + 2 ω_b × ċ_i),
    about a fifth fewer instructions than the three terms apart.
    """
    bias = ca.cross(omega_b, ca.mtimes(motion.inertia, omega_b))
    for link in motion.links:
        j, w = link.inertia, link.omega
        trace = j[0, 0] + j[1, 1] + j[2, 2]
        bias += (ca.cross(w, ca.mtimes(j, 2.0 * omega_b + w) - trace * omega_b) + ca.mtimes(j, link.alpha)
                 + link.mass * ca.cross(link.com - motion.com, link.com_acc + 2.0 * ca.cross(omega_b, link.com_vel)))
    return bias


def _angular_acceleration(motion: BaseMotion, rot: Expr, omega: Expr, torque: Expr) -> Expr:
    """ω̇ of eq. (6), evaluated in base axes: I_b Rᵀ ω̇ = Rᵀ τ − (ω_b × L_b + İ_b ω_b + dL̂/dt)."""
    omega_b = ca.mtimes(rot.T, omega)
    rhs = ca.mtimes(rot.T, torque) - _momentum_rate_bias(motion, omega_b)
    return ca.mtimes(rot, _spd_solve3(motion.inertia, rhs))


def whole_body_expressions(kin: SymbolicKinematics, layout: Layout) -> WholeBodyExpressions:
    """The dynamics and outputs of the module docstring at fresh symbols x, u, p."""
    lx, lu, lp, n, dt = layout.x, layout.u, layout.p, layout.n_dof, layout.dt
    x, u, p = ca.SX.sym("x", layout.nx), ca.SX.sym("u", layout.nu), ca.SX.sym("p", layout.npar)
    com, vel, q, omega = x[lx["p"]], x[lx["v"]], x[lx["q"]], x[lx["omega"]]
    theta, dtheta, ddtheta = x[lx["theta"]], x[lx["dtheta"]], u[lu["ddtheta"]]
    rot = ca.mtimes(so3_exp(q), row_major_matrix(p[lp["R_bar"]]))
    motion = base_motion(kin, theta, dtheta, ddtheta)
    arms = {side: ca.mtimes(rot, f.pos - motion.com) for side, f in motion.feet.items()}
    feet = _world_feet(motion, rot, arms, vel, omega, com)
    flags = {side: p[lp["contact"]][i] for i, side in enumerate(FEET)}
    inputs = {side: (u[lu[f"f_{side}"]], u[lu[f"eta_{side}"]]) for side in FEET}
    # the wrench that acts: none on a swing foot (its input is then only pulled to 0 by the cost)
    forces = {side: flags[side] * inputs[side][0] for side in FEET}
    moments = {side: flags[side] * inputs[side][1] for side in FEET}
    torque = sum((moments[s] + ca.cross(arms[s], forces[s]) for s in FEET), ca.SX.zeros(3))
    omega_dot = _angular_acceleration(motion, rot, omega, torque)
    inertia = ca.mtimes([rot, motion.inertia, rot.T])
    momentum = ca.mtimes(rot, ca.mtimes(motion.inertia, ca.mtimes(rot.T, omega)) + motion.momentum)
    omega_x = skew(omega)
    inertia_rate = (ca.mtimes(omega_x, inertia) - ca.mtimes(inertia, omega_x)
                    + ca.mtimes([rot, motion.inertia_rate, rot.T]))
    accel = sum((forces[s] for s in FEET), ca.SX.zeros(3)) / kin.mass + _const(layout.gravity)
    x_next = ca.vertcat(com + dt * vel, vel + dt * accel, q + dt * so3_left_jacobian_inverse_times(q, omega),
                        omega + dt * omega_dot, theta + dt * dtheta, dtheta + dt * ddtheta)
    raw = {"com_position": com, "com_velocity": vel, "base_rotation": q, "base_angular_velocity": omega,
           "angular_momentum": momentum, "joint_angle": theta, "joint_velocity": dtheta, "joint_acceleration": ddtheta,
           "joint_limit": (ca.fmax(0, _const(layout.joint_lower) - theta)
                           - ca.fmax(0, theta - _const(layout.joint_upper)))}
    for side, f in feet.items():
        r_ref = row_major_matrix(p[lp[f"R_ref_{side}"]])
        raw |= {f"foot_position_{side}": f.pos, f"foot_rotation_{side}": skew_part(ca.mtimes(r_ref.T, f.rot)),
                f"foot_velocity_{side}": f.vel, f"foot_angular_velocity_{side}": f.omega,
                f"foot_force_{side}": inputs[side][0], f"foot_moment_{side}": inputs[side][1]}
    y = ca.vertcat(*(raw[f.name] for f in _y_fields(n, terminal=False))) / _const(layout.y_scale)
    rows = [wrench_cone.wrench_rows(*inputs[s], flags[s], p[lp[f"surface_{s}"]], layout.weight) for s in FEET]
    both = wrench_cone.WrenchRows(ca.vertcat(*(r.h for r in rows)), np.concatenate([r.lower for r in rows]),
                                  np.concatenate([r.upper for r in rows]))
    return WholeBodyExpressions(x, u, p, rot, motion, inertia, inertia_rate, momentum, torque, omega_dot, feet,
                                x_next, y, both)


def _weight_vector(layout: Layout, weights: Mapping[str, float] | None) -> np.ndarray:
    """Stage weights by y entry from `weights`, every key of TABLE_1C_WEIGHTS and no other (default: the table)."""
    w = complete_weights(weights, TABLE_1C_WEIGHTS, "WB-MPC")

    def weight(f: Field) -> float | np.ndarray:
        key = f.name.removesuffix("_left").removesuffix("_right")
        if key in ("joint_angle", "joint_velocity"):
            return np.where(layout.leg_joints, w[f"leg_{key}"], w[f"other_{key}"])
        return w[key]

    return field_vector(_y_fields(layout.n_dof, terminal=False), weight)


class WholeBodyModel:
    """The whole-body model of one robot: layout, symbolic expressions and their CasADi Functions."""

    def __init__(self, robot: Robot, dt: float = 0.02, length: float | None = None):
        self.kin = SymbolicKinematics(robot)
        self.layout = make_layout(robot, self.kin, dt, length)
        self.ex = whole_body_expressions(self.kin, self.layout)

    def dynamics(self) -> ca.Function:
        """F(x, u, p) -> x⁺, one explicit Euler step."""
        ex = self.ex
        return ca.Function("wb_dynamics", [ex.x, ex.u, ex.p], [ex.x_next], ["x", "u", "p"], ["x_next"], _CSE)

    def output(self) -> ca.Function:
        """y(x, u, p), normalized."""
        ex = self.ex
        return ca.Function("wb_output", [ex.x, ex.u, ex.p], [ex.y], ["x", "u", "p"], ["y"], _CSE)

    def terminal_output(self) -> ca.Function:
        """y_N(x, p): the first ny_terminal entries of y (they do not depend on u)."""
        ex = self.ex
        return ca.Function("wb_terminal_output", [ex.x, ex.p], [ex.y[: self.layout.ny_terminal]], ["x", "p"], ["y"],
                           _CSE)

    def wrench_constraint(self) -> ca.Function:
        """h(x, u, p): the contact wrench rows of both feet (`formulations.contact`), bounds in `ex.wrench_rows`."""
        ex = self.ex
        return ca.Function("wb_wrench_constraint", [ex.x, ex.u, ex.p], [ex.wrench_rows.h], ["x", "u", "p"], ["h"],
                           _CSE)

    def functions(self) -> dict[str, ca.Function]:
        """Diagnostics: the base-axes pass, the world centroidal quantities and eq. (6)."""
        ex, n = self.ex, self.layout.n_dof
        theta, dtheta, ddtheta = (ca.SX.sym(name, n) for name in ("theta", "dtheta", "ddtheta"))
        m = base_motion(self.kin, theta, dtheta, ddtheta)
        return {
            "base_motion": ca.Function(
                "base_motion", [theta, dtheta, ddtheta],
                [m.com, m.com_vel, m.inertia, m.inertia_rate, m.momentum, m.momentum_rate],
                ["theta", "dtheta", "ddtheta"], ["c_b", "dc_b", "I_b", "dI_b", "L_hat", "dL_hat"], _CSE),
            "centroidal": ca.Function("centroidal", [ex.x, ex.p], [ex.rot, ex.inertia, ex.inertia_rate, ex.momentum],
                                      ["x", "p"], ["R", "I", "dI", "L"], _CSE),
            "angular_acceleration": ca.Function("angular_acceleration", [ex.x, ex.u, ex.p], [ex.omega_dot, ex.torque],
                                                ["x", "u", "p"], ["omega_dot", "torque"], _CSE),
        }

    def models(self, weights: Mapping[str, float] | None = None,
               wrench_constraints: bool = True) -> tuple[StageModel, TerminalModel]:
        """Stage and terminal models weighted by `weights` (complete, keys of TABLE_1C_WEIGHTS; default the table);
        the stage model constrains the contact wrenches (`wrench_constraint`) unless `wrench_constraints` is off."""
        w = _weight_vector(self.layout, weights)
        rows = self.ex.wrench_rows
        constraint = Constraint(self.wrench_constraint(), rows.lower, rows.upper) if wrench_constraints else None
        return (StageModel(self.dynamics(), self.output(), w, constraint=constraint),
                TerminalModel(self.terminal_output(), w[: self.layout.ny_terminal].copy()))


def wb_mpc_models(robot: Robot, dt: float = 0.02, weights: Mapping[str, float] | None = None,
                  wrench_constraints: bool = True) -> tuple[StageModel, TerminalModel, Layout]:
    """The WB-MPC stage model (x 76, u 44, p 65 -> x⁺, y 179, h 30), the terminal model (y 135) and the layout
    (sizes for the 32-joint robot), weighted by `weights` (complete, keys of TABLE_1C_WEIGHTS; default the table),
    the wrenches constrained unless `wrench_constraints` is off."""
    wb = WholeBodyModel(robot, dt)
    return (*wb.models(weights, wrench_constraints), wb.layout)
