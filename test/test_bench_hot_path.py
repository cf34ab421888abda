"""The accounting of ``ur5_smfc.bench.hot_path.CpuSampler`` and of the lockstep section's CPU
per step: interpolation between samples, windows outside the samples left out, the
figures of a run (no timing: the samples are given)."""

from __future__ import annotations

import os

import pytest

from ur5_smfc.bench.hot_path import CpuSampler, _cpu_s
from ur5_smfc.bench.loop import _cpu_per_step


def _sampler(series: dict[str, list[tuple[float, float]]], started_at: float = 0.0) -> CpuSampler:
    sampler = CpuSampler()
    sampler.samples = series
    sampler.started_at = started_at
    return sampler


def test_used_cpu_is_interpolated_between_samples() -> None:
    # 0.5 s of CPU a second of wall time, sampled every 0.5 s
    sampler = _sampler({"a": [(0.0, 1.0), (0.5, 1.25), (1.0, 1.5), (1.5, 1.75)], "b": [(0.0, 0.0), (1.5, 0.3)]})
    used = sampler.used_s(0.25, 1.25)
    assert used["a"] == pytest.approx(0.5)
    assert used["b"] == pytest.approx(0.2)


def test_a_window_the_samples_do_not_cover_is_left_out() -> None:
    sampler = _sampler({"early": [(0.0, 0.0), (0.5, 0.1)], "late": [(0.4, 0.0), (2.0, 1.0)], "one": [(0.0, 0.0)]})
    assert sampler.used_s(0.1, 1.0) == {}  # early ends before 1.0, late starts after 0.1, one has a single sample


def test_cpu_per_step_uses_the_middle_of_the_run() -> None:
    # time starts at 10 s; the run: 1000 steps in 2 s of wall time; 'hw' uses 50 us a step
    sampler = _sampler({"hw": [(10.0, 0.0), (12.0, 0.05)], "ctrl": [(10.0, 0.0), (12.0, 0.1)]}, started_at=10.0)
    figures = _cpu_per_step(sampler, {"wall_time_s": 2.0, "steps_planned": 1000})
    assert figures is not None
    assert figures["hw"] == pytest.approx(50.0) and figures["ctrl"] == pytest.approx(100.0)
    assert figures["all_nodes"] == pytest.approx(150.0)
    assert _cpu_per_step(_sampler({}, started_at=None), {"wall_time_s": 2.0, "steps_planned": 10}) is None  # type: ignore[arg-type]
    assert _cpu_per_step(sampler, {"wall_time_s": None, "steps_planned": 1000}) is None


def test_cpu_seconds_of_this_process_and_of_none() -> None:
    own = _cpu_s(os.getpid())
    assert own is not None and own > 0.0
    assert _cpu_s(2**22 + 12345) is None  # above the kernel's pid range: no such process
