"""UR5 parameter sets: DH kinematics, Kufieta's Model C inertial data, friction and limits.

:func:`robot_parameters` gives a named set (:data:`PARAMETER_SET_NAMES`): ``paper`` (the
DH values of the paper's eq. 6), ``ur5_cb3`` (the official UR5 CB3 values),
``kufieta_model_c`` (Kufieta's 2014 model, the dynamics the paper uses) and
``ur5_identified`` (``ur5_cb3`` kinematics with the links, rotor inertias and joint friction
identified from the recorded real arm, :func:`ur5_identified_links`,
:data:`UR5_IDENTIFIED_ARMATURE_KGM2`, :data:`UR5_IDENTIFIED_FRICTION`). The other sets have
Model C's links (inertia tensors computed from homogeneous cylinders, never typed in); every
set has the plant's friction (which the controller never sees) and the UR5 CB3 limits. The rotor inertia ``armature_kgm2`` (0.1 kg m^2 a joint
by default, :data:`DEFAULT_ARMATURE_KGM2`; 0: Kufieta's rigid-body model) is part of M(q).
:func:`robot_from_config` reads an experiment's ``robot`` section.

See ``docs/robot.md`` (why the rotor inertia) and ``docs/identification.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ur5_smfc.core.errors import ConfigurationError

__all__ = [
    "JOINT_NAMES",
    "N_JOINTS",
    "PARAMETER_SET_NAMES",
    "DEFAULT_ARMATURE_KGM2",
    "UR5_IDENTIFIED_ARMATURE_KGM2",
    "UR5_IDENTIFIED_FRICTION",
    "DhParameters",
    "Cylinder",
    "LinkInertia",
    "FrictionParameters",
    "JointLimits",
    "RobotParameters",
    "kufieta_model_c_links",
    "ur5_identified_links",
    "robot_parameters",
    "robot_from_config",
]

#: Joint names and order as in ros2_control and the UR driver.
JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
N_JOINTS = 6

#: Names accepted by :func:`robot_parameters`.
PARAMETER_SET_NAMES: tuple[str, ...] = ("paper", "ur5_cb3", "kufieta_model_c", "ur5_identified")


def _frozen_array(value: object, shape: tuple[int, ...], key: str) -> np.ndarray:
    """Return ``value`` as a read-only float array of ``shape`` or raise ConfigurationError."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(key, value, f"an array of numbers with shape {shape}") from exc
    if arr.shape != shape:
        raise ConfigurationError(key, value, f"shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigurationError(key, value, "finite values")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class DhParameters:
    """Standard Denavit-Hartenberg chain: T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i).

    Attributes:
        d_m: link offsets d_1..d_6 [m].
        a_m: link lengths a_1..a_6 [m].
        alpha_rad: link twists alpha_1..alpha_6 [rad].
    """

    d_m: np.ndarray
    a_m: np.ndarray
    alpha_rad: np.ndarray

    def __post_init__(self) -> None:
        for name in ("d_m", "a_m", "alpha_rad"):
            object.__setattr__(self, name, _frozen_array(getattr(self, name), (N_JOINTS,), f"dh.{name}"))

    def link_transform(self, i: int, theta_rad: float) -> np.ndarray:
        """The 4x4 transform from DH frame i-1 to frame i (i in 0..5) at joint angle theta [rad]."""
        ct, st = np.cos(theta_rad), np.sin(theta_rad)
        ca, sa = np.cos(self.alpha_rad[i]), np.sin(self.alpha_rad[i])
        a, d = self.a_m[i], self.d_m[i]
        return np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )

    def fixed_transform(self, i: int) -> np.ndarray:
        """The joint-independent part Tz(d_i) Tx(a_i) Rx(alpha_i) of link i's transform (4x4)."""
        return self.link_transform(i, 0.0)


