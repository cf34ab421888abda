"""Inverse kinematics of the UR5: the paper's extended Kalman filter (eq. 9-12) and a
damped least-squares (Levenberg-Marquardt) solver with the same interface.

Measurement (eq. 11, 12)
------------------------
The state is the joint vector theta (6,) [rad]; the measurement is the top three rows of
the 4x4 flange pose, row by row, ``h = (T11 T12 T13 T14 T21 ... T34)`` (12 values), and the
target ``T_d`` is the same 12 values of the desired pose. Its Jacobian ``H = dh/dtheta``
(eq. 10, 12x6) is analytic, from the geometric Jacobian ``J = (J_v; J_w)``: column i of
``dp/dtheta`` is ``J_v[:, i]`` and ``dR/dtheta_i = skew(J_w[:, i]) R``.

The filter never forms H. With the measurement covariance R = diag(r_p on the three
position entries, r_o on the nine rotation entries) and an orthonormal FK rotation
``R(theta) = (r_1 r_2 r_3)`` (the rotation rows of H for column j of R are
``-skew(r_j) J_w``), the identities ``sum_j skew(r_j)^T skew(r_j) = 2 I`` and
``sum_j skew(r_j) (rd_j - r_j) = sum_j r_j x rd_j`` give, exactly,

    H^T R^-1 H          = J_v^T J_v / r_p + 2 J_w^T J_w / r_o
    H^T R^-1 (T_d - h)  = J_v^T (p_d - p) / r_p + J_w^T g / r_o,
    g = sum_j r_j x rd_j = vee(R_d R^T - R R_d^T) = 2 sin(phi) u

(phi, u: angle and axis of ``R_d R^T``), which costs two 6x6 products instead of 12x6 ones.

EKF update (eq. 9, its typos read as in DESIGN.md)
---------------------------------------------------
``K = P H^T (R + H P H^T)^-1``, ``theta += K (T_d - h(theta))``, ``P = P - K H P + Q``.
It is computed in the information form, which is the same update by the matrix inversion
lemma (``P - K H P = (P^-1 + H^T R^-1 H)^-1`` and ``K = (P^-1 + H^T R^-1 H)^-1 H^T R^-1``):

    A = P^-1 + H^T R^-1 H        (6x6, symmetric positive definite; Cholesky)
    theta += A^-1 H^T R^-1 (T_d - h)
    P = A^-1 + Q                 (with Q = 0: P^-1 = A, no inverse at all)

so a 6x6 Cholesky replaces the 12x12 inverse of ``R + H P H^T``.

Measurement noise. R is the floor ``(r_p, r_o)`` plus ``gain * ||T_d - h||^2`` on every
entry: the linearisation of eq. (8) neglects terms of order ``||dtheta||^2``, which is of
the order of the squared residual, and treating them as measurement noise keeps the
first, far-from-solution updates short (robust) while the last ones, where the residual is
tiny, are full Gauss-Newton steps (quadratic convergence). ``gain = 0`` gives a constant R.

Covariance resetting (the rule)
-------------------------------
P is reset to ``P0 = p0 I6`` (``p0 = 1``, Table 2):

1. at the start of every solve (and of every restart): a new target pose is a new
   estimation problem, and the covariance left by the last one describes confidence in a
   different theta; carried over, it would shrink the first gain;
2. after an update, whenever ``trace(P^-1) > reset_information_bound`` (default 100
   [1/rad^2]: the filter claims a standard deviation below 0.1 rad in some direction of
   joint space, since ``trace(P^-1) >= 1 / lambda_min(P)``). Why: theta is a constant the
   filter estimates, so with Q = 0 the information ``P^-1 = P0^-1 + sum_k H_k^T R_k^-1 H_k``
   only grows, the gain K decays like 1/k, and the iteration stalls far from the solution
   while the filter "believes" it has converged (``test_ik.py`` shows it stalling above
   1e-6; the benchmark: 0 % of cold solves within 200 updates with R = 1e-2 and no reset,
   against 74 % with it). The reset gives the gain back. With the default R every update
   crosses the bound, so every update starts from P0 and is a Gauss-Newton step damped by
   R / p0; measured on 1,000 cold solves, a larger bound (keeping the covariance for a few
   updates) only slows the filter: 92 % solved in a median of 11 updates at 1e2, 91.5 % /
   13 at 1e3, 92 % / 17 at 1e4, 89 % / 25 at 1e6;
3. with Q > 0, also whenever ``trace(P) > reset_covariance_bound``: along directions the
   measurement does not see (at a singularity) Q accumulates without bound, the
   "covariance bursting" the paper's conclusion names, and the next update along such a
   direction would be a huge step.

Stopping, restarts and branches
-------------------------------
A solve stops as soon as the position error is at most ``position_tolerance_m`` and the
orientation error (angle of ``R_d R^T``) at most ``orientation_tolerance_rad``, or after
``max_iterations`` updates in all (the paper's 200). With ``max_restarts > 0`` an attempt
that stalls (the squared residual not halved over ``stall_window`` updates) is abandoned and
the solve restarts from a joint vector drawn uniformly within the limits by a generator
seeded with ``restart_seed`` afresh at each solve (so a solve never depends on the ones
before it); ``time_budget_s`` bounds the wall time of a solve with restarts. Restarts are
off by default: a warm-started tracking solve must stay on its branch, not jump to another.

The returned joint vector is moved, joint by joint, by the multiple of 2 pi that brings it
nearest the seed within the joint limits (the pose is unchanged): consecutive solutions of a
tracked path never differ by a 2 pi jump. A pose not reached ends with ``converged=False``
and its residual; with ``strict=True`` the solver raises
:class:`~ur5_smfc.core.errors.UnreachablePoseError` instead.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields, replace
from typing import Any, NamedTuple

import eigenpy
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ur5_smfc.core.errors import ConfigurationError, UnreachablePoseError, Ur5SmfcError
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import N_JOINTS

__all__ = [
    "Q_HOME_RAD",
    "IkResult",
    "InvalidIkInputError",
    "IkOptions",
    "EkfIkOptions",
    "LevenbergMarquardtOptions",
    "EkfIk",
    "LevenbergMarquardtIk",
    "pose_error",
]

#: The UR5's upright "home" configuration (0, -pi/2, 0, -pi/2, 0, 0) [rad], the cold seed.
Q_HOME_RAD: np.ndarray = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
Q_HOME_RAD.setflags(write=False)

_TWO_PI = 2.0 * math.pi
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# Flat indices into a row-major 3x3 M for vee(M - M^T) = (M21 - M12, M02 - M20, M10 - M01).
_VEE_PLUS = np.array([7, 2, 3])
_VEE_MINUS = np.array([5, 6, 1])


class IkResult(NamedTuple):
    """The outcome of one inverse-kinematics solve.

    Attributes:
        q: (6,) joint angles [rad], on the seed's branch (see the module docstring).
        converged: both tolerances met.
        iterations: updates spent in all (every restart included).
        residual: ``||T_d - h(q)||`` of the 12-value measurement (eq. 9, 11, 12) at ``q``
            [m and dimensionless mixed, as in the paper].
        position_error_m: ``||p_d - p(q)||`` [m].
        orientation_error_rad: angle of ``R_d R(q)^T`` [rad].
        restarts: restarts used (0: the seed's own attempt succeeded or restarts are off).
    """

    q: np.ndarray
    converged: bool
    iterations: int
    residual: float
    position_error_m: float
    orientation_error_rad: float
    restarts: int = 0


class InvalidIkInputError(Ur5SmfcError, ValueError):
    """A target pose or seed handed to a solver is malformed; nothing was solved.

    Attributes:
        argument: ``"target_pose"`` or ``"q_seed"``.
        reason: what is wrong with it.
    """

    def __init__(self, argument: str, reason: str) -> None:
        self.argument = argument
        self.reason = reason
        super().__init__(f"{argument}: {reason}")


def _check_positive(key: str, value: Any, *, allow_zero: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not allow_zero):
        raise ConfigurationError(key, value, "a finite number " + (">= 0" if allow_zero else "> 0"))


def _check_int(key: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ConfigurationError(key, value, f"an integer >= {low}")


@dataclass(frozen=True)
class IkOptions:
    """Options shared by both solvers (units in the names).

    Attributes:
        max_iterations: cap on the updates of one solve, restarts included (paper: 200).
        position_tolerance_m: converged when ``||p_d - p|| <=`` this [m].
        orientation_tolerance_rad: ... and the angle of ``R_d R^T <=`` this [rad].
        strict: raise :class:`UnreachablePoseError` instead of returning ``converged=False``.
        max_restarts: random restarts allowed after the seed's attempt stalls (0: none).
        time_budget_s: wall-time bound of a solve, restarts included [s] (None: none; note that
            a time bound makes results depend on the machine's speed).
        restart_seed: seed of the restart generator (re-seeded at each solve).
        stall_window: an attempt has stalled when its squared residual has not fallen
            below ``stall_ratio`` times its value ``stall_window`` updates earlier (only
            checked when a restart is possible).
        stall_ratio: see ``stall_window``, in (0, 1).
        rigid_tolerance: largest accepted ``|R^T R - I|`` entry and bottom-row deviation of a
            target pose.
    """

    max_iterations: int = 200
    position_tolerance_m: float = 1e-10
    orientation_tolerance_rad: float = 1e-10
    strict: bool = False
    max_restarts: int = 0
    time_budget_s: float | None = None
    restart_seed: int = 0
    stall_window: int = 10
    stall_ratio: float = 0.5
    rigid_tolerance: float = 1e-9

    def __post_init__(self) -> None:
        """Validate every field (ConfigurationError naming it)."""
        _check_int("max_iterations", self.max_iterations, 1)
        _check_positive("position_tolerance_m", self.position_tolerance_m)
        _check_positive("orientation_tolerance_rad", self.orientation_tolerance_rad)
        if not isinstance(self.strict, bool):
            raise ConfigurationError("strict", self.strict, "True or False")
        _check_int("max_restarts", self.max_restarts, 0)
        if self.time_budget_s is not None:
            _check_positive("time_budget_s", self.time_budget_s)
        _check_int("restart_seed", self.restart_seed, 0)
        _check_int("stall_window", self.stall_window, 1)
        _check_positive("stall_ratio", self.stall_ratio)
        if self.stall_ratio >= 1.0:
            raise ConfigurationError("stall_ratio", self.stall_ratio, "a number in (0, 1)")
        _check_positive("rigid_tolerance", self.rigid_tolerance)


@dataclass(frozen=True)
class EkfIkOptions(IkOptions):
    """Options of :class:`EkfIk` (see the module docstring for the filter and the reset rule).

    Attributes:
        measurement_noise_position: floor r_p of R on the three position entries [m^2].
        measurement_noise_rotation: floor r_o of R on the nine rotation entries [-].
        measurement_noise_gain: R grows by this times ``||T_d - h||^2`` on every entry [-].
        process_noise: Q = q I6 [rad^2] (0: the paper's constant-parameter model).
        initial_covariance: P0 = p0 I6 [rad^2] (Table 2: I6).
        covariance_reset: apply the reset rule within a solve (P0 at the start of every
            solve regardless). False, with Q = 0, is the plain filter that stalls.
        reset_information_bound: reset when ``trace(P^-1)`` exceeds this [1/rad^2].
        reset_covariance_bound: reset when ``trace(P)`` exceeds this [rad^2] (Q > 0 only).
    """

    measurement_noise_position: float = 1e-12
    measurement_noise_rotation: float = 1e-12
    measurement_noise_gain: float = 0.01
    process_noise: float = 0.0
    initial_covariance: float = 1.0
    covariance_reset: bool = True
    reset_information_bound: float = 1e2
    reset_covariance_bound: float = 1e3

    def __post_init__(self) -> None:
        """Validate every field (ConfigurationError naming it)."""
        super().__post_init__()
        _check_positive("measurement_noise_position", self.measurement_noise_position)
        _check_positive("measurement_noise_rotation", self.measurement_noise_rotation)
        _check_positive("measurement_noise_gain", self.measurement_noise_gain, allow_zero=True)
        _check_positive("process_noise", self.process_noise, allow_zero=True)
        _check_positive("initial_covariance", self.initial_covariance)
        if not isinstance(self.covariance_reset, bool):
            raise ConfigurationError("covariance_reset", self.covariance_reset, "True or False")
        _check_positive("reset_information_bound", self.reset_information_bound)
        if self.reset_information_bound <= N_JOINTS / self.initial_covariance:
            raise ConfigurationError(
                "reset_information_bound",
                self.reset_information_bound,
                f"a bound above trace(P0^-1) = {N_JOINTS / self.initial_covariance:g}",
            )
        _check_positive("reset_covariance_bound", self.reset_covariance_bound)
        if self.reset_covariance_bound <= N_JOINTS * self.initial_covariance:
            raise ConfigurationError(
                "reset_covariance_bound",
                self.reset_covariance_bound,
                f"a bound above trace(P0) = {N_JOINTS * self.initial_covariance:g}",
            )


@dataclass(frozen=True)
class LevenbergMarquardtOptions(IkOptions):
    """Options of :class:`LevenbergMarquardtIk`.

    The cost is the same squared 12-value residual ``||T_d - h||^2`` as the filter's.

    Attributes:
        initial_damping: lambda of the first step (``(H^T H + lambda I) dq = H^T e``) [-].
        damping_increase: factor on lambda after a rejected step (cost not decreased).
        damping_decrease: factor on lambda after an accepted step.
        min_damping, max_damping: bounds of lambda.
    """

    initial_damping: float = 1e-2
    damping_increase: float = 10.0
    damping_decrease: float = 0.1
    min_damping: float = 1e-12
    max_damping: float = 1e8

    def __post_init__(self) -> None:
        """Validate every field (ConfigurationError naming it)."""
        super().__post_init__()
        _check_positive("initial_damping", self.initial_damping)
        _check_positive("damping_increase", self.damping_increase)
        if self.damping_increase <= 1.0:
            raise ConfigurationError("damping_increase", self.damping_increase, "a factor > 1")
        _check_positive("damping_decrease", self.damping_decrease)
        if self.damping_decrease >= 1.0:
            raise ConfigurationError("damping_decrease", self.damping_decrease, "a factor in (0, 1)")
        _check_positive("min_damping", self.min_damping)
        _check_positive("max_damping", self.max_damping)
        if not self.min_damping <= self.initial_damping <= self.max_damping:
            raise ConfigurationError(
                "initial_damping", self.initial_damping, "a value within [min_damping, max_damping]"
            )


def pose_error(target_pose: ArrayLike, pose: ArrayLike) -> tuple[float, float]:
    """Position error [m] and orientation error [rad] between two 4x4 poses.

    The orientation error is the angle of ``R_t R^T``, computed as
    ``atan2(|vee(M - M^T)| / 2, (tr M - 1) / 2)`` with ``M = R_t R^T``: accurate near 0 (no
    ``acos``) and near pi.
    """
    a = np.asarray(target_pose, dtype=float)
    b = np.asarray(pose, dtype=float)
    if a.shape != (4, 4) or b.shape != (4, 4):
        raise ValueError(f"poses must be 4x4, got {a.shape} and {b.shape}")
    m = a[:3, :3] @ b[:3, :3].T
    g = m.ravel()[_VEE_PLUS] - m.ravel()[_VEE_MINUS]
    angle = math.atan2(0.5 * float(np.sqrt(g @ g)), 0.5 * (float(np.trace(m)) - 1.0))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), angle


class _Attempt(NamedTuple):
    q: np.ndarray
    converged: bool
    iterations: int
    position_error_sq: float
    orientation_error: float
    stalled: bool


class _SolverBase:
    """Input checks, restarts, branch keeping and the shared residual evaluation."""

    _options_type: type[IkOptions] = IkOptions

    def __init__(self, model: Ur5Model, options: IkOptions | None = None, **overrides: Any) -> None:
        if not isinstance(model, Ur5Model):
            raise TypeError(f"model must be a Ur5Model, got {type(model).__name__}")
        if options is None:
            known = {f.name for f in fields(self._options_type)}
            unknown = sorted(set(overrides) - known)
            if unknown:
                raise ConfigurationError(unknown[0], overrides[unknown[0]], f"one of {', '.join(sorted(known))}")
            options = self._options_type(**overrides)
        elif not isinstance(options, self._options_type):
            raise TypeError(f"options must be {self._options_type.__name__}, got {type(options).__name__}")
        elif overrides:
            options = replace(options, **overrides)
        self.model = model
        self.options = options
        self._pin_model = model.model
        self._pin_data = model.model.createData()  # own workspace: the model's stays untouched
        self._frame = model.flange_frame_id
        lim = model.params.limits
        self._lower = np.array(lim.position_lower_rad, dtype=float)
        self._upper = np.array(lim.position_upper_rad, dtype=float)
        self._lower_list = self._lower.tolist()
        self._upper_list = self._upper.tolist()
        self._llt = eigenpy.LLT(np.eye(N_JOINTS))

    # -- inputs ---------------------------------------------------------------------------
    def _target(self, target_pose: ArrayLike) -> tuple[np.ndarray, tuple[float, float, float]]:
        """(R_d, p_d [m]) of a validated rigid target pose (checks in plain floats: this runs at 1 kHz)."""
        try:
            T = np.asarray(target_pose, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidIkInputError("target_pose", f"not an array of numbers ({exc})") from exc
        if T.shape != (4, 4):
            raise InvalidIkInputError("target_pose", f"must be a 4x4 homogeneous pose, got shape {T.shape}")
        values = T.ravel().tolist()
        if not math.isfinite(sum(values)):  # any NaN or infinity makes the sum non-finite
            raise InvalidIkInputError("target_pose", "contains NaN or infinite entries")
        tol = self.options.rigid_tolerance
        r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz, b0, b1, b2, b3 = values
        if abs(b0) > tol or abs(b1) > tol or abs(b2) > tol or abs(b3 - 1.0) > tol:
            raise InvalidIkInputError("target_pose", f"bottom row must be (0, 0, 0, 1), got {(b0, b1, b2, b3)}")
        # Entries of R^T R - I (columns' norms and mutual dot products) and det R.
        dev = max(
            abs(r00 * r00 + r10 * r10 + r20 * r20 - 1.0),
            abs(r01 * r01 + r11 * r11 + r21 * r21 - 1.0),
            abs(r02 * r02 + r12 * r12 + r22 * r22 - 1.0),
            abs(r00 * r01 + r10 * r11 + r20 * r21),
            abs(r00 * r02 + r10 * r12 + r20 * r22),
            abs(r01 * r02 + r11 * r12 + r21 * r22),
        )
        det = r00 * (r11 * r22 - r12 * r21) - r01 * (r10 * r22 - r12 * r20) + r02 * (r10 * r21 - r11 * r20)
        if dev > tol or det <= 0.0:
            raise InvalidIkInputError(
                "target_pose",
                f"rotation part is not a rotation (max |R^T R - I| = {dev:.3e}, det = {det:.6f}; "
                f"tolerance {tol:g})",
            )
        return T[:3, :3].copy(), (px, py, pz)

    @staticmethod
    def _seed(q_seed: ArrayLike) -> np.ndarray:
        try:
            q = np.array(q_seed, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidIkInputError("q_seed", f"not an array of numbers ({exc})") from exc
        if q.shape != (N_JOINTS,):
            raise InvalidIkInputError("q_seed", f"must have shape ({N_JOINTS},), got {q.shape}")
        if not math.isfinite(sum(q.tolist())):
            raise InvalidIkInputError("q_seed", "contains NaN or infinite entries")
        return q

    # -- shared pieces --------------------------------------------------------------------
    def _evaluate(
        self, q: np.ndarray, Rd: np.ndarray, pd: tuple[float, float, float]
    ) -> tuple[np.ndarray, tuple[float, ...]]:
        """One Pinocchio kinematics pass at q: the geometric Jacobian and the residual terms.

        Returns ``(J, (ex, ey, ez, gx, gy, gz, |p_d - p|^2, angle))`` in plain floats, with
        ``e = p_d - p`` [m], ``g = vee(R_d R^T - R R_d^T)`` (``= 2 sin(angle) axis``) and the
        angle of ``R_d R^T``, ``atan2(|g| / 2, (tr(R_d R^T) - 1) / 2)`` [rad].
        """
        J = pin.computeFrameJacobian(self._pin_model, self._pin_data, q, self._frame, _LWA)
        placement = pin.updateFramePlacement(self._pin_model, self._pin_data, self._frame)
        m00, m01, m02, m10, m11, m12, m20, m21, m22 = Rd.dot(placement.rotation.T).ravel().tolist()
        px, py, pz = placement.translation.tolist()
        ex, ey, ez = pd[0] - px, pd[1] - py, pd[2] - pz
        gx, gy, gz = m21 - m12, m02 - m20, m10 - m01
        angle = math.atan2(0.5 * math.sqrt(gx * gx + gy * gy + gz * gz), 0.5 * (m00 + m11 + m22 - 1.0))
        return J, (ex, ey, ez, gx, gy, gz, ex * ex + ey * ey + ez * ez, angle)

    def _to_seed_branch(self, q: np.ndarray, seed: np.ndarray) -> np.ndarray:
        """Shift each joint by the multiple of 2 pi nearest the seed, then into the limits.

        The flange pose is unchanged (revolute joints). A joint outside its limits after
        the first shift moves by the fewest turns that bring it inside (ranges >= 2 pi).
        """
        values = q.tolist()
        changed = False
        for i, (v, s, lo, hi) in enumerate(zip(values, seed.tolist(), self._lower_list, self._upper_list)):
            if not -math.pi < v - s < math.pi:
                v -= _TWO_PI * round((v - s) / _TWO_PI)
                changed = True
            if v < lo:
                v += _TWO_PI * math.ceil((lo - v) / _TWO_PI)
                changed = True
            elif v > hi:
                v -= _TWO_PI * math.ceil((v - hi) / _TWO_PI)
                changed = True
            values[i] = v
        return np.array(values) if changed else q

    def _attempt(
        self, Rd: np.ndarray, pd: tuple[float, float, float], q0: np.ndarray, budget: int, stall_check: bool,
        deadline: float | None,
    ) -> _Attempt:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- public ---------------------------------------------------------------------------
    def solve(self, target_pose: ArrayLike, q_seed: ArrayLike) -> IkResult:
        """Joint angles [rad] whose flange pose is ``target_pose``, starting from ``q_seed``.

        Args:
            target_pose: (4, 4) homogeneous flange pose in the DH base frame [m].
            q_seed: (6,) initial joint angles [rad] (the last solution when tracking).

        Returns:
            :class:`IkResult`; ``converged=False`` (with the residual) for a pose not reached.

        Raises:
            InvalidIkInputError: malformed pose (shape, non-finite, non-rigid) or seed.
            UnreachablePoseError: with ``strict=True``, for a pose not reached.
        """
        Rd, pd = self._target(target_pose)
        seed = self._seed(q_seed)
        opt = self.options
        deadline = None if opt.time_budget_s is None else time.perf_counter() + opt.time_budget_s
        can_restart = opt.max_restarts > 0
        used = 0
        restarts = 0
        best: _Attempt | None = None
        start = seed
        rng: np.random.Generator | None = None
        while True:
            att = self._attempt(Rd, pd, start, opt.max_iterations - used, can_restart, deadline)
            used += att.iterations
            if best is None or att.converged or (
                att.position_error_sq + att.orientation_error**2
                < best.position_error_sq + best.orientation_error**2
            ):
                best = att
            if att.converged:
                break
            if (
                restarts >= opt.max_restarts
                or used >= opt.max_iterations
                or (deadline is not None and time.perf_counter() >= deadline)
            ):
                break
            if rng is None:
                rng = np.random.default_rng(opt.restart_seed)
            start = rng.uniform(self._lower, self._upper)
            restarts += 1
        q = self._to_seed_branch(best.q, seed)
        pe = math.sqrt(best.position_error_sq)
        angle = best.orientation_error
        residual = math.sqrt(best.position_error_sq + 8.0 * math.sin(0.5 * angle) ** 2)
        if not best.converged and opt.strict:
            raise UnreachablePoseError(np.asarray(target_pose, dtype=float), residual, used)
        return IkResult(q, best.converged, used, residual, pe, angle, restarts)


class EkfIk(_SolverBase):
    """The paper's EKF inverse kinematics (eq. 9-12) with covariance resetting.

    ``EkfIk(model, **options)`` with the fields of :class:`EkfIkOptions` (or
    ``EkfIk(model, EkfIkOptions(...))``); :meth:`solve` ``(target_pose_4x4, q_seed) ->``
    :class:`IkResult`. See the module docstring for the update, R, and the reset rule.
    Not thread-safe (one Pinocchio workspace per solver).
    """

    _options_type = EkfIkOptions
    options: EkfIkOptions

    def __init__(self, model: Ur5Model, options: EkfIkOptions | None = None, **overrides: Any) -> None:
        """Build the solver for ``model`` (its own Pinocchio data)."""
        super().__init__(model, options, **overrides)
        opt = self.options
        self._info0 = np.eye(N_JOINTS) / opt.initial_covariance
        self._q_matrix = np.eye(N_JOINTS) * opt.process_noise
        self._eye = np.eye(N_JOINTS)

    def _attempt(
        self, Rd: np.ndarray, pd: tuple[float, float, float], q0: np.ndarray, budget: int, stall_check: bool,
        deadline: float | None,
    ) -> _Attempt:
        """One filter run from q0 (P = P0) for at most ``budget`` updates (eq. 9 in information form)."""
        opt = self.options
        tol_p2 = opt.position_tolerance_m**2
        tol_o = opt.orientation_tolerance_rad
        r_p, r_o, gain = opt.measurement_noise_position, opt.measurement_noise_rotation, opt.measurement_noise_gain
        with_q = opt.process_noise > 0.0
        reset = opt.covariance_reset
        info_bound, cov_bound = opt.reset_information_bound, opt.reset_covariance_bound
        info0_trace = N_JOINTS / opt.initial_covariance
        window, ratio = opt.stall_window, opt.stall_ratio
        info0, q_matrix, eye = self._info0, self._q_matrix, self._eye
        llt = self._llt
        evaluate = self._evaluate
        sqrt, sin, isfinite = math.sqrt, math.sin, math.isfinite
        q = q0
        info = info0  # P^-1 (never written in place)
        info_trace = info0_trace
        history: list[float] = []
        best = (math.inf, q0, 0.0, 0.0)  # (cost, q, |p_d - p|^2, angle) of the best iterate
        k = 0
        while True:
            J, (ex, ey, ez, gx, gy, gz, pe2, angle) = evaluate(q, Rd, pd)
            if pe2 <= tol_p2 and angle <= tol_o:
                return _Attempt(q, True, k, pe2, angle, False)
            cost = pe2 + 8.0 * sin(0.5 * angle) ** 2  # ||T_d - h||^2
            if cost < best[0]:
                best = (cost, q, pe2, angle)
            stalled = stall_check and len(history) >= window and cost > ratio * history[-window]
            if k >= budget or stalled or not isfinite(cost) or (
                deadline is not None and time.perf_counter() >= deadline
            ):
                # A run that did not converge ends at its best iterate, not its last one.
                return _Attempt(best[1], False, k, best[2], best[3], stalled)
            if stall_check:
                history.append(cost)
            # R^-1 on the position / rotation entries: floor plus the residual-proportional part.
            wp = 1.0 / (r_p + gain * cost)
            wo = 1.0 / (r_o + gain * cost)
            # Rows of J scaled by sqrt(diag(wp, wp, wp, 2 wo, 2 wo, 2 wo)): Js^T Js = H^T R^-1 H,
            # and Js^T es = H^T R^-1 (T_d - h) with es = (sqrt(wp) e, sqrt(wo / 2) g).
            sp, so = sqrt(wp), sqrt(2.0 * wo)
            J *= np.array((sp, sp, sp, so, so, so))[:, None]
            a = J.T.dot(J)  # (.dot: less call overhead than @ on 6x6)
            a += info  # A = P^-1 + H^T R^-1 H: symmetric positive definite (P^-1 is)
            llt.compute(a)  # a failure would show as a non-finite cost next pass
            hw = 0.5 * so
            q = q + llt.solve(np.array((sp * ex, sp * ey, sp * ez, hw * gx, hw * gy, hw * gz)).dot(J))
            k += 1
            if with_q:
                cov = llt.solve(eye) + q_matrix  # P = A^-1 + Q
                if reset and float(np.trace(cov)) > cov_bound:
                    info, info_trace = info0, info0_trace
                else:
                    info = np.linalg.inv(cov)
                    info_trace = float(np.trace(info))
                    if reset and info_trace > info_bound:
                        info, info_trace = info0, info0_trace
            elif reset:
                # trace(A) = trace(P^-1) + wp |J_v|_F^2 + 2 wo |J_w|_F^2, and |J_w|_F^2 = 6 (unit
                # joint axes): the cheap lower bound decides without the exact trace when it can.
                if info_trace + 12.0 * wo > info_bound:
                    info, info_trace = info0, info0_trace
                else:
                    trace_a = float(a.trace())
                    if trace_a > info_bound:
                        info, info_trace = info0, info0_trace
                    else:
                        info, info_trace = a, trace_a
            else:
                info = a  # Q = 0: P^-1 = A exactly


class LevenbergMarquardtIk(_SolverBase):
    """Damped least squares (Levenberg-Marquardt) on the same 12-value residual as :class:`EkfIk`.

    Minimizes ``||T_d - h(theta)||^2``: each iteration solves
    ``(H^T H + lambda I) dq = H^T (T_d - h)`` (with ``H^T H = J_v^T J_v + 2 J_w^T J_w``, as
    in the module docstring), keeps the step if the cost fell (lambda *= damping_decrease)
    and rejects it otherwise (lambda *= damping_increase). One kinematics pass an
    iteration, accepted or not. Same interface, options and stopping as :class:`EkfIk`:
    ``LevenbergMarquardtIk(model, **options)`` with the fields of
    :class:`LevenbergMarquardtOptions`.
    """

    _options_type = LevenbergMarquardtOptions
    options: LevenbergMarquardtOptions

    def __init__(self, model: Ur5Model, options: LevenbergMarquardtOptions | None = None, **overrides: Any) -> None:
        """Build the solver for ``model`` (its own Pinocchio data)."""
        super().__init__(model, options, **overrides)
        self._row_scale = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])[:, None]
        self._eye = np.eye(N_JOINTS)

    def _attempt(
        self, Rd: np.ndarray, pd: tuple[float, float, float], q0: np.ndarray, budget: int, stall_check: bool,
        deadline: float | None,
    ) -> _Attempt:
        """One damped least-squares run from q0 for at most ``budget`` iterations."""
        opt = self.options
        tol_p2 = opt.position_tolerance_m**2
        tol_o = opt.orientation_tolerance_rad
        up, down = opt.damping_increase, opt.damping_decrease
        lam_min, lam_max = opt.min_damping, opt.max_damping
        window, ratio = opt.stall_window, opt.stall_ratio
        llt, evaluate, row_scale, eye = self._llt, self._evaluate, self._row_scale, self._eye
        sin, isfinite = math.sin, math.isfinite
        q = q0.copy()
        lam = opt.initial_damping
        J, (ex, ey, ez, gx, gy, gz, pe2, angle) = evaluate(q, Rd, pd)
        cost = pe2 + 8.0 * sin(0.5 * angle) ** 2
        history: list[float] = []
        k = 0
        while True:
            if pe2 <= tol_p2 and angle <= tol_o:
                return _Attempt(q, True, k, pe2, angle, False)
            stalled = stall_check and len(history) >= window and cost > ratio * history[-window]
            if k >= budget or stalled or not isfinite(cost) or (
                deadline is not None and time.perf_counter() >= deadline
            ):
                return _Attempt(q, False, k, pe2, angle, stalled)
            if stall_check:
                history.append(cost)
            a = J.T.dot(row_scale * J)  # H^T H = J_v^T J_v + 2 J_w^T J_w
            a += lam * eye
            llt.compute(a)
            q_try = q + llt.solve(np.array((ex, ey, ez, gx, gy, gz)).dot(J))  # H^T (T_d - h)
            k += 1
            J_try, terms = evaluate(q_try, Rd, pd)
            cost_try = terms[6] + 8.0 * sin(0.5 * terms[7]) ** 2
            if cost_try < cost:
                q, J, cost = q_try, J_try, cost_try
                ex, ey, ez, gx, gy, gz, pe2, angle = terms
                lam = max(lam * down, lam_min)
            else:
                lam = min(lam * up, lam_max)
