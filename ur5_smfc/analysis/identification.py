"""Rotor inertia and joint friction of the UR5, identified from recorded logs by linear least squares.

Three regressions (method, criteria and results: ``docs/identification.md``):

- rotor inertia, per joint j, on the controller's target torque: ``tau_target_j - ID_j(q, qd,
  qdd) = I_j qdd_j`` with ID the rigid-body inverse dynamics (eq. 1 without friction) of
  ``ur5_cb3`` kinematics and Kufieta's Model C links, at the targets (q, qd, qdd);
- motor current, per joint, on the samples where it moves: ``i_j = (tau_j + F_v v_dz + F_c
  sgn(v)) / k_j`` with tau the identified model's torque, v_dz = v - dead zone sgn(v) as in
  the plant's friction; linear in (1 / k, F_v / k, F_c / k);
- the controller's own model: every inertial parameter of the chain plus the rotor
  inertias, reduced to the identifiable (base) parameters (:func:`fit_base_parameters`), and
  a physically consistent full set of them, by LMI-constrained least squares with a prior
  toward Kufieta's Model C (:func:`identify_consistent_model`; the convex program is in
  :mod:`ur5_smfc.analysis.inertial_parameters`).

Confidence intervals use a Newey-West (Bartlett) covariance within each movement, since the
residuals are correlated in time; :func:`least_squares` also keeps the white-noise one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np
import pinocchio as pin

from ur5_smfc.analysis.inertial_parameters import (
    N_LINK_PARAMETERS,
    BaseParameters,
    ConsistentFit,
    ConsistentFitSettings,
    InertialParameterError,
    base_parameters,
    fit_consistent_parameters,
    link_from_parameters,
    link_parameters,
    parameter_names,
)
from ur5_smfc.analysis.ur5_logs import RecordedMovement
from ur5_smfc.core.errors import ConfigurationError, Ur5SmfcError
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import N_JOINTS, DhParameters, LinkInertia, RobotParameters

__all__ = [
    "IdentificationError",
    "LinearFit",
    "least_squares",
    "newey_west_covariance",
    "lag_samples",
    "rms",
    "batch_inverse_dynamics",
    "target_torque_error",
    "RotorInertiaEstimate",
    "fit_rotor_inertia",
    "FoldResult",
    "cross_validate_rotor_inertia",
    "friction_regressor",
    "CurrentModelFit",
    "fit_current_model",
    "FrictionCriteria",
    "FrictionDecision",
    "assess_friction",
    "FULL_PARAMETER_NAMES",
    "full_regressor",
    "standard_parameters",
    "links_from_standard_parameters",
    "model_base_parameters",
    "base_columns",
    "BaseFit",
    "fit_base_parameters",
    "ConsistentModel",
    "identify_consistent_model",
    "ConsistentFold",
    "cross_validate_consistent",
    "ControllerModel",
    "fit_controller_model",
    "inertia_mismatch",
    "bang_bang_states",
    "minimum_diagonal_inertia",
    "smallest_mass_matrix_eigenvalue",
]


class IdentificationError(Ur5SmfcError):
    """The data cannot support a fit (too few samples, a regressor without excitation)."""


def _check_level(level: float) -> float:
    if not (isinstance(level, (int, float)) and 0.0 < float(level) < 1.0):
        raise ConfigurationError("level", level, "a confidence level in (0, 1)")
    return float(level)


@dataclass(frozen=True, eq=False)
class LinearFit:
    """The least-squares solution of ``A x = b`` and its statistics.

    Attributes:
        names: one name a column (coefficient).
        coefficients: x (p,).
        covariance: Newey-West covariance of x (p, p), autocorrelation within each block.
        covariance_white: the white-noise covariance s^2 (A^T A)^-1 (p, p).
        residual_rms: RMS of A x - b over all samples [unit of b].
        n_samples: rows of A.
        condition_number: of A with its columns scaled to unit norm.
        hac_lag: Bartlett window of the Newey-West covariance [samples].
    """

    names: tuple[str, ...]
    coefficients: np.ndarray
    covariance: np.ndarray
    covariance_white: np.ndarray
    residual_rms: float
    n_samples: int
    condition_number: float
    hac_lag: int

    def standard_errors(self) -> np.ndarray:
        """Newey-West standard errors of the coefficients (p,)."""
        return np.sqrt(np.diag(self.covariance))

    def confidence_intervals(self, level: float = 0.95) -> np.ndarray:
        """Normal-approximation intervals (p, 2): coefficient -+ z se, Newey-West se."""
        z = NormalDist().inv_cdf(0.5 + _check_level(level) / 2.0)
        se = self.standard_errors()
        return np.column_stack([self.coefficients - z * se, self.coefficients + z * se])

    def predict(self, regressor: np.ndarray) -> np.ndarray:
        """A x for a regressor with the same columns (n, p) -> (n,)."""
        a = np.asarray(regressor, dtype=float)
        if a.ndim != 2 or a.shape[1] != len(self.names):
            raise ValueError(f"regressor must have shape (n, {len(self.names)}), got {a.shape}")
        return a @ self.coefficients


def newey_west_covariance(
    blocks: Sequence[tuple[np.ndarray, np.ndarray]], gram_inverse: np.ndarray, lag: int
) -> np.ndarray:
    """(A^T A)^-1 S (A^T A)^-1 with S the Bartlett-weighted sum of the score autocovariances.

    Args:
        blocks: (A_b, r_b) per independent block (a movement): its rows and their residuals;
            lags never cross blocks.
        gram_inverse: (A^T A)^-1 of all the rows (p, p).
        lag: window L [samples]; weights 1 - l / (L + 1), l = 1..L. L = 0 gives White's
            heteroskedasticity-consistent covariance.
    """
    if isinstance(lag, bool) or not isinstance(lag, (int, np.integer)) or lag < 0:
        raise ConfigurationError("lag", lag, "an integer >= 0 [samples]")
    p = gram_inverse.shape[0]
    meat = np.zeros((p, p))
    n_total = 0
    for a, r in blocks:
        g = a * r[:, None]
        n_total += len(r)
        meat += g.T @ g
        for ell in range(1, min(lag, len(r) - 1) + 1):
            gamma = g[ell:].T @ g[:-ell]
            meat += (1.0 - ell / (lag + 1.0)) * (gamma + gamma.T)
    scale = n_total / max(n_total - p, 1)
    return scale * gram_inverse @ meat @ gram_inverse


def least_squares(
    blocks: Sequence[tuple[np.ndarray, np.ndarray]], names: Sequence[str], hac_lag: int = 0
) -> LinearFit:
    """Solve the stacked ``A x = b`` of every block, with both covariances (see :class:`LinearFit`).

    Args:
        blocks: (A_b (n_b, p), b_b (n_b,)) per independent block (a movement).
        names: p coefficient names.
        hac_lag: Newey-West window [samples].

    Raises:
        IdentificationError: fewer rows than 2 p, or a column without excitation (the
            scaled regressor's condition number above 1e8).
        ValueError: inconsistent shapes.
    """
    names = tuple(names)
    p = len(names)
    if not blocks:
        raise IdentificationError("least squares needs at least one block of data")
    checked = []
    for a, b in blocks:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        if a.ndim != 2 or a.shape[1] != p or b.shape != (a.shape[0],):
            raise ValueError(f"a block must be A (n, {p}) and b (n,), got {a.shape} and {b.shape}")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise ValueError("regressor and data must be finite")
        checked.append((a, b))
    a_all = np.vstack([a for a, _ in checked])
    b_all = np.concatenate([b for _, b in checked])
    n = len(b_all)
    if n < 2 * p:
        raise IdentificationError(f"{n} samples cannot determine {p} coefficients {names}")
    norms = np.linalg.norm(a_all, axis=0)
    if np.any(norms == 0.0):
        dead = [names[i] for i in np.flatnonzero(norms == 0.0)]
        raise IdentificationError(f"the data never excite {dead}")
    cond = float(np.linalg.cond(a_all / norms))
    if not cond < 1e8:
        raise IdentificationError(f"the columns {names} are linearly dependent (condition number {cond:.3g})")
    x, *_ = np.linalg.lstsq(a_all, b_all, rcond=None)
    gram_inv = np.linalg.inv(a_all.T @ a_all)
    residuals = [a @ x - b for a, b in checked]
    r_all = np.concatenate(residuals)
    s2 = float(r_all @ r_all) / max(n - p, 1)
    hac = newey_west_covariance([(a, r) for (a, _), r in zip(checked, residuals, strict=True)], gram_inv, hac_lag)
    return LinearFit(
        names=names,
        coefficients=x,
        covariance=hac,
        covariance_white=s2 * gram_inv,
        residual_rms=float(np.sqrt(np.mean(r_all**2))),
        n_samples=n,
        condition_number=cond,
        hac_lag=int(hac_lag),
    )


def lag_samples(movement: RecordedMovement, window_s: float) -> int:
    """The Newey-West window [samples] covering ``window_s`` [s] at the movement's median period."""
    if not (isinstance(window_s, (int, float)) and np.isfinite(window_s) and window_s >= 0):
        raise ConfigurationError("hac_window_s", window_s, "a duration >= 0 [s]")
    dt = float(np.median(np.diff(movement.t_s))) if len(movement.t_s) > 1 else 1.0
    return int(round(window_s / dt))


def rms(x: np.ndarray) -> np.ndarray:
    """Root mean square over the samples (axis 0)."""
    a = np.asarray(x, dtype=float)
    return np.sqrt(np.mean(a**2, axis=0))


def batch_inverse_dynamics(model: Ur5Model, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """``model.inverse_dynamics`` at every sample: (N, 6) arrays in, (N, 6) torques [N m] out."""
    q, qd, qdd = (np.asarray(x, dtype=float) for x in (q, qd, qdd))
    if q.ndim != 2 or q.shape[1] != N_JOINTS or qd.shape != q.shape or qdd.shape != q.shape:
        raise ValueError(f"q, qd, qdd must be (N, {N_JOINTS}) arrays, got {q.shape}, {qd.shape}, {qdd.shape}")
    return np.array([model.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)]).reshape(q.shape)


def target_torque_error(model: Ur5Model, movement: RecordedMovement) -> np.ndarray:
    """Model torque at the controller's targets minus its target torque ``m_target``, (N, 6) [N m]."""
    tau = batch_inverse_dynamics(model, movement["q_target"], movement["qd_target"], movement["qdd_target"])
    return tau - movement["m_target"]


def _rigid(params: RobotParameters) -> RobotParameters:
    return dataclasses.replace(params, armature_kgm2=np.zeros(N_JOINTS))


def _check_movements(movements: Sequence[RecordedMovement], minimum: int = 1) -> tuple[RecordedMovement, ...]:
    movements = tuple(movements)
    if len(movements) < minimum:
        raise IdentificationError(f"needs at least {minimum} movement(s), got {len(movements)}")
    names = [m.name for m in movements]
    if len(set(names)) != len(names):
        raise IdentificationError(f"movement names must be distinct, got {names}")
    return movements


@dataclass(frozen=True, eq=False)
class RotorInertiaEstimate:
    """One rotor inertia a joint, from the target torques of some movements.

    Attributes:
        armature_kgm2: the estimates (6,) [kg m^2].
        fits: the joint's :class:`LinearFit` (one coefficient ``I_j``), per joint.
        movements: names of the movements fitted.
    """

    armature_kgm2: np.ndarray
    fits: tuple[LinearFit, ...]
    movements: tuple[str, ...]

    def confidence_intervals(self, level: float = 0.95) -> np.ndarray:
        """(6, 2) intervals [kg m^2] (Newey-West)."""
        return np.vstack([f.confidence_intervals(level) for f in self.fits])

    def with_parameters(self, params: RobotParameters) -> RobotParameters:
        """``params`` with these rotor inertias."""
        return dataclasses.replace(params, armature_kgm2=self.armature_kgm2)


def fit_rotor_inertia(
    movements: Sequence[RecordedMovement], params: RobotParameters, hac_window_s: float = 1.0
) -> RotorInertiaEstimate:
    """Least squares of ``m_target - ID_rigid(q, qd, qdd)_target = I qdd_target``, joint by joint.

    Args:
        movements: recorded movements (``q_target``, ``qd_target``, ``qdd_target``, ``m_target``).
        params: kinematics and links of the model; its own rotor inertia is ignored.
        hac_window_s: Newey-West window [s].

    Raises:
        IdentificationError: no movement, or a joint never accelerated.
    """
    movements = _check_movements(movements)
    rigid = Ur5Model(_rigid(params))
    residual = [-target_torque_error(rigid, m) for m in movements]
    lag = max(lag_samples(m, hac_window_s) for m in movements)
    fits = tuple(
        least_squares(
            [(m["qdd_target"][:, j : j + 1], r[:, j]) for m, r in zip(movements, residual, strict=True)],
            (f"I_{j + 1}",),
            lag,
        )
        for j in range(N_JOINTS)
    )
    return RotorInertiaEstimate(
        armature_kgm2=np.array([f.coefficients[0] for f in fits]), fits=fits, movements=tuple(m.name for m in movements)
    )


@dataclass(frozen=True, eq=False)
class FoldResult:
    """One fold of leave-one-movement-out cross-validation.

    Attributes:
        held_out: the movement tested.
        trained_on: the movements fitted.
        armature_kgm2: the rotor inertias fitted on them (6,).
        rms_rigid_nm: RMS of the target-torque error on ``held_out`` with no rotor inertia (6,).
        rms_before_nm: the same with ``before_armature_kgm2`` (6,).
        rms_after_nm: the same with the fitted rotor inertias (6,).
        before_armature_kgm2: the reference rotor inertia (6,).
    """

    held_out: str
    trained_on: tuple[str, ...]
    armature_kgm2: np.ndarray
    rms_rigid_nm: np.ndarray
    rms_before_nm: np.ndarray
    rms_after_nm: np.ndarray
    before_armature_kgm2: np.ndarray


def cross_validate_rotor_inertia(
    movements: Sequence[RecordedMovement],
    params: RobotParameters,
    before_armature_kgm2: float | Sequence[float] = 0.1,
    hac_window_s: float = 1.0,
) -> tuple[FoldResult, ...]:
    """Leave one movement out: fit on the others, RMS [N m] on it before and after.

    Raises:
        IdentificationError: fewer than two movements.
    """
    movements = _check_movements(movements, minimum=2)
    before = np.broadcast_to(np.asarray(before_armature_kgm2, dtype=float), (N_JOINTS,)).copy()
    rigid = Ur5Model(_rigid(params))
    reference = Ur5Model(dataclasses.replace(params, armature_kgm2=before))
    folds = []
    for k, held in enumerate(movements):
        train = movements[:k] + movements[k + 1 :]
        est = fit_rotor_inertia(train, params, hac_window_s)
        fitted = Ur5Model(est.with_parameters(params))
        folds.append(
            FoldResult(
                held_out=held.name,
                trained_on=tuple(m.name for m in train),
                armature_kgm2=est.armature_kgm2,
                rms_rigid_nm=rms(target_torque_error(rigid, held)),
                rms_before_nm=rms(target_torque_error(reference, held)),
                rms_after_nm=rms(target_torque_error(fitted, held)),
                before_armature_kgm2=before,
            )
        )
    return tuple(folds)


# ---------------------------------------------------------------------------------------------
# friction from the motor currents


def friction_regressor(qd: np.ndarray, dead_zone_rad_s: float) -> np.ndarray:
    """Columns (v_dz, sgn v) of the plant's friction F_v v_dz + F_c sgn(v), v_dz = v - dz sgn(v).

    Outside the dead zone this is :func:`ur5_smfc.core.plant.friction_torque` (``kufieta``)
    divided into its two coefficients; inside it both columns are zero. (N,) in, (N, 2) out.
    """
    if not (np.isfinite(dead_zone_rad_s) and dead_zone_rad_s >= 0):
        raise ConfigurationError("dead_zone_rad_s", dead_zone_rad_s, "a value >= 0 [rad/s]")
    v = np.asarray(qd, dtype=float)
    outside = np.abs(v) > dead_zone_rad_s
    sgn = np.sign(v) * outside
    return np.column_stack([(v - dead_zone_rad_s * sgn) * outside, sgn])


@dataclass(frozen=True, eq=False)
class CurrentModelFit:
    """``i = (tau + F_v v_dz + F_c sgn v) / k`` for one joint, fitted on its moving samples.

    Attributes:
        joint: joint index 0..5.
        fit: the linear fit of (1 / k [A/(N m)], F_v / k [A s/rad], F_c / k [A]).
        torque_constant_nm_a: k [N m/A].
        viscous_nms: F_v [N m s/rad].
        coulomb_nm: F_c [N m].
        covariance: (3, 3) covariance of (k, F_v, F_c), delta method on the Newey-West one.
        movements: names of the movements fitted.
        min_speed_rad_s: samples with |qd_actual| at or below it were left out.
    """

    joint: int
    fit: LinearFit
    torque_constant_nm_a: float
    viscous_nms: float
    coulomb_nm: float
    covariance: np.ndarray
    movements: tuple[str, ...]
    min_speed_rad_s: float

    @property
    def values(self) -> np.ndarray:
        """(k [N m/A], F_v [N m s/rad], F_c [N m])."""
        return np.array([self.torque_constant_nm_a, self.viscous_nms, self.coulomb_nm])

    def confidence_intervals(self, level: float = 0.95) -> np.ndarray:
        """(3, 2) intervals of (k, F_v, F_c)."""
        z = NormalDist().inv_cdf(0.5 + _check_level(level) / 2.0)
        se = np.sqrt(np.diag(self.covariance))
        return np.column_stack([self.values - z * se, self.values + z * se])


def _current_blocks(
    movements: Sequence[RecordedMovement], model: Ur5Model, joint: int, min_speed_rad_s: float, dead_zone_rad_s: float
) -> list[tuple[np.ndarray, np.ndarray]]:
    blocks = []
    for m in movements:
        tau = batch_inverse_dynamics(model, m["q_target"], m["qd_target"], m["qdd_target"])[:, joint]
        v = m["qd_actual"][:, joint]
        keep = np.abs(v) > min_speed_rad_s
        a = np.column_stack([tau, friction_regressor(v, dead_zone_rad_s)])[keep]
        blocks.append((a, m["i_actual"][keep, joint]))
    return blocks


def fit_current_model(
    movements: Sequence[RecordedMovement],
    model: Ur5Model,
    joint: int,
    min_speed_rad_s: float = 0.05,
    dead_zone_rad_s: float = 0.02,
    hac_window_s: float = 1.0,
) -> CurrentModelFit:
    """Torque constant and friction of ``joint`` from ``i_actual`` against the model torque.

    The model torque is ``model.inverse_dynamics`` at the targets (the identified rotor
    inertia included); friction follows the measured velocity ``qd_actual``. Samples at
    rest (|qd| <= ``min_speed_rad_s``) are left out: there the friction is static, anywhere
    between -F_s and F_s, and the current says nothing about k.

    Raises:
        ConfigurationError: a joint index out of 0..5 or a speed below the dead zone.
        IdentificationError: too few moving samples, or no torque excitation.
    """
    if isinstance(joint, bool) or not isinstance(joint, (int, np.integer)) or not 0 <= joint < N_JOINTS:
        raise ConfigurationError("joint", joint, f"a joint index in 0..{N_JOINTS - 1}")
    if not (np.isfinite(min_speed_rad_s) and min_speed_rad_s >= dead_zone_rad_s):
        raise ConfigurationError("min_speed_rad_s", min_speed_rad_s, f"a speed >= the dead zone {dead_zone_rad_s} rad/s")
    movements = _check_movements(movements)
    blocks = _current_blocks(movements, model, joint, min_speed_rad_s, dead_zone_rad_s)
    lag = max(lag_samples(m, hac_window_s) for m in movements)
    fit = least_squares(blocks, ("1/k", "F_v/k", "F_c/k"), lag)
    a, b, c = fit.coefficients
    if not a > 0:
        raise IdentificationError(f"joint {joint + 1}: the current falls as the torque rises (1/k = {a:.3g})")
    # delta method: (k, F_v, F_c) = (1/a, b/a, c/a)
    jac = np.array([[-1 / a**2, 0, 0], [-b / a**2, 1 / a, 0], [-c / a**2, 0, 1 / a]])
    return CurrentModelFit(
        joint=int(joint),
        fit=fit,
        torque_constant_nm_a=float(1 / a),
        viscous_nms=float(b / a),
        coulomb_nm=float(c / a),
        covariance=jac @ fit.covariance @ jac.T,
        movements=tuple(m.name for m in movements),
        min_speed_rad_s=float(min_speed_rad_s),
    )


def _held_out_current_rms(
    train: Sequence[RecordedMovement], test: RecordedMovement, model: Ur5Model, joint: int, min_speed: float, dz: float
) -> tuple[float, float]:
    """RMS [A] on ``test`` of the full current model and of the torque-only one (i = tau / k)."""
    (a_test, i_test), = _current_blocks([test], model, joint, min_speed, dz)
    blocks = _current_blocks(train, model, joint, min_speed, dz)
    full = least_squares(blocks, ("1/k", "F_v/k", "F_c/k"))
    torque_only = least_squares([(a[:, :1], i) for a, i in blocks], ("1/k",))
    return (
        float(rms(full.predict(a_test) - i_test)),
        float(rms(torque_only.predict(a_test[:, :1]) - i_test)),
    )


@dataclass(frozen=True)
class FrictionCriteria:
    """When the currents support a friction identification of a joint (all must hold).

    Attributes:
        max_relative_spread: the fits on each movement alone agree: for k, F_v and F_c,
            (max - min) over the movements / the pooled value at most this.
        max_relative_ci: the 95 % interval of k is at most this fraction of k either side.
        min_speed_rad_s: moving samples only (|qd_actual| above it) [rad/s].
        dead_zone_rad_s: the plant's friction dead zone [rad/s].
        hac_window_s: Newey-West window [s].
    """

    max_relative_spread: float = 0.25
    max_relative_ci: float = 0.2
    min_speed_rad_s: float = 0.05
    dead_zone_rad_s: float = 0.02
    hac_window_s: float = 1.0

    def __post_init__(self) -> None:
        """Validate every field."""
        for key in ("max_relative_spread", "max_relative_ci"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and 0 < v < 10):
                raise ConfigurationError(key, v, "a fraction in (0, 10)")
        if not (np.isfinite(self.dead_zone_rad_s) and self.dead_zone_rad_s >= 0):
            raise ConfigurationError("dead_zone_rad_s", self.dead_zone_rad_s, "a value >= 0 [rad/s]")
        if not (np.isfinite(self.min_speed_rad_s) and self.min_speed_rad_s >= self.dead_zone_rad_s):
            raise ConfigurationError("min_speed_rad_s", self.min_speed_rad_s, "a speed >= dead_zone_rad_s [rad/s]")


@dataclass(frozen=True, eq=False)
class FrictionDecision:
    """Whether the currents of one joint support its friction, and the evidence.

    Attributes:
        joint: joint index 0..5.
        identified: every criterion holds.
        reasons: the criteria that failed, in words (empty when identified).
        pooled: the fit on every movement.
        per_movement: the fit on each movement alone.
        held_out_rms_a: per movement left out: (RMS [A] of the current model fitted on
            the others, RMS of the torque-only model i = tau / k fitted on them).
    """

    joint: int
    identified: bool
    reasons: tuple[str, ...]
    pooled: CurrentModelFit
    per_movement: tuple[CurrentModelFit, ...]
    held_out_rms_a: tuple[tuple[float, float], ...]


def assess_friction(
    movements: Sequence[RecordedMovement], model: Ur5Model, joint: int, criteria: FrictionCriteria | None = None
) -> FrictionDecision:
    """Fit the current model of ``joint`` on all movements and on each alone; apply ``criteria``.

    Raises:
        IdentificationError: fewer than two movements (nothing to cross-validate on).
    """
    crit = criteria or FrictionCriteria()
    movements = _check_movements(movements, minimum=2)
    kw = {"min_speed_rad_s": crit.min_speed_rad_s, "dead_zone_rad_s": crit.dead_zone_rad_s, "hac_window_s": crit.hac_window_s}
    pooled = fit_current_model(movements, model, joint, **kw)
    reasons: list[str] = []
    per: list[CurrentModelFit] = []
    for m in movements:
        try:
            per.append(fit_current_model([m], model, joint, **kw))
        except IdentificationError as err:
            reasons.append(f"{m.name} alone gives no fit ({err})")
    names = ("k", "F_v", "F_c")
    if np.any(pooled.values <= 0):
        bad = [n for n, v in zip(names, pooled.values, strict=True) if v <= 0]
        reasons.append(f"pooled {', '.join(bad)} not positive ({np.round(pooled.values, 3).tolist()})")
    ci = pooled.confidence_intervals()[0]
    half = (ci[1] - ci[0]) / 2.0 / abs(pooled.torque_constant_nm_a)
    if not half <= crit.max_relative_ci:
        reasons.append(
            f"k = {pooled.torque_constant_nm_a:.3g} N m/A is uncertain by +-{100 * half:.0f} % (95 %; "
            f"limit {100 * crit.max_relative_ci:.0f} %): the joint's model torque (RMS "
            f"{_torque_rms(movements, model, joint):.3g} N m) is small against its friction "
            f"(F_c about {pooled.coulomb_nm:.2g} N m), so the current hardly depends on it"
        )
    if len(per) >= 2:
        values = np.array([f.values for f in per])
        spread = (values.max(axis=0) - values.min(axis=0)) / np.abs(pooled.values)
        for n, s, col in zip(names, spread, values.T, strict=True):
            if not s <= crit.max_relative_spread:
                reasons.append(
                    f"{n} differs between the movements by {100 * s:.0f} % of its value "
                    f"({', '.join(f'{v:.3g}' for v in col)}; limit {100 * crit.max_relative_spread:.0f} %)"
                )
    held = []
    for k, m in enumerate(movements):
        train = movements[:k] + movements[k + 1 :]
        held.append(_held_out_current_rms(train, m, model, joint, crit.min_speed_rad_s, crit.dead_zone_rad_s))
    for m, (with_f, without) in zip(movements, held, strict=True):
        if not with_f < without:
            reasons.append(f"on {m.name} held out, friction does not lower the current error ({with_f:.3f} vs {without:.3f} A)")
    return FrictionDecision(
        joint=int(joint),
        identified=not reasons,
        reasons=tuple(reasons),
        pooled=pooled,
        per_movement=tuple(per),
        held_out_rms_a=tuple(held),
    )


def _torque_rms(movements: Sequence[RecordedMovement], model: Ur5Model, joint: int) -> float:
    tau = np.concatenate(
        [batch_inverse_dynamics(model, m["q_target"], m["qd_target"], m["qdd_target"])[:, joint] for m in movements]
    )
    return float(rms(tau))


# ---------------------------------------------------------------------------------------------
# the controller's own model (diagnostic)


def full_regressor(model: Ur5Model, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """(N, 6, 66): Pinocchio's joint-torque regressor (10 inertial parameters a link, in the
    joint frames) followed by diag(qdd) (the six rotor inertias), per sample."""
    q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
    if q.shape[1] != N_JOINTS or qd.shape != q.shape or qdd.shape != q.shape:
        raise ValueError(f"q, qd, qdd must be (N, {N_JOINTS}) arrays, got {q.shape}, {qd.shape}, {qdd.shape}")
    out = np.empty((len(q), N_JOINTS, 10 * N_JOINTS + N_JOINTS))
    for k, (a, b, c) in enumerate(zip(q, qd, qdd, strict=True)):
        out[k, :, : 10 * N_JOINTS] = pin.computeJointTorqueRegressor(model.model, model.data, a, b, c)
        out[k, :, 10 * N_JOINTS :] = np.diag(c)
    return out


#: The 66 columns of :func:`full_regressor`: ``m_1 .. Izz_6`` (joint frames) then ``Ia_1 .. Ia_6``.
FULL_PARAMETER_NAMES: tuple[str, ...] = parameter_names(N_JOINTS)


def standard_parameters(params: RobotParameters) -> np.ndarray:
    """The 66 parameters of :func:`full_regressor` of a set: its links in the joint frames, its rotor inertias.

    Link i is given in DH frame i, which sits in joint i's frame at ``dh.fixed_transform(i)``
    (as ``core.model`` builds the Pinocchio model): c_joint = R c + t, I_joint = R I R^T.
    """
    out = []
    for i, link in enumerate(params.links):
        fixed = params.dh.fixed_transform(i)
        rot = fixed[:3, :3]
        out.append(link_parameters(link.mass_kg, rot @ link.com_m + fixed[:3, 3], rot @ link.inertia_kgm2 @ rot.T))
    return np.concatenate([*out, np.asarray(params.armature_kgm2, dtype=float)])


def links_from_standard_parameters(
    pi: np.ndarray, dh: DhParameters, geometry: Sequence[LinkInertia] | None = None
) -> tuple[tuple[LinkInertia, ...], np.ndarray]:
    """The inverse of :func:`standard_parameters`: (links in their DH frames, rotor inertias (6,)).

    Args:
        pi: 66 parameters.
        dh: the kinematics whose joint frames ``pi`` is given in.
        geometry: links whose cylinders the new links keep as their geometry (the URDF's
            visuals), or None for none.

    Raises:
        ConfigurationError: ``pi`` of another shape; a link that ``LinkInertia`` refuses
            (not physically consistent).
        InertialParameterError: a link without positive mass.
    """
    pi = np.asarray(pi, dtype=float)
    if pi.shape != (len(FULL_PARAMETER_NAMES),) or not np.all(np.isfinite(pi)):
        raise ConfigurationError("pi", pi.shape, f"{len(FULL_PARAMETER_NAMES)} finite parameters")
    links = []
    for i in range(N_JOINTS):
        m, c, ic = link_from_parameters(pi[N_LINK_PARAMETERS * i : N_LINK_PARAMETERS * (i + 1)])
        fixed = dh.fixed_transform(i)
        rot = fixed[:3, :3]
        inertia = rot.T @ ic @ rot
        links.append(LinkInertia(mass_kg=m, com_m=rot.T @ (c - fixed[:3, 3]), inertia_kgm2=0.5 * (inertia + inertia.T),
                                 cylinders=() if geometry is None else geometry[i].cylinders))
    return tuple(links), pi[N_LINK_PARAMETERS * N_JOINTS :].copy()


def model_base_parameters(model: Ur5Model, n_samples: int = 300, seed: int = 0, tol: float = 1e-9) -> BaseParameters:
    """The base parameters of the arm's :func:`full_regressor` (its kinematics only matter).

    QR with column pivoting of the regressor stacked over ``n_samples`` random states (q
    uniform in [-pi, pi]^6, qd and qdd standard normal; ``seed``), see
    :func:`ur5_smfc.analysis.inertial_parameters.base_parameters`.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 20:
        raise ConfigurationError("n_samples", n_samples, "an integer >= 20")
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n_samples, N_JOINTS))
    w = full_regressor(model, q, rng.normal(size=q.shape), rng.normal(size=q.shape))
    return base_parameters(w.reshape(-1, len(FULL_PARAMETER_NAMES)), FULL_PARAMETER_NAMES, tol)


def base_columns(model: Ur5Model, n_samples: int = 300, seed: int = 0, tol: float = 1e-9) -> np.ndarray:
    """Indices of the identifiable (base) columns of :func:`full_regressor` (:func:`model_base_parameters`)."""
    return model_base_parameters(model, n_samples, seed, tol).columns


def _regressor_blocks(model: Ur5Model, movements: Sequence[RecordedMovement]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(Y (6 N, 66), m_target (6 N,)) of each movement at its targets."""
    blocks = []
    for m in movements:
        y = full_regressor(model, m["q_target"], m["qd_target"], m["qdd_target"])
        blocks.append((y.reshape(-1, y.shape[2]), m["m_target"].reshape(-1)))
    return blocks


@dataclass(frozen=True, eq=False)
class BaseFit:
    """The base parameters fitted by ordinary least squares to the target torques.

    Attributes:
        base: which combinations (:class:`~ur5_smfc.analysis.inertial_parameters.BaseParameters`).
        fit: their least squares (Newey-West intervals; ``condition_number`` of the base
            regressor on the data with unit-norm columns).
        condition_number_raw: of the base regressor on the data, SI units.
        movements: the movements fitted.
    """

    base: BaseParameters
    fit: LinearFit
    condition_number_raw: float
    movements: tuple[str, ...]


def fit_base_parameters(
    movements: Sequence[RecordedMovement], kinematics: RobotParameters, hac_window_s: float = 1.0
) -> BaseFit:
    """Least squares of ``m_target = Y_b(q, qd, qdd)_target beta`` over the base parameters beta.

    Rows are the six joints of every sample. The Newey-West covariance takes the score of
    each sample (the sum over its six rows of y r) as one observation, with lags of up to
    ``hac_window_s`` within each movement (the six joints' errors of one instant are
    correlated too).

    Raises:
        IdentificationError: no movement, or base parameters the data do not excite.
    """
    movements = _check_movements(movements)
    model = Ur5Model(_rigid(kinematics))
    base = model_base_parameters(model)
    blocks = [(y[:, base.columns], tau) for y, tau in _regressor_blocks(model, movements)]
    fit = least_squares(blocks, base.base_names(), 0)
    a_all = np.vstack([y for y, _ in blocks])
    gram_inv = np.linalg.inv(a_all.T @ a_all)
    scores = []
    for y, tau in blocks:
        g = (y * (y @ fit.coefficients - tau)[:, None]).reshape(-1, N_JOINTS, base.rank).sum(axis=1)
        scores.append((g, np.ones(len(g))))
    lag = max(lag_samples(m, hac_window_s) for m in movements)
    fit = dataclasses.replace(fit, covariance=newey_west_covariance(scores, gram_inv, lag), hac_lag=lag)
    raw = float(np.linalg.cond(a_all))
    return BaseFit(base=base, fit=fit, condition_number_raw=raw, movements=tuple(m.name for m in movements))


@dataclass(frozen=True, eq=False)
class ConsistentModel:
    """A physically consistent full set identified from target torques.

    Attributes:
        params: the parameter set: the kinematics' DH and friction, the identified links
            (the prior's cylinders as their geometry) and rotor inertias.
        fit: the convex program's result (standard parameters, RMS, prior distance).
        movements: the movements fitted.
    """

    params: RobotParameters
    fit: ConsistentFit
    movements: tuple[str, ...]


def identify_consistent_model(
    movements: Sequence[RecordedMovement],
    kinematics: RobotParameters,
    prior: RobotParameters,
    settings: ConsistentFitSettings | None = None,
    name: str | None = None,
) -> ConsistentModel:
    """Every link's inertial parameters and the rotor inertias, physically consistent, from ``m_target``.

    The LMI-constrained least squares of :func:`~ur5_smfc.analysis.inertial_parameters.fit_consistent_parameters`
    on :func:`full_regressor` at the targets; the prior is ``prior``'s links (Kufieta's Model C)
    and counts only where the data leave the parameters free (within the fit tolerance).

    Args:
        movements: recorded movements.
        kinematics: the DH chain (and the friction the set keeps).
        prior: the links the prior is taken from (their DH must be ``kinematics``'s for the
            joint frames to agree; its rotor inertias are not used).
        settings: the convex program's settings.
        name: the set's name (default: ``kinematics.name``).

    Raises:
        IdentificationError: no movement, or the convex program failed.
    """
    movements = _check_movements(movements)
    model = Ur5Model(_rigid(kinematics))
    prior_pi = standard_parameters(dataclasses.replace(kinematics, links=prior.links, armature_kgm2=np.zeros(N_JOINTS)))
    try:
        fit = fit_consistent_parameters(_regressor_blocks(model, movements), prior_pi, N_JOINTS, settings)
        links, armature = links_from_standard_parameters(fit.parameters, kinematics.dh, prior.links)
    except InertialParameterError as err:
        raise IdentificationError(f"consistent identification on {[m.name for m in movements]}: {err}") from err
    params = dataclasses.replace(kinematics, name=name or kinematics.name, links=links, armature_kgm2=armature)
    return ConsistentModel(params=params, fit=fit, movements=tuple(m.name for m in movements))


@dataclass(frozen=True, eq=False)
class ConsistentFold:
    """One fold of leave-one-movement-out cross-validation of the consistent identification.

    Attributes:
        held_out: the movement tested.
        trained_on: the movements fitted.
        model: the set identified on them.
        rms_train_nm: RMS of the target-torque error on the training movements (6,).
        rms_held_out_nm: RMS of the target-torque error on ``held_out`` (6,).
        rms_base_held_out_nm: the same for the unconstrained base-parameter fit on the same
            training movements (6,).
    """

    held_out: str
    trained_on: tuple[str, ...]
    model: ConsistentModel
    rms_train_nm: np.ndarray
    rms_held_out_nm: np.ndarray
    rms_base_held_out_nm: np.ndarray


def cross_validate_consistent(
    movements: Sequence[RecordedMovement],
    kinematics: RobotParameters,
    prior: RobotParameters,
    settings: ConsistentFitSettings | None = None,
) -> tuple[ConsistentFold, ...]:
    """Leave one movement out: identify on the others, RMS [N m] of the target torque on it.

    Raises:
        IdentificationError: fewer than two movements.
    """
    movements = _check_movements(movements, minimum=2)
    folds = []
    for k, held in enumerate(movements):
        train = movements[:k] + movements[k + 1 :]
        ident = identify_consistent_model(train, kinematics, prior, settings)
        model = Ur5Model(ident.params)
        base = fit_base_parameters(train, kinematics)
        y = full_regressor(Ur5Model(_rigid(kinematics)), held["q_target"], held["qd_target"], held["qdd_target"])
        base_err = y[:, :, base.base.columns] @ base.fit.coefficients - held["m_target"]
        folds.append(
            ConsistentFold(
                held_out=held.name,
                trained_on=tuple(m.name for m in train),
                model=ident,
                rms_train_nm=rms(np.vstack([target_torque_error(model, m) for m in train])),
                rms_held_out_nm=rms(target_torque_error(model, held)),
                rms_base_held_out_nm=rms(base_err),
            )
        )
    return tuple(folds)


@dataclass(frozen=True, eq=False)
class ControllerModel:
    """A rigid-body model with rotor inertia fitted to the target torques (base parameters).

    Attributes:
        model: the kinematic model whose regressor is used.
        columns: base columns of :func:`full_regressor`.
        fit: the fit of their coefficients on the target torques [N m].
    """

    model: Ur5Model
    columns: np.ndarray
    fit: LinearFit

    def torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Its torque (N, 6) [N m] at (N, 6) states."""
        y = full_regressor(self.model, q, qd, qdd)[:, :, self.columns]
        return y @ self.fit.coefficients

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Its M(q) (6, 6) [kg m^2]: the torque of unit accelerations at rest minus gravity."""
        q = np.asarray(q, dtype=float)
        states = np.vstack([np.zeros(N_JOINTS), np.eye(N_JOINTS)])
        tau = self.torque(np.tile(q, (N_JOINTS + 1, 1)), np.zeros((N_JOINTS + 1, N_JOINTS)), states)
        return (tau[1:] - tau[0]).T


def fit_controller_model(movements: Sequence[RecordedMovement], kinematics: RobotParameters) -> ControllerModel:
    """Fit every base parameter of the chain (links and rotor inertias) to ``m_target``
    (:func:`fit_base_parameters`), as a model with a torque and an inertia matrix.

    Raises:
        IdentificationError: no movement, or the base columns not excited.
    """
    base = fit_base_parameters(movements, kinematics)
    return ControllerModel(model=Ur5Model(_rigid(kinematics)), columns=base.base.columns, fit=base.fit)


def inertia_mismatch(reference: ControllerModel, model: Ur5Model, q: np.ndarray) -> np.ndarray:
    """M_reference(q) - M_model(q) at each of the (N, 6) configurations: (N, 6, 6) [kg m^2].

    Row j of the difference times qdd is the torque error of joint j [N m] that no choice
    of a (diagonal) rotor inertia can remove off the diagonal.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return np.array([reference.mass_matrix(qi) - model.mass_matrix(qi) for qi in q])


def bang_bang_states(
    q0: np.ndarray, joint: int, accel_rad_s2: float, duration_s: float, dt_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A bang-bang move of one joint from rest at ``q0``: +a for half the time, -a after.

    Returns (q, qd, qdd), (N, 6) each, sampled every ``dt_s`` (closed form: the joint moves
    a T^2 / 4 and peaks at a T / 2); the other joints stay at ``q0``.
    """
    if isinstance(joint, bool) or not isinstance(joint, (int, np.integer)) or not 0 <= joint < N_JOINTS:
        raise ConfigurationError("joint", joint, f"a joint index in 0..{N_JOINTS - 1}")
    for key, v in (("accel_rad_s2", accel_rad_s2), ("duration_s", duration_s), ("dt_s", dt_s)):
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise ConfigurationError(key, v, "a positive number")
    t = np.arange(0.0, duration_s, dt_s)
    half = duration_s / 2.0
    a = np.where(t < half, accel_rad_s2, -accel_rad_s2)
    v = np.where(t < half, accel_rad_s2 * t, accel_rad_s2 * (duration_s - t))
    x = np.where(t < half, 0.5 * accel_rad_s2 * t**2, accel_rad_s2 * (half**2 - 0.5 * (duration_s - t) ** 2))
    q = np.tile(np.asarray(q0, dtype=float), (len(t), 1))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    q[:, joint] += x
    qd[:, joint] = v
    qdd[:, joint] = a
    return q, qd, qdd


def minimum_diagonal_inertia(params: RobotParameters, n_samples: int = 20000, seed: int = 0) -> np.ndarray:
    """Smallest M_ii(q) per joint over uniform random q in [-pi, pi]^6 [kg m^2] (rotor inertia included).

    The sampling of ``core.control.UR5_RIGID_MIN_DIAGONAL_INERTIA_KGM2`` (20000
    configurations); round it down before use as a design value.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 1:
        raise ConfigurationError("n_samples", n_samples, "an integer >= 1")
    model = Ur5Model(params)
    rng = np.random.default_rng(seed)
    low = np.full(N_JOINTS, np.inf)
    for q in rng.uniform(-np.pi, np.pi, (n_samples, N_JOINTS)):
        low = np.minimum(low, np.diag(model.mass_matrix(q)))
    return low


def smallest_mass_matrix_eigenvalue(
    params: RobotParameters, n_samples: int = 10000, seed: int = 0
) -> tuple[float, float]:
    """(smallest eigenvalue of M(q) [kg m^2], largest defect [kg m^2 or N m]) over ``n_samples``
    configurations uniform in [-pi, pi]^6 (``seed``).

    M(q) is ``Ur5Model.mass_matrix`` (Pinocchio's crba, rotor inertia included); the defect is
    the largest of |M - M^T| and |M qdd - (rnea(q, 0, qdd) - G(q))| for a standard normal qdd
    at each configuration (two algorithms, one inertia)."""
    if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 1:
        raise ConfigurationError("n_samples", n_samples, "an integer >= 1")
    model = Ur5Model(params)
    rng = np.random.default_rng(seed)
    low, asym = np.inf, 0.0
    for q in rng.uniform(-np.pi, np.pi, (n_samples, N_JOINTS)):
        m = model.mass_matrix(q)
        qdd = rng.normal(size=N_JOINTS)
        via_rnea = model.inverse_dynamics(q, np.zeros(N_JOINTS), qdd) - model.gravity(q)
        asym = max(asym, float(np.max(np.abs(m - m.T))), float(np.max(np.abs(m @ qdd - via_rnea))))
        low = min(low, float(np.linalg.eigvalsh(m)[0]))
    return low, asym
