"""The simulated UR5 arm: rigid-body dynamics, joint friction, torque saturation, integration.

The plant is eq. (1) with the friction the controller never sees:

    M(q) qdd + C(q, qd) qd + G(q) + F(qd) = tau_applied,   tau_applied = sat(tau_cmd)

written as a first-order system x = (q, qd), ``f(t, x, u, params) -> xdot`` (the
python-control convention), and integrated over one control period with the torque held
(zero-order hold).

Integration scheme (chosen by measurement, ``scripts/plant_energy_drift.py``): classical
fourth-order Runge-Kutta. Released from rest, unforced and frictionless, from three poses,
the arm's total energy drifts over 10 s at a 1 ms period (max |E - E0| over the swing of
potential energy) as follows:

=====================  ==================  ==================  ======================
scheme                 rotor inertia 0.1   Kufieta rigid body  cost a period
=====================  ==================  ==================  ======================
RK4, 1 sub-step        5.3e-10 .. 4.0e-9   1.2e-7 .. 5.0e-6    4 ABA evaluations
RK4, 2 sub-steps       3.4e-11 .. 2.5e-10  2.1e-8 .. 3.7e-7    8
semi-implicit Euler    0.020 .. 0.038      0.14                1
same, 10 sub-steps     0.0017 .. 0.0027    0.012               10
=====================  ==================  ==================  ======================

The free fall reaches joint speeds far above the arm's 3.14 rad/s limit, so these are
worst cases. Default: RK4 with one sub-step; a model without rotor inertia
(``armature_kgm2=0``) needs two to stay below 1e-6.

A command that is not six finite numbers raises :class:`InvalidCommandError`; states are
immutable, so a rejected command leaves the state untouched.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin

from ur5_smfc.core.errors import ConfigurationError, InvalidCommandError
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import N_JOINTS, FrictionParameters

__all__ = [
    "PlantState",
    "PlantConfig",
    "PlantParams",
    "PlantStep",
    "Ur5Plant",
    "friction_torque",
    "saturate",
    "validate_torque",
    "dynamics",
]

Integrator = Literal["rk4", "semi_implicit_euler"]


def _readonly(value: np.ndarray, name: str) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != (N_JOINTS,):
        raise ValueError(f"{name} must have shape ({N_JOINTS},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PlantState:
    """Joint positions q [rad] and velocities qd [rad/s] at time t_s [s]."""

    q: np.ndarray
    qd: np.ndarray
    t_s: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", _readonly(self.q, "q"))
        object.__setattr__(self, "qd", _readonly(self.qd, "qd"))

    @classmethod
    def at_rest(cls, q: np.ndarray, t_s: float = 0.0) -> "PlantState":
        """A state at joint positions ``q`` [rad] with zero velocity."""
        return cls(q=q, qd=np.zeros(N_JOINTS), t_s=t_s)


@dataclass(frozen=True)
class PlantConfig:
    """Integration settings of the plant.

    Attributes:
        dt_s: control period [s] over which the torque is held.
        substeps: integration steps per period.
        integrator: ``"rk4"`` (default) or ``"semi_implicit_euler"``.
    """

    dt_s: float = 1e-3
    substeps: int = 1
    integrator: Integrator = "rk4"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt_s) and 0.0 < self.dt_s <= 0.1):
            raise ConfigurationError("plant.dt_s", self.dt_s, "a period in (0, 0.1] s")
        if not (isinstance(self.substeps, int) and 1 <= self.substeps <= 1000):
            raise ConfigurationError("plant.substeps", self.substeps, "an integer in [1, 1000]")
        if self.integrator not in ("rk4", "semi_implicit_euler"):
            raise ConfigurationError("plant.integrator", self.integrator, "'rk4' or 'semi_implicit_euler'")


@dataclass(frozen=True, eq=False)
class PlantParams:
    """What ``dynamics`` needs: the true model and the plant friction."""

    model: Ur5Model
    friction: FrictionParameters


@dataclass(frozen=True, eq=False)
class PlantStep:
    """Result of one plant step.

    Attributes:
        state: the state one period later.
        applied_torque_nm: the saturated torque the motors applied [N m].
        friction_torque_nm: friction at the start of the period [N m] (for logging).
        saturated: per joint, whether the command was clipped.
    """

    state: PlantState
    applied_torque_nm: np.ndarray
    friction_torque_nm: np.ndarray
    saturated: np.ndarray = field(repr=False)


def friction_torque(qd: np.ndarray, friction: FrictionParameters) -> np.ndarray:
    """Joint friction torque F(qd) [N m] opposing the motion, per ``friction.model``.

    ``kufieta``: zero for |v| <= dead zone, else Fc sign(v_dz) + Fv v_dz with
    v_dz = v - dead_zone sign(v), that is sign(v) (Fc + Fv (|v| - dead_zone)).
    ``tanh``: Fc tanh(v / v_s) + Fv v. ``none``: zero.
    """
    v = np.asarray(qd, dtype=float)
    if friction.model == "none":
        return np.zeros_like(v)
    if friction.model == "tanh":
        return friction.coulomb_nm * np.tanh(v / friction.tanh_velocity_rad_s) + friction.viscous_nms * v
    excess = np.abs(v) - friction.dead_zone_rad_s
    return np.sign(v) * (friction.coulomb_nm + friction.viscous_nms * excess) * (excess > 0.0)


def validate_torque(tau_nm: object) -> np.ndarray:
    """Return the command as a (6,) float array, or raise InvalidCommandError saying why."""
    try:
        tau = np.asarray(tau_nm, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidCommandError(f"torque command is not numeric: {tau_nm!r}") from exc
    if tau.shape != (N_JOINTS,):
        raise InvalidCommandError(f"torque command must have {N_JOINTS} values, got shape {tau.shape}")
    bad = ~np.isfinite(tau)
    if np.any(bad):
        raise InvalidCommandError(f"torque command has non-finite values at joints {np.flatnonzero(bad).tolist()}")
    return tau


def saturate(tau_nm: np.ndarray, limit_nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip each joint torque to +-limit [N m]; returns (clipped torque, per-joint clipped flag)."""
    clipped = np.clip(tau_nm, -limit_nm, limit_nm)
    return clipped, clipped != tau_nm


