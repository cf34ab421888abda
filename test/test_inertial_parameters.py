"""ur5_smfc.analysis.inertial_parameters and the consistent identification, on synthetic data.

Closed forms (a point mass, a solid box), identities (the regressor times the standard
parameters is Pinocchio's RNEA torque; Y pi = Y_b K pi), recovery of a known consistent arm,
and the negative cases.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from ur5_smfc.analysis.identification import (
    FULL_PARAMETER_NAMES,
    IdentificationError,
    batch_inverse_dynamics,
    cross_validate_consistent,
    fit_base_parameters,
    full_regressor,
    identify_consistent_model,
    links_from_standard_parameters,
    model_base_parameters,
    rms,
    smallest_mass_matrix_eigenvalue,
    standard_parameters,
)
from ur5_smfc.analysis.inertial_parameters import (
    ConsistentFitSettings,
    InertialParameterError,
    base_parameters,
    fit_consistent_parameters,
    link_consistency,
    link_from_parameters,
    link_parameters,
    parameter_names,
    parameters_from_pseudo_inertia,
    pseudo_inertia,
)
from ur5_smfc.analysis.ur5_logs import RecordedMovement
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import LinkInertia, robot_parameters

DT_S = 0.008


def _box(m: float, a: float, b: float, c: float) -> np.ndarray:
    return m * np.diag([b**2 + c**2, a**2 + c**2, a**2 + b**2]) / 12.0


# ------------------------------------------------------------------ one link


def test_pseudo_inertia_of_a_point_mass_is_its_outer_product() -> None:
    # J = m [c; 1][c; 1]^T for a point mass m at c (Wensing et al. 2017, eq. 7)
    m, c = 2.5, np.array([0.1, -0.2, 0.3])
    j = pseudo_inertia(link_parameters(m, c, np.zeros((3, 3))))
    v = np.append(c, 1.0)
    np.testing.assert_allclose(j, m * np.outer(v, v), atol=1e-15)
    assert np.linalg.matrix_rank(j, tol=1e-12) == 1


def test_pseudo_inertia_of_a_box_is_its_second_moment() -> None:
    # A solid box a x b x c about its centre: Sigma = m diag(a^2, b^2, c^2) / 12.
    m, a, b, c = 3.0, 0.2, 0.1, 0.4
    j = pseudo_inertia(link_parameters(m, np.zeros(3), _box(m, a, b, c)))
    np.testing.assert_allclose(j, np.diag([m * a**2 / 12, m * b**2 / 12, m * c**2 / 12, m]), atol=1e-15)


def test_parameters_round_trip_through_pinocchio_and_the_pseudo_inertia(rng: np.random.Generator) -> None:
    for _ in range(10):
        m = rng.uniform(0.1, 10.0)
        c = rng.normal(scale=0.2, size=3)
        rot = pin.exp3(rng.normal(size=3))
        ic = rot @ _box(m, *rng.uniform(0.05, 0.5, 3)) @ rot.T
        pi = link_parameters(m, c, ic)
        np.testing.assert_allclose(pi, pin.Inertia(m, c, ic).toDynamicParameters(), atol=1e-12)
        np.testing.assert_allclose(parameters_from_pseudo_inertia(pseudo_inertia(pi)), pi, atol=1e-12)
        m2, c2, ic2 = link_from_parameters(pi)
        assert m2 == pytest.approx(m) and np.allclose(c2, c) and np.allclose(ic2, ic, atol=1e-12)
        assert link_consistency(pi).consistent


def test_consistency_figures_follow_the_triangle_inequality() -> None:
    ok = link_consistency(link_parameters(1.0, np.zeros(3), np.diag([1.0, 1.0, 1.5])))
    assert ok.consistent and ok.triangle_margin_kgm2 == pytest.approx(0.5)
    # I_zz > I_xx + I_yy: positive definite but no mass distribution has it; J has a negative eigenvalue
    bad = link_consistency(link_parameters(1.0, np.zeros(3), np.diag([1.0, 1.0, 2.5])))
    assert not bad.consistent and bad.triangle_margin_kgm2 == pytest.approx(-0.5)
    assert bad.pseudo_inertia_min_eigenvalue < 0 and min(bad.principal_moments_kgm2) > 0
    negative = link_consistency(np.array([-1.0, 0, 0, 0, 1, 0, 1, 0, 0, 1]))
    assert not negative.consistent and np.isnan(negative.triangle_margin_kgm2)


def test_single_link_functions_refuse_bad_input() -> None:
    with pytest.raises(ConfigurationError, match="pi"):
        pseudo_inertia(np.zeros(9))
    with pytest.raises(ConfigurationError, match="pi"):
        pseudo_inertia(np.full(10, np.nan))
    with pytest.raises(InertialParameterError, match="no centre of mass"):
        link_from_parameters(np.zeros(10))
    with pytest.raises(ConfigurationError, match="pseudo_inertia"):
        parameters_from_pseudo_inertia(np.arange(16.0).reshape(4, 4))
    with pytest.raises(ConfigurationError, match="length_scale_m"):
        link_consistency(np.ones(10), length_scale_m=0.0)
    with pytest.raises(ConfigurationError, match="n_links"):
        parameter_names(0)
    with pytest.raises(ConfigurationError, match="link"):
        link_parameters(1.0, np.zeros(2), np.eye(3))


# ------------------------------------------------------------------ the arm's regressor and base parameters


@pytest.fixture(scope="module")
def cb3() -> Ur5Model:
    return Ur5Model(robot_parameters("ur5_cb3", armature_kgm2=0.0))


def test_regressor_times_the_sets_parameters_is_the_rnea_torque(rng: np.random.Generator) -> None:
    for name in ("ur5_cb3", "ur5_identified"):
        params = robot_parameters(name)
        model = Ur5Model(params)
        q, qd, qdd = rng.uniform(-np.pi, np.pi, (20, 6)), rng.normal(size=(20, 6)), rng.normal(scale=5.0, size=(20, 6))
        np.testing.assert_allclose(full_regressor(model, q, qd, qdd) @ standard_parameters(params),
                                   batch_inverse_dynamics(model, q, qd, qdd), atol=1e-9)


def test_standard_parameters_round_trip_to_the_links() -> None:
    params = robot_parameters("ur5_cb3")
    links, armature = links_from_standard_parameters(standard_parameters(params), params.dh, params.links)
    np.testing.assert_array_equal(armature, params.armature_kgm2)
    for a, b in zip(links, params.links, strict=True):
        assert a.mass_kg == pytest.approx(b.mass_kg, rel=1e-14)
        np.testing.assert_allclose(a.com_m, b.com_m, atol=1e-15)
        np.testing.assert_allclose(a.inertia_kgm2, b.inertia_kgm2, atol=1e-15)
        assert a.cylinders is b.cylinders
    with pytest.raises(ConfigurationError, match="pi"):
        links_from_standard_parameters(np.zeros(60), params.dh)


def test_base_parameters_reproduce_every_torque(cb3: Ur5Model, rng: np.random.Generator) -> None:
    base = model_base_parameters(cb3)
    assert base.rank == 40 and base.combination.shape == (40, 66)
    np.testing.assert_array_equal(base.combination[:, base.columns], np.eye(40))
    # Y pi = Y_b (K pi) for any pi, on states the base was not computed on
    q, qd, qdd = rng.uniform(-np.pi, np.pi, (30, 6)), rng.normal(size=(30, 6)), rng.normal(size=(30, 6))
    y = full_regressor(cb3, q, qd, qdd)
    for _ in range(3):
        pi = rng.normal(size=66)
        np.testing.assert_allclose(y @ pi, y[:, :, base.columns] @ base.base(pi), atol=1e-9)
    # the classical groupings (Khalil and Dombre): the first joint's rotor inertia never stands alone
    # and the last joint's does
    assert "Ia_6" in base.base_names() and "Ia_1" not in base.base_names()
    assert any("Ia_1" in e for e in base.expressions())


def test_base_parameters_of_a_known_rank_deficient_regressor() -> None:
    # columns x, 2x, y: rank 2; the dependent column folds into the kept one with factor 2
    x, y = np.arange(1.0, 11.0), np.cos(np.arange(10.0))
    base = base_parameters(np.column_stack([x, 2 * x, y]), ("a", "b", "c"))
    assert base.rank == 2 and set(base.base_names()) in ({"b", "c"}, {"a", "c"})
    if "b" in base.base_names():
        assert base.base(np.array([1.0, 0.0, 0.0]))[0] == pytest.approx(0.5)
    with pytest.raises(ConfigurationError, match="regressor_rows"):
        base_parameters(np.zeros((2, 3)), ("a", "b", "c"))
    with pytest.raises(InertialParameterError, match="zero"):
        base_parameters(np.zeros((5, 3)), ("a", "b", "c"))
    with pytest.raises(ConfigurationError, match="tol"):
        base_parameters(np.ones((5, 3)), ("a", "b", "c"), tol=2.0)


# ------------------------------------------------------------------ identification of a known arm


def _trajectory(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) * DT_S
    amp, freq, phase = rng.uniform(0.3, 1.0, (3, 6)), rng.uniform(0.2, 1.2, (3, 6)), rng.uniform(0, 2 * np.pi, (3, 6))
    w = 2 * np.pi * freq
    arg = t[:, None, None] * w + phase
    q = np.array([0.0, -1.57, 1.2, -1.2, -1.57, 0.0]) + np.sum(amp * np.sin(arg), axis=1)
    return q, np.sum(amp * w * np.cos(arg), axis=1), -np.sum(amp * w**2 * np.sin(arg), axis=1)


def _movement(name: str, model: Ur5Model, rng: np.random.Generator, n: int = 500) -> RecordedMovement:
    q, qd, qdd = _trajectory(rng, n)
    return RecordedMovement(name=name, t_s=np.arange(n) * DT_S, signals={
        "q_target": q, "qd_target": qd, "qdd_target": qdd, "m_target": batch_inverse_dynamics(model, q, qd, qdd)})


@pytest.fixture(scope="module")
def other_arm() -> Ur5Model:
    """A consistent arm unlike Model C: heavier forearm, a shifted wrist centre of mass, other rotors."""
    params = robot_parameters("ur5_cb3", armature_kgm2=np.array([1.6, 1.5, 1.9, 0.16, 0.155, 0.165]))
    links = list(params.links)
    links[2] = LinkInertia(mass_kg=2.6, com_m=links[2].com_m * 0.9, inertia_kgm2=links[2].inertia_kgm2 * 1.3)
    links[3] = LinkInertia(mass_kg=1.0, com_m=links[3].com_m + [0.0, 0.01, 0.0], inertia_kgm2=links[3].inertia_kgm2)
    return Ur5Model(dataclasses.replace(params, links=tuple(links)))


@pytest.fixture(scope="module")
def other_movements(other_arm: Ur5Model) -> list[RecordedMovement]:
    rng = np.random.default_rng(11)
    return [_movement(f"other_{k}", other_arm, rng) for k in range(2)]


def test_base_fit_recovers_the_arms_base_parameters(other_arm: Ur5Model, other_movements: list[RecordedMovement]) -> None:
    fit = fit_base_parameters(other_movements, robot_parameters("ur5_cb3"))
    truth = fit.base.base(standard_parameters(other_arm.params))
    np.testing.assert_allclose(fit.fit.coefficients, truth, atol=1e-8)
    assert fit.fit.residual_rms < 1e-9 and fit.fit.condition_number < 1e3 and fit.condition_number_raw >= 1.0


def test_consistent_fit_reproduces_a_consistent_arm(other_arm: Ur5Model, other_movements: list[RecordedMovement],
                                                    rng: np.random.Generator) -> None:
    kin = robot_parameters("ur5_cb3")
    ident = identify_consistent_model(other_movements, kin, kin, name="other")
    assert ident.params.name == "other" and ident.fit.status[0] in ("optimal", "optimal_inaccurate")
    # the true arm is consistent, so the best consistent fit is (nearly) exact
    st = ident.fit.settings
    allowed = np.hypot(ident.fit.rms_best_nm * np.sqrt(1 + st.fit_tolerance), st.fit_floor_nm)
    assert ident.fit.rms_best_nm < 1e-6 and ident.fit.rms_nm <= 1.01 * allowed
    model = Ur5Model(ident.params)
    q, qd, qdd = rng.uniform(-np.pi, np.pi, (50, 6)), rng.normal(size=(50, 6)), rng.normal(scale=3.0, size=(50, 6))
    err = batch_inverse_dynamics(model, q, qd, qdd) - batch_inverse_dynamics(other_arm, q, qd, qdd)
    assert np.all(rms(err) < 1e-3), rms(err)
    pi = standard_parameters(ident.params)
    for k in range(6):
        assert link_consistency(pi[10 * k: 10 * k + 10]).consistent
    # what the data cannot see stays Model C's: link 1's mass and centre of mass
    assert ident.params.links[0].mass_kg == pytest.approx(kin.links[0].mass_kg, rel=1e-6)
    np.testing.assert_allclose(ident.params.links[0].com_m, kin.links[0].com_m, atol=1e-6)
    low, defect = smallest_mass_matrix_eigenvalue(ident.params, n_samples=200)
    assert low > 0 and defect < 1e-9


def test_consistent_fit_is_consistent_where_least_squares_is_not() -> None:
    # A one-link toy whose rows see only m and I_zz, with torques made by m = -1 kg: least
    # squares returns the negative mass; the LMI keeps J >= margin (m >= 1 g) and pays in fit.
    rng = np.random.default_rng(3)
    y = np.zeros((200, 11))          # columns: the link's 10 parameters, then its rotor inertia (unexcited)
    y[:, 0] = rng.normal(size=200)   # mass
    y[:, 9] = rng.normal(size=200)   # I_zz
    tau = y @ np.array([-1.0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0.0])  # m = -1 kg
    prior = link_parameters(1.0, np.zeros(3), np.eye(3) * 0.01)
    fit = fit_consistent_parameters([(y, tau)], np.append(prior, 0.0), 1, ConsistentFitSettings(margin_kg=1e-3))
    assert fit.parameters[0] >= 1e-3 * (1 - 1e-6) and link_consistency(fit.parameters[:10]).consistent
    assert fit.rms_nm > 0.1  # the data asked for the impossible
    lstsq = np.linalg.lstsq(y, tau, rcond=None)[0]
    assert lstsq[0] == pytest.approx(-1.0)


def test_cross_validation_of_the_consistent_fit(other_arm: Ur5Model, other_movements: list[RecordedMovement]) -> None:
    kin = robot_parameters("ur5_cb3")
    folds = cross_validate_consistent(other_movements, kin, kin)
    assert [f.held_out for f in folds] == ["other_0", "other_1"]
    for f in folds:
        assert np.all(f.rms_held_out_nm < 1e-3) and np.all(f.rms_base_held_out_nm < 1e-7)
    with pytest.raises(IdentificationError, match="at least 2"):
        cross_validate_consistent(other_movements[:1], kin, kin)


def test_consistent_fit_refuses_bad_input(other_movements: list[RecordedMovement]) -> None:
    kin = robot_parameters("ur5_cb3")
    prior = standard_parameters(kin)
    y = np.ones((12, 66))
    with pytest.raises(ConfigurationError, match="blocks"):
        fit_consistent_parameters([(y, np.ones(11))], prior, 6)
    with pytest.raises(ConfigurationError, match="blocks"):
        fit_consistent_parameters([(np.full((12, 66), np.nan), np.ones(12))], prior, 6)
    with pytest.raises(InertialParameterError, match="at least one block"):
        fit_consistent_parameters([], prior, 6)
    with pytest.raises(ConfigurationError, match="prior"):
        fit_consistent_parameters([(y, np.ones(12))], prior[:60], 6)
    bad_prior = prior.copy()
    bad_prior[0] = 0.0
    with pytest.raises(ConfigurationError, match="prior"):
        fit_consistent_parameters([(y, np.ones(12))], bad_prior, 6)
    for kwargs in ({"length_scale_m": -1.0}, {"margin_kg": 0.0}, {"fit_tolerance": float("nan")}, {"solver": "OSQP"}):
        with pytest.raises(ConfigurationError):
            ConsistentFitSettings(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(IdentificationError, match="at least 1"):
        identify_consistent_model([], kin, kin)
    assert len(FULL_PARAMETER_NAMES) == 66 and FULL_PARAMETER_NAMES[-1] == "Ia_6"
    with pytest.raises(ConfigurationError, match="n_samples"):
        smallest_mass_matrix_eigenvalue(kin, n_samples=0)
