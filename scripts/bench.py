#!/usr/bin/env python3
"""Performance figures of ur5_smfc as JSON: ``bench.py --out FILE [--only SECTION ...]``.

Each section is a function returning a JSON-ready dict, registered in :data:`SECTIONS`
under its name; the script runs the chosen sections (all by default) in order, prints the
combined JSON to stdout and writes it to ``--out``. To add a section (the controller loop,
the ROS lockstep...), write ``def my_section(args) -> dict`` and register it with
``@section("name")``; its options, if any, go in :func:`build_parser`.

Sections:
  ik        the analytic UR IK (10,000 random poses: FK of every branch, time per pose), cold
            solves from q_home (1,000 random reachable poses: EKF, LM, analytic), tracking of
            trajectory 2 at 1 kHz next to the Pinocchio floor, covariance resetting, the
            printed trajectory 2, a synthetic singular rest, and the recorded real-arm poses
            (``ur5_smfc.bench.ik.run_ik_benchmark``); about two minutes.
  loop      the in-process closed loop (``simulate``) on the default experiment (trajectory 2,
            radius 0.1 m): wall time, real-time factor, cost of each component of a step
            (trajectory pose, IK stream step, law step, plant step, FK), median and p99.
  lockstep  the default experiment through the five node processes in lockstep: real-time
            factor, wall time, state-to-command latency p50/p99, peak RSS per node, next to
            a bare two-process rclpy ping-pong measured before and after (round trips/s).
  realtime  the default experiment (the paper's gains) in real time: late/missing fraction, latency
            and period p50/p99, next to two 1 kHz sleep loops (a bare one beside the run,
            one scheduled as the hardware alone before and after it) and their ratios.
  hotpath   the ROS hot path taken apart (``ur5_smfc.bench.hot_path``): the Python work of the
            hardware's and the controller's shells per step, the bytes ping-pong on one CPU,
            two and unpinned, alone and with a recorder-like third reader, and the CPU of a
            bare 1 kHz loop publishing one state a period (reliable, best effort).
  idle      an idle and a protectively stopped real-time ur5_hardware: CPU share of a core
            over ``--idle-window-s`` each, and the share of the stopped window's periods that
            published a state (``ur5_smfc.bench.idle``).
  (``ur5_smfc.bench.loop``; each ROS section in a ROS domain of its own.)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from ur5_smfc.bench.hot_path import hot_path_figures
from ur5_smfc.bench.idle import idle_figures
from ur5_smfc.bench.ik import run_ik_benchmark
from ur5_smfc.bench.loop import lockstep_figures, loop_figures, realtime_figures, realtime_series

ROOT = Path(__file__).resolve().parents[1]

DEFAULT_RECORDED = Path(__file__).resolve().parents[2] / "shared" / "data" / "ur5_recorded"

SectionFn = Callable[[argparse.Namespace], dict[str, Any]]
#: Section name -> function(args) -> JSON-ready dict, in registration order.
SECTIONS: dict[str, SectionFn] = {}


def section(name: str) -> Callable[[SectionFn], SectionFn]:
    """Register ``fn`` as the benchmark section ``name``."""

    def register(fn: SectionFn) -> SectionFn:
        if name in SECTIONS:
            raise ValueError(f"benchmark section {name!r} registered twice")
        SECTIONS[name] = fn
        return fn

    return register


@section("ik")
def ik_section(args: argparse.Namespace) -> dict[str, Any]:
    """EKF, Levenberg-Marquardt and analytic inverse kinematics (see ur5_smfc.bench.ik)."""
    data = Path(args.recorded_data) if args.recorded_data else None
    if data is not None and not any(data.glob("*/log_q_actual.csv")):
        data = None
    return run_ik_benchmark(
        n_poses=args.ik_poses, pose_seed=args.ik_seed, recorded_data_dir=data, analytic_poses=args.ik_analytic_poses
    )


@section("loop")
def loop_section(args: argparse.Namespace) -> dict[str, Any]:
    """The in-process closed loop and the cost of each component (ur5_smfc.bench.loop)."""
    return loop_figures(repeats=args.loop_repeats)


@section("lockstep")
def lockstep_section(args: argparse.Namespace) -> dict[str, Any]:
    """The five node processes in lockstep, next to a bare rclpy ping-pong baseline."""
    return lockstep_figures(pingpong_s=args.pingpong_s, run_dir=args.run_dir)


@section("realtime")
def realtime_section(args: argparse.Namespace) -> dict[str, Any]:
    """The five node processes in real time (the default experiment, the paper's gains), with
    the two 1 kHz sleep-loop baselines (bare beside the run; FIFO before and after it), the
    bytes ping-pong before and after; ``--realtime-runs N`` > 1: the series of N runs."""
    raw = yaml.safe_load((ROOT / "config" / "experiments" / "default.yaml").read_text())
    if args.realtime_runs > 1:
        return realtime_series(args.realtime_runs, raw, run_dir=args.run_dir, pingpong_s=args.pingpong_s)
    return realtime_figures(raw, run_dir=args.run_dir, pingpong_s=args.pingpong_s)


@section("hotpath")
def hot_path_section(args: argparse.Namespace) -> dict[str, Any]:
    """The ROS hot path taken apart: the shells' Python per step, the bytes ping-pong floors
    (one CPU, two, unpinned; alone and with a recorder-like third reader), the CPU of a bare
    1 kHz publishing loop (ur5_smfc.bench.hot_path)."""
    return hot_path_figures(pingpong_s=args.pingpong_s)


@section("idle")
def idle_section(args: argparse.Namespace) -> dict[str, Any]:
    """An idle and a stopped real-time hardware node: CPU share, states published."""
    return idle_figures(window_s=args.idle_window_s)


def build_parser() -> argparse.ArgumentParser:
    """The command line (every section's options included)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, type=Path, help="JSON file to write")
    parser.add_argument(
        "--only", nargs="+", choices=list(SECTIONS), metavar="SECTION",
        help=f"sections to run (default: all of {', '.join(SECTIONS)})",
    )
    ik = parser.add_argument_group("ik section")
    ik.add_argument("--ik-poses", type=int, default=1000, help="random reachable poses for the cold solves")
    ik.add_argument("--ik-analytic-poses", type=int, default=10_000, help="random poses for the analytic solver")
    ik.add_argument("--ik-seed", type=int, default=20220131, help="seed of the random poses")
    ik.add_argument(
        "--recorded-data", default=str(DEFAULT_RECORDED),
        help="directory of the recorded UR5 logs (skipped when absent; '' to skip)",
    )
    loop = parser.add_argument_group("loop, lockstep and realtime sections")
    loop.add_argument("--loop-repeats", type=int, default=3, help="runs of simulate() (the fastest is reported)")
    loop.add_argument("--pingpong-s", type=float, default=3.0, help="measured time of each ping-pong baseline [s]")
    loop.add_argument(
        "--run-dir", type=Path, default=None,
        help="keep the ROS runs in RUN_DIR/lockstep and RUN_DIR/realtime (default: temporary, removed)",
    )
    loop.add_argument("--realtime-runs", type=int, default=1, help="real-time runs in a row (more than 1: the series)")
    idle = parser.add_argument_group("idle section")
    idle.add_argument("--idle-window-s", type=float, default=10.0, help="each measured window [s]")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the chosen sections, print and write the JSON."""
    args = build_parser().parse_args(argv)
    if args.ik_poses < 1 or args.ik_analytic_poses < 1:
        print("--ik-poses and --ik-analytic-poses must be >= 1", file=sys.stderr)
        return 2
    if args.loop_repeats < 1 or args.realtime_runs < 1 or not args.pingpong_s > 0 or not args.idle_window_s > 0:
        print("--loop-repeats and --realtime-runs must be >= 1, --pingpong-s and --idle-window-s > 0", file=sys.stderr)
        return 2
    report: dict[str, Any] = {}
    for name in args.only or list(SECTIONS):
        t0 = time.perf_counter()
        report[name] = SECTIONS[name](args)
        report[name]["section_wall_time_s"] = round(time.perf_counter() - t0, 1)
    text = json.dumps(report, indent=2)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
