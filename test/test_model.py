"""UR5 kinematics and dynamics: closed forms, identities between algorithms, finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.model import NominalModel, Ur5Model
from ur5_smfc.core.robot import robot_parameters


def _random_q(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    return rng.uniform(-np.pi, np.pi, size=(6,) if n is None else (n, 6))


def paper_eq6_transforms(theta: np.ndarray) -> list[np.ndarray]:
    """The six link matrices of the paper's eq. (6), typed from the paper.

    The printed first three matrices have their third row as (0 0 0 d) and (0 0 0 0), which
    are not rigid transforms (a typo or extraction loss); the DH twist alpha_1 = pi/2 puts a
    1 in column 2 of the first, alpha_2 = alpha_3 = 0 a 1 in column 3 of the next two. Those
    entries are restored here; every other entry is as printed.
    """
    c, s = np.cos(theta), np.sin(theta)
    return [
        np.array([[c[0], 0, s[0], 0], [s[0], 0, -c[0], 0], [0, 1, 0, 0.08916], [0, 0, 0, 1]]),
        np.array([[c[1], -s[1], 0, -0.425 * c[1]], [s[1], c[1], 0, -0.425 * s[1]], [0, 0, 1, 0], [0, 0, 0, 1]]),
        np.array([[c[2], -s[2], 0, -0.392 * c[2]], [s[2], c[2], 0, -0.392 * s[2]], [0, 0, 1, 0], [0, 0, 0, 1]]),
        np.array([[c[3], 0, s[3], 0], [s[3], 0, -c[3], 0], [0, 1, 0, 0.1092], [0, 0, 0, 1]]),
        np.array([[c[4], 0, -s[4], 0], [s[4], 0, c[4], 0], [0, -1, 0, 0.0947], [0, 0, 0, 1]]),
        np.array([[c[5], -s[5], 0, 0], [s[5], c[5], 0, 0], [0, 0, 1, 0.0823], [0, 0, 0, 1]]),
    ]


def test_fk_equals_product_of_paper_matrices(paper_model: Ur5Model, rng: np.random.Generator) -> None:
    for q in _random_q(rng, 200):
        expected = np.linalg.multi_dot(paper_eq6_transforms(q))
        np.testing.assert_allclose(paper_model.forward_kinematics(q), expected, atol=1e-12)


def test_fk_at_zero_is_the_stretched_arm(paper_model: Ur5Model) -> None:
    # q = 0: the arm points along -x: x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
    pose = paper_model.forward_kinematics(np.zeros(6))
    np.testing.assert_allclose(pose[:3, 3], [-0.817, -0.1915, 0.08916 - 0.0947], atol=1e-12)


def test_jacobian_equals_finite_differences(paper_model: Ur5Model, rng: np.random.Generator) -> None:
    eps = 1e-6
    for q in _random_q(rng, 50):
        jac = paper_model.jacobian(q)
        pose0 = paper_model.forward_kinematics(q)
        numeric = np.zeros((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = eps
            plus, minus = paper_model.forward_kinematics(q + dq), paper_model.forward_kinematics(q - dq)
            numeric[:3, j] = (plus[:3, 3] - minus[:3, 3]) / (2 * eps)
            omega_hat = (plus[:3, :3] - minus[:3, :3]) / (2 * eps) @ pose0[:3, :3].T  # dR/dq R^T
            numeric[3:, j] = [omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0]]
        np.testing.assert_allclose(jac, numeric, atol=1e-6)
    pose, jac2 = paper_model.pose_and_jacobian(q)
    np.testing.assert_allclose(pose, pose0)
    np.testing.assert_allclose(jac2, jac)


def test_mass_matrix_symmetric_positive_definite(kufieta_model: Ur5Model, rng: np.random.Generator) -> None:
    for q in _random_q(rng, 1000):
        mass = kufieta_model.mass_matrix(q)
        assert np.array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass)[0] > 0


def test_mass_matrix_matches_kinetic_energy(rng: np.random.Generator) -> None:
    # Without rotor inertia, Pinocchio's kinetic energy of the bodies equals qd^T M qd / 2.
    rigid = Ur5Model(robot_parameters("kufieta_model_c", armature_kgm2=0.0))
    q, qd = _random_q(rng), rng.normal(size=6)
    bodies = pin.computeKineticEnergy(rigid.model, rigid.data, q, qd)
    assert bodies == pytest.approx(0.5 * qd @ rigid.mass_matrix(q) @ qd, rel=1e-12)
    assert rigid.kinetic_energy(q, qd) == pytest.approx(bodies, rel=1e-12)


def test_armature_adds_to_the_diagonal(rng: np.random.Generator) -> None:
    rigid = Ur5Model(robot_parameters("paper", armature_kgm2=0.0))
    geared = Ur5Model(robot_parameters("paper", armature_kgm2=[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]))
    q, qd, qdd = _random_q(rng), rng.normal(size=6), rng.normal(size=6)
    np.testing.assert_allclose(geared.mass_matrix(q) - rigid.mass_matrix(q), np.diag([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]), atol=1e-14)
    np.testing.assert_allclose(
        geared.inverse_dynamics(q, qd, qdd) - rigid.inverse_dynamics(q, qd, qdd), np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]) * qdd, atol=1e-12
    )
    np.testing.assert_allclose(geared.gravity(q), rigid.gravity(q))
    with pytest.raises(ConfigurationError, match="armature"):
        robot_parameters("paper", armature_kgm2=-0.1)


def test_mdot_minus_2c_is_skew_symmetric(kufieta_model: Ur5Model, rng: np.random.Generator) -> None:
    eps = 1e-6
    for _ in range(50):
        q, qd = _random_q(rng), rng.normal(size=6)
        mdot = (kufieta_model.mass_matrix(q + eps * qd) - kufieta_model.mass_matrix(q - eps * qd)) / (2 * eps)
        c = kufieta_model.coriolis_matrix(q, qd)
        np.testing.assert_allclose(c @ qd, kufieta_model.coriolis(q, qd), atol=1e-10)
        n = mdot - 2 * c
        np.testing.assert_allclose(n, -n.T, atol=1e-6)


def test_forward_dynamics_inverts_mass_matrix(kufieta_model: Ur5Model, rng: np.random.Generator) -> None:
    # aba (forward dynamics) against the crba mass matrix: qdd = M^-1 (tau - C qd - G).
    for _ in range(200):
        q, qd, tau = _random_q(rng), rng.normal(size=6), rng.normal(scale=10, size=6)
        qdd = kufieta_model.forward_dynamics(q, qd, tau)
        expected = np.linalg.solve(
            kufieta_model.mass_matrix(q), tau - kufieta_model.coriolis(q, qd) - kufieta_model.gravity(q)
        )
        np.testing.assert_allclose(qdd, expected, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(kufieta_model.inverse_dynamics(q, qd, qdd), tau, atol=1e-9)
        m_inv = pin.computeMinverse(kufieta_model.model, kufieta_model.data, q)
        m_inv = np.triu(m_inv) + np.triu(m_inv, 1).T
        np.testing.assert_allclose(m_inv @ kufieta_model.mass_matrix(q), np.eye(6), atol=1e-8)


def kufieta_gravity_expression(q: np.ndarray) -> np.ndarray:
    """Kufieta's symbolic gravity vector (facts file); its sign is that of -G."""
    q2, q3, q4, q5 = q[1], q[2], q[3], q[4]
    s23, c23, s234, c234 = np.sin(q2 + q3), np.cos(q2 + q3), np.sin(q2 + q3 + q4), np.cos(q2 + q3 + q4)
    g2 = (
        16.1906 * c23
        + 37.9293 * np.cos(q2)
        - np.sin(q5) * (0.344414 * s23 * np.sin(q4) - 0.344414 * c23 * np.cos(q4))
        - 1.45743 * c23 * np.sin(q4)
        - 1.45743 * s23 * np.cos(q4)
    )
    g3 = 16.1906 * c23 - 1.45743 * s234 + 0.344414 * c234 * np.sin(q5)
    g4 = 0.344414 * c234 * np.sin(q5) - 1.45743 * s234
    g5 = 0.344414 * s234 * np.cos(q5)
    return np.array([0.0, g2, g3, g4, g5, 0.0])


