"""Closed-form centroidal dynamics and the CD-MPC model (paper §III–IV-B, DESIGN §5).

Part 1, the closed form. With contacts l of stiffness λ_l ≥ 0, force-line offset r_l and moment
η_l held constant over an interval, and the contact force f_l = m λ_l² (p − (p_l + r_l)) (eq. 3),
the centroidal dynamics p̈ = Σ f_l / m + g, L̇ = Σ [η_l + (p_l − p) × f_l] integrate exactly:

    μ = λ̄² = Σ λ_l²,   a0 = μ p0 − Σ λ_l² (p_l + r_l) + g          (the initial acceleration)
    p(t) = p0 + S v0 + C a0,   v(t) = cosh(λ̄t) v0 + S a0,   ∫₀ᵗ p = p0 t + C v0 + D a0
    L(t) = L0 + t Σ η_l + m Σ λ_l² (∫₀ᵗ p − t p_l) × r_l

with S = sinh(λ̄t)/λ̄, C = (cosh(λ̄t) − 1)/λ̄², D = (sinh(λ̄t) − λ̄t)/λ̄³. (L̇ simplifies because
(p_l − p) × f_l = m λ_l² (p − p_l) × r_l: the part of f_l along p − p_l has no moment about p.)
S, C, D and cosh are entire functions of x = μ t²; they are evaluated by a Taylor series for
x ≤ X_SWITCH and the closed form above, so flight (μ = 0) is the exact ballistic motion and every
derivative is finite. No square root of μ and no ε.

Part 2, CD-MPC: an `hmpc.ocp` stage and terminal model per key-frame interval (state 25, input
25, output 50), normalized by physical scales, weighted by a complete weight mapping (default the paper's
Table I(b), `TABLE_1B_WEIGHTS`; the CD-MPC's effective weights are hmpc.mpc.weights.CD_WEIGHTS), plus a helper
that builds the per-stage references and parameters from a numeric key-frame schedule.

The base rotation of the state is a rotation vector in a chart per key frame (`base_charts`): θ_k with
R_k = Exp(θ_k) C_k (world frame), C_k a stage parameter, so that the state stays far from the cut of the
rotation vector at |θ| = π however far the base turns.

Units SI (m, s, kg, N, rad); every vector is in world axes unless its name says local.
Everything here builds CasADi expressions (SX, MX or numeric DM); nothing imports MuJoCo or
pinocchio.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from formulations.common import (
    FEET,
    GRAVITY,
    STANDARD_GRAVITY,
    Expr,
    Field,
    Scales,
    as_casadi,
    complete_weights,
    field_vector,
    layout_slices,
    rotation_exp,
    rotation_log,
    row_major_matrix,
    switched,
)
from formulations.common import skew as skew  # re-exported (public here before formulations.common)
from formulations.contact import MOMENT_LENGTH, cmp_rows, cop_region
from hmpc import rotations as rotations_np
from hmpc.ocp import OCP, Constraint, StageModel, TerminalModel

# ---------------------------------------------------------------------------------------------
# Entire functions of x = μ t², switched Taylor series / closed form (`formulations.common.switched`)
# ---------------------------------------------------------------------------------------------

X_SWITCH = 4.0  # series for x ≤ 4 (λ̄t ≤ 2), closed form above
_N_SERIES = 12  # truncation 4^12/26! < 1e-19 relative at the switch; both sides accurate to < 1e-15
_HYP_C2 = tuple(1.0 / math.factorial(2 * k + 2) for k in range(_N_SERIES))  # (cosh y − 1)/y²
_HYP_S3 = tuple(1.0 / math.factorial(2 * k + 3) for k in range(_N_SERIES))  # (sinh y − y)/y³


def _cosh_c2(x: Expr) -> Expr:
    """(cosh √x − 1)/x = 2 sinh²(√x/2)/x (no cancellation); 1/2 at x = 0."""
    return switched(x, _HYP_C2, lambda z: 2.0 * ca.sinh(0.5 * ca.sqrt(z)) ** 2 / z, X_SWITCH)


def _sinh_s3(x: Expr) -> Expr:
    """(sinh √x − √x)/x^{3/2}; 1/6 at x = 0 (closed form relative error ≈ 3 ε above the switch)."""

    def closed(z: Expr) -> Expr:
        y = ca.sqrt(z)
        return (ca.sinh(y) - y) / (y * z)

    return switched(x, _HYP_S3, closed, X_SWITCH)


class Kernels(NamedTuple):
    """Time functions of the interval solution for μ = λ̄² [1/s²] ≥ 0 and time t [s]."""

    cosh: Expr  # cosh(λ̄t)                     [-]
    S: Expr  # sinh(λ̄t)/λ̄                     [s]
    C: Expr  # (cosh(λ̄t) − 1)/λ̄²              [s²]
    D: Expr  # (sinh(λ̄t) − λ̄t)/λ̄³            [s³]


def hyperbolic_kernels(mu: Expr, t: Expr) -> Kernels:
    """cosh, S, C, D of the interval solution, smooth in (μ, t) at μ = 0 (t, t²/2, t³/6 there).

    Built from c2 = (cosh y − 1)/y² and s3 = (sinh y − y)/y³ of x = y² = μ t² by the exact identities
    cosh = 1 + x c2, S = t (1 + x s3), C = t² c2, D = t³ s3, so S' = cosh, C' = S, D' = C hold in AD.
    """
    x = mu * t * t
    c2, s3 = _cosh_c2(x), _sinh_s3(x)
    return Kernels(cosh=1.0 + x * c2, S=t * (1.0 + x * s3), C=t * t * c2, D=t * t * t * s3)


# ---------------------------------------------------------------------------------------------
# Closed-form centroidal prediction
# ---------------------------------------------------------------------------------------------


class Contact(NamedTuple):
    """One contact held over an interval (zero-order hold); world frame."""

    stiffness: Expr  # λ_l ≥ 0 [1/s]
    offset: Expr  # r_l (3,) [m], CMP offset; (r_x, r_y, 0) on flat ground
    moment: Expr  # η_l (3,) [N m]
    position: Expr  # p_l (3,) [m], contact point (sole reference point)


class CentroidalState(NamedTuple):
    p: Expr  # CoM position (3,) [m]
    v: Expr  # CoM velocity (3,) [m/s]
    L: Expr  # angular momentum about the CoM (3,) [kg m²/s]


@dataclass(frozen=True, eq=False)
class CentroidalInterval:
    """The solution over one interval from (p0, v0, L0), evaluated at any t by `at`.

    Holds the interval constants μ = Σ λ_l² [1/s²], a0 [m/s²], ρ = Σ λ_l² r_l [m/s²] and
    ζ = Σ η_l − m Σ λ_l² p_l × r_l [N m], so that L(t) = L0 + t ζ + m (∫₀ᵗ p) × ρ.
    """

    p0: Expr
    v0: Expr
    L0: Expr
    mass: Expr
    mu: Expr
    a0: Expr
    rho: Expr
    zeta: Expr

    @classmethod
    def build(cls, p0: Expr, v0: Expr, L0: Expr, contacts: Sequence[Contact], mass: Expr,
              gravity: Expr = GRAVITY) -> CentroidalInterval:
        p0, v0, L0 = as_casadi(p0), as_casadi(v0), as_casadi(L0)
        mu, anchor = ca.DM(0.0), ca.DM.zeros(3)  # Σ λ², Σ λ² (p_l + r_l)
        rho, zeta = ca.DM.zeros(3), ca.DM.zeros(3)
        for c in contacts:
            lam2 = c.stiffness * c.stiffness
            r, pl = as_casadi(c.offset), as_casadi(c.position)
            mu = mu + lam2
            anchor = anchor + lam2 * (pl + r)
            rho = rho + lam2 * r
            zeta = zeta + as_casadi(c.moment) - mass * lam2 * ca.cross(pl, r)
        return cls(p0, v0, L0, mass, mu, mu * p0 - anchor + as_casadi(gravity), rho, zeta)

    def kernels(self, t: Expr) -> Kernels:
        return hyperbolic_kernels(self.mu, t)

    def at(self, t: Expr) -> CentroidalState:
        """(p, v, L) at time t [s] after the interval start."""
        k = self.kernels(t)
        p = self.p0 + k.S * self.v0 + k.C * self.a0
        v = k.cosh * self.v0 + k.S * self.a0
        p_integral = t * self.p0 + k.C * self.v0 + k.D * self.a0
        L = self.L0 + t * self.zeta + self.mass * ca.cross(p_integral, self.rho)
        return CentroidalState(p, v, L)


def centroidal_prediction(p0: Expr, v0: Expr, L0: Expr, t: Expr, contacts: Sequence[Contact], mass: Expr,
                          gravity: Expr = GRAVITY) -> CentroidalState:
    """(p, v, L) after time t [s] under the held contacts (any number, 0 = flight); see the module."""
    return CentroidalInterval.build(p0, v0, L0, contacts, mass, gravity).at(t)


# ---------------------------------------------------------------------------------------------
# Rotations (Exp and Log: `formulations.common`)
# ---------------------------------------------------------------------------------------------


def rpy_matrix(rpy: Expr) -> Expr:
    """R = Rz(yaw) Ry(pitch) Rx(roll) of (roll, pitch, yaw) [rad] (the foot-orientation coordinates)."""
    rpy = as_casadi(rpy)
    cr, sr, cp, sp, cy, sy = (ca.cos(rpy[0]), ca.sin(rpy[0]), ca.cos(rpy[1]), ca.sin(rpy[1]),
                              ca.cos(rpy[2]), ca.sin(rpy[2]))
    return ca.vertcat(ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
                      ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
                      ca.horzcat(-sp, cp * sr, cp * cr))


def solve3(A: Expr, b: Expr) -> Expr:
    """A⁻¹ b for a 3x3 A by its adjugate (rows c2×c3, c3×c1, c1×c2 of the columns c_i)."""
    c1, c2, c3 = A[:, 0], A[:, 1], A[:, 2]
    r1, r2, r3 = ca.cross(c2, c3), ca.cross(c3, c1), ca.cross(c1, c2)
    return ca.vertcat(ca.dot(r1, b), ca.dot(r2, b), ca.dot(r3, b)) / ca.dot(c1, r1)


# ---------------------------------------------------------------------------------------------
# Charts of the base rotation
# ---------------------------------------------------------------------------------------------

HALF_TURN = np.diag([-1.0, -1.0, 1.0])  # Rz(π)


def base_charts(rotations: np.ndarray) -> np.ndarray:
    """The chart C_k (n, 3, 3) of each key frame's reference base rotation R_k (n, 3, 3, world): the identity where
    R_k's heading (the yaw of its x axis) is within π/2 of 0, else the half turn Rz(π).

    The state's base rotation at key frame k is θ_k = Log(R C_kᵀ) [rad, world] (R = Exp(θ_k) C_k), a chart of SO(3)
    centred on C_k, as manifold-aware OCP libraries move the chart with the state (Crocoddyl's StateMultibody
    diff / integrate). The principal Log is cut at |θ| = π, where its derivatives blow up; with these charts
    |θ| ≤ π/2 + the tilt + the plan's distance from the reference, however many turns the choreography makes, and a
    stage maps its start's chart to its end's (`cd_mpc_dynamics`). A choreography whose base heading stays within
    ±π/2 has C_k = I throughout: the very problem of the principal rotation vector (R = Exp(θ)), so runs that never
    turned so far are unchanged to rounding. (Centring each chart on the reference itself, θ_ref = 0, would change
    the cost from |θ − θ_ref| of the principal vectors to |Log(R R_refᵀ)| for every choreography, also those.)"""
    rotations = np.asarray(rotations, dtype=float)
    charts = np.tile(np.eye(3), (len(rotations), 1, 1))
    charts[np.abs(np.arctan2(rotations[:, 1, 0], rotations[:, 0, 0])) > 0.5 * np.pi] = HALF_TURN
    return charts


def chart_coordinates(rotations: np.ndarray, charts: np.ndarray) -> np.ndarray:
    """θ = Log(R Cᵀ) [rad, world] (n, 3) of rotations R in charts C (n, 3, 3 each): the inverse of `chart_rotations`."""
    return rotations_np.quat_log(rotations_np.matrix_to_quat(rotations @ np.swapaxes(charts, -1, -2)))


def chart_rotations(theta: np.ndarray, charts: np.ndarray) -> np.ndarray:
    """R = Exp(θ) C (n, 3, 3) of rotation vectors θ [rad, world] (n, 3) in charts C (n, 3, 3)."""
    return rotations_np.quat_to_matrix(rotations_np.quat_exp(theta)) @ charts


def base_rotation_substeps(R0: Expr, interval: CentroidalInterval, tau: Expr, inertias: Sequence[Expr],
                           local_momenta: Sequence[Expr]) -> list[Expr]:
    """Base rotations R_0 .. R_n over an interval of length tau [s] split into n = len(inertias) sub-steps.

    Explicit Euler on SO(3) (paper eq. 2): R_{j+1} = Exp(ω_j Δ) R_j, Δ = tau/n,
    ω_j = I_j⁻¹ (L(jΔ) − R_j L̂_j) [rad/s, world], with L from the closed form of `interval`, I_j the
    composite inertia about the CoM (3x3, world) [kg m²] and L̂_j the local angular momentum (3, base
    frame) [kg m²/s] of sub-step j (reference data).
    """
    n = len(inertias)
    delta = tau / n
    rots = [as_casadi(R0)]
    for j, (inertia, local) in enumerate(zip(inertias, local_momenta)):
        L = interval.at(j * delta).L
        omega = solve3(as_casadi(inertia), L - ca.mtimes(rots[-1], as_casadi(local)))
        rots.append(ca.mtimes(rotation_exp(omega * delta), rots[-1]))
    return rots


# ---------------------------------------------------------------------------------------------
# CD-MPC: layout, scales (`formulations.common.Scales`), weights
# ---------------------------------------------------------------------------------------------

_X_FIELDS = (
    Field("p", 3, "length", "com_position"),
    Field("v", 3, "velocity", "com_velocity"),
    Field("L", 3, "angular_momentum", "angular_momentum"),
    Field("t", 1, "time", "time"),
    Field("base_rot", 3, "angle", "base_rotation"),  # rotation vector, world, in the key frame's chart C_k:
    # R_base = Exp(base_rot) C_k (`base_charts`)
    *(f for side in FEET for f in (Field(f"{side}_pos", 3, "length", "foot_position"),
                                   Field(f"{side}_rpy", 3, "angle", "foot_rotation"))),
)
_U_FIELDS = (
    Field("tau", 1, "time", "duration"),
    *(f for side in FEET for f in (Field(f"{side}_lambda", 1, "stiffness", "foot_stiffness"),
                                   Field(f"{side}_r", 2, "length", "foot_cmp_offset"),
                                   Field(f"{side}_eta", 3, "moment", "foot_moment"),
                                   Field(f"{side}_vel", 3, "velocity", "foot_velocity"),
                                   Field(f"{side}_omega", 3, "angular_velocity", "foot_angular_velocity"))),
)
X = layout_slices(_X_FIELDS)  # state layout, name -> slice of x (25)
U = layout_slices(_U_FIELDS)  # input layout, name -> slice of u (25)
NX, NU = X["right_rpy"].stop, U["right_omega"].stop
PAR_CONTACT = slice(0, 2)  # stage parameters: contact flags (left, right) ∈ {0, 1}, then per sub-step j
PAR_PER_SUBSTEP = 12  # I_j (9, row-major) [kg m²], L̂_j (3) [kg m²/s]; then PAR_CHARTS, then PAR_TAIL
PAR_CHARTS = 18  # the base rotation's charts C_k, C_k+1 at the interval's start and end (9 each, row-major)
PAR_TAIL = 13  # the last parameters: the feet's CMP regions (2 x (4 + heading)), the rolling flags (2), τ_min [s]
DEFAULT_SOLE = (-0.10, 0.15, -0.05, 0.05)  # m, the reference controller's flat CoP region (x_min, x_max, y_min, y_max)
DEFAULT_REGION = np.array([(*DEFAULT_SOLE, 0.0)] * 2)  # per foot (region, heading): a level foot heading along x

TABLE_1B_WEIGHTS: dict[str, float] = {  # paper Table I(b), applied to the normalized variables (the paper's values)
    "com_position": 10.0, "com_velocity": 10.0, "base_rotation": 10.0, "angular_momentum": 10.0,
    "time": 1.0, "foot_position": 10.0, "foot_rotation": 1.0, "duration": 1.0, "foot_velocity": 1.0,
    "foot_angular_velocity": 1.0, "foot_stiffness": 1.0, "foot_cmp_offset": 100.0, "foot_moment": 100.0,
}


def _weight_vector(fields: Sequence[Field], weights: Mapping[str, float]) -> np.ndarray:
    return field_vector(fields, lambda f: weights[f.weight])


# ---------------------------------------------------------------------------------------------
# CD-MPC: dynamics, output, models
# ---------------------------------------------------------------------------------------------


def cd_mpc_interval(x: Expr, u: Expr, flags: Expr, mass: float, gravity: Expr = GRAVITY) -> CentroidalInterval:
    """The closed-form motion of one CD-MPC interval from state x under input u, the wrench
    (λ_l, η_l) of each foot masked by its contact flag c_l (a swing foot carries nothing)."""
    contacts = []
    for i, side in enumerate(FEET):
        c = flags[i]
        r = ca.vertcat(u[U[f"{side}_r"]], 0.0)
        contacts.append(Contact(c * u[U[f"{side}_lambda"]], r, c * u[U[f"{side}_eta"]], x[X[f"{side}_pos"]]))
    return CentroidalInterval.build(x[X["p"]], x[X["v"]], x[X["L"]], contacts, mass, gravity)


def cd_mpc_dynamics(x: Expr, u: Expr, par: Expr, mass: float, n_substeps: int, gravity: Expr = GRAVITY) -> Expr:
    """x+ of one key-frame interval of duration τ = u[tau] (see `cd_mpc_models` for the layouts).

    The contact flags c_l = par[PAR_CONTACT] mask the wrench (λ_l, η_l) of a swing foot and the
    velocity (v_l, ω_l) of a stance foot that does not roll (the rolling flags ρ_l, the last two parameters: a
    foot rolling about its toe or heel line moves while it bears weight), so contact consistency holds exactly
    in every back-end. The base rotation starts at Exp(θ) C_k and ends as Log(R C_k+1ᵀ), C_k and C_k+1 the
    charts of the interval's start and end (parameters; `base_charts`).
    """
    tau = u[U["tau"]]
    flags = par[PAR_CONTACT]
    _, rolling, _ = stage_tail(par)
    first = par.numel() - PAR_TAIL - PAR_CHARTS
    start_chart, end_chart = (row_major_matrix(par[first + 9 * i:first + 9 * (i + 1)]) for i in range(2))
    feet = []
    for i, side in enumerate(FEET):
        free = 1 - flags[i] * (1 - rolling[i])
        feet += [x[X[f"{side}_pos"]] + free * tau * u[U[f"{side}_vel"]],
                 x[X[f"{side}_rpy"]] + free * tau * u[U[f"{side}_omega"]]]
    interval = cd_mpc_interval(x, u, flags, mass, gravity)
    end = interval.at(tau)
    blocks = [par[PAR_CONTACT.stop + j * PAR_PER_SUBSTEP:PAR_CONTACT.stop + (j + 1) * PAR_PER_SUBSTEP]
              for j in range(n_substeps)]
    inertias = [row_major_matrix(b[:9]) for b in blocks]
    rots = base_rotation_substeps(ca.mtimes(rotation_exp(x[X["base_rot"]]), start_chart), interval, tau, inertias,
                                  [b[9:] for b in blocks])
    return ca.vertcat(end.p, end.v, end.L, x[X["t"]] + tau, rotation_log(ca.mtimes(rots[-1], end_chart.T)), *feet)


def stage_tail(par: Expr) -> tuple[Expr, Expr, Expr]:
    """The last PAR_TAIL stage parameters (`stage_parameters`): the feet's CMP regions with their headings (10),
    the rolling flags (2) and the interval's least duration τ_min [s] (1). CasADi column or NumPy vector."""
    start = par.shape[0] - PAR_TAIL
    return par[start:start + 10], par[start + 10:start + 12], par[start + 12]


