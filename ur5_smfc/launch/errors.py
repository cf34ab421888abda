"""Exception types of the orchestration helpers."""

from __future__ import annotations

from ur5_smfc.core.errors import Ur5SmfcError

__all__ = ["LaunchError", "ProcessStartError", "ReadinessTimeoutError", "DomainUnavailableError"]


class LaunchError(Ur5SmfcError):
    """Base class of the orchestration errors."""


class ProcessStartError(LaunchError):
    """A node executable cannot be found or started, or it exited when it should run."""


class ReadinessTimeoutError(LaunchError, TimeoutError):
    """A readiness condition was not met before its deadline.

    Attributes:
        waited_s: how long [s] was waited.
        missing: what was still missing at the deadline (human-readable items).
    """

    def __init__(self, what: str, waited_s: float, missing: list[str]) -> None:
        self.waited_s = float(waited_s)
        self.missing = list(missing)
        super().__init__(f"{what}: still missing after {self.waited_s:.1f} s: {', '.join(self.missing)}")


class DomainUnavailableError(LaunchError):
    """No ROS domain id of the candidate range could be reserved."""
