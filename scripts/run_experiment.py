#!/usr/bin/env python3
"""Run an experiment through every node of the stack, each its own process, recorded.

Starts ur5_hardware, trajectory_publisher, ekf_ik, smfc_controller and bag_recorder from
their installed executables in a ROS domain of the run's own (loopback discovery only;
``--domain-id N`` to choose it, else a free one; printed at the start),
runs the experiment in lockstep or real time, stops them cleanly and writes DIR/bag (a
rosbag2 MCAP directory), DIR/summary.json (E_p, E_o, steps, timing, memory), DIR/params.yaml
and DIR/logs/ (DIR: ``--out``, else ``out/<experiment>_<law>_<mode>``, one folder per
experiment, law and mode, e.g. ``out/default_smc_lockstep``). Prints the results. Exit status: 0 on success, 2 for a bad configuration or
an infeasible trajectory (nothing started), 1 when the run failed (the bag is kept).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from ur5_smfc.analysis.table3 import PAPER_TABLE3
from ur5_smfc.core.errors import ConfigurationError, InfeasibleTrajectoryError, UnreachablePoseError
from ur5_smfc.experiment_file import load_experiment
from ur5_smfc.launch.environment import domain_id_argument
from ur5_smfc.launch.errors import DomainUnavailableError
from ur5_smfc.launch.experiment_run import RunError, RunOptions, run_folder_name, run_law
from ur5_smfc.progress import ProgressBar, progress_unit
from ur5_smfc.stack_run import run_and_analyse

__all__ = ["DEFAULT_OUT_ROOT", "default_out_dir", "main", "states_line"]

#: Where a run goes without ``--out``: ``out/<experiment>_<law>_<mode>`` (:func:`run_folder_name`).
DEFAULT_OUT_ROOT = Path("out")


def default_out_dir(experiment: str, law: str, mode: str, root: Path = DEFAULT_OUT_ROOT) -> Path:
    """``root/<experiment>_<law>_<mode>``: one folder per experiment, law and mode."""
    return root / run_folder_name(experiment, law, mode)


def _window(window: dict | None) -> str:
    """A FIFO baseline window as ``0.1 % missed`` (or why it has none)."""
    if not window:
        return "none"
    return f"{100 * window['missed_fraction']:.1f} % missed" if "missed_fraction" in window else str(window)


def _count(value: object) -> int | None:
    """A count of the hardware's diagnostics (strings such as ``"13"``) as an int, or None."""
    try:
        return int(float(str(value)))
    except ValueError:
        return None


def _ratio_text(ratio: object) -> str:
    """``stack / loop = 0.03``; no ratio when it is undefined or infinite (the loop missed nothing)."""
    if not isinstance(ratio, (int, float)) or not math.isfinite(ratio):
        return "no stack / loop ratio (the loop missed no period)"
    return f"stack / loop = {ratio:.2f}"


def states_line(summary: dict) -> str:
    """How many states the analysis has against the planned periods, and why any lack one:
    in real time the arm's own overrun periods (a tick more than a period late integrates
    them after the fact and publishes no state for them) are not lost data."""
    m = summary.get("metrics") or {}
    samples = (m.get("steps") or {}).get("samples")
    planned = summary["steps_planned"]
    text = f"{samples} of {planned} periods"
    if samples is None or samples >= planned:
        return text
    gap = planned - samples
    overruns = _count((summary.get("hardware_final") or {}).get("overrun_periods")) or 0
    if summary["mode"] == "realtime" and overruns:
        own = min(overruns, gap)
        text += (f"; {own} without a state are the arm's own overrun periods (ticks more than a period late "
                 "integrate them after the fact and publish no state): not data loss")
        if gap > own:
            text += f"; {gap - own} more without a state (see the bag completeness and report.md)"
        return text
    return text + f"; {gap} without a state (see the bag completeness and report.md)"


def _paper(law: str, key: str) -> str:
    """``(paper's Table 3, SMFC: 8.255e-05 m)`` for E_p or E_o of ``law``."""
    row = PAPER_TABLE3.get(law)
    if row is None:
        return ""
    unit = " m" if key == "E_p_m" else ""
    return f"  (paper's Table 3, {law.upper()}: {row[key]:.4g}{unit})"


