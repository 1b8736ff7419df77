"""Numeric rotations (numpy): quaternions (w, x, y, z), matrices, roll-pitch-yaw, slerp.

Every function accepts one rotation or a stack of them along the leading axes.
"""

from __future__ import annotations

import math

import numpy as np


def quat_to_matrix(quat) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) = (w, x, y, z), normalized here."""
    q = np.asarray(quat, dtype=float)
    if q.ndim == 1:  # one rotation (the control loop's case): in Python floats, a numpy call only for the result
        w, x, y, z = q.tolist()
        # the squares summed in order, as numpy's norm (add.reduce) does: the bits of the stacked case
        norm = math.sqrt(((w * w + x * x) + y * y) + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat(rot) -> np.ndarray:
    """Unit quaternions (..., 4) with w >= 0 of rotation matrices (..., 3, 3) (Shepperd's method:
    of the four formulas, the one with the largest square root, for every matrix at once)."""
    r = np.asarray(rot, dtype=float)
    if r.ndim == 2:
        return _matrix_to_quat_one(r)
    m = r.reshape(-1, 3, 3)
    d0, d1, d2 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    # 4 w^2, 4 x^2, 4 y^2, 4 z^2 (up to the common +1), and the off-diagonal sums and differences
    diag = np.stack([1 + d0 + d1 + d2, 1 + d0 - d1 - d2, 1 - d0 + d1 - d2, 1 - d0 - d1 + d2], -1)
    a21, a02, a10 = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    s01, s02, s12 = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    # row i: 4 q_i q_j for j = w, x, y, z (row i of the symmetric matrix 4 q q^T)
    outer = np.stack([
        np.stack([diag[:, 0], a21, a02, a10], -1),
        np.stack([a21, diag[:, 1], s01, s02], -1),
        np.stack([a02, s01, diag[:, 2], s12], -1),
        np.stack([a10, s02, s12, diag[:, 3]], -1),
    ], 1)
    best = np.argmax(diag, axis=-1)
    row = outer[np.arange(len(m)), best]
    q = row / np.sqrt(np.maximum(row[np.arange(len(m)), best], 1e-300))[:, None]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[:, :1] < 0.0, -q, q)
    return q.reshape(r.shape[:-2] + (4,))


def _matrix_to_quat_one(m: np.ndarray) -> np.ndarray:
    """`matrix_to_quat` of one matrix, in scalar arithmetic (the same formulas)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m.tolist()
    diag = [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22]
    a21, a02, a10 = m21 - m12, m02 - m20, m10 - m01
    s01, s02, s12 = m01 + m10, m02 + m20, m12 + m21
    outer = [[diag[0], a21, a02, a10], [a21, diag[1], s01, s02], [a02, s01, diag[2], s12], [a10, s02, s12, diag[3]]]
    best = max(range(4), key=diag.__getitem__)
    q = np.array(outer[best]) / np.sqrt(max(outer[best][best], 1e-300))
    q /= np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def rpy_to_matrix(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for (..., 3) = (roll, pitch, yaw) [rad]."""
    a = np.asarray(rpy, dtype=float)
    cr, sr = np.cos(a[..., 0]), np.sin(a[..., 0])
    cp, sp = np.cos(a[..., 1]), np.sin(a[..., 1])
    cy, sy = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([
        np.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
        np.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
        np.stack([-sp, cp * sr, cp * cr], -1),
    ], -2)


def matrix_to_rpy(rot) -> np.ndarray:
    """(roll, pitch, yaw) [rad] of R = Rz Ry Rx, pitch in [-pi/2, pi/2]."""
    r = np.asarray(rot, dtype=float)
    return np.stack([
        np.arctan2(r[..., 2, 1], r[..., 2, 2]),
        np.arcsin(np.clip(-r[..., 2, 0], -1.0, 1.0)),
        np.arctan2(r[..., 1, 0], r[..., 0, 0]),
    ], -1)


def rotation_error(rot) -> np.ndarray:
    """How far matrices (..., 3, 3) are from a rotation: max |R^T R - I| and |det R - 1|."""
    r = np.asarray(rot, dtype=float)
    ortho = np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(3)).max(axis=(-1, -2))
    return np.maximum(ortho, np.abs(np.linalg.det(r) - 1.0))


def cross3(a, b) -> np.ndarray:
    """a x b of two 3-vectors (np.cross without its axis handling, for the control loop's single vectors)."""
    (a0, a1, a2), (b0, b1, b2) = np.asarray(a, dtype=float).tolist(), np.asarray(b, dtype=float).tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def cross(a, b) -> np.ndarray:
    """a x b over the last axis of stacks of 3-vectors (..., 3): np.cross's values bit for bit, without its axis
    handling (half its time on the few rows of a WB-MPC problem)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    a0, a1, a2, b0, b1, b2 = a[..., 0], a[..., 1], a[..., 2], b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a * b of quaternions (..., 4)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim == b.ndim == 1:
        (aw, ax, ay, az), (bw, bx, by, bz) = a.tolist(), b.tolist()
        return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                         aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], -1)


def quat_log(q) -> np.ndarray:
    """Rotation vectors (..., 3) [rad] of unit quaternions (the shorter way round)."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0.0, -q, q)
    vec = q[..., 1:]
    s = np.linalg.norm(vec, axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0 / np.maximum(q[..., 0], 1e-300))
    return vec * scale[..., None]


def quat_angle(a, b) -> np.ndarray:
    """The angle [rad] (..., in [0, pi]) of the rotation between unit quaternions a and b (..., 4): |log(a^-1 b)|."""
    a = np.asarray(a, dtype=float)
    return np.linalg.norm(quat_log(quat_multiply(a * np.array([1.0, -1.0, -1.0, -1.0]), b)), axis=-1)


def quat_exp(v) -> np.ndarray:
    """Unit quaternions of rotation vectors (..., 3) [rad]."""
    v = np.asarray(v, dtype=float)
    angle = np.linalg.norm(v, axis=-1)
    half = 0.5 * angle
    sinc = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5 - angle**2 / 48.0)
    return np.concatenate([np.cos(half)[..., None], v * sinc[..., None]], -1)


def slerp(q0, q1, s) -> tuple[np.ndarray, np.ndarray]:
    """Spherical interpolation q(s) = q0 exp(s log(q0^-1 q1)) for s in [0, 1], and the
    rotation vector of the whole way, log(q0^-1 q1) in q0's frame [rad] (so the angular
    velocity in the world is R(q0) @ that / duration)."""
    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    q0_inv = q0 * np.array([1.0, -1.0, -1.0, -1.0])
    delta = quat_log(quat_multiply(q0_inv, q1))
    s = np.asarray(s, dtype=float)[..., None]
    return quat_multiply(q0, quat_exp(s * delta)), delta
