"""Tests of ur5_smfc.core.control on a closed-form 6-joint test arm (not the UR5).

The test arm has decoupled joints with configuration-dependent inertia
``m_i(q_i) = a_i (1 + b_i cos q_i)``, the Coriolis/centrifugal term of that inertia
``C_i qd_i = -a_i b_i sin(q_i) qd_i^2 / 2`` (from Lagrange's equations), pendulum gravity
``G_i = g_i sin q_i`` and friction (viscous plus smoothed Coulomb) that only the plant has.
The controller's nominal model scales M, C qd and G by fixed factors in [0.9, 1.1].
"""

from __future__ import annotations

import math
import numpy as np
import pytest

from ur5_smfc.core.control import (
    DEFAULT_PSI0_NM,
    DEFAULT_THETA0_NM_S_RAD,
    EmptyState,
    JointMeasurement,
    JointReference,
    PdLaw,
    PdParameters,
    SmcLaw,
    SmcParameters,
    SmfcLaw,
    SmfcParameters,
    SmfcState,
    UR5_MIN_DIAGONAL_INERTIA_KGM2,
    control_law_from_config,
    sliding_variable,
    tracking_errors,
)
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.fuzzy import default_partition, firing_strengths, log_spaced_sets, FuzzyPartition

DT = 1e-3
A = np.array([1.0, 1.5, 0.6, 0.05, 0.03, 0.02])  # inertia scale [kg m^2]
B = np.array([0.3, 0.2, 0.3, 0.1, 0.1, 0.0])
G = np.array([10.0, 20.0, 5.0, 1.0, 0.5, 0.2])  # gravity amplitude [N m]
COULOMB = np.array([2.0, 2.0, 1.5, 0.3, 0.2, 0.2])  # [N m]
VISCOUS = np.full(6, 0.5)  # [N m s/rad]
M_MIN = A * (1 - B)
THETA0 = tuple(0.5 * M_MIN / DT)  # same design rule as the UR5 defaults
PSI0 = tuple(COULOMB + 0.1 * G + 0.2)
#: Sampled switching of psi0 on the lightest inertia moves s by about 2 psi0 dt / m per
#: period; the error band is that over lambda, plus the lag of the tracking itself.
QUASI_SLIDING_BAND_RAD = 2 * np.array(PSI0) * DT / (M_MIN * 50.0) + 5e-5


class ClosedFormArm:
    """The closed-form arm; with scale factors it is the controller's nominal model."""

    def __init__(self, m_scale=np.ones(6), c_scale=np.ones(6), g_scale=np.ones(6)) -> None:
        self.m_scale, self.c_scale, self.g_scale = (np.asarray(x, float) for x in (m_scale, c_scale, g_scale))

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return np.diag(self.m_scale * A * (1 + B * np.cos(q)))

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return self.c_scale * (-0.5 * A * B * np.sin(q) * qd**2)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return self.g_scale * G * np.sin(q)


TRUE_ARM = ClosedFormArm()
NOMINAL = ClosedFormArm(
    m_scale=np.array([1.08, 0.93, 1.1, 0.9, 1.05, 0.95]),
    c_scale=np.array([0.92, 1.1, 0.95, 1.02, 0.9, 1.07]),
    g_scale=np.array([1.1, 0.9, 1.06, 0.94, 1.1, 0.91]),
)


def _accel(q: np.ndarray, qd: np.ndarray, tau: np.ndarray, friction: bool) -> np.ndarray:
    f = COULOMB * np.tanh(qd / 0.05) + VISCOUS * qd if friction else 0.0
    m = A * (1 + B * np.cos(q))
    return (tau - TRUE_ARM.coriolis(q, qd) - TRUE_ARM.gravity(q) - f) / m


