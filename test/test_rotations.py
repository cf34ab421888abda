"""Tests of ur5_smfc.core.rotations: closed forms, round trips, near-singular cases."""

from __future__ import annotations

import numpy as np
import pytest

from ur5_smfc.core import rotations as rot

RNG_SEED = 20220114


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return rot.quaternion_to_matrix(q)


def _near_singular_rotations() -> np.ndarray:
    """Angles near 0 and pi about assorted axes, and rpy gimbal-lock cases."""
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, -2, 0.5], [-0.3, 0.2, -1]], float)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = [0.0, 1e-300, 1e-16, 1e-9, 1e-5, np.pi - 1e-5, np.pi - 1e-9, np.pi - 1e-14, np.pi]
    mats = [rot.rotvec_to_matrix(a * n) for a in angles for n in axes]
    for pitch in (np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, -np.pi / 2 + 1e-12, np.pi / 2 - 1e-4):
        for roll, yaw in ((0.3, -1.2), (2.9, 3.1), (-3.0, 0.0)):
            mats.append(_rz(yaw) @ _ry(pitch) @ _rx(roll))
    return np.array(mats)


def test_rpy_matches_elementary_product() -> None:
    rng = np.random.default_rng(RNG_SEED)
    for roll, pitch, yaw in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        expected = _rz(yaw) @ _ry(pitch) @ _rx(roll)
        np.testing.assert_allclose(rot.rpy_to_matrix([roll, pitch, yaw]), expected, atol=1e-15)


def test_rpy_round_trip_random_and_in_range() -> None:
    rng = np.random.default_rng(RNG_SEED)
    rpy = np.column_stack(
        [rng.uniform(-np.pi, np.pi, 500), rng.uniform(-np.pi / 2, np.pi / 2, 500), rng.uniform(-np.pi, np.pi, 500)]
    )
    back = rot.matrix_to_rpy(rot.rpy_to_matrix(rpy))
    np.testing.assert_allclose(back, rpy, atol=1e-9)
    R = _random_rotations(rng, 500)
    e = rot.matrix_to_rpy(R)
    assert np.all(np.abs(e[:, 1]) <= np.pi / 2 + 1e-15)
    assert np.all(np.abs(e[:, [0, 2]]) <= np.pi)
    np.testing.assert_allclose(rot.rpy_to_matrix(e), R, atol=1e-14)


def test_rpy_at_gimbal_lock_reproduces_matrix() -> None:
    R = _near_singular_rotations()
    np.testing.assert_allclose(rot.rpy_to_matrix(rot.matrix_to_rpy(R)), R, atol=2e-15)
    # Exactly vertical first column: yaw is set to 0, roll carries the rest.
    e = rot.matrix_to_rpy(_rz(0.0) @ _ry(np.pi / 2) @ _rx(0.7))
    np.testing.assert_allclose(e, [0.7, np.pi / 2, 0.0], atol=1e-15)


