"""Timing statistics of a periodic loop: periods and latencies over a sliding window.

Pure numerics (the nodes feed it measured durations): a fixed-size ring buffer of the last
``window`` samples, with percentiles on demand, plus running counts and maxima over the
whole run.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DurationStats"]


class DurationStats:
    """Running statistics of durations [s] (periods, latencies)."""

    def __init__(self, window: int = 10_000) -> None:
        """Keep the last ``window`` samples for percentiles."""
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self._buffer = np.zeros(window)
        self._next = 0
        self.count = 0
        self.max_s = 0.0
        self.total_s = 0.0

    def add(self, duration_s: float) -> None:
        """Record one duration [s]."""
        self._buffer[self._next] = duration_s
        self._next = (self._next + 1) % self._buffer.size
        self.count += 1
        self.total_s += duration_s
        if duration_s > self.max_s:
            self.max_s = duration_s

    def window(self) -> np.ndarray:
        """The samples currently in the window (oldest first is not guaranteed)."""
        return self._buffer[: min(self.count, self._buffer.size)]

    def percentile_s(self, q: float) -> float:
        """The q-th percentile (0..100) of the window [s]; NaN before any sample."""
        samples = self.window()
        return float(np.percentile(samples, q)) if samples.size else float("nan")

    def mean_s(self) -> float:
        """Mean over the whole run [s]; NaN before any sample."""
        return self.total_s / self.count if self.count else float("nan")

    def summary_us(self) -> dict[str, float]:
        """count, mean, p50, p99, max in microseconds."""
        return {
            "count": float(self.count),
            "mean_us": self.mean_s() * 1e6,
            "p50_us": self.percentile_s(50) * 1e6,
            "p99_us": self.percentile_s(99) * 1e6,
            "max_us": self.max_s * 1e6,
        }
