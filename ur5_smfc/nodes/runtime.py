"""How every node of the stack runs: init, the EventsExecutor loop, signals, shutdown.

rclpy 7.1's ``EventsExecutor.spin()`` busy-loops without running timers on this platform
(measured: 0 timer callbacks in 2 s at 90 % CPU, while ``spin_once`` and
``spin_until_future_complete`` with a timeout run them), so nodes spin in slices of
``spin_until_future_complete(never_done, timeout_sec=...)``, which returns to Python only
once a slice. SIGINT and SIGTERM are caught by our own handler (rclpy is told not to
install its own, which would shut the context down at once and drop pending work); the
loop then ends, the node's ``on_shutdown`` runs, and the process exits with status 0.
A configuration error found at start-up is logged in one line naming the parameter and
exits with status 2: an argument the program does not take, a missing or malformed
parameter file, a bad value from a file or ``-p`` (the command line is read before rclpy,
:func:`init_node_process`), an unknown name (with the nearest known one).
"""

from __future__ import annotations

import gc
import signal
import sys
import time
from collections.abc import Callable, Sequence
from types import FrameType
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.timer import Timer

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.nodes.command_line import parse_command_line
from ur5_smfc.nodes.executables import wants_help
from ur5_smfc.nodes.parameters import check_command_line, explain, use_command_line
from ur5_smfc.nodes.settings import TABLES

__all__ = [
    "EXIT_OK", "EXIT_CONFIGURATION", "EXIT_FAILURE", "StopFlag", "configuration_error", "diagnostics_timer",
    "release_executor",
    "init_node_process", "run_node", "wants_help", "wall_timer",
]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_CONFIGURATION = 2

_SPIN_SLICE_S = 0.25  # the loop's checks (signals, finished) this often; fewer wake-ups of an idle node


def wall_timer(node: Node, period_s: float, callback: Callable[[], None]) -> Timer:
    """A timer on the steady (wall) clock: it runs whatever ``use_sim_time`` says, even
    before the first /clock message (a ROS-time timer would wait for simulated time)."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def diagnostics_timer(node: Node, period_s: float, callback: Callable[[], None]) -> Timer:
    """:func:`wall_timer` for a node's /diagnostics, which also reports every 50 ms during
    its first 3 s: its matched endpoints, which an orchestrator waits for, are then known
    within 50 ms of matching instead of a whole period later."""
    fast_until = time.monotonic() + _START_UP_REPORTS_S
    timer: Timer | None = None

    def start_up() -> None:
        callback()
        if time.monotonic() >= fast_until and timer is not None:
            timer.cancel()

    timer = wall_timer(node, min(_START_UP_PERIOD_S, period_s), start_up)
    return wall_timer(node, period_s, callback)


_START_UP_PERIOD_S, _START_UP_REPORTS_S = 0.05, 3.0


class StopFlag:
    """Counts SIGINT/SIGTERM deliveries; installed before ``rclpy.init``."""

    def __init__(self) -> None:
        """A flag with no signal received yet."""
        self.count = 0
        self.signal_name = ""
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        """Catch SIGINT and SIGTERM."""
        for signum in (signal.SIGINT, signal.SIGTERM):
            self._previous[signum] = signal.signal(signum, self._handle)

    def restore(self) -> None:
        """Put the previous handlers back."""
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        del frame
        self.count += 1
        self.signal_name = signal.Signals(signum).name


def configuration_error(name: str, err: ConfigurationError) -> int:
    """Log ``err`` in one line (with the nearest known name of an unknown key) and return
    :data:`EXIT_CONFIGURATION`."""
    get_logger(name).error(f"invalid configuration: {explain(err, name)}")
    return EXIT_CONFIGURATION


def init_node_process(name: str, args: Sequence[str] | None) -> int | None:
    """Read the command line of node executable ``name`` (``args`` without the program's
    name; None: ``sys.argv``), check its table's values, and ``rclpy.init`` on it (rclpy's
    signal handlers not installed). Returns None when the node may be made, else the exit
    status after one line (:data:`EXIT_CONFIGURATION`)."""
    argv = list(sys.argv[1:] if args is None else args)
    try:
        line = parse_command_line(name, argv)
        if name in TABLES:
            check_command_line(line, TABLES[name])
    except ConfigurationError as err:
        return configuration_error(name, err)
    use_command_line(line)
    try:
        rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    except (_rclpy.RCLError, _rclpy.UnknownROSArgsError) as exc:  # what the reading above let through
        first = " ".join(str(exc).split(", at ")[0].split())
        get_logger(name).error(f"invalid configuration: rcl refuses the command line: {first}")
        return EXIT_CONFIGURATION
    return None


def run_node(
    factory: Callable[[], Node], name: str, args: Sequence[str] | None = None, help_text: str | None = None
) -> int:
    """Run the node ``factory()`` until SIGINT/SIGTERM or ``node.finished`` (True when the
    node has nothing more to do; a node whose own thread failed also sets ``fatal_error``,
    and the exit status is then 1); ``node.on_shutdown()`` runs once after the loop. With
    ``-h``/``--help`` print ``help_text`` and return 0, starting nothing. Returns the exit status."""
    if help_text is not None and wants_help(args):
        print(help_text)
        return EXIT_OK
    stop = StopFlag()
    stop.install()
    refused = init_node_process(name, args)
    if refused is not None:
        stop.restore()
        return refused
    node: Any = None
    executor: EventsExecutor | None = None
    status = EXIT_OK
    try:
        node = factory()
        executor = EventsExecutor()
        executor.add_node(node)
        # Everything built so far lives as long as the process: keep the collector from
        # walking it again and again (gen-2 passes cost milliseconds in the 1 kHz loop).
        gc.collect()
        gc.freeze()
        never: Future = Future()
        while stop.count == 0 and rclpy.ok() and not getattr(node, "finished", False):
            executor.spin_until_future_complete(never, timeout_sec=_SPIN_SLICE_S)
        if stop.count:
            node.get_logger().info(f"{stop.signal_name} received: shutting down")
        fatal = getattr(node, "fatal_error", None)
        if fatal is not None:  # a node's own thread failed (logged there): not a clean end
            status = EXIT_FAILURE
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigurationError as err:
        status = configuration_error(name, err)
    finally:
        if node is not None:
            try:
                node.on_shutdown()
            finally:
                if executor is not None:
                    release_executor(executor, node)
                    executor = None  # its last reference: it goes before the node's entities
                node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return status


def release_executor(executor: Any, node: Node) -> None:
    """Take ``node`` out of its EventsExecutor and shut the executor down, before the node's
    entities are destroyed; the caller then drops its reference. The EventsExecutor's
    destructor touches the event handlers of the entities it served (rclpy issue 1644): run
    after ``destroy_node``, it met an already freed handler once, a node's SIGSEGV at exit
    after a peer had been killed (CI)."""
    executor.remove_node(node)
    executor.shutdown(timeout_sec=1.0)
