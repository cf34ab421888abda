"""Exception types of ur5_smfc, each carrying the context needed to act on it."""

from __future__ import annotations

import numpy as np

__all__ = [
    "Ur5SmfcError",
    "ConfigurationError",
    "InvalidCommandError",
    "UnreachablePoseError",
    "InfeasibleTrajectoryError",
]


class Ur5SmfcError(Exception):
    """Base class of every error raised by ur5_smfc."""


class ConfigurationError(Ur5SmfcError, ValueError):
    """A parameter or configuration value is missing, malformed or out of range.

    Attributes:
        key: dotted name of the offending parameter (e.g. ``"controller.lambda_"``).
        value: the value that was rejected.
        allowed: human-readable description of what is accepted.
    """

    def __init__(self, key: str, value: object, allowed: str) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        super().__init__(f"{key}={value!r} is invalid: expected {allowed}")


class InvalidCommandError(Ur5SmfcError, ValueError):
    """A joint torque command was rejected (NaN, infinite, wrong length) and not applied."""


class UnreachablePoseError(Ur5SmfcError):
    """Inverse kinematics could not reach a pose.

    Attributes:
        pose: the 4x4 target pose [m, rad].
        residual: norm of the final measurement residual (eq. 9's T_d - h(theta)).
        iterations: iterations spent.
    """

    def __init__(self, pose: np.ndarray, residual: float, iterations: int) -> None:
        self.pose = np.array(pose, dtype=float)
        self.residual = float(residual)
        self.iterations = int(iterations)
        p = self.pose[:3, 3]
        super().__init__(
            f"pose with position ({p[0]:.6f}, {p[1]:.6f}, {p[2]:.6f}) m is not reachable: "
            f"residual {self.residual:.3e} after {self.iterations} iterations"
        )


class InfeasibleTrajectoryError(Ur5SmfcError):
    """A Cartesian trajectory fails its feasibility check before anything moves.

    Attributes:
        time_s: first time [s] at which the check fails.
        reason: what failed (reach, singularity margin, joint speed).
    """

    def __init__(self, time_s: float, reason: str) -> None:
        self.time_s = float(time_s)
        self.reason = reason
        super().__init__(f"trajectory infeasible at t = {self.time_s:.3f} s: {reason}")