def _plant_step(q: np.ndarray, qd: np.ndarray, tau: np.ndarray, friction: bool = True, substeps: int = 4):
    """RK4 over one period with the torque held (zero-order hold)."""
    h = DT / substeps
    for _ in range(substeps):
        k1q, k1v = qd, _accel(q, qd, tau, friction)
        k2q, k2v = qd + h / 2 * k1v, _accel(q + h / 2 * k1q, qd + h / 2 * k1v, tau, friction)
        k3q, k3v = qd + h / 2 * k2v, _accel(q + h / 2 * k2q, qd + h / 2 * k2v, tau, friction)
        k4q, k4v = qd + h * k3v, _accel(q + h * k3q, qd + h * k3v, tau, friction)
        q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return q, qd


Q0 = np.array([0.3, -0.6, 1.0, -1.2, 0.5, 0.2])
AMP = np.array([0.2, 0.1, 0.15, 0.2, 0.3, 0.25])
W = 1.0  # [rad/s]


def _reference(t: float, w: float = W) -> JointReference:
    return JointReference(Q0 + AMP * np.sin(w * t), AMP * w * np.cos(w * t), -AMP * w**2 * np.sin(w * t))


def _simulate(law, duration_s: float, q_start: np.ndarray | None = None, friction: bool = True):
    """Closed loop from rest; returns times, e, s (lambda = law's), tau and the final state."""
    n = int(round(duration_s / DT))
    q = Q0.copy() if q_start is None else q_start.copy()
    qd = _reference(0.0).qd.copy()
    state = law.initial_state()
    lam = getattr(law.params, "lambda_", 50.0)
    E, S, TAU = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    for k in range(n):
        ref = _reference(k * DT)
        tau, state = law.step(state, JointMeasurement(q, qd), ref, DT)
        E[k] = ref.q - q
        S[k] = (ref.qd - qd) + lam * E[k]
        TAU[k] = tau
        q, qd = _plant_step(q, qd, tau, friction)
    return np.arange(n) * DT, E, S, TAU, state


def _smfc(**kwargs) -> SmfcLaw:
    kw = {"psi0_nm": PSI0, "theta0_nm_s_rad": THETA0}
    kw.update(kwargs)
    return SmfcLaw(NOMINAL, SmfcParameters(**kw))


# --------------------------------------------------------------------------------------------
# the law, term by term


def test_errors_and_sliding_variable_follow_eq19_eq20() -> None:
    q, qd = np.arange(6.0), np.ones(6)
    ref = (q + 0.01, qd - 0.2, np.zeros(6))
    e, edot = tracking_errors((q, qd), ref)
    np.testing.assert_allclose(e, 0.01)
    np.testing.assert_allclose(edot, -0.2)
    np.testing.assert_allclose(sliding_variable(e, edot, 50.0), 0.3)


def test_smfc_torque_is_eq28_with_the_sign_of_s() -> None:
    rng = np.random.default_rng(28)
    law = _smfc(feedforward="paper")  # eq. (28) as printed (the default is "sliding")
    state = law.initial_state()
    # Make the consequents rule-dependent so that the fuzzy weighting matters.
    state = SmfcState(state.psi * rng.uniform(0.5, 1.5, state.psi.shape),
                      state.theta * rng.uniform(0.5, 1.5, state.theta.shape))
    for _ in range(20):
        q, qd = rng.normal(size=6), rng.normal(size=6)
        ref = (q + rng.normal(scale=1e-3, size=6), qd + rng.normal(scale=1e-2, size=6), rng.normal(size=6))
        t = law.terms(state, (q, qd), ref)
        e, edot = ref[0] - q, ref[1] - qd
        s = edot + 50.0 * e
        h = firing_strengths(e, edot, default_partition())
        expected = (
            NOMINAL.mass_matrix(q) @ ref[2] + NOMINAL.coriolis(q, qd) + NOMINAL.gravity(q)
            + (h * state.psi).sum(axis=1) * np.sign(s) + (h * state.theta).sum(axis=1) * s
        )
        np.testing.assert_allclose(t.tau, expected, rtol=1e-12, atol=1e-12)
        tau, _ = law.step(state, (q, qd), ref, DT)
        np.testing.assert_array_equal(tau, t.tau)
        # The robust terms push along s (e = q_d - q: s > 0 means the joint lags).
        assert np.all(t.tau_switching * s > 0) and np.all(t.tau_linear * s > 0)
    # The "sliding" variant adds exactly M_n lambda edot.
    sliding = _smfc(feedforward="sliding")
    ts = sliding.terms(state, (q, qd), ref)
    np.testing.assert_allclose(ts.tau - t.tau, NOMINAL.mass_matrix(q) @ (50.0 * edot), rtol=1e-12)