@dataclass(frozen=True, eq=False)
class Cylinder:
    """A homogeneous solid cylinder, one piece of a link's inertia model.

    Attributes:
        height_m: length along its axis [m].
        radius_m: radius [m].
        offset_m: centre of the cylinder relative to the link's centre of mass, link frame [m].
        mass_kg: mass [kg].
        axis: the link-frame axis the cylinder's axis is parallel to.
    """

    height_m: float
    radius_m: float
    offset_m: np.ndarray
    mass_kg: float
    axis: Literal["x", "y", "z"]

    def __post_init__(self) -> None:
        if not (self.height_m > 0 and self.radius_m > 0):
            raise ConfigurationError("cylinder.height_m/radius_m", (self.height_m, self.radius_m), "positive sizes")
        if not self.mass_kg > 0:
            raise ConfigurationError("cylinder.mass_kg", self.mass_kg, "a positive mass")
        if self.axis not in ("x", "y", "z"):
            raise ConfigurationError("cylinder.axis", self.axis, "'x', 'y' or 'z'")
        object.__setattr__(self, "offset_m", _frozen_array(self.offset_m, (3,), "cylinder.offset_m"))

    def inertia_about_own_centre(self) -> np.ndarray:
        """Inertia tensor [kg m^2] about the cylinder's centre, link-frame axes.

        I_axis = m r^2 / 2 and I_side = m (3 r^2 + h^2) / 12.
        """
        m, r, h = self.mass_kg, self.radius_m, self.height_m
        i_axis = m * r**2 / 2.0
        i_side = m * (3.0 * r**2 + h**2) / 12.0
        diag = np.full(3, i_side)
        diag["xyz".index(self.axis)] = i_axis
        return np.diag(diag)

    def inertia_about_link_centre(self) -> np.ndarray:
        """Inertia tensor [kg m^2] about the link's centre of mass (parallel-axis theorem).

        I = I_own + m (|d|^2 I_3 - d d^T) with d the offset from the link centre of mass.
        """
        d = self.offset_m
        return self.inertia_about_own_centre() + self.mass_kg * (d @ d * np.eye(3) - np.outer(d, d))


@dataclass(frozen=True, eq=False)
class LinkInertia:
    """Inertial parameters of one link, expressed in its DH link frame.

    Attributes:
        mass_kg: link mass [kg].
        com_m: centre of mass in the DH link frame [m].
        inertia_kgm2: inertia tensor about the centre of mass, DH link-frame axes [kg m^2].
        cylinders: the homogeneous cylinders the link was built from (:meth:`from_cylinders`),
            kept for its geometry (the URDF's visuals); empty for a link given by its tensor.
    """

    mass_kg: float
    com_m: np.ndarray
    inertia_kgm2: np.ndarray
    cylinders: tuple[Cylinder, ...] = ()

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise ConfigurationError("link.mass_kg", self.mass_kg, "a positive, finite mass [kg]")
        object.__setattr__(self, "com_m", _frozen_array(self.com_m, (3,), "link.com_m"))
        inertia = _frozen_array(self.inertia_kgm2, (3, 3), "link.inertia_kgm2")
        if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12):
            raise ConfigurationError("link.inertia_kgm2", inertia.tolist(), "a symmetric tensor")
        eig = np.linalg.eigvalsh(inertia)
        if eig[0] <= 0.0:
            raise ConfigurationError("link.inertia_kgm2", inertia.tolist(), "a positive-definite tensor")
        # Principal moments of a physical body satisfy the triangle inequality.
        if eig[2] > eig[0] + eig[1] + 1e-12:
            raise ConfigurationError(
                "link.inertia_kgm2", inertia.tolist(), "principal moments obeying the triangle inequality"
            )
        object.__setattr__(self, "inertia_kgm2", inertia)

    @classmethod
    def from_cylinders(cls, com_m: np.ndarray, cylinders: tuple[Cylinder, ...]) -> "LinkInertia":
        """A link made of homogeneous cylinders: the mass is their sum, the tensor their
        tensors moved to the link's centre of mass.

        Args:
            com_m: the link's centre of mass in its DH frame [m].
            cylinders: the pieces, with offsets relative to that centre of mass.
        """
        if not cylinders:
            raise ConfigurationError("link.cylinders", cylinders, "at least one cylinder")
        mass = float(sum(c.mass_kg for c in cylinders))
        inertia = sum((c.inertia_about_link_centre() for c in cylinders), np.zeros((3, 3)))
        return cls(mass_kg=mass, com_m=com_m, inertia_kgm2=inertia, cylinders=tuple(cylinders))


