"""Exception and warning types of the bag writing and reading side (no rclpy)."""

from __future__ import annotations

from pathlib import Path

from ur5_smfc.core.errors import Ur5SmfcError

__all__ = ["BagReadError", "BagWriteError", "BagRecoveryWarning"]


class BagReadError(Ur5SmfcError):
    """A bag cannot be read: missing, truncated, corrupt or with an unexpected content.

    Attributes:
        path: the file or directory at fault (the ``.mcap`` file when it is the culprit).
        reason: what is wrong, and what to do about it where there is something to do.
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"cannot read bag {str(self.path)!r}: {reason}")


class BagWriteError(Ur5SmfcError):
    """A bag cannot be written as asked (existing directory, unknown type, closed writer).

    Attributes:
        path: the bag directory.
        reason: what is wrong.
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"cannot write bag {str(self.path)!r}: {reason}")


class BagRecoveryWarning(UserWarning):
    """A damaged bag was read through the recovery path: some messages are missing."""