def test_saturation_switching_and_zero_s() -> None:
    law = _smfc(switching="saturation", boundary_layer_rad_s=0.1)
    st = law.initial_state()
    q = np.zeros(6)
    for s_val, frac in ((0.05, 0.5), (-0.02, -0.2), (0.3, 1.0), (-7.0, -1.0)):
        t = law.terms(st, (q, np.full(6, -s_val)), (q, np.zeros(6), np.zeros(6)))  # e = 0, s = edot
        np.testing.assert_allclose(t.s, s_val)
        np.testing.assert_allclose(t.tau_switching, np.array(PSI0) * frac, rtol=1e-12)
    # sgn(0) = 0: no switching torque exactly on the surface.
    t = _smfc().terms(st, (q, np.zeros(6)), (q, np.zeros(6), np.zeros(6)))
    np.testing.assert_array_equal(t.tau_switching, 0.0)


def test_initial_consequents_give_the_documented_gains_from_the_first_step() -> None:
    law = _smfc()
    st = law.initial_state()
    assert st.psi.shape == (6, 81) and st.theta.shape == (6, 81)
    t = law.terms(st, (Q0, np.zeros(6)), (Q0 + 1e-3, np.zeros(6), np.zeros(6)))
    np.testing.assert_allclose(np.abs(t.tau_switching), PSI0, rtol=1e-12)
    np.testing.assert_allclose(t.tau_linear, np.array(THETA0) * 0.05, rtol=1e-12)
    # UR5 defaults follow the documented rule.
    np.testing.assert_allclose(DEFAULT_THETA0_NM_S_RAD, 0.5 * np.array(UR5_MIN_DIAGONAL_INERTIA_KGM2) / 1e-3)
    assert SmfcParameters().psi0_nm == DEFAULT_PSI0_NM
    p = SmfcParameters()
    assert (p.lambda_, p.rho, p.gamma, p.delta) == (50.0, (0.1,) * 6, (0.1,) * 6, 0.01)  # Table 2
    assert p.psi_max_nm == tuple(2 * x for x in DEFAULT_PSI0_NM)


def test_step_is_pure() -> None:
    law = _smfc()
    st = law.initial_state()
    before = (st.psi.copy(), st.theta.copy())
    meas, ref = (Q0, np.zeros(6)), (Q0 + 2e-3, np.full(6, 0.01), np.zeros(6))
    tau1, st1 = law.step(st, meas, ref, DT)
    tau2, st2 = law.step(st, meas, ref, DT)
    np.testing.assert_array_equal(tau1, tau2)
    np.testing.assert_array_equal(st1.psi, st2.psi)
    np.testing.assert_array_equal(st.psi, before[0])
    np.testing.assert_array_equal(st.theta, before[1])
    assert not np.array_equal(st1.psi, st.psi)  # it did adapt
    with pytest.raises(ValueError):
        st1.psi[0, 0] = 1.0  # read-only


