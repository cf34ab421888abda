"""Tests of ur5_smfc.core.joint_reference against closed-form references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.joint_reference import (
    InvalidJointSampleError,
    JointReference,
    JointReferenceDifferentiator,
    JointReferenceState,
)

DT = 1e-3
A = np.array([0.1, -1.2, 0.8, -1.5, 0.4, 0.0])
B = np.array([0.3, -0.2, 0.05, 0.0, 1.0, -0.7])  # [rad/s]
C = np.array([-0.4, 0.25, 0.1, 0.6, -1.5, 2.0])  # [rad/s^2] / 2


def _run(diff: JointReferenceDifferentiator, samples: np.ndarray) -> list[JointReference]:
    state = diff.initial_state()
    out = []
    for q in samples:
        ref, state = diff.update(state, q)
        out.append(ref)
    return out


def test_quadratic_is_differentiated_exactly_from_the_third_sample() -> None:
    t = np.arange(50) * DT + 0.3
    q = A + B * t[:, None] + C * t[:, None] ** 2
    refs = _run(JointReferenceDifferentiator(DT), q)
    np.testing.assert_array_equal(refs[0].qd, np.zeros(6))
    np.testing.assert_array_equal(refs[0].qdd, np.zeros(6))
    # Second sample: two-point difference, the exact mean velocity over the step, no acceleration.
    np.testing.assert_allclose(refs[1].qd, B + C * (t[0] + t[1]), rtol=0, atol=2e-9)
    np.testing.assert_array_equal(refs[1].qdd, np.zeros(6))
    for k in range(2, len(t)):
        np.testing.assert_array_equal(refs[k].q, q[k])
        np.testing.assert_allclose(refs[k].qd, B + 2 * C * t[k], rtol=0, atol=5e-9)  # round-off only
        np.testing.assert_allclose(refs[k].qdd, 2 * C, rtol=0, atol=5e-6)  # 4 eps |q| / dt^2


@pytest.mark.parametrize("dt", [1e-3, 2e-3, 8e-3])
def test_sine_errors_follow_the_truncation_terms(dt: float) -> None:
    """Backward differences: qd error -(dt^2/3) q''', qdd error -dt q''' to leading order."""
    w, amp = 1.26, np.array([0.5, 0.2, 0.3, 0.1, 0.4, 0.25])
    t = np.arange(400) * dt
    q = amp * np.sin(w * t[:, None])
    refs = _run(JointReferenceDifferentiator(dt), q)
    for k in range(2, len(t)):
        third = -amp * w**3 * np.cos(w * t[k])
        qd_exact = amp * w * np.cos(w * t[k])
        qdd_exact = -amp * w**2 * np.sin(w * t[k])
        np.testing.assert_allclose(refs[k].qd - qd_exact, -(dt**2) / 3 * third, rtol=0, atol=dt**3 * 3 + 1e-9)
        np.testing.assert_allclose(refs[k].qdd - qdd_exact, -dt * third, rtol=0, atol=dt**2 * 3 + 1e-6)


def test_pure_step_with_explicit_state() -> None:
    diff = JointReferenceDifferentiator(DT)
    s0 = diff.initial_state()
    r1, s1 = diff.update(s0, A)
    r2, s2 = diff.update(s1, A + 1e-3)
    # The old state is untouched: updating it again gives the same answer (no hidden state).
    r2_again, s2_again = diff.update(s1, A + 1e-3)
    np.testing.assert_array_equal(r2.qd, r2_again.qd)
    assert s0.samples == 0 and s1.samples == 1 and s2.samples == 2 and s2_again.samples == 2
    assert s1.previous is not None and s1.before_previous is None
    np.testing.assert_array_equal(s2.before_previous, s1.previous)
    # Samples stored in the state cannot be changed from outside.
    source = A.copy()
    _, s = diff.update(s0, source)
    source[0] = 99.0
    assert s.previous is not None and s.previous[0] == A[0]
    with pytest.raises(ValueError):
        s.previous[0] = 1.0  # read-only


def test_identical_inputs_give_bit_identical_outputs() -> None:
    rng = np.random.default_rng(7)
    q = np.cumsum(rng.normal(scale=1e-3, size=(100, 6)), axis=0)
    a = _run(JointReferenceDifferentiator(DT), q)
    b = _run(JointReferenceDifferentiator(DT), q)
    for ra, rb in zip(a, b):
        for x, y in zip(ra, rb):
            np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf, True, "1e-3"])
def test_bad_period_is_refused(dt) -> None:
    with pytest.raises(ConfigurationError, match="dt_s"):
        JointReferenceDifferentiator(dt)


@pytest.mark.parametrize(
    ("sample", "message"),
    [(np.zeros(5), r"shape \(6,\)"), (np.zeros((2, 6)), r"shape \(6,\)"), ([0, 0, 0, np.nan, 0, 0], "NaN"),
     ([0, 0, 0, 0, 0, -np.inf], "NaN"), (["x"] * 6, "not an array of numbers")],
)
def test_bad_sample_is_refused_and_state_kept(sample, message: str) -> None:
    diff = JointReferenceDifferentiator(DT)
    _, state = diff.update(diff.initial_state(), A)
    with pytest.raises(InvalidJointSampleError, match=message):
        diff.update(state, sample)
    ref, _ = diff.update(state, A + B * DT)
    np.testing.assert_allclose(ref.qd, B, atol=1e-9)


def test_wrong_state_type_is_refused() -> None:
    with pytest.raises(TypeError, match="JointReferenceState"):
        JointReferenceDifferentiator(DT).update(None, A)  # type: ignore[arg-type]
    assert isinstance(JointReferenceDifferentiator.initial_state(), JointReferenceState)
