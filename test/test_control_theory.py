"""Each control law against what its theory says, on the UR5 model (not a test arm).

- Exact model, no friction, the paper's trajectory 1 through the whole in-process loop
  (trajectory, EKF IK, law, plant): the SMFC's sliding variable stays in the quasi-sliding
  band of its sampled switching, the SMC's in its boundary layer, and the PD's error is the
  quasi-static one of PD with gravity compensation.
- A step (the arm at rest 0.02 rad off a fixed reference): s reaches its band (SMFC) or
  boundary layer (SMC) within the finite-time bound of eq. (43).
- The delta-modification of eq. (44) bounds the adapted consequents; without it they drift.
- The default gains obey the design rules documented in ``ur5_smfc.core.control``.

Eq. (43) with the inertia. With the exact model and the sliding feedforward
``M_n (qdd_d + lambda edot)``, the plant and eq. (28) give ``M sdot = -u`` with
``u_i = psi_i sgn(s_i) + theta_i s_i`` (SMFC; SMC: ``K_i sat(s_i / phi_i) + K_d s_i``). For
``V = s^T M s / 2``: ``Vdot = -s^T u + s^T Mdot s / 2 <= -eta ||s||_1``, with
``eta = min_i psi_i (1 - eps)`` and ``eps`` the largest ratio ``|s^T Mdot s| / (2 psi ||s||_1)``
along the run (measured here, a few per cent; eq. 38 of the paper assumes it away). As
``||s||_1 >= ||s||_2 >= sqrt(2 V / lambda_max(M))``, ``sqrt(V)`` falls at least at the rate
``eta / sqrt(2 lambda_max)``: s reaches zero before ``t_max = sqrt(2 lambda_max V(0)) / eta
<= lambda_max sum_i |s_i(0)| / eta``, which is eq. (43) (printed for M = I). Sampled at
1 kHz, "zero" is the quasi-sliding band: one period of switching moves s by
``dt M^-1 psi`` (in magnitude, row sums of ``|M^-1|``), so ``|s_i| <= B_i = 2 dt (|M^-1| psi)_i``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

from ur5_smfc.core.control import (
    DEFAULT_PSI0_NM,
    DEFAULT_THETA0_NM_S_RAD,
    PdParameters,
    SmcLaw,
    SmcParameters,
    SmfcLaw,
    SmfcParameters,
    control_law_from_config,
)
from ur5_smfc.core.experiment import build_experiment, experiment_from_dict
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.plant import PlantConfig, PlantState, Ur5Plant
from ur5_smfc.core.robot import robot_parameters
from ur5_smfc.core.simulation import initial_joint_positions, simulate

DT = 1e-3
LAMBDA = 50.0
MODEL = Ur5Model(robot_parameters("paper"))
PSI0 = np.array(DEFAULT_PSI0_NM)


def _quasi_sliding_band(masses: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """B_i = 2 dt max over the run of (|M^-1| psi)_i [rad/s] (module docstring)."""
    return 2 * DT * np.max([np.abs(np.linalg.inv(M)) @ psi for M in masses], axis=0)


@lru_cache(maxsize=None)
def _exact_trajectory_1(law: str, duration_s: float = 0.6):
    """The in-process loop on trajectory 1, exact controller model, no friction."""
    config = experiment_from_dict({
        "trajectory": {"kind": "paper_1", "duration_s": duration_s},
        "controller": {"law": law},
        "uncertainty": {"seed": 0, "max_relative_error": 0.0},
        "plant": {"friction": "none"},
    })
    result = simulate(config)
    e = result.q_ref - result.q
    s = (result.qd_ref - result.qd) + LAMBDA * e
    masses = np.array([MODEL.mass_matrix(q) for q in result.q])
    return result, e, s, masses


# --------------------------------------------------------------------------------------------
# trajectory 1, exact model, no friction


def test_smfc_exact_model_tracks_trajectory_1_in_its_quasi_sliding_band() -> None:
    result, e, s, masses = _exact_trajectory_1("smfc")
    band = _quasi_sliding_band(masses, PSI0)
    # The reference starts moving while the arm is at rest: s(1 ms) = qd_d ~ 0.14 rad/s,
    # reached well within eq. (43)'s bound (0.2 s is generous: about 20 ms here).
    late = result.t > 0.2
    assert np.abs(s[1]).max() > 0.1
    assert np.all(np.abs(s[late]).max(axis=0) <= band)
    # On the surface, e obeys edot = -lambda e + s: |e| <= sup |s| / lambda.
    assert np.all(np.abs(e[late]).max(axis=0) <= band / LAMBDA)
    # And the switching chatters about zero, so e is far smaller still.
    assert np.abs(e[late]).max() < 1e-6


def test_smc_exact_model_tracks_trajectory_1_inside_its_boundary_layer() -> None:
    result, e, s, _ = _exact_trajectory_1("smc")
    phi = np.array(SmcParameters().boundary_layer_rad_s)
    late = result.t > 0.2
    assert np.all(np.abs(s[late]).max(axis=0) <= phi)
    assert np.all(np.abs(e[late]).max(axis=0) <= phi / LAMBDA)
    # Inside the layer the loop is linear, M sdot = -(K / phi + K_d) s: s decays to the
    # reference's differentiation error, orders of magnitude inside the layer.
    assert np.all(np.abs(s[late]).max(axis=0) < 1e-3 * phi)


def test_pd_exact_model_error_is_the_quasi_static_error_of_its_theory() -> None:
    """With exact gravity compensation, PD gives ``M e_ddot + (C + K_d) edot + K_p e =
    M qdd_d + C(q, qd) qd_d``: once the transient has died, e = K_p^-1 (M qdd_d + C qd_d)
    up to terms of order K_d / K_p = 1 / lambda times its rate."""
    result, e, _, masses = _exact_trajectory_1("pd")
    kp = np.array(PdParameters().kp_nm_rad)
    w = np.array([
        M @ qdd + MODEL.coriolis_matrix(q, qd) @ qd_ref
        for M, q, qd, qdd, qd_ref in zip(masses, result.q, result.qd, result.qdd_ref, result.qd_ref)
    ])
    predicted = w / kp
    late = result.t > 0.4
    assert np.abs(e[late]).max() > 1e-7  # PD does leave an error
    np.testing.assert_array_less(
        np.abs(e[late] - predicted[late]).max(axis=0), 0.05 * np.abs(predicted[late]).max(axis=0) + 2e-8
    )


def test_the_three_laws_see_the_same_reference_and_rank_as_their_theory_says() -> None:
    runs = {law: _exact_trajectory_1(law) for law in ("pd", "smc", "smfc")}
    q_ref = runs["smfc"][0].q_ref
    for law in ("pd", "smc"):
        np.testing.assert_array_equal(runs[law][0].q_ref, q_ref)  # the IK does not depend on the law
    late = runs["pd"][0].t > 0.4
    worst = {law: np.abs(r[1][late]).max() for law, r in runs.items()}
    # PD's error is set by its stiffness; SMC and SMFC cancel the (exact) model terms.
    assert worst["smc"] < worst["pd"] and worst["smfc"] < worst["pd"]


# --------------------------------------------------------------------------------------------
# step: finite-time reaching, eq. (43)


Q_SET = np.array([0.3, -1.2, 1.0, -1.4, -1.5, 0.2])
STEP_RAD = 0.02


def _step_response(law, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The arm at rest STEP_RAD below Q_SET on every joint, no friction; (s, M) per step."""
    plant = Ur5Plant(MODEL, PlantConfig(dt_s=DT), MODEL.params.friction.with_model("none"))
    state = PlantState.at_rest(Q_SET - STEP_RAD)
    law_state = law.initial_state()
    zeros = np.zeros(6)
    s = np.empty((n_steps, 6))
    masses = np.empty((n_steps, 6, 6))
    for k in range(n_steps):
        s[k] = -state.qd + LAMBDA * (Q_SET - state.q)
        masses[k] = MODEL.mass_matrix(state.q)
        tau, law_state = law.step(law_state, (state.q, state.qd), (Q_SET, zeros, zeros), DT)
        state = plant.step(state, tau).state
    return s, masses