@pytest.mark.parametrize("law_factory", [_smfc, lambda: SmcLaw(NOMINAL), lambda: PdLaw(NOMINAL)])
def test_step_is_torque_then_update_bit_for_bit(law_factory) -> None:
    """The controller node sends ``torque`` before it runs ``update``; ``simulate`` calls
    ``step``: over a random run (fixed seed) both give identical torques and states."""
    law = law_factory()
    rng = np.random.default_rng(7)
    st_step = st_split = law.initial_state()
    for _ in range(200):
        q = Q0 + rng.normal(0.0, 1e-2, 6)
        meas = (q, rng.normal(0.0, 0.1, 6))
        ref = (q + rng.normal(0.0, 1e-3, 6), rng.normal(0.0, 0.1, 6), rng.normal(0.0, 1.0, 6))
        tau_step, st_step = law.step(st_step, meas, ref, DT)
        tau_split, pending = law.torque(st_split, meas, ref)
        st_split = law.update(st_split, pending, DT)
        np.testing.assert_array_equal(tau_step, tau_split)
        for a, b in zip(st_step, st_split):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="dt_s"):
        law.update(st_split, pending, 0.0)


# --------------------------------------------------------------------------------------------
# adaptation (eq. 44)


def test_adaptation_is_explicit_euler_of_eq44_with_closed_form() -> None:
    rho, gamma, delta, dt = 2.0, 3.0, 0.5, 0.01
    law = _smfc(rho=rho, gamma=gamma, delta=delta, psi_max_nm=math.inf, theta_max_nm_s_rad=math.inf)
    st = law.initial_state()
    meas, ref = (np.zeros(6), np.zeros(6)), (np.full(6, 4e-4), np.full(6, 0.03), np.zeros(6))  # constant s
    terms = law.terms(st, meas, ref)
    s = terms.s[:, None]
    n = 300
    for _ in range(n):
        _, st = law.step(st, meas, ref, dt)
    psi_inf = terms.h * np.abs(s) / delta
    theta_inf = terms.w * s**2 / delta
    psi0 = np.array(PSI0)[:, None]
    theta0 = np.array(THETA0)[:, None]
    np.testing.assert_allclose(st.psi, psi_inf + (1 - dt * rho * delta) ** n * (psi0 - psi_inf), rtol=1e-10)
    np.testing.assert_allclose(st.theta, theta_inf + (1 - dt * gamma * delta) ** n * (theta0 - theta_inf), rtol=1e-10)


def test_projection_bounds_the_consequents() -> None:
    law = _smfc(rho=1e3, gamma=1e5, delta=0.0, psi_max_nm=[p * 1.5 for p in PSI0], theta_max_nm_s_rad=1e3)
    st = law.initial_state()
    meas, ref = (np.zeros(6), np.zeros(6)), (np.full(6, 0.01), np.full(6, 0.5), np.zeros(6))
    for _ in range(200):
        _, st = law.step(st, meas, ref, DT)
    np.testing.assert_allclose(st.psi.max(axis=1), 1.5 * np.array(PSI0), rtol=1e-12)
    assert np.all(st.theta <= 1e3) and np.isclose(st.theta.max(), 1e3)


