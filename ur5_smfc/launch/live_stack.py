"""A live stack to watch and drive, running until stopped (``scripts/run_stack.py``).

The README's by-hand commands in one: ``ur5_hardware`` and ``smfc_controller`` from the
shipped parameter file (``config/ur5_smfc.yaml``), with ``-p`` overrides for the mode and the
law; on request the reference pipeline (``ekf_ik``, ``trajectory_publisher``: the
experiment's trajectory) and a ``bag_recorder``. Every node is its own process in a ROS
domain leased for the stack (:func:`~ur5_smfc.launch.experiment_run.lease_domain`: the one
asked for, else a free one), with loopback discovery and the project's DDS transport, so
another shell attaches with the lines of :func:`~ur5_smfc.launch.environment.attach_lines`.
Time starts once the controller is connected (the hardware's ``autostart``) and runs until
:meth:`LiveStack.stop`: the nodes stopped by PID, the hardware first, the recorder last.
Real time runs the control loop at SCHED_FIFO and holds the CPU wake-up latency request, as
``run_experiment`` does.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.launch.cpu_latency import CpuLatencyRequest
from ur5_smfc.launch.environment import MAX_DOMAIN_ID, DomainLease, attach_lines
from ur5_smfc.launch.errors import LaunchError
from ur5_smfc.launch.experiment_run import (
    REALTIME_LEAD_STEPS,
    RunOptions,
    _HardwareWatch,
    describe_exit_status,
    lease_domain,
    recorder_close_timeout_s,
    run_transport,
    scheduling_plan,
)
from ur5_smfc.launch.process import NodeProcess

__all__ = ["DEFAULT_PARAMS_FILE", "LiveStack", "LiveStackOptions", "NodeEndedError", "live_nodes"]

#: The shipped parameter file of every node (the default experiment), in the source tree.
DEFAULT_PARAMS_FILE = Path(__file__).resolve().parents[2] / "config" / "ur5_smfc.yaml"


class NodeEndedError(LaunchError):
    """A node of the live stack ended while it was running."""


@dataclass(frozen=True)
class LiveStackOptions:
    """How to run a live stack.

    Attributes:
        mode: ``lockstep`` (the hardware steps time as soon as the controller answers) or
            ``realtime`` (the 1 kHz wall clock).
        law: ``smfc``, ``smc`` or ``pd``; None: the parameter file's.
        domain_id: the ROS domain to run in (leased; refused while another run holds it);
            None: a free one.
        with_reference: also run ``ekf_ik`` and ``trajectory_publisher`` (the parameter file's
            trajectory, then its last pose held); without them the controller waits for goals
            (trajectory_msgs/JointTrajectory on ``/joint_reference``, or the action).
        record: bag directory to record to (must not exist); None: no recorder.
        params_file: the nodes' parameter file.
        log_dir: directory of the nodes' log files.
        realtime_priority: real time: SCHED_FIFO priority of the control loop (None: the
            normal scheduler); the others as ``run_experiment`` sets them.
        cpu_latency_us: real time: the CPU wake-up latency request [us] (None: none).
        ready_timeout_s: deadline for the nodes to be discovered and time to start [s].
        stop_timeout_s: per-signal deadline when stopping a node [s].
    """

    mode: str = "lockstep"
    law: str | None = None
    domain_id: int | None = None
    with_reference: bool = False
    record: Path | None = None
    params_file: Path = DEFAULT_PARAMS_FILE
    log_dir: Path = Path("out") / "live" / "logs"
    realtime_priority: int | None = 50
    cpu_latency_us: int | None = 0
    ready_timeout_s: float = 60.0
    stop_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        # the shared checks (mode, law, priority, latency, domain id) are RunOptions'
        RunOptions(mode=self.mode, law=self.law, domain_id=self.domain_id, realtime_priority=self.realtime_priority,
                   cpu_latency_us=self.cpu_latency_us, ready_timeout_s=self.ready_timeout_s,
                   stop_timeout_s=self.stop_timeout_s)
        if self.domain_id is not None and not 0 <= self.domain_id <= MAX_DOMAIN_ID:
            raise ConfigurationError("domain_id", self.domain_id, f"a ROS domain id in 0..{MAX_DOMAIN_ID}")
        if not Path(self.params_file).is_file():
            raise ConfigurationError("params_file", str(self.params_file), "an existing parameter file")
        if self.record is not None and Path(self.record).exists():
            raise ConfigurationError("record", str(self.record), "a bag directory that does not exist yet")


def live_nodes(options: LiveStackOptions) -> list[tuple[str, dict[str, Any]]]:
    """(node, its ``-p`` overrides) in start order, as the README starts them by hand: the
    recorder (when recording), the controller, the reference pipeline (when asked for), the
    hardware last, so that time, which starts once a controller is connected, finds the
    references already flowing."""
    shared: dict[str, Any] = {"use_sim_time": options.mode == "lockstep"}
    nodes: list[tuple[str, dict[str, Any]]] = []
    if options.record is not None:
        nodes.append(("bag_recorder", {**shared, "bag_path": str(options.record)}))
    nodes.append(("smfc_controller", {**shared, **({"law": options.law} if options.law else {})}))
    if options.with_reference:
        nodes.append(("ekf_ik", dict(shared)))
        lead = {"lead_steps": REALTIME_LEAD_STEPS} if options.mode == "realtime" else {}
        nodes.append(("trajectory_publisher", {**shared, **lead}))
    nodes.append(("ur5_hardware", dict(shared)))
    return nodes


class LiveStack:
    """The live stack's processes and its domain (see the module doc). Use it as a context
    manager: every node is stopped on the way out, however it is left."""

    def __init__(self, options: LiveStackOptions) -> None:
        self.options = options
        self.processes: list[NodeProcess] = []
        self.domain: DomainLease | None = None
        self.transport = run_transport(RunOptions(mode=options.mode))
        self._latency: CpuLatencyRequest | None = None
        self._probe: Any = None
        self._watch: _HardwareWatch | None = None
        self.exit_codes: dict[str, int | None] = {}

    # -------------------------------------------------------------- start
    def lease(self) -> int:
        """Lease the stack's ROS domain; return its id.

        Raises:
            DomainUnavailableError: the asked domain is held by another run (or every one is).
        """
        self.domain = lease_domain(self.options.domain_id)
        return self.domain.domain_id

    def attach_lines(self) -> list[str]:
        """The lines another shell runs to reach the stack (``lease`` first)."""
        if self.domain is None:
            raise LaunchError("the live stack has no domain yet (lease it first)")
        return attach_lines(self.domain.domain_id, self.transport)

    def start(self) -> None:
        """Start every node and wait until they are discovered and the arm's time runs.

        Raises:
            ProcessStartError: a node could not start or ended during start-up.
            ReadinessTimeoutError: not ready within ``ready_timeout_s``.
        """
        from ur5_smfc.launch.readiness import ReadinessProbe

        if self.domain is None:
            self.lease()
        assert self.domain is not None
        options = self.options
        realtime = options.mode == "realtime"
        if realtime and options.cpu_latency_us is not None:
            self._latency = CpuLatencyRequest(options.cpu_latency_us)
            self._latency.acquire()
        plan = scheduling_plan(options.mode, True, options.realtime_priority)
        for name, overrides in live_nodes(options):
            cpus, priority = plan[name]
            self.processes.append(
                NodeProcess(name, domain=self.domain, log_dir=options.log_dir, node_name=name,
                            params_files=[options.params_file], parameters=overrides, cpus=cpus,
                            realtime_priority=priority, transport=self.transport).start()
            )
        self._probe = ReadinessProbe(self.domain, node_name="ur5_smfc_live_stack")
        self._watch = _HardwareWatch(self._probe)
        names = [f"/{p.label}" for p in self.processes]
        self._probe.wait_for_nodes(names, timeout_s=options.ready_timeout_s, watch=self.processes)
        self._probe.spin_until(lambda: self.step > 0, timeout_s=options.ready_timeout_s,
                               what="the arm's time to start", watch=self.processes)

    # -------------------------------------------------------------- running
    @property
    def step(self) -> int:
        """The hardware's step as its last ``ur5_hardware: state`` diagnostics said (0 before)."""
        if self._watch is None:
            return 0
        try:
            return int(float(self._watch.hardware.get("step", "0")))
        except ValueError:
            return 0

    def status_line(self) -> str:
        """One line on the arm: its step and time, late and missing commands, protective stop."""
        hw = self._watch.hardware if self._watch is not None else {}
        stop = "PROTECTIVE STOP (ros2 service call /ur5_hardware/reset)" if hw.get("protective_stop") == "true" else "running"
        return (f"step {hw.get('step', '?')}: {stop}; late {hw.get('late_commands', '?')}, "
                f"missing {hw.get('missing_commands', '?')} commands, protective stops {hw.get('protective_stops', '?')}")

    def watch(self, duration_s: float, should_stop: Callable[[], bool] = lambda: False) -> None:
        """Spin the stack's probe for ``duration_s`` [s] (less once ``should_stop()``),
        checking every node is alive.

        Raises:
            NodeEndedError: a node ended (its exit status and the end of its log).
        """
        deadline = time.monotonic() + duration_s
        assert self._probe is not None
        while (left := deadline - time.monotonic()) > 0 and not should_stop():
            for p in self.processes:
                if not p.is_alive():
                    raise NodeEndedError(f"node {p.label} (pid {p.pid}) ended with "
                                         f"{describe_exit_status(p.returncode)}; its log: {p.stderr_path}")
            self._probe.spin_for(min(0.1, left))

    def run(self, status_period_s: float, say: Callable[[str], None],
            should_stop: Callable[[], bool] = lambda: False) -> None:
        """Watch the stack until ``should_stop()`` (the caller's stop signal, checked every
        0.1 s at most), a node ends (raises) or the caller is interrupted (KeyboardInterrupt),
        saying :meth:`status_line` every ``status_period_s`` [s] (0: never)."""
        while not should_stop():
            self.watch(status_period_s if status_period_s > 0 else 1.0, should_stop)
            if status_period_s > 0 and not should_stop():
                say(self.status_line())

    # -------------------------------------------------------------- stop
    def stop(self) -> dict[str, int | None]:
        """Stop every node by its PID in the reverse of their start (the hardware first, so that
        the arm's time ends before its controller goes), the recorder last; release the domain
        and the latency request; return the exit codes by node (idempotent)."""
        probe, self._probe = self._probe, None
        try:
            if probe is not None:
                probe.close()
        finally:
            self._stop_nodes()
        return dict(self.exit_codes)

    def _stop_nodes(self) -> None:
        recorder = [p for p in self.processes if p.label == "bag_recorder"]
        others = [p for p in self.processes if p.label != "bag_recorder"]
        for p in reversed(others):
            self.exit_codes[p.label] = p.stop(self.options.stop_timeout_s)
        for p in recorder:
            size = 0
            if self.options.record is not None:
                with contextlib.suppress(OSError):
                    size = sum(f.stat().st_size for f in Path(self.options.record).glob("*.mcap"))
            self.exit_codes[p.label] = p.stop(recorder_close_timeout_s(size, self.options.stop_timeout_s))
        self.processes = []
        if self._latency is not None:
            self._latency.release()
            self._latency = None
        if self.domain is not None:
            self.domain.release()

    def __enter__(self) -> LiveStack:
        """Return the stack itself."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Stop the stack."""
        self.stop()

