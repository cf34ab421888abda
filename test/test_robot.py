"""Parameter sets: values from the facts file, inertias from cylinders, validation."""

from __future__ import annotations

import numpy as np
import pytest

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.robot import (
    JOINT_NAMES,
    Cylinder,
    DhParameters,
    FrictionParameters,
    JointLimits,
    LinkInertia,
    kufieta_model_c_links,
    robot_parameters,
    ur5_identified_links,
)


@pytest.mark.parametrize(
    ("name", "d1", "a3"), [("paper", 0.08916, -0.392), ("ur5_cb3", 0.089159, -0.39225), ("kufieta_model_c", 0.0892, -0.39243)]
)
def test_parameter_sets(name: str, d1: float, a3: float) -> None:
    params = robot_parameters(name)
    assert params.dh.d_m[0] == d1 and params.dh.a_m[2] == a3
    np.testing.assert_allclose(params.dh.alpha_rad, [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0])
    np.testing.assert_allclose([k.mass_kg for k in params.links], [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879])
    np.testing.assert_allclose(params.limits.torque_nm, [150, 150, 150, 28, 28, 28])
    assert len(JOINT_NAMES) == 6 and JOINT_NAMES[0] == "shoulder_pan_joint"


def test_unknown_set_is_refused() -> None:
    with pytest.raises(ConfigurationError, match="robot='ur10'"):
        robot_parameters("ur10")


def test_single_cylinder_link_matches_closed_form() -> None:
    # Link 6: one cylinder (h 35 mm, r 38.4 mm, 0.1879 kg) at the link's centre of mass.
    link6 = kufieta_model_c_links()[5]
    m, r, h = 0.1879, 0.0384, 0.035
    np.testing.assert_allclose(np.diag(link6.inertia_kgm2), [m * (3 * r**2 + h**2) / 12] * 2 + [m * r**2 / 2])
    np.testing.assert_allclose(link6.com_m, [0, 0, -0.001159])


def test_parallel_axis_theorem() -> None:
    cyl = Cylinder(0.2, 0.05, np.array([0.1, 0.0, 0.0]), 2.0, "x")
    i_own = np.diag([2.0 * 0.05**2 / 2] + [2.0 * (3 * 0.05**2 + 0.2**2) / 12] * 2)
    shift = 2.0 * np.diag([0.0, 0.01, 0.01])  # m (|d|^2 I - d d^T) for d = (0.1, 0, 0)
    np.testing.assert_allclose(cyl.inertia_about_link_centre(), i_own + shift)


def test_link_inertias_are_physical() -> None:
    for link in kufieta_model_c_links():
        eig = np.linalg.eigvalsh(link.inertia_kgm2)
        assert eig[0] > 0 and eig[2] <= eig[0] + eig[1]


def test_link_masses_are_the_sums_of_their_cylinders() -> None:
    # Kufieta's published link masses equal the sums of the cylinder masses they are built from.
    masses = [link.mass_kg for link in kufieta_model_c_links()]
    np.testing.assert_allclose(masses, [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879], rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass_kg": -1.0, "com_m": np.zeros(3), "inertia_kgm2": np.eye(3)}, "mass"),
        ({"mass_kg": 1.0, "com_m": np.zeros(2), "inertia_kgm2": np.eye(3)}, "com_m"),
        ({"mass_kg": 1.0, "com_m": np.zeros(3), "inertia_kgm2": -np.eye(3)}, "positive-definite"),
        ({"mass_kg": 1.0, "com_m": np.zeros(3), "inertia_kgm2": np.diag([1.0, 1.0, 3.0])}, "triangle"),
        ({"mass_kg": 1.0, "com_m": np.zeros(3), "inertia_kgm2": np.array([[1, 0.5, 0], [0, 1, 0], [0, 0, 1.0]])}, "symmetric"),
        ({"mass_kg": 1.0, "com_m": [0, np.nan, 0], "inertia_kgm2": np.eye(3)}, "finite"),
    ],
)
def test_link_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigurationError, match=match):
        LinkInertia(**kwargs)


def test_other_validation() -> None:
    with pytest.raises(ConfigurationError, match="dh.d_m"):
        DhParameters(d_m=np.zeros(5), a_m=np.zeros(6), alpha_rad=np.zeros(6))
    with pytest.raises(ConfigurationError, match="cylinder.mass_kg"):
        Cylinder(0.1, 0.1, np.zeros(3), 0.0, "z")
    with pytest.raises(ConfigurationError, match="cylinder.axis"):
        Cylinder(0.1, 0.1, np.zeros(3), 1.0, "w")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="friction.coulomb_nm"):
        FrictionParameters(coulomb_nm=-np.ones(6), viscous_nms=np.ones(6))
    with pytest.raises(ConfigurationError, match="friction.model"):
        FrictionParameters(coulomb_nm=np.ones(6), viscous_nms=np.ones(6), model="stribeck")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="limits.torque_nm"):
        JointLimits(np.zeros(6), np.ones(6), -np.ones(6), np.ones(6))
    with pytest.raises(ConfigurationError, match="position_lower"):
        JointLimits(np.ones(6), np.ones(6), np.ones(6), np.ones(6))


def test_parameters_are_immutable() -> None:
    params = robot_parameters("paper")
    with pytest.raises(ValueError):
        params.dh.d_m[0] = 1.0
    with pytest.raises(AttributeError):
        params.name = "other"  # type: ignore[misc]


def test_identified_links_are_physical_and_keep_model_c_geometry() -> None:
    # ur5_identified's links are typed in (identified), not built from cylinders: each must pass
    # LinkInertia's checks with margin, and keeps Model C's cylinders for its URDF visuals only.
    identified, model_c = ur5_identified_links(), kufieta_model_c_links()
    assert robot_parameters("ur5_identified").links[2].mass_kg == identified[2].mass_kg
    for link, ref in zip(identified, model_c, strict=True):
        eig = np.linalg.eigvalsh(link.inertia_kgm2)
        assert link.mass_kg > 0.1 and eig[0] > 1e-6 and eig[0] + eig[1] - eig[2] > 1e-6
        assert np.all(np.abs(link.com_m) < 0.3)
        assert len(link.cylinders) == len(ref.cylinders)
        assert sum(c.mass_kg for c in link.cylinders) == pytest.approx(ref.mass_kg)
    # plausibility: the forearm and wrists together within 5 % of UR's published masses (4.96 kg)
    ur_published = 2.33 + 1.219 + 1.219 + 0.1879
    assert sum(k.mass_kg for k in identified[2:]) == pytest.approx(ur_published, rel=0.05)
