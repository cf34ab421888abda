"""Running one experiment through the five node processes, launch-file free.

:func:`run_experiment` does what a launch file plus ``ros2 bag record`` would: it checks the
experiment and its trajectory's feasibility before anything starts (q_d(0) becomes the
arm's initial position), writes one parameter file for every node (``DIR/params.yaml``),
reserves a ROS domain of the run's own and starts the :data:`NODES` from their installed
executables with their scheduling (:func:`scheduling_plan`), waits until every endpoint has
matched its peers (:func:`expected_connections`), starts time with ``/ur5_hardware/start``,
watches every process (a node that dies: :class:`NodeDiedError`), stops the nodes by PID,
the recorder last, and writes ``summary.json`` (timing, peak memory, exit codes, bag
completeness, in real time the sleep-loop baselines). The tracking figures come from the
bag: :func:`ur5_smfc.stack_run.run_and_analyse` composes this run with the analysis.

See ``docs/orchestration.md`` (the seven steps in full).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ur5_smfc.bag.completeness import bag_completeness, completeness_summary
from ur5_smfc.bag.errors import BagReadError
from ur5_smfc.core.control import select_law
from ur5_smfc.core.errors import ConfigurationError, Ur5SmfcError
from ur5_smfc.core.experiment import NODE_SECTIONS, SECTIONS, ExperimentConfig, build_experiment
from ur5_smfc.core.feasibility import check_trajectory
from ur5_smfc.core.simulation import initial_joint_positions
from ur5_smfc.launch.cpu_latency import CpuLatencyRequest
from ur5_smfc.launch.environment import (
    DDS_TRANSPORTS,
    MAX_DOMAIN_ID,
    TRANSPORT_VARIABLE,
    DomainLease,
    acquire_domain,
    dds_transport,
)
from ur5_smfc.launch.errors import DomainUnavailableError, ProcessStartError
from ur5_smfc.launch.process import GroupStop, NodeProcess, write_params_file
from ur5_smfc.launch.readiness import ReadinessProbe
from ur5_smfc.launch.sleep_loop import start_sleep_loop

__all__ = [
    "NODES",
    "RECORDER_CLOSE_S_PER_MIB",
    "RECORDER_DRAIN_TIMEOUT_S",
    "ProgressCallback",
    "NodeDiedError",
    "RunError",
    "RunOptions",
    "StartCallback",
    "describe_exit_status",
    "expected_connections",
    "node_parameters",
    "by_hand_parameters",
    "recorder_close_timeout_s",
    "run_experiment",
    "run_folder_name",
    "run_law",
    "run_transport",
    "DomainCallback",
    "lease_domain",
]

#: (executable, node name), in start order; stopped in reverse, the recorder last.
NODES: tuple[tuple[str, str], ...] = (
    ("bag_recorder", "bag_recorder"),
    ("ur5_hardware", "ur5_hardware"),
    ("smfc_controller", "smfc_controller"),
    ("ekf_ik", "ekf_ik"),
    ("trajectory_publisher", "trajectory_publisher"),
)

#: The recorder's ``drain_timeout_s`` (its default, which the run's parameter file keeps) [s].
RECORDER_DRAIN_TIMEOUT_S = 2.0

#: Allowance of the recorder's close per MiB of bag on disk when its stop begins [s/MiB]:
#: the close reads the recording back to derive the viewer topics, writes them, the last
#: chunk, the summary and the footer. Measured: 0.015 s/MiB (0.13 s for a 9 MB lockstep bag);
#: 9.8 s for a 3-minute real-time bag (docs/faults.md), about 0.05 s/MiB at the stack's
#: 1.1 MB/s: twice that.
RECORDER_CLOSE_S_PER_MIB = 0.1

ProgressCallback = Callable[[float, float, str], None]
#: Called once time has started, with the PID of every node by name.
StartCallback = Callable[[Mapping[str, int]], None]
#: Called once the run's ROS domain is leased, with its id (before any node starts).
DomainCallback = Callable[[int], None]


class RunError(Ur5SmfcError):
    """The run could not complete (a node died, a deadline passed); names what failed."""


def describe_exit_status(code: int | None) -> str:
    """``"exit status 1"``, ``"exit status -9 (killed by SIGKILL)"``, ``"no exit status"``."""
    if code is None:
        return "no exit status"
    if code < 0:
        try:
            return f"exit status {code} (killed by {signal.Signals(-code).name})"
        except ValueError:
            return f"exit status {code} (killed by signal {-code})"
    return f"exit status {code}"


class NodeDiedError(RunError):
    """A node process ended while the run was going on.

    Attributes:
        node: the node's label (its node name).
        pid: its process id.
        exit_status: its exit code (negative: the signal that ended it).
        during: ``"the run"`` (time had been asked to start) or ``"start-up"``.
    """

    def __init__(self, node: str, pid: int, exit_status: int | None, log_tail: str, during: str = "the run") -> None:
        self.node = node
        self.pid = pid
        self.exit_status = exit_status
        self.during = during
        super().__init__(
            f"node {node} (pid {pid}) died with {describe_exit_status(exit_status)} during {during}:\n{log_tail}"
        )


@dataclass(frozen=True)
class RunOptions:
    """How to run an experiment.

    Attributes:
        mode: ``lockstep`` or ``realtime``.
        law: control law overriding the experiment's (None: keep it).
        prefix: ament install prefix holding ``lib/ur5_smfc/<node>`` (None: the venv's bin).
        ready_timeout_s: deadline for discovery and connection [s].
        settle_s: wait after every node reported its endpoints matched [s].
        run_timeout_factor: the run may take this many times the simulated duration, plus
            ``run_timeout_extra_s``, before it is declared stuck.
        run_timeout_extra_s: see above [s].
        stop_timeout_s: per-signal deadline when stopping a node [s].
        diagnostics_period_s: wall period of the nodes' /diagnostics [s].
        pin_cpus: lockstep (and real time without ``realtime_priority``): give the control
            loop (ur5_hardware, smfc_controller, which take turns) the first CPU and the
            other nodes the rest (needs 2 CPUs or more). See :func:`scheduling_plan`.
        realtime_priority: in real-time mode, the SCHED_FIFO priority of the control loop
            (ur5_hardware, smfc_controller), as ros2_control runs its loop, and 10 less for
            the reference pipeline; None: the normal scheduler.
        cpu_latency_us: the CPU wake-up latency [us] requested from the kernel for the run
            (:class:`~ur5_smfc.launch.cpu_latency.CpuLatencyRequest`; 0: the CPUs poll
            instead of halting): every message of the stack wakes a process, and on this VM
            a halted CPU wakes slowly (lockstep, measured alternately: 1.13 x real time with
            it, 0.90 to 1.02 without; real time: see the module). None: no request.
        transport: the nodes' DDS transport (:data:`~ur5_smfc.launch.environment.DDS_TRANSPORTS`);
            None: ``UR5_SMFC_DDS_TRANSPORT`` if set, else by mode (:func:`run_transport`).
        domain_id: the ROS domain id to run in, leased as any other (refused while another
            run holds it); None: a free one (:func:`lease_domain`). An exported
            ``ROS_DOMAIN_ID`` is never used on its own: pass it here.
    """

    mode: str = "lockstep"
    law: str | None = None
    prefix: Path | None = None
    ready_timeout_s: float = 30.0
    settle_s: float = 0.2
    run_timeout_factor: float = 20.0
    run_timeout_extra_s: float = 60.0
    stop_timeout_s: float = 10.0
    diagnostics_period_s: float = 0.5
    pin_cpus: bool = True
    realtime_priority: int | None = 50
    cpu_latency_us: int | None = 0
    transport: str | None = None
    domain_id: int | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("lockstep", "realtime"):
            raise ConfigurationError("mode", self.mode, "'lockstep' or 'realtime'")
        if self.law is not None and self.law not in ("smfc", "smc", "pd"):
            raise ConfigurationError("law", self.law, "'smfc', 'smc' or 'pd'")
        for name, low, high in (
            ("ready_timeout_s", 0.1, 3600.0), ("settle_s", 0.0, 60.0), ("run_timeout_factor", 1.0, 1000.0),
            ("run_timeout_extra_s", 0.0, 3600.0), ("stop_timeout_s", 0.1, 600.0),
            ("diagnostics_period_s", 0.01, 60.0),  # the nodes' own range
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
                raise ConfigurationError(name, value, f"a number in [{low}, {high}]")
        if self.transport is not None and self.transport not in DDS_TRANSPORTS:
            raise ConfigurationError("transport", self.transport, "None or one of " + ", ".join(DDS_TRANSPORTS))
        for name, low, high in (("realtime_priority", 1, 99), ("cpu_latency_us", 0, 10**6), ("domain_id", 0, MAX_DOMAIN_ID)):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high):
                raise ConfigurationError(name, value, f"None or an integer in [{low}, {high}]")


def lease_domain(domain_id: int | None = None) -> DomainLease:
    """The lease of a run's ROS domain: ``domain_id`` if given (its lock, so that no other
    run of the project shares it), else a free one (:func:`~ur5_smfc.launch.environment.acquire_domain`).

    Raises:
        DomainUnavailableError: ``domain_id`` is held by another run, or every candidate is.
        ConfigurationError: ``domain_id`` out of range.
    """
    if domain_id is None:
        return acquire_domain()
    try:
        return acquire_domain(candidates=[domain_id])
    except DomainUnavailableError as err:
        raise DomainUnavailableError(
            f"ROS domain {domain_id} is in use by another run of this machine (choose another --domain-id, "
            "or leave it out for a free one)"
        ) from err


def run_law(config: ExperimentConfig, options: RunOptions) -> str:
    """The control law a run uses: ``options.law``, else the experiment's (``smfc`` when it names none)."""
    return options.law or str(config.section("controller").get("law", "smfc"))