def stage_parameters(contact: Sequence[bool], inertias: np.ndarray, local_momenta: np.ndarray,
                     regions: np.ndarray | None = None, rolling: Sequence[bool] = (False, False),
                     charts: np.ndarray | None = None, min_duration: float = 0.0) -> np.ndarray:
    """Stage parameter vector: contact flags (left, right), then per sub-step I_j (row-major 9), L̂_j (3), then the
    base rotation's charts C_k, C_k+1 (2, 3, 3; row-major 9 each; default the identity: θ is the principal rotation
    vector; `base_charts`) of the interval's start and end, then per foot the region (x_lo, x_hi, y_lo, y_hi) [m] of
    its CMP offset in the frame of its heading ψ [rad], and ψ (`formulations.contact.cop_region`; default
    `DEFAULT_REGION`, a flat contact of the reference controller's sole heading along x), then the rolling flags
    (left, right: 1 for a stance foot rolling about its toe or heel line, which may move), then the least duration
    τ_min [s] of the interval (`duration_row`)."""
    inertias = np.asarray(inertias, dtype=float).reshape(-1, 9)
    local_momenta = np.asarray(local_momenta, dtype=float).reshape(-1, 3)
    regions = np.broadcast_to(DEFAULT_REGION if regions is None else np.asarray(regions, dtype=float), (2, 5))
    charts = np.broadcast_to(np.eye(3) if charts is None else np.asarray(charts, dtype=float), (2, 3, 3))
    return np.concatenate([np.asarray(contact, dtype=float), np.hstack([inertias, local_momenta]).ravel(),
                           charts.ravel(), regions.ravel(), np.asarray(rolling, dtype=float), [min_duration]])


