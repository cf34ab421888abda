"""Tests of ur5_smfc.core.metrics against closed forms."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ur5_smfc.core.metrics import (
    TrackingMetrics,
    orientation_error,
    orientation_errors,
    position_error,
    rotation_angles,
    tracking_metrics,
)
from ur5_smfc.core.rotations import (
    matrix_to_quaternion,
    quaternion_multiply,
    quaternion_to_matrix,
    rotvec_to_matrix,
    rotvec_to_quaternion,
)

SEED = 4849


def _random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return quaternion_to_matrix(q)


def test_position_error_is_the_mean_of_norms() -> None:
    pd = np.zeros((4, 3))
    pa = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 2.0, 2.0]])
    assert position_error(pd, pa) == pytest.approx((5 + 1 + 0 + 3) / 4, rel=1e-15)
    # Mean of norms, not norm of the mean: opposite errors do not cancel.
    assert position_error(np.zeros((2, 3)), [[1e-4, 0, 0], [-1e-4, 0, 0]]) == pytest.approx(1e-4)


@pytest.mark.parametrize("angle", [0.0, 1e-6, 2e-4, 0.3, 1.5, 3.0, math.pi])
def test_constant_rotation_error_gives_two_sin_quarter_angle(angle: float) -> None:
    rng = np.random.default_rng(SEED)
    R_actual = _random_rotations(rng, 30)
    axis = np.array([0.2, -0.5, 0.84])
    axis /= np.linalg.norm(axis)
    R_err = rotvec_to_matrix(angle * axis)
    R_desired = R_err @ R_actual  # q_d = q_err q_r
    expected = 2 * math.sin(angle / 4)
    assert orientation_error(R_desired, R_actual) == pytest.approx(expected, rel=1e-9, abs=1e-15)
    np.testing.assert_allclose(rotation_angles(R_desired, R_actual), angle, atol=1e-9)
    # The same with quaternions of either sign, and with mixed forms.
    qd = matrix_to_quaternion(R_desired) * rng.choice([-1.0, 1.0], (30, 1))
    qa = matrix_to_quaternion(R_actual) * rng.choice([-1.0, 1.0], (30, 1))
    assert orientation_error(qd, qa) == pytest.approx(expected, rel=1e-9, abs=1e-15)
    assert orientation_error(qd, R_actual) == pytest.approx(expected, rel=1e-9, abs=1e-15)


def test_orientation_error_literal_eq49_with_known_quaternions() -> None:
    # q_d = rotation of 0.2 rad about z; q_r = identity given as -1 (same rotation).
    qd = rotvec_to_quaternion([[0.0, 0.0, 0.2]])
    qr = np.array([[-1.0, 0.0, 0.0, 0.0]])
    e = quaternion_multiply(qd, qr * np.array([1, -1, -1, -1]))  # raw product has w < 0
    assert e[0, 0] < 0
    np.testing.assert_allclose(orientation_errors(qd, qr), [np.hypot(np.cos(0.1) - 1, np.sin(0.1))], rtol=1e-14)
    # Non-unit quaternions are normalized.
    assert orientation_error(3 * qd, 0.5 * qr) == pytest.approx(orientation_error(qd, qr), rel=1e-14)


def test_tracking_metrics_closed_form() -> None:
    n = 10
    pd = np.zeros((n, 3))
    pa = np.tile([0.0, 3e-4, 4e-4], (n, 1))
    pa[-1] = [0.0, 0.0, 1e-2]
    Rd = np.tile(np.eye(3), (n, 1, 1))
    Ra = np.tile(rotvec_to_matrix([0.0, 0.0, 0.01]), (n, 1, 1))
    qd = np.zeros((n, 6))
    qa = np.zeros((n, 6))
    qa[:, 0] = np.where(np.arange(n) % 2 == 0, 1e-3, -1e-3)
    qa[3, 5] = 0.02
    limits = np.array([150, 150, 150, 28, 28, 28.0])
    tau = np.zeros((n, 6))
    tau[:, 1] = 3.0
    tau[:2, 0] = 150.0  # clipped torque sitting at the limit
    tau[5, 4] = -30.0  # commanded beyond the limit
    tau[5, 0] = 149.9
    m = tracking_metrics(pd, pa, Rd, Ra, qd, qa, tau, limits)
    assert isinstance(m, TrackingMetrics)
    assert m.n_samples == n
    assert m.position_error_m == pytest.approx((9 * 5e-4 + 1e-2) / n, rel=1e-12)
    assert m.position_error_max_m == pytest.approx(1e-2)
    assert m.orientation_error == pytest.approx(2 * math.sin(0.01 / 4), rel=1e-9)
    assert m.rotation_angle_mean_rad == pytest.approx(0.01, rel=1e-9)
    np.testing.assert_allclose(m.joint_error_rms_rad, [1e-3, 0, 0, 0, 0, 0.02 / math.sqrt(n)], rtol=1e-12)
    np.testing.assert_allclose(m.joint_error_max_rad, [1e-3, 0, 0, 0, 0, 0.02], rtol=1e-12)
    np.testing.assert_allclose(m.torque_rms_nm[1], 3.0)
    np.testing.assert_allclose(m.torque_rms_nm[0], math.sqrt((2 * 150**2 + 149.9**2) / n))
    np.testing.assert_allclose(m.saturation_fraction, [0.2, 0, 0, 0, 0.1, 0])
    assert m.saturation_fraction_any == pytest.approx(0.3)
    d = m.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert isinstance(d["joint_error_rms_rad"], list) and len(d["saturation_fraction"]) == 6
    assert all(isinstance(v, (int, float, list)) for v in d.values())


def _good_inputs() -> dict:
    n = 5
    return {
        "p_desired": np.zeros((n, 3)), "p_actual": np.zeros((n, 3)),
        "orientation_desired": np.tile([1.0, 0, 0, 0], (n, 1)), "orientation_actual": np.tile(np.eye(3), (n, 1, 1)),
        "q_desired": np.zeros((n, 6)), "q_actual": np.zeros((n, 6)), "tau": np.zeros((n, 6)),
        "torque_limits_nm": [150, 150, 150, 28, 28, 28],
    }


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("p_desired", np.zeros((5, 2))),
        ("p_actual", np.zeros((4, 3))),
        ("p_actual", np.full((5, 3), np.nan)),
        ("orientation_desired", np.zeros((5, 3))),
        ("orientation_desired", np.zeros((5, 4))),
        ("orientation_actual", np.tile(np.eye(3), (4, 1, 1))),
        ("q_desired", np.zeros(5)),
        ("q_actual", np.zeros((5, 5))),
        ("tau", np.full((5, 6), np.inf)),
        ("tau", np.zeros((6, 6))),
        ("torque_limits_nm", [150, 150, 150, 28, 28]),
        ("torque_limits_nm", [150, 150, 150, 28, 28, 0]),
    ],
)
def test_bad_inputs_raise(key: str, value) -> None:
    args = _good_inputs()
    tracking_metrics(**args)  # the baseline is valid
    args[key] = value
    with pytest.raises(ValueError):
        tracking_metrics(**args)


def test_empty_inputs_raise() -> None:
    with pytest.raises(ValueError, match="N >= 1"):
        position_error(np.zeros((0, 3)), np.zeros((0, 3)))
    with pytest.raises(ValueError):
        orientation_error(np.zeros((0, 4)), np.zeros((0, 4)))