_FOLDER_UNSAFE = re.compile(r"[^A-Za-z0-9.-]+")


def run_folder_name(experiment: str, law: str, mode: str) -> str:
    """The output folder of a run, one per experiment, law and mode: ``default_smc_lockstep``
    (``run.sh`` and ``run_experiment.py`` without ``--out`` write ``out/<this>``). Characters
    other than letters, digits, ``.`` and ``-`` in the experiment's name become ``-``, so that
    the three parts stay apart on ``_``.

    Raises:
        ConfigurationError: an empty experiment name, an unknown law or mode.
    """
    if law not in ("smfc", "smc", "pd"):
        raise ConfigurationError("law", law, "'smfc', 'smc' or 'pd'")
    if mode not in ("lockstep", "realtime"):
        raise ConfigurationError("mode", mode, "'lockstep' or 'realtime'")
    name = _FOLDER_UNSAFE.sub("-", experiment).strip("-.")
    if not name:
        raise ConfigurationError("experiment name", experiment, "a name with a letter or digit")
    return f"{name}_{law}_{mode}"


def run_transport(options: RunOptions, environ: Mapping[str, str] | None = None) -> str:
    """The DDS transport of a run's nodes: ``options.transport``, else the environment's
    ``UR5_SMFC_DDS_TRANSPORT``, else by mode. Real time: ``udp``, since a peer killed while
    it wrote into a node's shared-memory port stops every stream into that node for about
    1 s, longer than the 40 ms watchdog (docs/faults.md: 50 kills, longest stall 31 ms over
    UDP against protective stops within 6 kills). Lockstep: ``default`` (shared memory):
    time waits for every answer there, so such a stall only delays the run (the first
    missing command is waited for 2 s), and shared memory runs it 1.2 to 1.4 times faster.

    Raises:
        ConfigurationError: an unknown transport in the environment.
    """
    if options.transport is not None:
        return options.transport
    env = os.environ if environ is None else environ
    if env.get(TRANSPORT_VARIABLE):
        return dds_transport(env)
    return "default" if options.mode == "lockstep" else "udp"