def _eq43_bound(s: np.ndarray, masses: np.ndarray, gain: float) -> tuple[float, float, float]:
    """(t_max = sqrt(2 lambda_max V(0)) / eta, its eq. (43) form, eps) (module docstring)."""
    m_dot = np.gradient(masses, DT, axis=0)
    ratio = np.abs(np.einsum("ki,kij,kj->k", s, m_dot, s)) / (2 * gain * np.abs(s).sum(axis=1) + 1e-300)
    eps = float(ratio.max())
    lam_max = max(float(np.linalg.eigvalsh(M).max()) for M in masses)
    v0 = 0.5 * s[0] @ masses[0] @ s[0]
    eta = gain * (1 - eps)
    return math.sqrt(2 * lam_max * v0) / eta, lam_max * float(np.abs(s[0]).sum()) / eta, eps


def _first_time_inside(s: np.ndarray, bound: np.ndarray) -> float:
    inside = np.all(np.abs(s) <= bound, axis=1)
    assert inside.any(), "never reached"
    return float(np.argmax(inside)) * DT


@pytest.mark.parametrize("theta0", [0.0, None], ids=["switching only", "default linear part"])
def test_smfc_sliding_variable_reaches_its_band_within_the_eq43_bound(theta0) -> None:
    psi = 3.0
    params = {"psi0_nm": psi, "feedforward": "sliding"}
    if theta0 is not None:
        params["theta0_nm_s_rad"] = theta0
    s, masses = _step_response(SmfcLaw(MODEL, SmfcParameters(**params)), 1600)
    t_max, t_eq43, eps = _eq43_bound(s, masses, psi)
    band = _quasi_sliding_band(masses, np.full(6, psi))
    t_reach = _first_time_inside(s, band)
    assert eps < 0.1
    assert t_reach <= t_max <= t_eq43
    if theta0 == 0.0:
        # The switching alone: the bound is within a factor 2 of the reaching time (it is
        # not vacuous), and s then stays at the band (chattering of the coupled joints
        # moves it by up to half a band more).
        assert t_reach > 0.5 * t_max
        k = int(round(t_reach / DT))
        assert np.all(np.abs(s[k:]) <= 1.5 * band)
    else:
        # The linear part only speeds the reaching up (Vdot gains -theta s^2).
        assert t_reach < 0.2 * t_max


