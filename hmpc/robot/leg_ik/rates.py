"""Leg joint rates [rad/s] of moving poses, the exact derivative of the IK solution: the leg's 6x6
world Jacobian solved against the sole's twist relative to the base link. Vectorized on the leg's
`Chain` (block elimination at the hip point, two 3x3 solves) where the leg has the closed form,
else by pinocchio per sample. A Jacobian (block) whose Hadamard ratio |det| / product of column
norms is below RATE_SINGULAR is singular: its rates are NaN."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hmpc.robot.leg_ik.algebra import ARRAYS, Vec, add, columns, cross, float_dot3, stack, sub
from hmpc.robot.leg_ik.leg import Leg

RATE_SINGULAR = 1e-9  # |det| / product of column norms of a Jacobian block below this: singular


def _combine(cols: list[Vec], x: tuple) -> Vec:
    """sum_k cols[k] x_k (3-vector components)."""
    return tuple(cols[0][i] * x[0] + cols[1][i] * x[1] + cols[2][i] * x[2] for i in range(3))


def _solve3(cols: list[Vec], rhs: list[Vec]) -> tuple[list[tuple], np.ndarray]:
    """Solutions x of [c0 c1 c2] x = b (3x3 of column components (N,)) for each b of rhs, by the
    inverse's rows c1 x c2, c2 x c0, c0 x c1 over the determinant; and the Hadamard ratio
    |det| / (|c0| |c1| |c2|) in [0, 1] (0: singular)."""
    rows = cross(cols[1], cols[2]), cross(cols[2], cols[0]), cross(cols[0], cols[1])
    det = float_dot3(cols[0], rows[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        ratio = np.abs(det) / np.sqrt(float_dot3(cols[0], cols[0]) * float_dot3(cols[1], cols[1])
                                      * float_dot3(cols[2], cols[2]))
    return [tuple(float_dot3(r, b) * inv for r in rows) for b in rhs], ratio


def _hadamard_ratio(jac: np.ndarray) -> np.ndarray:
    """|det J| / product of J's column norms (..., 6, 6): in [0, 1], 0 where J is singular."""
    return np.abs(np.linalg.det(jac)) / np.prod(np.linalg.norm(jac, axis=-2), axis=-1)


def rates_block(leg: Leg, base_pos, base_rot, base_vel, base_omega, foot_vel, foot_omega,
                theta) -> tuple[np.ndarray, np.ndarray]:
    """`LegIK.rates_batch` with the leg's `Chain` (closed-form legs). At the hip point X, where the
    three hip axes meet, the world Jacobian is [[E, F], [G, K]]: E (linear, hip columns
    a_k x (X - o_k)) vanishes up to `closed_form.GEOMETRY_TOL`, F (linear, knee and ankle) and the
    axes G (hip), K (knee and ankle). Exact block elimination on F: x2 = F^-1 (b1 - E x1),
    (G - K F^-1 E) x1 = b2 - K F^-1 b1."""
    xp, chain, n = ARRAYS, leg.chain, len(theta)
    rot_p, pos_p = chain.parent(columns(base_rot), columns(base_pos), xp)
    sole, origins, axes = chain.joint_axes(rot_p, pos_p, np.ascontiguousarray(theta.T), xp)
    hip = add(pos_p, xp.mv(rot_p, leg.closed.hip_p))
    v_b, w_b, v_f, w_f, p_b = (columns(a) for a in (base_vel, base_omega, foot_vel, foot_omega, base_pos))
    # the sole's twist relative to the base link, with the velocity at the hip point (world)
    b1 = sub(add(v_f, cross(w_f, sub(hip, sole))), add(v_b, cross(w_b, sub(hip, p_b))))
    b2 = sub(w_f, w_b)
    lin = [cross(a, sub(hip, o)) for a, o in zip(axes, origins)]
    solved, ratio_f = _solve3(lin[3:], [*lin[:3], b1])
    y_e, y_b = solved[:3], solved[3]
    schur = [sub(g, _combine(axes[3:], y)) for g, y in zip(axes[:3], y_e)]
    (x1,), ratio_s = _solve3(schur, [sub(b2, _combine(axes[3:], y_b))])
    x2 = tuple(y_b[i] - (y_e[0][i] * x1[0] + y_e[1][i] * x1[1] + y_e[2][i] * x1[2]) for i in range(3))
    singular = ~(np.minimum(ratio_f, ratio_s) >= RATE_SINGULAR)
    rates = stack(x1 + x2, n)
    rates[singular] = np.nan
    return rates, singular


def rates_each(leg: Leg, base_pos, base_rot, base_vel, base_omega, foot_vel, foot_omega,
               theta) -> tuple[np.ndarray, np.ndarray]:
    """`LegIK.rates_batch` per sample by pinocchio (any leg): the sole's world-aligned Jacobian."""
    out, singular = np.full((len(theta), 6), np.nan), np.zeros(len(theta), dtype=bool)
    for i in range(len(theta)):
        pin.computeJointJacobians(leg.model, leg.data, leg.config(leg.root(base_pos[i], base_rot[i]), theta[i]))
        sole = pin.updateFramePlacement(leg.model, leg.data, leg.sole_id).translation
        jac = pin.getFrameJacobian(leg.model, leg.data, leg.sole_id, pin.LOCAL_WORLD_ALIGNED)[:, 6:]
        twist = np.concatenate([foot_vel[i] - base_vel[i] - np.cross(base_omega[i], sole - base_pos[i]),
                                foot_omega[i] - base_omega[i]])
        singular[i] = _hadamard_ratio(jac[None])[0] < RATE_SINGULAR
        if not singular[i]:
            out[i] = np.linalg.solve(jac, twist)
    return out, singular