def _ros_value(value: Any) -> Any:
    """A value a ROS 2 parameter file accepts: homogeneous arrays (floats if any float)."""
    if isinstance(value, Mapping):
        return {str(k): _ros_value(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        items = [_ros_value(v) for v in value]
        if any(isinstance(v, float) for v in items) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            return [float(v) for v in items]
        return items
    if isinstance(value, np.generic):
        return value.item()
    return value


def node_parameters(config: ExperimentConfig, q0: np.ndarray, options: RunOptions, bag_path: Path) -> dict[str, dict]:
    """The parameter file's content: shared settings under ``/**``, one section per node."""
    lockstep = options.mode == "lockstep"
    sections = {**config.sections, "controller": select_law({"law": "smfc", **config.section("controller")}, options.law)}
    shared = {"use_sim_time": lockstep, "dt_s": config.dt_s, "diagnostics_period_s": options.diagnostics_period_s}
    params: dict[str, dict[str, Any]] = {"/**": shared}
    for node, names in NODE_SECTIONS.items():
        params[node] = {name: dict(sections.get(name, {})) for name in names}
    params["ur5_hardware"].update(initial_positions=[float(x) for x in q0], max_steps=config.steps, autostart=False)
    # Real time: the references run 0.25 s ahead of the arm, so that a stall of the
    # reference pipeline shorter than that never leaves the controller without one
    # (lockstep: the node's default, enough since time waits for the controller).
    if not lockstep:
        params["trajectory_publisher"]["lead_steps"] = REALTIME_LEAD_STEPS
    params["bag_recorder"]["bag_path"] = str(bag_path)
    return {node: {k: _ros_value(v) for k, v in p.items() if v != {}} for node, p in params.items()}


def by_hand_parameters(
    config: ExperimentConfig, q0: np.ndarray, mode: str = "lockstep", other_laws: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, dict]:
    """A parameter file for nodes started by hand (``ros2 run``): every setting under the
    shared ``/**`` entry, so that ``-p NAME:=VALUE`` after ``--params-file`` overrides any of
    them (rcl lets a node's own entry of a file beat ``-p``). Time runs until stopped, the
    hardware starts once a controller is connected, the recorder names its bag, and the
    controller section carries the gains of ``other_laws`` too (``-p law:=pd`` keeps them)."""
    controller = {"law": "smfc", **config.section("controller")}
    for law, section in (other_laws or {}).items():
        if law != controller["law"]:
            controller[law] = {k: v for k, v in section.items() if k != "law"}
    shared: dict[str, Any] = {"use_sim_time": mode == "lockstep", "dt_s": config.dt_s,
                              "initial_positions": [float(x) for x in q0]}
    names = sorted({s for names in NODE_SECTIONS.values() for s in names}, key=list(SECTIONS).index)
    shared.update({name: dict(config.section(name)) for name in names})
    shared["controller"] = controller
    if mode == "realtime":
        shared["lead_steps"] = REALTIME_LEAD_STEPS
    return {"/**": {k: _ros_value(v) for k, v in shared.items() if v != {}}}


#: Longest window [s] of the SCHED_FIFO sleep loop before and after a real-time run.
FIFO_BASELINE_WINDOW_S = 5.0


def _fifo_window(duration_s: float, dt_s: float, priority: int, cpus: set[int] | None) -> dict[str, Any]:
    """The FIFO sleep loop alone for ``duration_s`` [s] (the run's length, at most
    :data:`FIFO_BASELINE_WINDOW_S`): its figures, or ``{"error": ...}``."""
    loop = start_sleep_loop(min(duration_s, FIFO_BASELINE_WINDOW_S), dt_s, priority, cpus)
    try:
        text, _ = loop.communicate(timeout=FIFO_BASELINE_WINDOW_S + 30)
        return json.loads(text) if text else {"error": f"the loop exited with status {loop.returncode}"}
    except (subprocess.TimeoutExpired, json.JSONDecodeError) as exc:
        loop.kill()
        loop.wait()
        return {"error": str(exc)}


def _fifo_baseline(before: dict[str, Any], after: dict[str, Any] | None) -> dict[str, Any]:
    """The FIFO baseline of a run from its windows before and after it: the periods and
    misses of both, their missed fraction, the worse of their wake-delay percentiles."""
    windows = {"before": before} if after is None else {"before": before, "after": after}
    good = [w for w in windows.values() if "periods" in w]
    out: dict[str, Any] = {"window": "before and after the run, not beside it", **windows}
    if good:
        periods = sum(w["periods"] for w in good)
        missed = sum(w["missed_periods"] for w in good)
        out.update(periods=periods, missed_periods=missed, missed_fraction=missed / periods if periods else math.nan,
                   wake_delay_p50_us=max(w["wake_delay_p50_us"] for w in good),
                   wake_delay_p99_us=max(w["wake_delay_p99_us"] for w in good))
    return out


def _start_service(probe: ReadinessProbe, deadline_s: float, watch: list[NodeProcess]) -> Any:
    """A client of ``/ur5_hardware/start``, once the service is there."""
    from std_srvs.srv import Trigger

    client = probe.node.create_client(Trigger, "/ur5_hardware/start")
    probe.spin_until(client.service_is_ready, timeout_s=deadline_s, what="service /ur5_hardware/start", watch=watch)
    return client


def _start_time(probe: ReadinessProbe, client: Any, deadline_s: float, watch: list[NodeProcess]) -> None:
    """Call ``/ur5_hardware/start`` and wait for its answer (time may run before it arrives)."""
    future = client.call_async(client.srv_type.Request())
    probe.spin_until(future.done, timeout_s=deadline_s, what="answer of /ur5_hardware/start", watch=watch)
    result = future.result()
    if result is None or not result.success:
        raise RunError(f"/ur5_hardware/start refused: {getattr(result, 'message', 'no answer')}")


REALTIME_LEAD_STEPS = 250
"""Real time: periods the trajectory publisher runs ahead of the wall clock."""

LOOP_NODES = ("ur5_hardware", "smfc_controller")


def scheduling_plan(mode: str, pin_cpus: bool, priority: int | None) -> dict[str, tuple[set[int] | None, int | None]]:
    """node -> (CPUs or None for any, SCHED_FIFO priority or None for the normal scheduler).

    - lockstep, ``pin_cpus``: the control loop (hardware and controller take turns, so one
      CPU serves both without a cross-CPU wake-up per message) on the first allowed CPU,
      the other nodes on the rest; the normal scheduler for all.
    - real time: the loop at SCHED_FIFO ``priority`` on any CPU, so that each of its two
      processes wakes on whichever CPU is free (pinned together, each waited for the other's
      turn); the reference pipeline below the loop but above everything else, so that its
      references stay ahead of the arm on a busy machine: the EKF IK at ``priority - 10``,
      the trajectory publisher at ``priority - 20``; the recorder at ``priority - 5``,
      above the reference pipeline: it needs about 0.16 of a core, but the writers keep
      only the last 5,000 samples for it, and at ``priority - 30`` a second real-time run
      starved it 3 s behind (docs/faults.md: bags under load). ``priority`` None: the
      normal scheduler for all, and ``pin_cpus`` as in lockstep.
    """
    allowed = sorted(os.sched_getaffinity(0))
    names = [name for _, name in NODES]
    if mode == "realtime" and priority is not None:
        plan: dict[str, tuple[set[int] | None, int | None]] = {name: (None, None) for name in names}
        for name in LOOP_NODES:
            plan[name] = (None, priority)
        plan["ekf_ik"] = (None, max(1, priority - 10))
        plan["trajectory_publisher"] = (None, max(1, priority - 20))
        plan["bag_recorder"] = (None, max(1, priority - 5))
        return plan
    if not pin_cpus or len(allowed) < 2:
        return {name: (None, None) for name in names}
    loop, rest = {allowed[0]}, set(allowed[1:])
    return {name: ((loop if name in LOOP_NODES else rest), None) for name in names}


def expected_connections(mode: str) -> dict[str, dict[str, int]]:
    """Matched endpoints every node must report before time starts (``<node>: connections``)."""
    lockstep = mode == "lockstep"
    expected = {
        "ur5_hardware": {"pub /joint_states": 2 if lockstep else 3, "pub /tcp_path": 1, "sub /effort_command": 1},
        "smfc_controller": {"pub /effort_command": 2, "sub /joint_states": 1, "sub /joint_reference": 1},
        "ekf_ik": {"pub /joint_reference": 2, "sub /cartesian_path": 1},
        "trajectory_publisher": {"pub /cartesian_path": 2, ("sub /clock" if lockstep else "sub /joint_states"): 1},
    }
    if lockstep:
        expected["ur5_hardware"]["pub /clock"] = 2
    return expected


class _HardwareWatch:
    """Follows /clock (progress), the hardware's diagnostics (finished, counts) and every
    node's matched connections."""

    def __init__(self, probe: ReadinessProbe) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        self.clock_ns = 0
        self.finished = False
        self.hardware: dict[str, str] = {}
        self.timing: dict[str, str] = {}
        self.connections: dict[str, dict[str, int]] = {}
        self.final_reports: set[str] = set()  # nodes whose last report (``final: true``) came
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        probe.node.create_subscription(Clock, "/clock", self._on_clock, qos)
        probe.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)

    def _on_clock(self, msg: Any) -> None:
        self.clock_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name.endswith(": connections"):
                node = status.name.split(":")[0]
                self.connections[node] = {kv.key: int(kv.value) for kv in status.values if kv.value.isdigit()}
                if any(kv.key == "final" and kv.value == "true" for kv in status.values):
                    self.final_reports.add(node)
            if status.name in ("ur5_hardware: timing", "smfc_controller: timing"):
                prefix = "" if status.name.startswith("ur5_hardware") else "controller_"
                self.timing.update({prefix + kv.key: kv.value for kv in status.values})
            if status.name == "ur5_hardware: state":
                self.hardware = {kv.key: kv.value for kv in status.values}
                if self.hardware.get("finished") == "true":
                    self.finished = True


def _close_once_reported(
    probe: ReadinessProbe, watch: _HardwareWatch, processes: Sequence[NodeProcess], bag_path: Path,
    options: RunOptions, poll_s: float = 0.01,
) -> GroupStop:
    """After a death, with the survivors' stop begun: wait (``options.stop_timeout_s`` at
    most) until every survivor has published its final report on /diagnostics or is gone,
    then begin the recorder's stop (SIGINT; its drain takes what is still in flight) and
    return it, so that the survivors' process teardown, after their last message, runs
    beside the bag's close instead of before it."""
    recorder, others = processes[0], [p for p in processes[1:] if p.is_alive()]
    deadline = time.monotonic() + options.stop_timeout_s
    while time.monotonic() < deadline and any(p.is_alive() and p.label not in watch.final_reports for p in others):
        probe.spin_for(poll_s)
    close_s = recorder_close_timeout_s(_recorded_bytes(bag_path), options.stop_timeout_s)
    stop = GroupStop([recorder], close_s)
    stop.begin()
    return stop


def _command_timing(hardware: Mapping[str, str], steps: int) -> dict[str, Any]:
    """Late and missing commands as counts and fractions of the steps, from the hardware's
    last diagnostics."""
    def number(key: str) -> float:
        try:
            return float(hardware.get(key, "nan"))
        except ValueError:
            return math.nan

    late, missing = number("late_commands"), number("missing_commands")
    return {
        "late_commands": late,
        "missing_commands": missing,
        "late_or_missing_fraction": (late + missing) / steps if steps else math.nan,
        "latency_p50_us": number("latency_p50_us"),
        "latency_p99_us": number("latency_p99_us"),
        "period_p50_us": number("period_p50_us"),
        "period_p99_us": number("period_p99_us"),
        "overrun_periods": number("overrun_periods"),
        # answers used for their period though they came after its due time (the tick for
        # the next period was late, by less than a period): "late" in a stricter reading
        "answered_after_due_time_fraction": number("answered_after_due_time") / steps if steps else math.nan,
        # the controller's side: state arrival after its nominal instant, state to command
        "controller_state_delay_p50_us": number("controller_state_delay_p50_us"),
        "controller_state_delay_p99_us": number("controller_state_delay_p99_us"),
        "controller_answer_p50_us": number("controller_answer_p50_us"),
        "controller_answer_p99_us": number("controller_answer_p99_us"),
    }


def _baseline_ratios(summary: Mapping[str, Any]) -> dict[str, float | None]:
    """The late-or-missing fraction over each baseline's missed fraction (None without one;
    inf when the baseline missed nothing and the stack did)."""
    stack = summary["command_timing"].get("late_or_missing_fraction")
    out: dict[str, float | None] = {}
    for key, name in (("baseline_sleep_loop", "ratio_to_baseline"), ("baseline_sleep_loop_fifo", "ratio_to_fifo_baseline")):
        missed = (summary.get(key) or {}).get("missed_fraction")
        if stack is None or missed is None or math.isnan(stack):
            out[name] = None
        elif missed > 0:
            out[name] = stack / missed
        else:
            out[name] = 0.0 if stack == 0 else math.inf
    return out


def recorder_close_timeout_s(
    recorded_bytes: int, stop_timeout_s: float, drain_timeout_s: float = RECORDER_DRAIN_TIMEOUT_S,
    pending_chunk_bytes: int = 64 * 1024,
) -> float:
    """Per-signal deadline [s] of the recorder's stop, from what it has left to do: its drain
    (at most ``drain_timeout_s``), then the close's work on what it recorded
    (:data:`RECORDER_CLOSE_S_PER_MIB` per MiB of ``recorded_bytes``, the size of its
    ``.mcap`` when the stop begins, plus its ``pending_chunk_bytes``), and ``stop_timeout_s``
    of margin. It depends on what there is to write, never on the run's planned length: a
    long run stopped early by a dead node gets the deadline of a short one.

    Raises:
        ConfigurationError: a negative size or deadline.
    """
    for name, value in (("recorded_bytes", recorded_bytes), ("pending_chunk_bytes", pending_chunk_bytes)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ConfigurationError(name, value, "a number of bytes >= 0")
    for name, seconds in (("stop_timeout_s", stop_timeout_s), ("drain_timeout_s", drain_timeout_s)):
        if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not 0 <= seconds < math.inf:
            raise ConfigurationError(name, seconds, "a finite number of seconds >= 0")
    mib = (recorded_bytes + pending_chunk_bytes) / 2**20
    return float(stop_timeout_s) + float(drain_timeout_s) + RECORDER_CLOSE_S_PER_MIB * mib


def _recorded_bytes(bag_path: Path) -> int:
    """Size [bytes] of the recorder's ``.mcap`` now (0 when it has none yet)."""
    try:
        return (bag_path / f"{bag_path.name}.mcap").stat().st_size
    except OSError:
        return 0


def _bag_completeness(bag_path: Path, recorder_exit: int | None) -> dict[str, Any]:
    """The bag's account per topic (:mod:`ur5_smfc.bag.completeness`); read through recovery
    when the recorder did not end cleanly."""
    try:
        return completeness_summary(bag_completeness(bag_path, recover=recorder_exit != 0))
    except BagReadError as err:
        return {"error": str(err)}


def run_experiment(
    config: ExperimentConfig,
    out_dir: str | Path,
    options: RunOptions | None = None,
    progress: ProgressCallback | None = None,
    on_start: StartCallback | None = None,
    on_domain: DomainCallback | None = None,
) -> dict[str, Any]:
    """Run ``config`` through the five node processes; write and return the summary.

    Args:
        config: the validated experiment.
        out_dir: output directory (created; must not hold a ``bag/`` yet).
        options: how to run (default :class:`RunOptions`).
        progress: called about every 0.2 s of wall time with (simulated time [s], duration
            [s], note).
        on_start: called once time has started with ``{node: pid}`` (to attach a profiler,
            or to inject a fault in a test); like ``progress`` it runs in the orchestrating
            thread, so it must return promptly.
        on_domain: called with the run's ROS domain id once it is leased, before any node
            starts (to say where to attach).

    Raises:
        DomainUnavailableError: ``options.domain_id`` is in use by another run.
        InfeasibleTrajectoryError: the reference fails the feasibility check (nothing started).
        NodeDiedError: a node died, while starting or during the run (the others stopped,
            the bag kept).
        RunError: a deadline passed, the hardware refused to start (the others stopped,
            the bag kept).
    """
    options = options or RunOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bag_path = out / "bag"
    if bag_path.exists():
        raise ConfigurationError("out", str(out), "a directory without a previous run's bag/")
    experiment = build_experiment(config)
    feasibility = check_trajectory(
        experiment.model, experiment.ik, experiment.trajectory, config.dt_s, experiment.ik_seed
    )
    feasibility.raise_if_infeasible()
    q0 = initial_joint_positions(experiment)
    params_file = write_params_file(out / "params.yaml", node_parameters(config, q0, options, bag_path))
    log_dir = out / "logs"
    processes: list[NodeProcess] = []
    summary: dict[str, Any] = {
        "experiment": config.name,
        "mode": options.mode,
        "law": run_law(config, options),
        "steps_planned": config.steps,
        "duration_s": config.duration_s,
        "feasibility": feasibility.summary(),
    }
    realtime = options.mode == "realtime"
    completed = False  # the run reached its end (else the baselines are stopped at once)
    failure: str | None = None
    failure_error: Ur5SmfcError | None = None
    baselines: dict[str, subprocess.Popen[str]] = {}
    fifo_plan: tuple[int, set[int] | None] | None = None  # real time: the loop's (priority, CPUs)
    fifo_before: dict[str, Any] | None = None  # the FIFO sleep loop's window before the run
    latency = CpuLatencyRequest(options.cpu_latency_us) if options.cpu_latency_us is not None else None
    survivors: GroupStop | None = None  # after a failure: every node but the recorder, stopped at once
    recorder_stop: GroupStop | None = None  # after a death: the recorder's, begun once the survivors reported
    with lease_domain(options.domain_id) as domain, (latency or contextlib.nullcontext()):
        summary["ros_domain_id"] = domain.domain_id
        if on_domain is not None:
            on_domain(domain.domain_id)
        if latency is not None:
            summary["cpu_latency_request"] = {
                "max_latency_us": latency.max_latency_us, "held": latency.held, "refusal": latency.refusal,
            }
        during = "start-up"  # what a node that dies interrupts (see NodeDiedError)
        try:
            plan = scheduling_plan(options.mode, options.pin_cpus, options.realtime_priority)
            transport = summary["dds_transport"] = run_transport(options)
            loop_cpus, loop_priority = plan["ur5_hardware"]
            if realtime and loop_priority is not None:  # the machine alone, before the stack starts
                fifo_plan = (loop_priority, loop_cpus)
                fifo_before = _fifo_window(config.duration_s, config.dt_s, *fifo_plan)
            started: dict[str, float] = {}  # node -> monotonic time its process was started
            for executable, name in NODES:
                started[name] = time.monotonic()
                cpus, priority = plan[name]
                processes.append(
                    NodeProcess(
                        executable, domain=domain, log_dir=log_dir, node_name=name,
                        params_files=[params_file], prefix=options.prefix, cpus=cpus,
                        realtime_priority=priority, transport=transport,
                    ).start()
                )
            with ReadinessProbe(domain) as probe:
                t_ready = time.monotonic()
                seen: dict[str, float] = {}

                def all_seen() -> bool:
                    now, names = time.monotonic(), probe.node_names()
                    for name in started:
                        if name not in seen and f"/{name}" in names:
                            seen[name] = now
                    return len(seen) == len(started)

                probe.spin_until(all_seen, timeout_s=options.ready_timeout_s, what="nodes not discovered",
                                 missing=lambda: sorted(set(started) - set(seen)), watch=processes)
                topics = {
                    "/effort_command": (1, 2), "/cartesian_path": (1, 2),
                    "/joint_reference": (1, 2), "/tcp_path": (1, 1), "/diagnostics": (3, 1),
                    "/joint_states": (1, 2 if options.mode == "lockstep" else 3),
                }
                if options.mode == "lockstep":
                    topics["/clock"] = (1, 2)
                probe.wait_for_topics(topics, timeout_s=options.ready_timeout_s, watch=processes)
                watch = _HardwareWatch(probe)
                expected = expected_connections(options.mode)

                def unmatched() -> list[str]:
                    return [
                        f"{node} {key} ({watch.connections.get(node, {}).get(key, 0)}/{count})"
                        for node, keys in expected.items()
                        for key, count in keys.items()
                        if watch.connections.get(node, {}).get(key, 0) < count
                    ]

                probe.spin_until(
                    lambda: not unmatched(), timeout_s=options.ready_timeout_s, what="endpoints not matched",
                    missing=unmatched, watch=processes,
                )
                probe.spin_for(options.settle_s)
                summary["ready_s"] = time.monotonic() - t_ready
                first = min(started.values())
                summary["start_up_s"] = {
                    "nodes_discovered": {name: seen[name] - started[name] for name in started},
                    "stack_matched": time.monotonic() - first,  # first process start to every endpoint matched
                }
                if realtime:  # the bare loop shares the machine with the run (the FIFO one: before and after)
                    baselines["baseline_sleep_loop"] = start_sleep_loop(config.duration_s, config.dt_s, None, None)
                start_client = _start_service(probe, options.ready_timeout_s, processes)
                during = "the run"  # from the request on, the arm may be moving
                _start_time(probe, start_client, options.ready_timeout_s, processes)
                t_start = time.monotonic()
                if on_start is not None:
                    on_start({p.label: p.pid for p in processes})
                limit = options.run_timeout_factor * config.duration_s + options.run_timeout_extra_s
                last_report = 0.0
                while not watch.finished:
                    for p in processes:
                        if not p.is_alive():
                            summary["failed_node"] = {"node": p.label, "pid": p.pid, "exit_status": p.returncode}
                            # the others' clean shutdown begins now, all at once (the recorder
                            # keeps recording until they are gone)
                            survivors = GroupStop(processes[1:], options.stop_timeout_s)
                            survivors.begin()
                            recorder_stop = _close_once_reported(probe, watch, processes, bag_path, options)
                            raise NodeDiedError(p.label, p.pid, p.returncode, p.log_tail(), during)
                    elapsed = time.monotonic() - t_start
                    if elapsed > limit:
                        raise RunError(f"run did not finish within {limit:.0f} s (hardware: {watch.hardware})")
                    probe.spin_for(0.05)
                    sim_s = watch.clock_ns * 1e-9 if options.mode == "lockstep" else min(elapsed, config.duration_s)
                    if progress is not None and elapsed - last_report >= 0.2:
                        progress(sim_s, config.duration_s, f"{elapsed:.1f} s wall")
                        last_report = elapsed
                wall = time.monotonic() - t_start
                if progress is not None:
                    progress(config.duration_s, config.duration_s, f"{wall:.1f} s wall")
                summary["wall_time_s"] = wall
                summary["real_time_factor"] = config.duration_s / wall if wall > 0 else math.inf
                summary["hardware_final"] = watch.hardware
                probe.spin_for(2.5 * options.diagnostics_period_s)  # the last timing report
                summary["command_timing"] = _command_timing({**watch.timing, **watch.hardware}, config.steps)
                probe.spin_for(0.5)  # let the last messages reach the recorder
                completed = True
        except ProcessStartError as err:  # a watched node died while a wait was going on
            dead = next((p for p in processes if not p.is_alive()), None)
            failure_error = err
            if dead is not None:
                summary["failed_node"] = {"node": dead.label, "pid": dead.pid, "exit_status": dead.returncode}
                failure_error = NodeDiedError(dead.label, dead.pid, dead.returncode, dead.log_tail(), during)
            failure = str(failure_error)
        except Ur5SmfcError as err:
            failure = str(err)
            failure_error = err
        finally:
            for p in processes:
                p.sample_peak_rss()
            exit_codes: dict[str, int | None] = {}
            if completed and survivors is None:  # the run's end: upstream first, each in turn
                for p in reversed(processes[1:]):
                    exit_codes[p.label] = p.stop(options.stop_timeout_s) if p.is_alive() else p.returncode
            else:  # a failure: every node at once, so the slowest shutdown bounds the stop, not their sum
                survivors = survivors or GroupStop(processes[1:], options.stop_timeout_s)
                codes = survivors.finish()
                exit_codes.update((p.label, codes[p.label]) for p in reversed(processes[1:]))
            if recorder_stop is not None:  # its close began once the survivors had reported
                exit_codes.update(recorder_stop.finish())
            elif processes:
                recorder = processes[0]
                close_s = recorder_close_timeout_s(_recorded_bytes(bag_path), options.stop_timeout_s)
                exit_codes[recorder.label] = recorder.stop(close_s) if recorder.is_alive() else recorder.returncode
            summary["exit_codes"] = exit_codes
            summary["pids"] = {p.label: p.pid for p in processes}
            summary["scheduling"] = {
                p.label: {
                    "cpus": sorted(p.cpus) if p.cpus is not None else None,
                    "sched_fifo_priority": None if p.realtime_priority is None or p.realtime_refused
                    else p.realtime_priority,
                }
                for p in processes
            }
            summary["executables"] = {p.label: str(p.executable) for p in processes}
            summary["peak_rss_mb"] = {p.label: p.peak_rss_mb for p in processes}
            for key, baseline in baselines.items():
                if not completed and baseline.poll() is None:
                    baseline.kill()  # the run failed or was interrupted: nothing to compare
                try:
                    text, _ = baseline.communicate(timeout=config.duration_s + 30)
                    summary[key] = json.loads(text) if text else {"error": "stopped: the run failed"}
                except (subprocess.TimeoutExpired, json.JSONDecodeError) as exc:
                    baseline.kill()
                    baseline.wait()
                    summary[key] = {"error": str(exc)}
            if fifo_plan is not None and fifo_before is not None:  # the stack has stopped: the machine alone again
                after = _fifo_window(config.duration_s, config.dt_s, *fifo_plan) if completed else None
                summary["baseline_sleep_loop_fifo"] = _fifo_baseline(fifo_before, after)
            if baselines and "command_timing" in summary:
                summary["command_timing"].update(_baseline_ratios(summary))
    bad_exits = {k: v for k, v in summary["exit_codes"].items() if v not in (0, None)}
    if failure is None and bad_exits:
        failure = f"nodes exited with non-zero status: {bad_exits}"
    summary["bag"] = str(bag_path)
    summary["bag_completeness"] = _bag_completeness(bag_path, summary["exit_codes"].get("bag_recorder"))
    summary["failure"] = failure
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    if isinstance(failure_error, RunError):
        raise failure_error
    if failure is not None:
        raise RunError(failure) from failure_error
    return summary