def dynamics(t_s: float, x: np.ndarray, u: np.ndarray, params: PlantParams) -> np.ndarray:
    """State derivative xdot = (qd, qdd) of eq. (1) with friction, for applied torque u [N m].

    ``t_s`` is unused (the plant is time-invariant) and kept for the f(t, x, u, params) form.
    """
    del t_s
    q, qd = x[:N_JOINTS], x[N_JOINTS:]
    qdd = params.model.forward_dynamics(q, qd, u - friction_torque(qd, params.friction))
    return np.concatenate((qd, qdd))


class Ur5Plant:
    """The simulated arm: one call of :meth:`step` advances one control period."""

    def __init__(
        self,
        model: Ur5Model,
        config: PlantConfig | None = None,
        friction: FrictionParameters | None = None,
    ) -> None:
        """A plant on ``model``'s dynamics; friction and limits default to the model's parameter set."""
        self.model = model
        self.config = config or PlantConfig()
        self.params = PlantParams(model=model, friction=friction or model.params.friction)
        self.torque_limit_nm = np.array(model.params.limits.torque_nm)

    def step(self, state: PlantState, tau_cmd_nm: object) -> PlantStep:
        """Apply ``tau_cmd_nm`` (saturated) for one period from ``state``.

        Raises:
            InvalidCommandError: the command is not six finite numbers (state untouched).
        """
        tau = validate_torque(tau_cmd_nm)
        applied, saturated = saturate(tau, self.torque_limit_nm)
        applied.setflags(write=False)
        h = self.config.dt_s / self.config.substeps
        x = np.concatenate((state.q, state.qd))
        t = state.t_s
        advance = _rk4 if self.config.integrator == "rk4" else _semi_implicit_euler
        for _ in range(self.config.substeps):
            x = advance(t, x, applied, self.params, h)
            t += h
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(f"plant integration diverged from state q={state.q}, qd={state.qd}")
        return PlantStep(
            state=PlantState(q=x[:N_JOINTS], qd=x[N_JOINTS:], t_s=state.t_s + self.config.dt_s),
            applied_torque_nm=applied,
            friction_torque_nm=friction_torque(state.qd, self.params.friction),
            saturated=saturated,
        )

    def total_energy(self, state: PlantState) -> float:
        """Kinetic plus potential energy [J] of ``state``."""
        return self.model.kinetic_energy(state.q, state.qd) + self.model.potential_energy(state.q)


def _qdd(params: PlantParams, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Joint accelerations of eq. (1) with friction (Pinocchio's ABA, no argument checks)."""
    m = params.model
    return pin.aba(m.model, m.data, q, qd, u - friction_torque(qd, params.friction)).copy()


def _rk4(t: float, x: np.ndarray, u: np.ndarray, params: PlantParams, h: float) -> np.ndarray:
    del t
    q, v = x[:N_JOINTS], x[N_JOINTS:]
    a1 = _qdd(params, q, v, u)
    v2 = v + 0.5 * h * a1
    a2 = _qdd(params, q + 0.5 * h * v, v2, u)
    v3 = v + 0.5 * h * a2
    a3 = _qdd(params, q + 0.5 * h * v2, v3, u)
    v4 = v + h * a3
    a4 = _qdd(params, q + h * v3, v4, u)
    out = np.empty(2 * N_JOINTS)
    out[:N_JOINTS] = q + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
    out[N_JOINTS:] = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return out


def _semi_implicit_euler(t: float, x: np.ndarray, u: np.ndarray, params: PlantParams, h: float) -> np.ndarray:
    del t
    q, v = x[:N_JOINTS], x[N_JOINTS:]
    qd = v + h * _qdd(params, q, v, u)
    return np.concatenate((q + h * qd, qd))