def cmp_constraint(x: Expr, u: Expr, par: Expr) -> tuple[Expr, np.ndarray, np.ndarray]:
    """CD-MPC stage constraint rows (8) with their bounds: each stance foot's CMP offset r inside its region
    (`stage_tail`) in the frame of its heading there (a parameter, the reference's, not the state's yaw: the rows
    stay linear, so Gauss-Newton steps on the penalty are exact), normalized by `formulations.contact.MOMENT_LENGTH`;
    a swing foot's rows are 0."""
    regions, _, _ = stage_tail(par)
    rows = [cmp_rows(u[U[f"{side}_r"]], regions[5 * i + 4], par[PAR_CONTACT][i], regions[5 * i:5 * i + 4],
                     MOMENT_LENGTH) for i, side in enumerate(FEET)]
    return (ca.vertcat(*(r[0] for r in rows)), np.concatenate([r[1] for r in rows]),
            np.concatenate([r[2] for r in rows]))


def duration_row(u: Expr, par: Expr, time_scale: float) -> tuple[Expr, np.ndarray, np.ndarray]:
    """CD-MPC stage constraint row (1): the interval lasts at least τ_min (`stage_tail`), (τ − τ_min)/T ≥ 0, T [s]
    the model's time unit. It bounds timing adaptation: a solve that could shorten an interval without limit
    trades the choreography's timing for its cost, down to intervals too short to step in (the DDPs ignore the
    input bound τ ≥ min_duration; this row they honour)."""
    _, _, tau_min = stage_tail(par)
    return (u[U["tau"]] - tau_min) / time_scale, np.zeros(1), np.full(1, np.inf)


