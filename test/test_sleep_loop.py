"""The bare sleep loop that real-time runs and tests are judged beside
(``ur5_smfc.launch.sleep_loop``): a stall made on purpose (SIGSTOP) shows in the figures of
the window that holds it, and the fixed-length loop's JSON is consistent. (Whether the
machine stalled the loop anywhere else is the machine's: nothing is asserted there.)"""

from __future__ import annotations

import json
import os
import signal
import time

import pytest

from ur5_smfc.launch.sleep_loop import SleepLoop, WindowFigures, start_sleep_loop

pytestmark = pytest.mark.stack  # a process of its own


def test_a_stall_shows_in_the_window_that_holds_it() -> None:
    with SleepLoop() as loop:
        time.sleep(0.2)
        stall_start = time.monotonic_ns()
        os.kill(loop.pid, signal.SIGSTOP)  # the machine "stalls" the loop for 150 ms
        time.sleep(0.15)
        os.kill(loop.pid, signal.SIGCONT)
        time.sleep(0.2)
        stall_end = time.monotonic_ns()
        during = loop.window(stall_start, stall_end)
    final = loop.close()
    # the first period due after the stop woke at least 150 ms late, minus the period it was in
    assert during.max_wake_delay_ms >= 140.0 and during.missed_periods >= 1, during
    assert during.periods == (stall_end - stall_start) // 1_000_000
    assert final is not None and final["max_wake_delay_us"] >= 140_000.0
    assert final["missed_periods"] >= during.missed_periods
    assert "longest wake delay" in during.describe()
    assert loop.window(stall_end + 10**9).periods == 0  # a window in the future holds nothing yet


def test_window_figures_from_counts() -> None:
    w = WindowFigures(0, 10_000_000, 10, 3, 2.5)
    assert w.missed_fraction == 0.3
    assert WindowFigures(5, 5, 0, 0, 0.0).missed_fraction == 0.0
    assert w.describe() == "the bare sleep loop beside it missed 30.0% of 10 periods, longest wake delay 2 ms"


def test_the_fixed_length_loop_reports_consistent_figures() -> None:
    process = start_sleep_loop(0.2, 1e-3)
    text, _ = process.communicate(timeout=30)
    figures = json.loads(text)
    assert process.returncode == 0 and figures["periods"] == 200
    assert figures["missed_fraction"] == figures["missed_periods"] / 200
    assert figures["max_wake_delay_us"] >= figures["wake_delay_p99_us"] >= figures["wake_delay_p50_us"]