def test_delta_modification_keeps_adaptation_bounded_over_a_long_run() -> None:
    """A persistent disturbance (friction the weak switching term cannot cancel) keeps s
    away from zero. With delta = 0 the consequents drift without limit; with the
    delta-modification each stays below max(psi0, sup h|s| / delta) and stops growing."""
    dt = 2e-3
    period = 1000  # steps: a reference of period 2 s
    n = 6 * period
    results = {}
    for delta in (0.0, 2.0):
        law = _smfc(rho=20.0, gamma=20.0, delta=delta, psi0_nm=0.05, theta0_nm_s_rad=0.0,
                    psi_max_nm=math.inf, theta_max_nm_s_rad=math.inf, feedforward="paper")
        st = law.initial_state()
        q, qd = Q0.copy(), np.zeros(6)
        sup_hs = np.zeros((6, 81))
        sup_ws2 = np.zeros((6, 81))
        psi_sum = np.empty((n, 6))
        theta_sum = np.empty((n, 6))
        for k in range(n):
            terms = law.terms(st, (q, qd), _reference(k * dt, w=math.pi))  # step() = terms() + adapt()
            sup_hs = np.maximum(sup_hs, terms.h * np.abs(terms.s)[:, None])
            sup_ws2 = np.maximum(sup_ws2, terms.w * (terms.s**2)[:, None])
            st = law.adapt(st, terms, dt)
            q, qd = _plant_step(q, qd, terms.tau, substeps=4)
            psi_sum[k] = st.psi.sum(axis=1)
            theta_sum[k] = st.theta.sum(axis=1)
        results[delta] = (st, sup_hs, sup_ws2, psi_sum, theta_sum)
    st, sup_hs, sup_ws2, psi_sum, theta_sum = results[2.0]
    assert np.all(np.isfinite(st.psi)) and np.all(np.isfinite(st.theta))
    assert np.all(st.psi <= np.maximum(0.05, sup_hs / 2.0) + 1e-12)
    assert np.all(st.theta <= sup_ws2 / 2.0 + 1e-12)
    # No trend: the last period of the reference peaks no higher than the third.
    for hist in (psi_sum, theta_sum):
        assert np.all(hist[-period:].max(axis=0) < 1.05 * hist[2 * period : 3 * period].max(axis=0))
    st0, _, _, psi_sum0, theta_sum0 = results[0.0]
    # Without delta-modification the consequents keep growing.
    assert np.all(psi_sum0[-1] > 1.15 * psi_sum0[3 * period])
    assert np.all(theta_sum0[-1] > 1.02 * theta_sum0[3 * period])
    assert np.all(psi_sum0[-1] > 10 * psi_sum[-period:].max(axis=0))


# --------------------------------------------------------------------------------------------
# closed loops on the test arm


def test_smfc_tracks_from_an_initial_error_under_friction_and_model_error() -> None:
    q_start = Q0 + np.array([0.02, -0.03, 0.01, 0.05, -0.04, 0.03])
    t, E, S, TAU, st = _simulate(_smfc(), 3.0, q_start)
    late = t > 1.0
    assert np.all(np.abs(E[0]) > 0.009)
    assert np.all(np.abs(E[late]).max(axis=0) < QUASI_SLIDING_BAND_RAD)
    assert np.all(np.abs(S[late]).max(axis=0) < 0.05)
    # Much better than the error left by friction over the linear part alone.
    np.testing.assert_array_less(np.abs(E[late]).max(axis=0), COULOMB / (50 * np.array(THETA0)))
    assert np.all(np.isfinite(st.psi)) and np.all(np.isfinite(TAU))


def test_smfc_sliding_feedforward_drives_s_to_a_boundary() -> None:
    q_start = Q0 + 0.02
    t, E, S, _, _ = _simulate(_smfc(feedforward="sliding"), 2.0, q_start)
    late = t > 0.5
    assert np.all(np.abs(S[late]).max(axis=0) < 0.05)
    assert np.all(np.abs(E[late]).max(axis=0) < QUASI_SLIDING_BAND_RAD)


def test_classical_smc_reaches_its_boundary_layer_and_tracks() -> None:
    K = np.array(PSI0)
    phi = K / np.array(THETA0)
    law = SmcLaw(NOMINAL, SmcParameters(switching_gain_nm=tuple(K), boundary_layer_rad_s=tuple(phi),
                                        linear_gain_nm_s_rad=THETA0))
    t, E, S, _, st = _simulate(law, 2.0, Q0 + 0.02)
    assert st == EmptyState()
    late = t > 0.5
    # Inside the layer, the disturbance is balanced by a fraction of the switching gain.
    assert np.all(np.abs(S[late]).max(axis=0) < phi)
    assert np.all(np.abs(E[late]).max(axis=0) < 1e-3)
    # And s decays at the rate (K / phi + K_d) / m: after 0.1 s it is far below its start.
    assert np.all(np.abs(S[100]) < 0.1 * np.abs(S[0]))