@dataclass(frozen=True, eq=False)
class CDMPCModels:
    """The CD-MPC models: one stage model per contact mode (shared Functions, own bounds), the terminal."""

    dynamics: ca.Function  # (x 25, u 25, p 2+12n+30) -> x+ 25
    output: ca.Function  # (x, u, p) -> y 50 = [x / x_scale, u / u_scale]
    constraint: ca.Function | None  # (x, u, p) -> h: the rows of `cmp_constraint`, then `duration_row` (either
    # absent if off; None if both are), bounds constraint_bounds
    constraint_bounds: tuple[np.ndarray, np.ndarray]
    terminal: TerminalModel  # (x, p 0) -> x / x_scale
    stages: dict[tuple[bool, bool, bool, bool], StageModel]  # by (left, right) contact, then (left, right) rolling
    scales: Scales
    n_substeps: int
    gravity: np.ndarray
    x_scale: np.ndarray
    u_scale: np.ndarray
    min_duration: float  # s, the least interval (the input bound of τ, and the least τ_min of `duration_row`)

    def stage(self, contact: Sequence[bool], rolling: Sequence[bool] = (False, False)) -> StageModel:
        """The stage model of a contact mode: each foot in contact or not, and rolling or not (if in contact)."""
        return self.stages[tuple(bool(c) for c in contact) + tuple(bool(c) and bool(r) for c, r in zip(contact,
                                                                                                      rolling))]

    def normalize(self, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """The output y for given x (and u): the reference of a stage (terminal without u)."""
        y = np.asarray(x, dtype=float) / self.x_scale
        return y if u is None else np.concatenate([y, np.asarray(u, dtype=float) / self.u_scale])


def _input_bounds(contact: tuple[bool, bool], min_duration: float,
                  rolling: tuple[bool, bool] = (False, False)) -> tuple[np.ndarray, np.ndarray]:
    """τ ≥ min_duration; λ ≥ 0; swing foot: λ = r = η = 0; stance foot: v = ω = 0 unless it rolls."""
    lo, hi = np.full(NU, -np.inf), np.full(NU, np.inf)
    lo[U["tau"]] = min_duration
    for side, c, rolls in zip(FEET, contact, rolling):
        lo[U[f"{side}_lambda"]] = 0.0
        pinned = (() if rolls else ("vel", "omega")) if c else ("lambda", "r", "eta")
        for name in pinned:
            lo[U[f"{side}_{name}"]] = hi[U[f"{side}_{name}"]] = 0.0
    return lo, hi


def cd_mpc_models(mass: float, n_substeps: int = 10, weights: Mapping[str, float] | None = None,
                  scales: Scales | None = None, gravity: Sequence[float] = GRAVITY,
                  min_duration: float = 0.02, length: float = 0.9, cmp_constraints: bool = True,
                  duration_constraints: bool = True) -> CDMPCModels:
    """The CD-MPC stage and terminal models of paper §IV-B.

    State x (25): p [m], v [m/s], L [kg m²/s] (about the CoM), t [s] (start of the interval),
    base rotation vector θ [rad] (world, in the key frame's chart C_k: R = Exp(θ) C_k, `base_charts`), then per
    foot (left, right) position [m] and roll-pitch-yaw [rad] (R = Rz Ry Rx). Input u (25): τ [s], then per foot
    λ [1/s], r (x, y) [m], η [N m], v [m/s], rpy rate [rad/s] (= the world angular velocity for a level foot).
    Stage parameters (2 + 12 n_substeps + 18 + 13): contact flags, the I_j / L̂_j samples, the charts of the
    interval's start and end, the feet's CMP regions, rolling flags and the least duration (`stage_parameters`),
    which the stage constraint reads: the rows of `cmp_constraint` (unless `cmp_constraints` is off), then
    `duration_row` (unless `duration_constraints` is off).
    Output y = [x / x_scale, u / u_scale] weighted by `weights`: every key of TABLE_1B_WEIGHTS and no other
    (`formulations.common.complete_weights`; default the table itself, the paper's values);
    scales default to `Scales(mass, length)` (l [m]: the robot's, `Robot.cd_length_scale`; 0.9 m by default,
    humanoid32's). The stage model of contact mode c bounds the inputs
    (`_input_bounds`); the masking in `cd_mpc_dynamics` makes contact consistency exact without them.

    Foot orientation is roll-pitch-yaw, not a rotation vector: the yaw of a footstep is then one
    coordinate with no cut at ±π (turns accumulate), roll and pitch are the flatness (0 in contact),
    and the rpy rate integrated by rpy += τ ω equals the world angular velocity of a level foot.
    The base rotation is a rotation vector in a chart per key frame (`base_charts`), so the base
    turns by any amount (the stage maps chart C_k to C_k+1; the terminal's state is in its own key frame's).
    The I_j, L̂_j samples are per sub-step: when the optimizer changes τ they are stretched with the interval.
    """
    scales = scales or Scales(mass, length=length, gravity=float(np.linalg.norm(gravity)))
    w = complete_weights(weights, TABLE_1B_WEIGHTS, "CD-MPC")
    x, u = ca.SX.sym("x", NX), ca.SX.sym("u", NU)
    par = ca.SX.sym("p", PAR_CONTACT.stop + PAR_PER_SUBSTEP * n_substeps + PAR_CHARTS + PAR_TAIL)
    x_scale, u_scale = scales.vector(_X_FIELDS), scales.vector(_U_FIELDS)
    y_x = x / ca.DM(x_scale)
    dynamics = ca.Function("cd_dynamics", [x, u, par], [cd_mpc_dynamics(x, u, par, mass, n_substeps, gravity)],
                           ["x", "u", "p"], ["x_next"])
    output = ca.Function("cd_output", [x, u, par], [ca.vertcat(y_x, u / ca.DM(u_scale))], ["x", "u", "p"], ["y"])
    rows = ([cmp_constraint(x, u, par)] if cmp_constraints else []) + \
        ([duration_row(u, par, scales.time)] if duration_constraints else [])
    h, lower, upper = (ca.vertcat(*(r[0] for r in rows)), np.concatenate([r[1] for r in rows]),
                       np.concatenate([r[2] for r in rows])) if rows else (ca.SX(0, 1), np.zeros(0), np.zeros(0))
    stage_constraint = ca.Function("cd_stage_constraint", [x, u, par], [h], ["x", "u", "p"], ["h"]) if rows else None
    w_x, w_u = _weight_vector(_X_FIELDS, w), _weight_vector(_U_FIELDS, w)
    terminal_par = ca.SX.sym("p", 0)
    terminal = TerminalModel(ca.Function("cd_terminal", [x, terminal_par], [y_x], ["x", "p"], ["y"]), w_x.copy())
    constraint = Constraint(stage_constraint, lower, upper) if rows else None
    modes = [(cl, cr, rl, rr) for cl in (True, False) for cr in (True, False) for rl in (False, cl)
             for rr in (False, cr)]
    stages = {m: StageModel(dynamics, output, np.concatenate([w_x, w_u]),
                            u_bounds=_input_bounds(m[:2], min_duration, m[2:]), constraint=constraint)
              for m in dict.fromkeys(modes)}
    return CDMPCModels(dynamics, output, stage_constraint, (lower, upper), terminal, stages, scales, n_substeps,
                       np.array(gravity, dtype=float), x_scale, u_scale, float(min_duration))


# ---------------------------------------------------------------------------------------------
# CD-MPC: references from a key-frame schedule
# ---------------------------------------------------------------------------------------------


def static_stiffness(com_height: float, n_contacts: int, gravity: float = STANDARD_GRAVITY) -> float:
    """λ [1/s] of each of n_contacts feet statically carrying the weight, shared equally in λ².

    With r = 0 and the CoM at height h above the soles, Σ_l m λ_l² h = m g (vertical balance), so
    λ_l = √(g / (n h)); the single-support value is √(g/h). 0 when no foot is in contact.
    """
    if n_contacts == 0:
        return 0.0
    if com_height <= 0:
        raise ValueError("static_stiffness: the CoM must be above the soles")
    return math.sqrt(gravity / (n_contacts * com_height))


@dataclass(frozen=True, eq=False)
class CDMPCReference:
    """Per-stage data of an N-interval CD-MPC problem (physical x_ref, u_ref; normalized refs)."""

    x_ref: np.ndarray  # (N+1, 25), the base rotation in the charts
    u_ref: np.ndarray  # (N, 25)
    contacts: list[tuple[bool, bool]]  # N
    rolling: list[tuple[bool, bool]]  # N: a stance foot rolling about its toe or heel line (it may move)
    params: list[np.ndarray]  # N+1 (the terminal's is empty)
    refs: list[np.ndarray]  # N+1, in output units
    charts: np.ndarray  # (N+1, 3, 3) the base rotation's chart at each key frame (`base_charts`)


def cd_mpc_reference(models: CDMPCModels, key_times: np.ndarray, com: np.ndarray, base_rot: np.ndarray,
                     foot_pos: np.ndarray, foot_rpy: np.ndarray, contact: np.ndarray, inertias: np.ndarray,
                     local_momenta: np.ndarray, com_vel: np.ndarray | None = None, kinds: np.ndarray | None = None,
                     soles: Sequence[Sequence[float]] | None = None, rolling: np.ndarray | None = None,
                     charts: np.ndarray | None = None, min_duration_ratio: float = 0.0) -> CDMPCReference:
    """References and parameters of the intervals [t_k, t_{k+1}] of a key-frame schedule, k = 0 .. N-1.

    key_times (N+1,) [s]; com, com_vel (N+1, 3) [m, m/s] (com_vel default 0); base_rot the base rotations, (N+1,
    3, 3) matrices or (N+1, 3) rotation vectors [rad] (world, R = Exp; of any length), in the charts `charts`
    (N+1, 3, 3; default `base_charts` of them); foot_pos, foot_rpy (N+1, 2, 3) [m, rad] (left, right; yaw
    unwrapped); contact (N, 2) the contact state of each foot over interval k; inertias (N, n, 3, 3) [kg m²] and
    local_momenta (N, n, 3) [kg m²/s] at the n sub-steps of each interval. Desired: L = 0, t = key times,
    τ = t_{k+1} − t_k, λ = `static_stiffness` of the CoM height above the mean sole height of the
    stance feet at t_k (0 in swing), r = η = 0, swing-foot velocities (pose_{k+1} − pose_k)/τ (0 in stance).
    kinds (N, 2) the contact kind of each foot over interval k (`formulations.contact.KINDS`; default flat where in
    contact) and soles (left, right) its sole rectangle (default `DEFAULT_SOLE`) give the CMP regions: the region of
    the kind at the foot's key pose at t_k (`formulations.contact.cop_region`). rolling (N, 2) (default none): a
    stance foot that rolls about its toe or heel line over interval k, whose pose then moves as a swing foot's.
    Each interval's least duration (`duration_row`) is min_duration_ratio of its key interval, and no less than
    the models' min_duration.
    """
    key_times, com = np.asarray(key_times, dtype=float), np.asarray(com, dtype=float)
    foot_pos, foot_rpy = np.asarray(foot_pos, dtype=float), np.asarray(foot_rpy, dtype=float)
    contact = np.asarray(contact, dtype=bool)
    n, n_sub = len(key_times) - 1, models.n_substeps
    rolling = np.zeros((n, 2), dtype=bool) if rolling is None else np.asarray(rolling, dtype=bool) & contact
    if contact.shape != (n, 2) or np.any(np.diff(key_times) <= 0):
        raise ValueError("cd_mpc_reference: need N+1 increasing key times and (N, 2) contact flags")
    if np.shape(inertias) != (n, n_sub, 3, 3) or np.shape(local_momenta) != (n, n_sub, 3):
        raise ValueError(f"cd_mpc_reference: need (N, {n_sub}, 3, 3) inertias and (N, {n_sub}, 3) local momenta")
    tau = np.diff(key_times)
    com_vel = np.zeros((n + 1, 3)) if com_vel is None else np.asarray(com_vel, dtype=float)
    x_ref = np.zeros((n + 1, NX))
    x_ref[:, X["p"]], x_ref[:, X["v"]], x_ref[:, X["t"]] = com, com_vel, key_times[:, None]
    base_rot = np.asarray(base_rot, dtype=float)
    rotations = base_rot if base_rot.ndim == 3 else rotations_np.quat_to_matrix(rotations_np.quat_exp(base_rot))
    charts = base_charts(rotations) if charts is None else np.asarray(charts, dtype=float)
    x_ref[:, X["base_rot"]] = chart_coordinates(rotations, charts)
    u_ref = np.zeros((n, NU))
    u_ref[:, U["tau"]] = tau[:, None]
    for i, side in enumerate(FEET):
        x_ref[:, X[f"{side}_pos"]], x_ref[:, X[f"{side}_rpy"]] = foot_pos[:, i], foot_rpy[:, i]
        moving = np.where(contact[:, i] & ~rolling[:, i], 0.0, 1.0 / tau)[:, None]  # a stance foot stays, a swing foot
        u_ref[:, U[f"{side}_vel"]] = moving * np.diff(foot_pos[:, i], axis=0)  # reaches its next key pose
        u_ref[:, U[f"{side}_omega"]] = moving * np.diff(foot_rpy[:, i], axis=0)

    for k in range(n):
        stance = np.flatnonzero(contact[k])
        height = com[k, 2] - foot_pos[k, stance, 2].mean() if stance.size else 0.0
        lam = static_stiffness(height, stance.size, models.scales.gravity)
        for i in stance:
            u_ref[k, U[f"{FEET[i]}_lambda"]] = lam
    contacts = [tuple(bool(c) for c in row) for row in contact]
    kinds = np.where(contact, "flat", "free") if kinds is None else np.asarray(kinds)
    soles = [DEFAULT_SOLE] * 2 if soles is None else soles
    foot_rot = rotations_np.rpy_to_matrix(foot_rpy[:n])  # (numeric: rpy_matrix's values, 400x faster than CasADi's)
    regions = [[(*cop_region(str(kinds[k, i]), foot_rot[k, i], soles[i]), foot_rpy[k, i, 2]) for i in range(2)]
               for k in range(n)]
    tau_min = np.maximum(min_duration_ratio * tau, models.min_duration)
    params = [stage_parameters(contact[k], inertias[k], local_momenta[k], np.array(regions[k]), rolling[k],
                               charts[k:k + 2], tau_min[k]) for k in range(n)]
    params.append(np.zeros(0))
    refs = [models.normalize(x_ref[k], u_ref[k]) for k in range(n)] + [models.normalize(x_ref[n])]
    return CDMPCReference(x_ref, u_ref, contacts, [tuple(bool(r) for r in row) for row in rolling], params, refs,
                          charts)


def cd_mpc_ocp(models: CDMPCModels, ref: CDMPCReference, x0: np.ndarray | None = None) -> OCP:
    """The OCP of a reference (the stage model of each interval's contact mode), from x0 (default x_ref[0])."""
    x0 = ref.x_ref[0].copy() if x0 is None else np.asarray(x0, dtype=float)
    stages = [models.stage(c, r) for c, r in zip(ref.contacts, ref.rolling)]
    return OCP(stages, models.terminal, x0, list(ref.params), list(ref.refs))
