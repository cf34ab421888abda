"""A one-line progress display on stderr for long runs (no dependency).

On a terminal the line is redrawn in place; when stderr is not a terminal (CI logs) a
line is printed at most every ``min_interval_s`` and at the end, so logs stay short.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["ProgressBar", "progress_unit"]


def progress_unit(mode: str) -> str:
    """The unit of a run's progress: ``s simulated`` in lockstep (the hardware steps time),
    ``s of wall-clock time`` in real time (the arm runs on the wall clock)."""
    return "s of wall-clock time" if mode == "realtime" else "s simulated"


class ProgressBar:
    """``[#####.....]  52.0 %  2.60 / 5.00 s  <note>`` on one line."""

    def __init__(self, label: str, total: float, unit: str = "", width: int = 30, stream: TextIO | None = None,
                 min_interval_s: float | None = None) -> None:
        """A bar for ``total`` units named ``unit``."""
        self.label, self.total, self.unit, self.width = label, float(total), unit, width
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.min_interval_s = min_interval_s if min_interval_s is not None else (0.1 if self.tty else 5.0)
        self._last = -float("inf")
        self._done = False

    def update(self, value: float, note: str = "") -> None:
        """Show ``value`` of ``total``; redraws at most every ``min_interval_s``."""
        if self._done:
            return
        now = time.monotonic()
        final = value >= self.total
        if not final and now - self._last < self.min_interval_s:
            return
        self._last = now
        frac = 0.0 if self.total <= 0 else min(max(value / self.total, 0.0), 1.0)
        filled = int(round(frac * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        text = f"{self.label} [{bar}] {100 * frac:5.1f} %  {value:.2f} / {self.total:.2f} {self.unit}  {note}".rstrip()
        if self.tty:
            self.stream.write("\r" + text + "\033[K")
        else:
            self.stream.write(text + "\n")
        if final and not self._done:
            self._done = True
            if self.tty:
                self.stream.write("\n")
        self.stream.flush()

    def close(self) -> None:
        """End the line (on a terminal) if the bar did not reach its total."""
        if self.tty and not self._done:
            self.stream.write("\n")
            self.stream.flush()
        self._done = True
