"""A bare 1 kHz sleep loop in a process of its own: what the machine itself gives a periodic
loop, measured beside a real-time run, so that the run's timing is judged against the same
machine at the same moment and never against a fixed figure.

The loop sleeps to each deadline ``t0 + k dt`` on CLOCK_MONOTONIC (shared by every process)
and counts a period as missed when it woke more than ``dt`` late. It has no DDS and no
imports beyond the standard library, so its misses are the machine's (its stalls, and the
load at the loop's priority), not the stack's.

Two ways to use it:

- :func:`start_sleep_loop` (a fixed number of periods, JSON figures on stdout at the end),
  as ``run_experiment`` runs it beside and around a real-time run;
- :class:`SleepLoop`, a context manager that runs until stopped and streams every late wake
  back, so that a test can ask for the figures of any window of monotonic time
  (:meth:`SleepLoop.window`) and say why a real-time window is inconclusive.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import IO, Any

__all__ = ["LOOP_CODE", "SleepLoop", "WindowFigures", "start_sleep_loop"]

#: The loop, run as ``python -c``: argv[1] = dt [s], argv[2] = periods (0: until SIGTERM),
#: argv[3] = "stream" to print each wake later than dt as "MONOTONIC_NS DELAY_NS".
LOOP_CODE = """\
import json, signal, sys, time
dt = float(sys.argv[1]); n = int(sys.argv[2]); stream = sys.argv[3] == 'stream'
dt_ns = int(round(dt * 1e9)); stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
t0 = time.monotonic_ns(); missed = 0; late = []; k = 0
print('START', t0, flush=True) if stream else None
while not stop and (n == 0 or k < n):
    k += 1
    target = t0 + k * dt_ns
    now = time.monotonic_ns()
    if target > now:
        time.sleep((target - now) * 1e-9)
    wake = time.monotonic_ns(); delay = wake - target
    late.append(delay)
    if delay > dt_ns:
        missed += 1
        print(wake, delay, flush=True) if stream else None
late.sort(); n = len(late)
print(json.dumps({'periods': n, 'missed_periods': missed, 'missed_fraction': missed / n if n else 0.0,
                  'wake_delay_p50_us': late[n // 2] * 1e-3 if n else 0.0,
                  'wake_delay_p99_us': late[int(n * 0.99)] * 1e-3 if n else 0.0,
                  'max_wake_delay_us': late[-1] * 1e-3 if n else 0.0}), flush=True)
"""


def _schedule(pid: int, priority: int | None, cpus: set[int] | None) -> None:
    """SCHED_FIFO ``priority`` and affinity ``cpus`` for ``pid``; refused (no CAP_SYS_NICE):
    the normal scheduler, as the loop's nodes get then too."""
    try:
        if cpus:
            os.sched_setaffinity(pid, cpus)
        if priority is not None:
            os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        pass


def start_sleep_loop(duration_s: float, dt_s: float, priority: int | None = None,
                     cpus: set[int] | None = None) -> subprocess.Popen[str]:
    """Start the loop for ``duration_s`` [s] of ``dt_s`` [s] periods, scheduled as the
    hardware node (SCHED_FIFO ``priority``, ``cpus``); its stdout ends with one JSON line:
    periods, missed_periods, missed_fraction, wake_delay_p50_us, wake_delay_p99_us,
    max_wake_delay_us."""
    periods = max(1, int(duration_s / dt_s))
    process = subprocess.Popen([sys.executable, "-c", LOOP_CODE, repr(dt_s), str(periods), "once"],
                               stdout=subprocess.PIPE, text=True)
    _schedule(process.pid, priority, cpus)  # before the interpreter is up: it starts no thread
    return process


@dataclass(frozen=True)
class WindowFigures:
    """The sleep loop's figures over a window of monotonic time."""

    start_ns: int
    end_ns: int
    periods: int
    missed_periods: int
    max_wake_delay_ms: float

    @property
    def missed_fraction(self) -> float:
        """Share of the window's periods the loop woke more than one period late."""
        return self.missed_periods / self.periods if self.periods else 0.0

    def describe(self) -> str:
        """One line for a report or a skip reason."""
        return (f"the bare sleep loop beside it missed {self.missed_fraction:.1%} of {self.periods} periods, "
                f"longest wake delay {self.max_wake_delay_ms:.0f} ms")


class SleepLoop:
    """The loop run beside a real-time test until :meth:`close`, its late wakes streamed back.

    Args:
        dt_s: period [s].
        priority: SCHED_FIFO priority (None: the normal scheduler), as the loop under test.
    """

    def __init__(self, dt_s: float = 1e-3, priority: int | None = None) -> None:
        """Start the loop; returns once it has taken its first deadline."""
        self.dt_ns = int(round(dt_s * 1e9))
        self._late: list[tuple[int, int]] = []  # (wake [ns, monotonic], delay [ns])
        self.final: dict[str, Any] | None = None  # the loop's own figures, once closed
        self._process = subprocess.Popen([sys.executable, "-c", LOOP_CODE, repr(dt_s), "0", "stream"],
                                         stdout=subprocess.PIPE, text=True)
        _schedule(self._process.pid, priority, None)
        stdout: IO[str] = self._process.stdout  # type: ignore[assignment]
        first = stdout.readline().split()
        if first[:1] != ["START"]:
            self._process.kill()
            self._process.wait()
            raise RuntimeError(f"the sleep loop did not start (it printed {first!r})")
        self.t0_ns = int(first[1])
        self._reader = threading.Thread(target=self._read, args=(stdout,), name="sleep_loop_reader", daemon=True)
        self._reader.start()

    def _read(self, stdout: IO[str]) -> None:
        for line in stdout:
            if line.startswith("{"):
                self.final = json.loads(line)
            else:
                wake, delay = line.split()
                self._late.append((int(wake), int(delay)))

    @property
    def pid(self) -> int:
        """The loop's process id."""
        return self._process.pid

    def window(self, start_ns: int, end_ns: int | None = None) -> WindowFigures:
        """Figures of the periods due in [``start_ns``, ``end_ns``] (monotonic [ns]; None:
        now). A late wake is reported when it happens, so a window that ends now may not yet
        hold a stall still in progress."""
        end_ns = time.monotonic_ns() if end_ns is None else end_ns
        start_ns = max(start_ns, self.t0_ns)
        late = [d for w, d in list(self._late) if start_ns <= w - d <= end_ns]
        periods = max(0, (end_ns - start_ns) // self.dt_ns)
        return WindowFigures(start_ns, end_ns, int(periods), len(late), max(late, default=0) * 1e-6)

    def close(self) -> dict[str, Any] | None:
        """Stop the loop (SIGTERM, then SIGKILL after 5 s); its figures over its whole run."""
        if self._process.poll() is None:
            self._process.send_signal(signal.SIGTERM)
            try:
                self._process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        self._reader.join(timeout=5.0)
        return self.final

    def __enter__(self) -> SleepLoop:
        """The running loop."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Stop the loop."""
        self.close()