FrictionModel = Literal["kufieta", "tanh", "none"]


@dataclass(frozen=True, eq=False)
class FrictionParameters:
    """Joint friction of the simulated plant (never known to the controller).

    ``kufieta`` (default): after a dead zone of +-``dead_zone_rad_s`` on the joint velocity v,
    tau_f = Fc sign(v_dz) + Fv v_dz with v_dz = v - dead_zone sign(v); zero inside it. With
    Fc = Fv = F this is Kufieta's F sign(v_dz) (1 + |v_dz|).
    ``tanh``: tau_f = Fc tanh(v / tanh_velocity_rad_s) + Fv v, a smooth identification-style
    model (Kovincic et al., Gaz and De Luca).
    ``none``: no friction.

    Attributes:
        coulomb_nm: Coulomb part Fc per joint [N m].
        viscous_nms: viscous part Fv per joint [N m s/rad].
        dead_zone_rad_s: half-width of the dead zone [rad/s] (``kufieta``).
        tanh_velocity_rad_s: velocity scale of the tanh smoothing [rad/s] (``tanh``).
        model: which model.
    """

    coulomb_nm: np.ndarray
    viscous_nms: np.ndarray
    dead_zone_rad_s: float = 0.02
    tanh_velocity_rad_s: float = 0.01
    model: FrictionModel = "kufieta"

    def __post_init__(self) -> None:
        for name in ("coulomb_nm", "viscous_nms"):
            arr = _frozen_array(getattr(self, name), (N_JOINTS,), f"friction.{name}")
            if np.any(arr < 0):
                raise ConfigurationError(f"friction.{name}", arr.tolist(), "non-negative values")
            object.__setattr__(self, name, arr)
        if not (np.isfinite(self.dead_zone_rad_s) and self.dead_zone_rad_s >= 0):
            raise ConfigurationError("friction.dead_zone_rad_s", self.dead_zone_rad_s, "a finite value >= 0 [rad/s]")
        if not (np.isfinite(self.tanh_velocity_rad_s) and self.tanh_velocity_rad_s > 0):
            raise ConfigurationError(
                "friction.tanh_velocity_rad_s", self.tanh_velocity_rad_s, "a finite value > 0 [rad/s]"
            )
        if self.model not in ("kufieta", "tanh", "none"):
            raise ConfigurationError("friction.model", self.model, "'kufieta', 'tanh' or 'none'")

    def with_model(self, model: FrictionModel) -> "FrictionParameters":
        """The same coefficients under another friction model."""
        return FrictionParameters(
            self.coulomb_nm, self.viscous_nms, self.dead_zone_rad_s, self.tanh_velocity_rad_s, model
        )

    def scaled(self, factor: float) -> "FrictionParameters":
        """The Coulomb and viscous coefficients times ``factor`` (>= 0)."""
        if not (np.isfinite(factor) and factor >= 0):
            raise ConfigurationError("friction_scale", factor, "a finite factor >= 0")
        return FrictionParameters(
            self.coulomb_nm * factor, self.viscous_nms * factor, self.dead_zone_rad_s, self.tanh_velocity_rad_s,
            self.model,
        )


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Actuator and range limits of the arm.

    Attributes:
        torque_nm: maximum joint torque magnitude [N m].
        speed_rad_s: maximum joint speed magnitude [rad/s].
        position_lower_rad, position_upper_rad: joint range [rad].
    """

    torque_nm: np.ndarray
    speed_rad_s: np.ndarray
    position_lower_rad: np.ndarray
    position_upper_rad: np.ndarray

    def __post_init__(self) -> None:
        for name in ("torque_nm", "speed_rad_s", "position_lower_rad", "position_upper_rad"):
            object.__setattr__(self, name, _frozen_array(getattr(self, name), (N_JOINTS,), f"limits.{name}"))
        for name in ("torque_nm", "speed_rad_s"):
            if np.any(getattr(self, name) <= 0):
                raise ConfigurationError(f"limits.{name}", getattr(self, name).tolist(), "positive values")
        if np.any(self.position_lower_rad >= self.position_upper_rad):
            raise ConfigurationError(
                "limits.position_lower_rad", self.position_lower_rad.tolist(), "values below position_upper_rad"
            )


@dataclass(frozen=True, eq=False)
class RobotParameters:
    """Everything that defines one simulated UR5.

    Attributes:
        name: parameter-set name.
        dh: kinematic chain.
        links: inertial data of links 1..6, each in its DH link frame.
        gravity_m_s2: gravity in the base frame [m/s^2].
        friction: plant friction.
        limits: actuator and range limits.
        armature_kgm2: reflected rotor inertia added to each joint [kg m^2].
    """

    name: str
    dh: DhParameters
    links: tuple[LinkInertia, ...]
    gravity_m_s2: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    friction: FrictionParameters = field(default_factory=lambda: _KUFIETA_FRICTION)
    limits: JointLimits = field(default_factory=lambda: _UR5_LIMITS)
    armature_kgm2: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, DEFAULT_ARMATURE_KGM2))

    def __post_init__(self) -> None:
        armature = _frozen_array(self.armature_kgm2, (N_JOINTS,), "armature_kgm2")
        if np.any(armature < 0):
            raise ConfigurationError("armature_kgm2", armature.tolist(), "non-negative values [kg m^2]")
        object.__setattr__(self, "armature_kgm2", armature)
        if len(self.links) != N_JOINTS or not all(isinstance(k, LinkInertia) for k in self.links):
            raise ConfigurationError("links", self.links, f"{N_JOINTS} LinkInertia entries")
        object.__setattr__(self, "links", tuple(self.links))
        object.__setattr__(self, "gravity_m_s2", _frozen_array(self.gravity_m_s2, (3,), "gravity_m_s2"))


_MM = 1e-3

#: Reflected rotor inertia of every joint [kg m^2] (MuJoCo Menagerie's UR5e value).
DEFAULT_ARMATURE_KGM2 = 0.1

_DH_SETS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    # name: (d_1..d_6, a_1..a_6) [m]
    "paper": ((0.08916, 0.0, 0.0, 0.1092, 0.0947, 0.0823), (0.0, -0.425, -0.392, 0.0, 0.0, 0.0)),
    "ur5_cb3": ((0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823), (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)),
    "kufieta_model_c": ((0.0892, 0.0, 0.0, 0.109, 0.093, 0.082), (0.0, -0.425, -0.39243, 0.0, 0.0, 0.0)),
}
_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


def _cyl(h_mm: float, r_mm: float, offset_mm: tuple[float, float, float], m_kg: float, axis: str) -> Cylinder:
    return Cylinder(h_mm * _MM, r_mm * _MM, np.array(offset_mm) * _MM, m_kg, axis)  # type: ignore[arg-type]


def kufieta_model_c_links() -> tuple[LinkInertia, ...]:
    """Kufieta's Model C links 1..6: centres of mass [mm in the facts] and cylinder data."""
    com_mm = [
        (0.0, -25.61, 1.93),
        (212.5, 0.0, 113.36),
        (119.93, 0.0, 26.5),
        (0.0, -1.8, 16.34),
        (0.0, 1.8, 16.34),
        (0.0, 0.0, -1.159),
    ]
    wrist = (_cyl(48.46, 38.4, (0, 0, 9.43), 1.0, "z"), _cyl(56.54, 38.4, (0, 0, -43.07), 0.219, "z"))
    cylinders = [
        (_cyl(54.19, 58.9, (0, -12.29, 0), 3.0, "y"), _cyl(75.81, 58.9, (0, 52.71, 0), 0.7, "y")),
        (
            _cyl(54.19, 58.9, (-212.5, 0, -16.26), 3.0, "z"),
            _cyl(75.81, 58.9, (-212.5, 0, 48.74), 0.7, "z"),
            _cyl(307.2, 43.0, (0, 0, 21.64), 0.993, "x"),
            _cyl(54.19, 58.9, (212.5, 0, -16.26), 3.0, "z"),
            _cyl(75.81, 58.9, (212.5, 0, 48.74), 0.7, "z"),
        ),
        (
            _cyl(48.46, 38.4, (-119.93, 0, 19.27), 1.0, "z"),
            _cyl(56.54, 38.4, (-119.93, 0, -33.23), 0.219, "z"),
            _cyl(294.7, 37.6, (65.82, 0, -9.0), 0.686, "x"),
            _cyl(52.75, 58.9, (272.07, 0, 17.12), 0.1, "z"),
            _cyl(37.3, 58.9, (272.07, 0, -27.9), 0.27, "z"),
        ),
        wrist,
        wrist,
        (_cyl(35.0, 38.4, (0, 0, 0), 0.1879, "z"),),
    ]
    return tuple(
        LinkInertia.from_cylinders(np.array(c) * _MM, cyl) for c, cyl in zip(com_mm, cylinders, strict=True)
    )