def test_pd_with_gravity_compensation_converges() -> None:
    kd = np.array(THETA0)
    kp = 50.0 * kd
    law = PdLaw(NOMINAL, PdParameters(kp_nm_rad=tuple(kp), kd_nm_s_rad=tuple(kd)))
    # Regulation to a fixed set point: the error settles at the level the gravity model
    # error and friction allow, |e| <= (|dG| + F_c) / K_p.
    q_set = Q0
    q, qd = Q0 + 0.05, np.zeros(6)
    st = law.initial_state()
    for _ in range(2000):
        tau, st = law.step(st, (q, qd), (q_set, np.zeros(6), np.zeros(6)), DT)
        q, qd = _plant_step(q, qd, tau)
    dG = np.abs(NOMINAL.gravity(q_set) - TRUE_ARM.gravity(q_set))
    assert np.all(np.abs(q_set - q) <= (dG + COULOMB) / kp)
    assert np.all(np.abs(qd) < 1e-3)
    # Tracking a moving reference also converges (to a small lag).
    t, E, _, _, _ = _simulate(law, 2.0)
    assert np.all(np.abs(E[t > 1.0]).max(axis=0) < 3e-3)


def test_smfc_beats_pd_with_the_same_linear_part_under_friction() -> None:
    t, E_smfc, _, _, _ = _simulate(_smfc(), 2.0)
    kd = np.array(THETA0)
    _, E_pd, _, _, _ = _simulate(PdLaw(NOMINAL, PdParameters(kp_nm_rad=tuple(50 * kd), kd_nm_s_rad=tuple(kd))), 2.0)
    late = t > 1.0
    rms = lambda E: np.sqrt(np.mean(E[late] ** 2, axis=0))  # noqa: E731
    assert np.all(rms(E_smfc) < 0.5 * rms(E_pd))


# --------------------------------------------------------------------------------------------
# bad inputs and configurations


@pytest.mark.parametrize("law_factory", [_smfc, lambda: SmcLaw(NOMINAL), lambda: PdLaw(NOMINAL)])
def test_bad_inputs_raise(law_factory) -> None:
    law = law_factory()
    st = law.initial_state()
    good_m, good_r = (Q0, np.zeros(6)), (Q0, np.zeros(6), np.zeros(6))
    law.step(st, good_m, good_r, DT)
    bad_cases = [
        ((Q0[:5], np.zeros(6)), good_r, DT),
        ((Q0, np.full(6, np.nan)), good_r, DT),
        (good_m, (Q0, np.zeros(6)), DT),
        (good_m, (Q0, np.zeros(6), np.full(6, np.inf)), DT),
        (good_m, (Q0.reshape(2, 3), np.zeros(6), np.zeros(6)), DT),
        (Q0, good_r, DT),
        (good_m, good_r, 0.0),
        (good_m, good_r, float("nan")),
        (good_m, good_r, 5.0),
    ]
    for meas, ref, dt in bad_cases:
        with pytest.raises(ValueError):
            law.step(st, meas, ref, dt)
    with pytest.raises(ValueError, match="state"):
        law.step(("not", "a state"), good_m, good_r, DT)
    # the message names the faulty vector
    for meas, ref, name in (
        ((Q0, np.full(6, np.nan)), good_r, "qd must be finite"),
        (good_m, (Q0, np.zeros(6), np.full(6, np.inf)), "qdd_d must be finite"),
        (good_m, (Q0.reshape(2, 3), np.zeros(6), np.zeros(6)), r"q_d must have shape \(6,\)"),
        ((Q0[:5], np.zeros(6)), good_r, r"q must have shape \(6,\)"),
    ):
        with pytest.raises(ValueError, match=name):
            law.torque(st, meas, ref)