def test_gravity_matches_kufieta_closed_form(kufieta_model: Ur5Model, rng: np.random.Generator) -> None:
    for q in _random_q(rng, 500):
        np.testing.assert_allclose(kufieta_model.gravity(q), -kufieta_gravity_expression(q), atol=1e-3)


def test_gravity_is_gradient_of_potential(kufieta_model: Ur5Model, rng: np.random.Generator) -> None:
    eps = 1e-6
    q = _random_q(rng)
    grad = [
        (kufieta_model.potential_energy(q + eps * e) - kufieta_model.potential_energy(q - eps * e)) / (2 * eps)
        for e in np.eye(6)
    ]
    np.testing.assert_allclose(kufieta_model.gravity(q), grad, atol=1e-6)  # eq. (3)


def test_nominal_model_scales_elements(kufieta_model: Ur5Model, rng: np.random.Generator) -> None:
    nominal = NominalModel(kufieta_model, seed=3, max_relative_error=0.1)
    assert np.array_equal(nominal.mass_scale, nominal.mass_scale.T)
    for scale in (nominal.mass_scale, nominal.coriolis_scale, nominal.gravity_scale):
        assert np.all((scale >= 0.9) & (scale <= 1.1))
    assert np.ptp(nominal.mass_scale) > 0.05  # factors actually differ
    q, qd = _random_q(rng), rng.normal(size=6)
    np.testing.assert_allclose(nominal.mass_matrix(q), nominal.mass_scale * kufieta_model.mass_matrix(q))
    np.testing.assert_allclose(nominal.gravity(q), nominal.gravity_scale * kufieta_model.gravity(q))
    np.testing.assert_allclose(nominal.coriolis(q, qd), nominal.coriolis_scale * kufieta_model.coriolis(q, qd))
    same = NominalModel(kufieta_model, seed=3)
    np.testing.assert_array_equal(same.mass_scale, nominal.mass_scale)
    exact = NominalModel(kufieta_model, seed=3, max_relative_error=0.0)
    np.testing.assert_array_equal(exact.mass_matrix(q), kufieta_model.mass_matrix(q))
    with pytest.raises(ConfigurationError, match="max_relative_error"):
        NominalModel(kufieta_model, max_relative_error=1.5)


def test_bad_inputs_are_refused(paper_model: Ur5Model) -> None:
    with pytest.raises(ValueError, match="shape"):
        paper_model.forward_kinematics(np.zeros(5))
    with pytest.raises(ValueError, match="qd"):
        paper_model.coriolis(np.zeros(6), np.zeros(7))


def test_models_of_the_three_sets_differ_by_their_dh(rng: np.random.Generator) -> None:
    q = _random_q(rng)
    poses = [Ur5Model(robot_parameters(n)).forward_kinematics(q) for n in ("paper", "ur5_cb3", "kufieta_model_c")]
    assert 1e-5 < np.linalg.norm(poses[0][:3, 3] - poses[1][:3, 3]) < 5e-3
