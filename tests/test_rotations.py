"""hmpc.rotations against pinocchio's conversions (an independent implementation)."""

import numpy as np
import pinocchio as pin
import pytest

from hmpc.rotations import matrix_to_quat, quat_log, quat_to_matrix


def _pin_quat(rot: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(rot).coeffs()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q


def _rotations(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=(200, 4))
    random = quat_to_matrix(q)
    axes = rng.normal(size=(30, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    half_turns = np.array([pin.exp3(np.pi * a) for a in axes])  # w = 0: the branch of each diagonal entry
    near = np.array([pin.exp3((np.pi - 1e-7) * a) for a in axes])
    return np.concatenate([random, half_turns, near, np.eye(3)[None]])


def test_matrix_to_quat_matches_pinocchio_in_a_batch_and_one_by_one():
    rots = _rotations(np.random.default_rng(3))
    batch = matrix_to_quat(rots)
    for rot, q in zip(rots, batch):
        ref = _pin_quat(rot)
        if abs(ref[0]) < 1e-12:  # a half turn: q and -q both have w = 0
            assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-12
        else:
            assert np.abs(q - ref).max() < 1e-12
        assert np.abs(matrix_to_quat(rot) - q).max() < 1e-15  # one matrix: the scalar path
    assert np.abs(quat_to_matrix(batch) - rots).max() < 1e-12


@pytest.mark.parametrize("shape", [(), (5,), (2, 3)])
def test_matrix_to_quat_keeps_leading_axes(shape):
    rots = np.broadcast_to(pin.exp3(np.array([0.1, -0.2, 0.3])), shape + (3, 3))
    assert matrix_to_quat(rots).shape == shape + (4,)
    assert np.abs(quat_log(matrix_to_quat(rots)) - np.array([0.1, -0.2, 0.3])).max() < 1e-14


def test_one_quaternion_gives_the_bits_of_the_stacked_path_and_pinocchios_rotation():
    """The control loop's path (one quaternion, normalized in Python floats) against the stacked numpy path, bit for
    bit, and against pinocchio's matrix of the normalized quaternion; unnormalized inputs of every scale."""
    rng = np.random.default_rng(7)
    quats = rng.normal(size=(20000, 4)) * 10.0 ** rng.integers(-3, 4, size=(20000, 1))
    stacked = quat_to_matrix(quats)
    one = np.array([quat_to_matrix(q) for q in quats])
    assert np.array_equal(one, stacked)
    for q, rot in zip(quats[:200], one):
        w, x, y, z = q / np.linalg.norm(q)
        assert np.abs(pin.Quaternion(w, x, y, z).toRotationMatrix() - rot).max() < 1e-14


def test_quat_angle_is_pinocchios_log3_of_the_relative_rotation():
    """quat_angle(a, b) = |log3(R_a' R_b)| (pinocchio), whatever the quaternions' signs, up to a half turn."""
    from hmpc.rotations import quat_angle

    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(300, 4)), rng.normal(size=(300, 4))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    b[::2] *= -1.0  # the same rotation
    expected = [np.linalg.norm(pin.log3(ra.T @ rb)) for ra, rb in zip(quat_to_matrix(a), quat_to_matrix(b))]
    np.testing.assert_allclose(quat_angle(a, b), expected, rtol=1e-9, atol=1e-9)
    assert quat_angle(a[0], a[0]) == pytest.approx(0.0, abs=1e-12)