def test_smc_sliding_variable_reaches_its_boundary_layer_within_the_eq43_bound() -> None:
    K, phi = 3.0, 0.05  # phi: K / phi dt / m_min < 1 on the lightest (wrist) joints
    law = SmcLaw(MODEL, SmcParameters(switching_gain_nm=K, boundary_layer_rad_s=phi, linear_gain_nm_s_rad=0.0))
    s, masses = _step_response(law, 1600)
    t_max, t_eq43, eps = _eq43_bound(s, masses, K)
    t_reach = _first_time_inside(s, np.full(6, phi))
    assert eps < 0.1
    assert 0.5 * t_max < t_reach <= t_max <= t_eq43
    # The layer is invariant: once in, s stays in.
    k = int(round(t_reach / DT))
    assert np.all(np.abs(s[k:]) <= phi)


# --------------------------------------------------------------------------------------------
# adaptation, eq. (44)


def _adapt_on_the_ur5(delta: float, n_steps: int = 600):
    """Fast adaptation (rho = gamma = 50) on trajectory 1 with friction and model error,
    projection off; returns the consequents at every step and the running sup of h |s|,
    w s^2."""
    config = experiment_from_dict({
        "trajectory": {"kind": "paper_1", "duration_s": (n_steps - 1) * DT},
        "controller": {"law": "smfc", "rho": 50.0, "gamma": 50.0, "delta": delta,
                       "psi_max_nm": math.inf, "theta_max_nm_s_rad": math.inf},
        "uncertainty": {"seed": 3},
    })
    exp = build_experiment(config)
    law: SmfcLaw = exp.law
    stream = exp.reference_stream()
    stream_state = stream.initial_state()
    state = PlantState.at_rest(initial_joint_positions(exp))
    ls = law.initial_state()
    psi0, theta0 = ls.psi.copy(), ls.theta.copy()
    psi, theta = np.empty((n_steps,) + psi0.shape), np.empty((n_steps,) + theta0.shape)
    sup_hs, sup_ws2 = np.zeros_like(psi), np.zeros_like(theta)
    run_hs, run_ws2 = np.zeros_like(psi0), np.zeros_like(theta0)
    for k in range(n_steps):
        pose = exp.trajectory.sample(k * DT).pose
        ref_step, stream_state = stream.step(stream_state, pose)
        ref = ref_step.reference
        terms = law.terms(ls, (state.q, state.qd), (ref.q, ref.qd, ref.qdd))
        run_hs = np.maximum(run_hs, terms.h * np.abs(terms.s)[:, None])
        run_ws2 = np.maximum(run_ws2, terms.w * (terms.s**2)[:, None])
        ls = law.adapt(ls, terms, DT)
        psi[k], theta[k], sup_hs[k], sup_ws2[k] = ls.psi, ls.theta, run_hs, run_ws2
        state = exp.plant.step(state, terms.tau).state
    return psi0, theta0, psi, theta, sup_hs, sup_ws2