def _print_results(summary: dict) -> None:
    m = summary.get("metrics") or {}
    tracking = m.get("tracking") or {}
    realtime = summary["mode"] == "realtime"
    clock = "on the 1 kHz wall clock" if realtime else "time stepped by the hardware"
    print(f"experiment {summary['experiment']}: law {summary['law']}, {summary['mode']} ({clock}), "
          f"ROS domain {summary.get('ros_domain_id')}")
    print(f"  states                {states_line(summary)}")
    if summary.get("E_p") is not None:
        print(f"  E_p (eq. 48)          {summary['E_p']:.4e} m   (max {tracking.get('position_error_max_m', float('nan')):.3e} m)"
              + _paper(summary["law"], "E_p_m"))
        print(f"  E_o (eq. 49)          {summary['E_o']:.4e}     (max rotation {tracking.get('rotation_angle_max_rad', float('nan')):.3e} rad)"
              + _paper(summary["law"], "E_o"))
    print(f"  wall time             {summary.get('wall_time_s', float('nan')):.2f} s"
          f"  ({summary.get('real_time_factor', float('nan')):.2f} x real time)")
    rss = summary.get("peak_rss_mb") or {}
    print("  peak RSS [MB]         " + ", ".join(f"{k} {v:.0f}" for k, v in rss.items() if v is not None))
    if realtime:
        hw = summary.get("hardware_final", {})
        missing, overruns = _count(hw.get("missing_commands")), _count(hw.get("overrun_periods"))
        own = f" ({overruns} of them the arm's own overrun periods, which had no state to answer)" if overruns else ""
        print(f"  commands              late {hw.get('late_commands')}, missing {missing}{own} of "
              f"{summary['steps_planned']} periods; protective stops {hw.get('protective_stops')}")
        timing = summary.get("command_timing") or {}
        print(
            f"  late or missing       {100 * timing.get('late_or_missing_fraction', float('nan')):.1f} % of the periods; "
            f"command latency p50 {timing.get('latency_p50_us', float('nan')):.0f} us, "
            f"p99 {timing.get('latency_p99_us', float('nan')):.0f} us"
        )
        for key, label in (("baseline_sleep_loop", "bare sleep loop"), ("baseline_sleep_loop_fifo", "FIFO sleep loop")):
            base = summary.get(key)
            if base and "missed_fraction" in base:
                ratio = timing.get("ratio_to_baseline" if key == "baseline_sleep_loop" else "ratio_to_fifo_baseline")
                print(
                    f"  {label:<21} {100 * base['missed_fraction']:.1f} % missed periods "
                    f"(wake delay p50 {base['wake_delay_p50_us']:.0f} us, p99 {base['wake_delay_p99_us']:.0f} us); "
                    + _ratio_text(ratio)
                    + (f"; alone before / after the run: {_window(base.get('before'))} / {_window(base.get('after'))}"
                       if "before" in base else "")
                )
            elif base:
                print(f"  {label:<21} {base}")
    print(f"  bag                   {summary['bag']}")
    completeness = summary.get("bag_completeness") or {}
    if "topics" in completeness:
        streams = ", ".join(f"{t} {a['recorded']}/{a['published']}" + ("" if a["exact"] else " (at least)")
                            for t, a in completeness["topics"].items() if t in ("/joint_states", "/effort_command"))
        verdict = "complete" if completeness["complete"] else "INCOMPLETE"
        print(f"  bag completeness      {verdict}: {streams} recorded/published")
    elif completeness:
        print(f"  bag completeness      unknown: {completeness.get('error')}")
    for warning in m.get("warnings") or []:
        print(f"  warning               {warning}")


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run, print; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, required=True, help="experiment file (config/experiments/*.yaml)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (must not hold a bag yet); default out/<experiment>_<law>_<mode>")
    parser.add_argument("--out-root", type=Path, default=DEFAULT_OUT_ROOT,
                        help="where the default output directory goes (default %(default)s)")
    parser.add_argument("--print-out-dir", action="store_true",
                        help="print the output directory this command line would write, and exit (nothing starts)")
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep", help="time mode")
    parser.add_argument("--law", choices=("smfc", "smc", "pd"), default=None, help="override the control law")
    parser.add_argument("--domain-id", type=domain_id_argument, default=None, metavar="N",
                        help="ROS domain to run in (refused while another run holds it); default: a free one, "
                             "printed at the start (an exported ROS_DOMAIN_ID is not used on its own)")
    parser.add_argument("--prefix", type=Path, default=None, help="ament install prefix with lib/ur5_smfc/<node>")
    parser.add_argument("--pin-cpus", action=argparse.BooleanOptionalAction, default=True,
                        help="control loop (hardware, controller) on the first CPU, the other nodes on the rest")
    args = parser.parse_args(argv)
    try:
        config = load_experiment(args.config)
        options = RunOptions(mode=args.mode, law=args.law, prefix=args.prefix, pin_cpus=args.pin_cpus,
                             domain_id=args.domain_id)
        out = args.out if args.out is not None else default_out_dir(config.name, run_law(config, options), args.mode, args.out_root)
    except ConfigurationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.print_out_dir:
        print(out)
        return 0
    bar = ProgressBar(f"{config.name} ({args.mode})", config.duration_s, progress_unit(args.mode))
    exported = os.environ.get("ROS_DOMAIN_ID")

    def said_domain(domain_id: int) -> None:
        how = "chosen with --domain-id" if args.domain_id is not None else "a free one, --domain-id N chooses"
        note = (f"; this shell's ROS_DOMAIN_ID={exported} is not used, --domain-id {exported} would use it"
                if exported and exported != str(domain_id) and args.domain_id is None else "")
        print(f"ROS domain {domain_id} ({how}{note}); output {out}", file=sys.stderr, flush=True)

    try:
        summary = run_and_analyse(config, out, options, progress=lambda v, total, note: bar.update(v, note),
                                  on_domain=said_domain)
    except (ConfigurationError, InfeasibleTrajectoryError, UnreachablePoseError) as err:
        bar.close()
        print(f"error: {err} (nothing was started)", file=sys.stderr)
        return 2
    except DomainUnavailableError as err:
        bar.close()
        print(f"error: {err} (nothing was started)", file=sys.stderr)
        return 2
    except RunError as err:
        bar.close()
        print(f"run failed: {err}\nsee {out / 'summary.json'} and {out / 'logs'}", file=sys.stderr)
        return 1
    bar.close()
    _print_results(summary)
    print(f"summary: {out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
