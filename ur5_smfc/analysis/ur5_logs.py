"""Loading the recorded real-UR5 (CB3) logs of ``shared/data/ur5_recorded``.

Each movement directory holds headerless CSV files, ``log_<signal>.csv``, whose first
column is time [s] and whose next six columns are one value per joint (or, for
``log_tool_vector``, x y z [m] and the rotation vector rx ry rz [rad] of the TCP in the DH
base frame). Files of one movement can differ by a few rows at the end, and each file's
time column is stamped a few microseconds apart, so signals are aligned on the time
column: :func:`load_movement` keeps the samples of the first signal that every other
signal has within half a controller period (4 ms at 125 Hz).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ur5_smfc.core.errors import Ur5SmfcError

__all__ = ["SIGNALS", "RecordedMovement", "RecordedDataError", "load_movement", "movement_dirs"]

#: Signal names as in the file names ``log_<name>.csv``.
SIGNALS: tuple[str, ...] = (
    "q_actual",
    "qd_actual",
    "q_target",
    "qd_target",
    "qdd_target",
    "m_target",
    "i_actual",
    "tool_vector",
)

_HALF_PERIOD_S = 0.004


class RecordedDataError(Ur5SmfcError):
    """A recorded log is missing or malformed; names the file."""


@dataclass(frozen=True, eq=False)
class RecordedMovement:
    """One recorded movement, every signal on the common time base ``t_s``.

    Attributes:
        name: directory name of the movement.
        t_s: sample times [s] (N,).
        signals: signal name -> (N, 6) array.
    """

    name: str
    t_s: np.ndarray
    signals: dict[str, np.ndarray]

    def __getitem__(self, signal: str) -> np.ndarray:
        """The (N, 6) array of ``signal``."""
        return self.signals[signal]


def _read_csv(path: Path) -> np.ndarray:
    try:
        data = np.loadtxt(path, delimiter=",", ndmin=2)
    except (OSError, ValueError) as exc:
        raise RecordedDataError(f"{path}: cannot be read as numeric CSV ({exc})") from exc
    if data.shape[1] != 7:
        raise RecordedDataError(f"{path}: expected 7 columns (time + 6 values), got {data.shape[1]}")
    return data


def load_movement(directory: str | Path, signals: tuple[str, ...] = SIGNALS) -> RecordedMovement:
    """Load ``signals`` of one movement directory, aligned on their time columns.

    Raises:
        RecordedDataError: a file is missing or malformed.
    """
    directory = Path(directory)
    raw = {}
    for name in signals:
        path = directory / f"log_{name}.csv"
        if not path.is_file():
            raise RecordedDataError(f"{path}: missing")
        raw[name] = _read_csv(path)
    base_t = raw[signals[0]][:, 0]
    keep = np.ones(base_t.shape, dtype=bool)
    index = {}
    for name, data in raw.items():
        t = data[:, 0]
        idx = np.clip(np.searchsorted(t, base_t), 1, len(t) - 1)
        left_closer = np.abs(t[idx - 1] - base_t) <= np.abs(t[idx] - base_t)
        idx = np.where(left_closer, idx - 1, idx)
        keep &= np.abs(t[idx] - base_t) <= _HALF_PERIOD_S
        index[name] = idx
    aligned = {name: raw[name][index[name][keep], 1:] for name in signals}
    return RecordedMovement(name=directory.name, t_s=base_t[keep], signals=aligned)


def movement_dirs(root: str | Path) -> list[Path]:
    """The movement directories under ``root`` (those holding a ``log_q_actual.csv``), sorted."""
    return sorted(p.parent for p in Path(root).glob("*/log_q_actual.csv"))
