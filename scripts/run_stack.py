#!/usr/bin/env python3
"""Run a live ur5_smfc stack until Ctrl-C, to watch and drive from another shell.

    run_stack.py [--mode lockstep|realtime] [--law smfc|smc|pd] [--domain-id N]
                 [--with-reference] [--record DIR]

Starts ur5_hardware and smfc_controller (and with --with-reference ekf_ik and
trajectory_publisher, the parameter file's trajectory; with --record DIR a bag_recorder
writing the bag directory DIR) from the shipped parameter file, each its own process, in a
ROS domain leased for the stack (--domain-id N, else a free one), with loopback discovery.
It prints the lines that attach another shell (the domain, loopback discovery, the
project's Fast DDS profile), then a status line every --status-period-s. Time starts once
the controller is connected; without --with-reference the arm holds where it is until a
goal comes: trajectory_msgs/JointTrajectory on /joint_reference or the FollowJointTrajectory
action (README, "Running the nodes by hand"). The hardware publishes /joint_states and
/robot_description (transient local).

Ctrl-C (SIGINT) or SIGTERM stops every node by its PID, the hardware first, the recorder last.
Exit status: 0 stopped cleanly; 1 a node ended on its own or did not stop cleanly; 2 bad
arguments, a domain in use, or a node that could not start.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

import yaml

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.launch.environment import domain_id_argument
from ur5_smfc.launch.errors import DomainUnavailableError, ProcessStartError, ReadinessTimeoutError
from ur5_smfc.launch.experiment_run import describe_exit_status
from ur5_smfc.launch.live_stack import DEFAULT_PARAMS_FILE, LiveStack, LiveStackOptions, NodeEndedError
from ur5_smfc.nodes.runtime import StopFlag

__all__ = ["ATTACH_HEADER", "main"]

#: The line before the attach lines (each of which is printed indented by four spaces).
ATTACH_HEADER = "attach from another shell (the project's venv active), with these lines:"


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    parser = argparse.ArgumentParser(prog="run_stack.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                        help="lockstep: the hardware steps time once each command came; realtime: the 1 kHz wall clock")
    parser.add_argument("--law", choices=("smfc", "smc", "pd"), default=None, help="control law (default: the file's)")
    parser.add_argument("--domain-id", type=domain_id_argument, default=None, metavar="N",
                        help="ROS domain (refused while another run holds it); default: a free one")
    parser.add_argument("--with-reference", action="store_true",
                        help="also run ekf_ik and trajectory_publisher (the file's trajectory)")
    parser.add_argument("--record", type=Path, default=None, metavar="DIR", help="record a bag into DIR (new)")
    parser.add_argument("--params-file", type=Path, default=DEFAULT_PARAMS_FILE,
                        help="the nodes' parameter file (default %(default)s)")
    parser.add_argument("--log-dir", type=Path, default=Path("out") / "live" / "logs",
                        help="the nodes' log files (default %(default)s)")
    parser.add_argument("--status-period-s", type=float, default=5.0,
                        help="seconds between status lines (0: none; default %(default)s)")
    return parser


def _file_law(path: Path) -> str:
    """``smfc (the parameter file's)``: the law the controller takes from the file."""
    try:
        doc = yaml.safe_load(path.read_text()) or {}
        law = doc["/**"]["ros__parameters"]["controller"]["law"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return "of the parameter file"
    return f"{law} (the parameter file's)"


def _say(text: str) -> None:
    print(text, flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the stack until interrupted; see the module docstring."""
    args = build_parser().parse_args(argv)
    if args.status_period_s < 0:
        print("error: --status-period-s must be >= 0", file=sys.stderr)
        return 2
    try:
        options = LiveStackOptions(mode=args.mode, law=args.law, domain_id=args.domain_id,
                                   with_reference=args.with_reference, record=args.record,
                                   params_file=args.params_file, log_dir=args.log_dir)
    except ConfigurationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    # SIGINT and SIGTERM set a flag that the watch loop reads between its spins: the stop
    # then begins from a clean state, never from inside an rclpy wait, and a SIGINT that this
    # process's parent ignored (an inherited SIG_IGN, which Python keeps) still stops it
    stop_flag = StopFlag()
    stop_flag.install()
    stack = LiveStack(options)
    status = 0
    try:
        try:
            domain_id = stack.lease()
        except DomainUnavailableError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        how = "chosen with --domain-id" if args.domain_id is not None else "a free one, --domain-id N chooses"
        nodes = ["ur5_hardware", "smfc_controller"] + (["ekf_ik", "trajectory_publisher"] if args.with_reference else [])
        record = f"; recording to {args.record}" if args.record else ""
        _say(f"live stack: {args.mode}, law {args.law or _file_law(args.params_file)}, ROS domain {domain_id} ({how}): "
             f"{', '.join(nodes)}{record}; logs in {args.log_dir}")
        _say(ATTACH_HEADER)
        for line in stack.attach_lines():
            _say(f"    {line}")
        _say("")
        try:
            stack.start()
        except (ProcessStartError, ReadinessTimeoutError) as err:
            print(f"error: the stack did not start: {str(err).splitlines()[0]} (logs in {args.log_dir})", file=sys.stderr)
            return 2
        _say(f"running: the arm's time has started ({stack.status_line()}); Ctrl-C stops the stack")
        stack.run(args.status_period_s, _say, lambda: stop_flag.count > 0)
        _say(f"stopping the stack ({stop_flag.signal_name})")
    except KeyboardInterrupt:
        _say("stopping the stack (Ctrl-C)")
    except NodeEndedError as err:
        print(f"error: {err}; stopping the others", file=sys.stderr)
        status = 1
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not cut the stop short
        codes = stack.stop()
        if codes:
            _say("stopped: " + ", ".join(f"{name} {describe_exit_status(code)}" for name, code in codes.items()))
    if any(code not in (0, None) for code in codes.values()):
        status = status or 1
    return status


if __name__ == "__main__":
    sys.exit(main())