def test_smfc_rejects_a_state_of_the_wrong_size_and_bad_models() -> None:
    law = _smfc()
    with pytest.raises(ValueError, match="state shapes"):
        law.step(SmfcState(np.zeros((6, 80)), np.zeros((6, 81))), (Q0, np.zeros(6)), (Q0, np.zeros(6), np.zeros(6)), DT)

    class NoGravity:
        def mass_matrix(self, q):
            return np.eye(6)

        def coriolis(self, q, qd):
            return np.zeros(6)

    with pytest.raises(ConfigurationError, match="model"):
        SmfcLaw(NoGravity())  # type: ignore[arg-type]

    class WrongShapes(ClosedFormArm):
        def gravity(self, q):
            return np.zeros(5)

    with pytest.raises(ValueError, match="nominal model"):
        SmfcLaw(WrongShapes()).step(law.initial_state(), (Q0, np.zeros(6)), (Q0, np.zeros(6), np.zeros(6)), DT)


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"lambda_": 0.0}, "lambda_"),
        ({"lambda_": float("nan")}, "lambda_"),
        ({"rho": -0.1}, "rho"),
        ({"gamma": [0.1] * 5}, "gamma"),
        ({"gamma": "0.1"}, "gamma"),
        ({"delta": True}, "delta"),
        ({"psi0_nm": [1, 1, 1, 1, 1, -1]}, "psi0_nm"),
        ({"theta0_nm_s_rad": float("inf")}, "theta0_nm_s_rad"),
        ({"switching": "tanh"}, "switching"),
        ({"boundary_layer_rad_s": 0.0}, "boundary_layer_rad_s"),
        ({"feedforward": "full"}, "feedforward"),
        ({"psi_max_nm": 0.1}, "psi_max_nm"),
        ({"theta_max_nm_s_rad": [1.0] * 6}, "theta_max_nm_s_rad"),
        ({"partition_linear": {"kind": "log_spaced"}}, "partition_linear"),
    ],
)
def test_smfc_parameter_validation(kwargs: dict, key: str) -> None:
    with pytest.raises(ConfigurationError) as info:
        SmfcParameters(**kwargs)
    assert info.value.key == key


def test_baseline_parameter_validation() -> None:
    for cls, kwargs, key in (
        (SmcParameters, {"switching_gain_nm": -1.0}, "switching_gain_nm"),
        (SmcParameters, {"boundary_layer_rad_s": [0.1] * 6 + [0.1]}, "boundary_layer_rad_s"),
        (SmcParameters, {"linear_gain_nm_s_rad": np.nan}, "linear_gain_nm_s_rad"),
        (PdParameters, {"kp_nm_rad": -1.0}, "kp_nm_rad"),
        (PdParameters, {"kd_nm_s_rad": [1.0, 2.0]}, "kd_nm_s_rad"),
    ):
        with pytest.raises(ConfigurationError) as info:
            cls(**kwargs)
        assert info.value.key == key


def test_control_law_from_config_builds_each_law() -> None:
    smfc = control_law_from_config({"law": "smfc"}, NOMINAL)
    assert isinstance(smfc, SmfcLaw) and smfc.params == SmfcParameters()
    cfg = {"law": "smfc", "lambda": 20, "rho": [0.2] * 6, "gamma": 0.3, "delta": 0.02, "psi0_nm": 1.0,
           "theta0_nm_s_rad": THETA0, "psi_max_nm": 5.0, "theta_max_nm_s_rad": math.inf, "switching": "saturation",
           "boundary_layer_rad_s": 0.05, "feedforward": "sliding",
           "fuzzy_switching": {"kind": "log_spaced", "sets_per_side": 2},
           "fuzzy_linear": {"kind": "explicit", "e_centres_rad": [0.0], "e_widths_rad": [1.0],
                            "edot_centres_rad_s": [0.0], "edot_widths_rad_s": [1.0]}}
    law = control_law_from_config(cfg, NOMINAL)
    p = law.params
    assert p.lambda_ == 20.0 and p.rho == (0.2,) * 6 and p.gamma == (0.3,) * 6 and p.psi_max_nm == (5.0,) * 6
    assert p.partition_switching.n_rules == 25 and p.partition_linear.n_rules == 1
    ce, _ = log_spaced_sets(1e-5 * 20, 1e-2 * 20, 2)
    assert p.partition_switching.edot_centres_rad_s == ce  # edot sets scale with lambda
    st = law.initial_state()
    assert st.psi.shape == (6, 25) and st.theta.shape == (6, 1)
    law.step(st, (Q0, np.zeros(6)), (Q0, np.zeros(6), np.zeros(6)), DT)
    smc = control_law_from_config({"law": "smc", "lambda": 30.0, "switching_gain_nm": [1, 2, 3, 4, 5, 6]}, NOMINAL)
    assert isinstance(smc, SmcLaw) and smc.params.switching_gain_nm == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    pd = control_law_from_config({"law": "pd", "kp_nm_rad": 100.0}, NOMINAL)
    assert isinstance(pd, PdLaw) and pd.params.kp_nm_rad == (100.0,) * 6
    assert pd.params.kd_nm_s_rad == PdParameters().kd_nm_s_rad
    assert {smfc.name, smc.name, pd.name} == {"smfc", "smc", "pd"}