#: Kufieta's plant friction: F = (7.2, 5.5, 5.7, 0.7, 0.7, 0.65), Coulomb [N m] = viscous [N m s/rad].
_KUFIETA_F = (7.2, 5.5, 5.7, 0.7, 0.7, 0.65)
_KUFIETA_FRICTION = FrictionParameters(coulomb_nm=_KUFIETA_F, viscous_nms=_KUFIETA_F, dead_zone_rad_s=0.02)

#: UR5 CB3: torque 150/150/150/28/28/28 N m; 180 deg/s; +-2 pi, the elbow +-pi (ur_description).
_UR5_LIMITS = JointLimits(
    torque_nm=(150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
    speed_rad_s=(np.pi,) * N_JOINTS,
    position_lower_rad=(-2 * np.pi, -2 * np.pi, -np.pi, -2 * np.pi, -2 * np.pi, -2 * np.pi),
    position_upper_rad=(2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi),
)


#: The ``ur5_identified`` links (the UR controller's own model of the arm): every link's
#: inertial parameters and the rotor inertias fitted to the real UR5's target torque
#: ``log_m_target`` at its target motion, both recorded movements of ``shared/data/ur5_recorded``
#: (Movement_No1, Movement_No7_Acc_slow_Verify_Model_short; 5,714 samples at 125 Hz),
#: ``scripts/identify_dynamics.py``: of the 66 standard parameters (10 a link and one rotor
#: inertia a joint) 40 base combinations are identifiable (condition number 18.4, unit-norm
#: columns); the full set is the physically consistent one (every link's pseudo-inertia
#: positive definite: Wensing, Kim and Slotine, RA-L 2017) nearest to Kufieta's Model C
#: within 1 % of the best consistent fit's mean squared error (RMS 2.5e-4 N m; fitted on one
#: movement, the other within 9.2e-4 N m RMS on every joint). Model C decides what the data
#: cannot see (link 1's mass and centre of mass, link 2's mass, ...). Per link, in its DH
#: frame: (mass [kg], centre of mass [m], inertia about the centre of mass [kg m^2] as xx, yy,
#: zz, xy, xz, yz). ``docs/identification.md`` has the method, intervals and residuals.
_UR5_IDENTIFIED_LINK_DATA: tuple[tuple[float, tuple[float, float, float], tuple[float, ...]], ...] = (
    (3.700000002, (0.0, -0.02561000009, 0.001929999997),
     (0.006676382326, 0.006418038576, 0.006676382326, 0.0, 0.0, -1.090486224e-12)),
    (8.393000013, (0.2108168479, 6.729754147e-07, 0.1133599997),
     (0.1836707968, 0.1815120988, 0.3492329874, -0.0003000768583, -0.00177694512, -3.560950727e-05)),
    (2.561259278, (0.1021975831, 3.463439513e-06, 0.02892057302),
     (0.00111747377, 0.001130077585, 0.0004002123947, 0.000143439438, 1.123919848e-05, 1.779545258e-05)),
    (0.9306124093, (8.844601079e-06, 0.02002166332, 0.02719204052),
     (0.001362124307, 0.0004186873902, 0.000973857185, -2.83898188e-05, 2.361081332e-05, 0.0005964014382)),
    (1.198581417, (5.095316919e-07, 0.004474519545, 0.01713607579),
     (3.52657436e-05, 2.706921572e-05, 3.027155656e-05, -1.066131084e-06, 2.439877829e-06, 4.053836721e-06)),
    (0.1864866008, (5.883977333e-06, -3.490495947e-05, -0.002490192128),
     (7.109039739e-05, 6.23025295e-05, 6.250420993e-05, 2.079291447e-05, -1.791656743e-05, 2.210056185e-05)),
)


def ur5_identified_links() -> tuple[LinkInertia, ...]:
    """The identified links 1..6 (:data:`_UR5_IDENTIFIED_LINK_DATA`), each with Model C's
    cylinders as its geometry only (the URDF's visuals): their masses and tensors are not these."""
    out = []
    for (mass, com, (ixx, iyy, izz, ixy, ixz, iyz)), geometry in zip(
        _UR5_IDENTIFIED_LINK_DATA, kufieta_model_c_links(), strict=True
    ):
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        out.append(LinkInertia(mass_kg=mass, com_m=np.array(com), inertia_kgm2=inertia, cylinders=geometry.cylinders))
    return tuple(out)


#: Rotor inertia of the ``ur5_identified`` set [kg m^2], fitted with its links (above). The
#: unconstrained least squares of the base parameters gives I_3 1.9155 (95 %, Newey-West:
#: 1.9153-1.9157), I_4 0.15984 (0.15971-0.15997), I_5 0.15987 (0.15981-0.15992), I_6 0.15989
#: (0.15983-0.15995); the consistent set's I_5 and I_6 sit 6e-5 lower (wrist 3 is at the
#: consistency margin). I_1 and I_2 are identifiable only together with link inertias (I_1
#: with link 1's about the base axis, where Model C decides the split). About a harmonic
#: drive's ratio squared (100^2) times a UR motor's rotor inertia.
UR5_IDENTIFIED_ARMATURE_KGM2: tuple[float, ...] = (
    1.721295083, 1.563919895, 1.915467239, 0.1598447233, 0.1598032933, 0.1598026042)

#: Joint friction of the ``ur5_identified`` plant (``kufieta`` form: dead zone 0.02 rad/s, then
#: F_c sign(v) + F_v v_dz). Joints 1 to 4: fitted with the torque constants from the motor
#: currents ``log_i_actual`` against the identified model's torque, samples with
#: |qd| > 0.05 rad/s of both movements (speeds up to 1.06 rad/s: beyond that F_v is an
#: extrapolation); 95 % intervals F_c 5.89-6.49, 7.03-8.13, 6.14-6.85, 1.43-1.77 N m, F_v
#: 6.72-7.84, 9.35-12.27, 7.19-8.74, 0.56-0.88 N m s/rad; torque constants 8.26, 10.57, 10.22,
#: 6.29 N m/A. Joints 5 and 6 are not identified (their model torque is too small against
#: their friction to fix the torque constant: the two movements alone disagree on k by a
#: factor of up to 3.7): they keep Kufieta's F = 0.7 and 0.65.
UR5_IDENTIFIED_FRICTION = FrictionParameters(
    coulomb_nm=(6.19, 7.578, 6.496, 1.597, 0.7, 0.65),
    viscous_nms=(7.277, 10.806, 7.969, 0.72, 0.7, 0.65),
    dead_zone_rad_s=0.02,
)

#: The kinematic set and the default friction and rotor inertia of every parameter set.
_SETS: dict[str, tuple[str, FrictionParameters, tuple[float, ...]]] = {
    "paper": ("paper", _KUFIETA_FRICTION, (DEFAULT_ARMATURE_KGM2,) * N_JOINTS),
    "ur5_cb3": ("ur5_cb3", _KUFIETA_FRICTION, (DEFAULT_ARMATURE_KGM2,) * N_JOINTS),
    "kufieta_model_c": ("kufieta_model_c", _KUFIETA_FRICTION, (DEFAULT_ARMATURE_KGM2,) * N_JOINTS),
    "ur5_identified": ("ur5_cb3", UR5_IDENTIFIED_FRICTION, UR5_IDENTIFIED_ARMATURE_KGM2),
}


def robot_parameters(name: str = "paper", armature_kgm2: float | np.ndarray | None = None) -> RobotParameters:
    """The named parameter set: ``"paper"``, ``"ur5_cb3"``, ``"kufieta_model_c"`` or ``"ur5_identified"``.

    The kinematics differ between sets; every set has the UR5 CB3 limits. ``paper``,
    ``ur5_cb3`` and ``kufieta_model_c`` share Kufieta's Model C links, his plant friction and
    a rotor inertia of 0.1 kg m^2 a joint; ``ur5_identified`` has the ``ur5_cb3`` kinematics
    and the links, rotor inertias and friction identified from the recorded real UR5
    (:func:`ur5_identified_links`, :data:`UR5_IDENTIFIED_ARMATURE_KGM2`,
    :data:`UR5_IDENTIFIED_FRICTION`, which say from which data and how). ``armature_kgm2`` (a number or six) [kg m^2] replaces the
    set's rotor inertia; None keeps it; 0 gives Kufieta's rigid-body model exactly.

    Raises:
        ConfigurationError: for an unknown name.
    """
    if name not in _SETS:
        raise ConfigurationError("robot", name, f"one of {', '.join(PARAMETER_SET_NAMES)}")
    kinematics, friction, own_armature = _SETS[name]
    d, a = _DH_SETS[kinematics]
    armature = own_armature if armature_kgm2 is None else armature_kgm2
    return RobotParameters(
        name=name,
        dh=DhParameters(d_m=d, a_m=a, alpha_rad=_ALPHA),
        links=ur5_identified_links() if name == "ur5_identified" else kufieta_model_c_links(),
        friction=friction,
        armature_kgm2=np.broadcast_to(np.asarray(armature, dtype=float), (N_JOINTS,)),
    )


def robot_from_config(section: Mapping[str, Any], prefix: str = "robot") -> RobotParameters:
    """``{parameter_set: paper|ur5_cb3|kufieta_model_c|ur5_identified, armature_kgm2: number or 6}``.

    Without ``armature_kgm2`` the set keeps its own rotor inertia (0.1 kg m^2 a joint, the
    identified ones for ``ur5_identified``).
    """
    for key in section:
        if key not in ("parameter_set", "armature_kgm2"):
            raise ConfigurationError(f"{prefix}.{key}", section[key], "one of the keys armature_kgm2, parameter_set")
    name = section.get("parameter_set", "paper")
    if name not in PARAMETER_SET_NAMES:
        raise ConfigurationError(f"{prefix}.parameter_set", name, f"one of {', '.join(PARAMETER_SET_NAMES)}")
    if "armature_kgm2" not in section:
        return robot_parameters(name)
    armature = section["armature_kgm2"]
    try:
        arr = np.broadcast_to(np.asarray(armature, dtype=float), (N_JOINTS,))
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{prefix}.armature_kgm2", armature, "a number or 6 numbers [kg m^2]") from exc
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > 10):
        raise ConfigurationError(f"{prefix}.armature_kgm2", armature, "values in [0, 10] kg m^2")
    return robot_parameters(name, armature_kgm2=arr)