def test_quaternion_round_trip_and_canonical_sign() -> None:
    rng = np.random.default_rng(RNG_SEED)
    q = rng.normal(size=(1000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = rot.matrix_to_quaternion(rot.quaternion_to_matrix(q))
    canonical = np.where(q[:, :1] < 0, -q, q)
    np.testing.assert_allclose(back, canonical, atol=1e-14)
    assert np.all(back[:, 0] >= 0)
    R = _near_singular_rotations()
    qq = rot.matrix_to_quaternion(R)
    np.testing.assert_allclose(np.linalg.norm(qq, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(rot.quaternion_to_matrix(qq), R, atol=2e-15)


def test_quaternion_closed_form_and_product_composes_rotations() -> None:
    a = 0.8
    n = np.array([1.0, 2.0, -2.0]) / 3.0
    q = rot.matrix_to_quaternion(rot.rotvec_to_matrix(a * n))
    np.testing.assert_allclose(q, np.r_[np.cos(a / 2), np.sin(a / 2) * n], atol=1e-15)
    rng = np.random.default_rng(RNG_SEED)
    qa = rot.quaternion_normalize(rng.normal(size=(50, 4)))
    qb = rot.quaternion_normalize(rng.normal(size=(50, 4)))
    lhs = rot.quaternion_to_matrix(rot.quaternion_multiply(qa, qb))
    rhs = rot.quaternion_to_matrix(qa) @ rot.quaternion_to_matrix(qb)
    np.testing.assert_allclose(lhs, rhs, atol=1e-14)
    ident = rot.quaternion_multiply(qa, rot.quaternion_conjugate(qa))
    np.testing.assert_allclose(ident, np.tile([1.0, 0, 0, 0], (50, 1)), atol=1e-15)
    # Active rotation of a vector: q (0, v) q* = (0, R v).
    v = rng.normal(size=(50, 3))
    pure = np.concatenate([np.zeros((50, 1)), v], axis=1)
    rotated = rot.quaternion_multiply(rot.quaternion_multiply(qa, pure), rot.quaternion_conjugate(qa))
    np.testing.assert_allclose(rotated[:, 1:], np.einsum("nij,nj->ni", rot.quaternion_to_matrix(qa), v), atol=1e-13)


def test_rotvec_closed_form_and_round_trip() -> None:
    np.testing.assert_allclose(rot.rotvec_to_matrix([0, 0, 0.3]), _rz(0.3), atol=1e-16)
    np.testing.assert_allclose(rot.rotvec_to_matrix([0, -2.0, 0]), _ry(-2.0), atol=1e-15)
    np.testing.assert_array_equal(rot.matrix_to_rotvec(np.eye(3)), np.zeros(3))
    rng = np.random.default_rng(RNG_SEED)
    axes = rng.normal(size=(400, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [rng.uniform(0, np.pi - 1e-6, 300), np.logspace(-12, -3, 50), np.pi - np.logspace(-12, -4, 50)]
    )
    phi = axes * angles[:, None]
    back = rot.matrix_to_rotvec(rot.rotvec_to_matrix(phi))
    # Absolute accuracy of the log map is limited by the matrix entries' round-off (~1e-16).
    np.testing.assert_allclose(back, phi, atol=1e-13)
    # Small angles keep relative accuracy.
    small = np.array([1e-12, -3e-12, 2e-12])
    np.testing.assert_allclose(rot.matrix_to_rotvec(rot.rotvec_to_matrix(small)), small, rtol=1e-6)
    R = _near_singular_rotations()
    np.testing.assert_allclose(rot.rotvec_to_matrix(rot.matrix_to_rotvec(R)), R, atol=3e-15)
    assert np.all(rot.rotation_angle(R) <= np.pi + 1e-15)


def test_rotvec_at_pi_gives_one_of_the_two_vectors() -> None:
    for n in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [0.6, 0.8, 0.0]):
        n = np.asarray(n, float)
        v = rot.matrix_to_rotvec(rot.rotvec_to_matrix(np.pi * n))
        assert min(np.linalg.norm(v - np.pi * n), np.linalg.norm(v + np.pi * n)) < 1e-14


def test_rotvec_quaternion_and_rpy_quaternion_consistency() -> None:
    rng = np.random.default_rng(RNG_SEED)
    phi = rng.normal(size=(100, 3))
    phi *= (rng.uniform(0, np.pi, 100) / np.linalg.norm(phi, axis=1))[:, None]
    np.testing.assert_allclose(
        rot.quaternion_to_matrix(rot.rotvec_to_quaternion(phi)), rot.rotvec_to_matrix(phi), atol=1e-14
    )
    np.testing.assert_allclose(rot.quaternion_to_rotvec(rot.rotvec_to_quaternion(phi)), phi, atol=1e-12)
    # q and -q give the same rotation vector.
    q = rot.rotvec_to_quaternion(phi)
    np.testing.assert_allclose(rot.quaternion_to_rotvec(-q), phi, atol=1e-12)
    rpy = rng.uniform(-1.5, 1.5, size=(100, 3))
    np.testing.assert_allclose(rot.quaternion_to_rpy(rot.rpy_to_quaternion(rpy)), rpy, atol=1e-12)


def test_skew_vee_and_pose_helpers() -> None:
    rng = np.random.default_rng(RNG_SEED)
    u, v = rng.normal(size=(2, 10, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", rot.skew(u), v), np.cross(u, v), atol=1e-15)
    np.testing.assert_allclose(rot.vee(rot.skew(u)), u)
    R = _random_rotations(rng, 10)
    p = rng.normal(size=(10, 3))
    T = rot.make_pose(R, p)
    assert T.shape == (10, 4, 4)
    np.testing.assert_array_equal(T[:, 3], np.tile([0, 0, 0, 1.0], (10, 1)))
    np.testing.assert_array_equal(rot.pose_rotation(T), R)
    np.testing.assert_array_equal(rot.pose_position(T), p)
    np.testing.assert_allclose(rot.invert_pose(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-14)
    # Broadcasting one rotation against many positions.
    assert rot.make_pose(np.eye(3), p).shape == (10, 4, 4)


@pytest.mark.parametrize(
    ("func", "arg"),
    [
        (rot.rpy_to_matrix, np.zeros(4)),
        (rot.rpy_to_matrix, [0.1, np.nan, 0.0]),
        (rot.matrix_to_rpy, np.eye(4)),
        (rot.matrix_to_quaternion, np.full((3, 3), np.inf)),
        (rot.quaternion_to_matrix, np.zeros(3)),
        (rot.quaternion_to_matrix, np.zeros(4)),
        (rot.quaternion_normalize, [1e-15, 0, 0, 0]),
        (rot.rotvec_to_matrix, [[0.0, 1.0]]),
        (rot.matrix_to_rotvec, [[np.nan] * 3] * 3),
        (rot.vee, np.zeros((2, 3))),
        (rot.pose_position, np.eye(3)),
        (rot.invert_pose, np.full((4, 4), np.nan)),
    ],
)
def test_bad_inputs_raise(func, arg) -> None:
    with pytest.raises(ValueError):
        func(arg)


def test_make_pose_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="p must have shape"):
        rot.make_pose(np.eye(3), np.zeros(4))
    with pytest.raises(ValueError, match="R must have shape"):
        rot.make_pose(np.eye(2), np.zeros(3))