@pytest.mark.parametrize(
    ("config", "key"),
    [
        ("smfc", "controller"),
        ({"lambda": 50.0}, "controller.law"),
        ({"law": "lqr"}, "controller.law"),
        ({"law": "smfc", "lambda_": 50.0}, "controller.lambda_"),
        ({"law": "smfc", "lambda": -1.0}, "controller.lambda"),
        ({"law": "smfc", "rho": [0.1, 0.1]}, "controller.rho"),
        ({"law": "smfc", "switching": 1}, "controller.switching"),
        ({"law": "smfc", "fuzzy_switching": {"kind": "log_spaced", "sets_per_side": 0}},
         "controller.fuzzy_switching.sets_per_side"),
        ({"law": "smfc", "fuzzy_linear": {"kind": "grid"}}, "controller.fuzzy_linear.kind"),
        ({"law": "smc", "kp_nm_rad": 1.0}, "controller.kp_nm_rad"),
        ({"law": "smc", "boundary_layer_rad_s": -0.1}, "controller.boundary_layer_rad_s"),
        ({"law": "pd", "lambda": 50.0}, "controller.lambda"),
        ({"law": "pd", "kd_nm_s_rad": [1.0] * 7}, "controller.kd_nm_s_rad"),
    ],
)
def test_control_config_errors_name_the_key(config, key: str) -> None:
    with pytest.raises(ConfigurationError) as info:
        control_law_from_config(config, NOMINAL)
    assert info.value.key == key
    assert info.value.allowed


def test_partitions_other_than_default_are_used() -> None:
    coarse = FuzzyPartition((-1e-3, 0.0, 1e-3), (5e-4, 5e-4, 5e-4), (0.0,), (1.0,))
    law = _smfc(partition_switching=coarse)
    st = law.initial_state()
    assert st.psi.shape == (6, 3) and st.theta.shape == (6, 81)
    t = law.terms(st, (Q0, np.zeros(6)), (Q0 + 1e-3, np.zeros(6), np.zeros(6)))
    np.testing.assert_allclose(t.h, firing_strengths(np.full(6, 1e-3), np.zeros(6), coarse))
    np.testing.assert_allclose(t.w, firing_strengths(np.full(6, 1e-3), np.zeros(6), default_partition()))


def test_hold_torque_is_gravity_compensation_with_damping() -> None:
    from ur5_smfc.core.control import hold_torque
    from ur5_smfc.core.model import NominalModel, Ur5Model
    from ur5_smfc.core.robot import robot_parameters

    nominal = NominalModel(Ur5Model(robot_parameters("paper")), seed=1)
    q, qd = np.full(6, 0.3), np.array([0.1, -0.2, 0.0, 0.4, 0.0, -1.0])
    np.testing.assert_allclose(hold_torque(nominal, q, qd, 5.0), nominal.gravity(q) - 5.0 * qd)
    np.testing.assert_array_equal(hold_torque(nominal, q, np.zeros(6), 5.0), nominal.gravity(q))