def test_delta_modification_keeps_psi_and_theta_bounded() -> None:
    """Explicit Euler of eq. (44), psi' = (1 - dt rho delta) psi + dt rho h |s|, is a convex
    combination when dt rho delta <= 1: every consequent stays at or below
    max(psi(0), sup h |s| / delta) (and theta likewise with w s^2), and at or above zero."""
    delta = 2.0
    psi0, theta0, psi, theta, sup_hs, sup_ws2 = _adapt_on_the_ur5(delta)
    assert np.all(psi >= 0) and np.all(theta >= 0)
    assert np.all(psi <= np.maximum(psi0, sup_hs / delta) * (1 + 1e-12))
    assert np.all(theta <= np.maximum(theta0, sup_ws2 / delta) * (1 + 1e-12))
    assert not np.allclose(psi[-1], psi0)  # it did adapt
    # Without the modification nothing pulls them back: they only grow (eq. 32, 33), far
    # past the bound the modification would have kept.
    _, _, psi_free, theta_free, _, _ = _adapt_on_the_ur5(0.0)
    assert np.all(np.diff(psi_free, axis=0) >= 0) and np.all(np.diff(theta_free, axis=0) >= 0)
    assert psi_free[-1].sum() > psi[-1].sum() and theta_free[-1].sum() > theta[-1].sum()


# --------------------------------------------------------------------------------------------
# the default gains' design rules


def test_default_gains_follow_their_design_rules() -> None:
    rng = np.random.default_rng(7)
    # theta0 = 0.5 m_min / dt: the sampled velocity loop m vdot = -theta0 v stays at
    # theta0 dt / M_ii(q) <= 0.5 (stable up to 2) in every configuration (to the
    # precision of m_min, the minimum over 20000 sampled configurations).
    worst = 0.0
    for _ in range(300):
        q = rng.uniform(-np.pi, np.pi, 6)
        worst = max(worst, float(np.max(np.array(DEFAULT_THETA0_NM_S_RAD) * DT / np.diag(MODEL.mass_matrix(q)))))
    assert 0.4 < worst <= 0.5 * (1 + 1e-4)
    # psi0 = 1.15 x the Coulomb level of the plant's friction (the controller never sees
    # the friction model; the number is a design input).
    np.testing.assert_allclose(PSI0, 1.15 * MODEL.params.friction.coulomb_nm, rtol=1e-12)
    # The SMC baseline shares them; its layer keeps (K / phi + K_d) dt / m_min = 1.
    smc = SmcParameters()
    np.testing.assert_allclose(smc.switching_gain_nm, PSI0)
    loop = (np.array(smc.switching_gain_nm) / np.array(smc.boundary_layer_rad_s) + np.array(smc.linear_gain_nm_s_rad))
    assert np.all(loop * DT / (2 * np.array(DEFAULT_THETA0_NM_S_RAD) * DT) < 1 + 1e-4)
    # And the configured SMFC is the paper's Table 2 with the sliding feedforward.
    law = control_law_from_config({"law": "smfc"}, MODEL)
    p = law.params
    assert (p.lambda_, p.rho, p.gamma, p.delta, p.feedforward) == (50.0, (0.1,) * 6, (0.1,) * 6, 0.01, "sliding")
