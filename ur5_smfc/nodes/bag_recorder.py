"""bag_recorder: record the stack's topics into a rosbag2 MCAP bag directory.

The ROS 2 counterpart of ``ros2 bag record -s mcap`` for this package (there is no rosbag2
binary in a PyPI install). Every topic is subscribed with ``raw=True``: the CDR bytes go
straight from the middleware into :class:`~ur5_smfc.bag.writer.BagWriter` with the node
clock's receive time [ns] (wall time, or /clock time under ``use_sim_time``), so nothing
is deserialized on the hot path. The node publishes nothing.

Parameters (all read-only, loadable from a ``--params-file``):

- ``bag_path`` (string): bag directory to create; empty (default) means
  ``rosbag2_YYYY_MM_DD-HH_MM_SS`` in the working directory, as ``ros2 bag record`` does.
- ``topics`` (string[]): ``"name:package/msg/Type"`` entries; default :data:`DEFAULT_TOPICS`.
- ``best_effort_topics`` (string[]): topics subscribed best effort (default ``["/clock"]``)
  so they match best-effort publishers such as the standard clock QoS.
- ``chunk_size_bytes`` (int), ``compression`` (none | lz4 | zstd), ``flush_period_s``
  (double): MCAP chunking; at most one chunk, and at most ``flush_period_s`` of data, is
  lost if the recorder is killed with SIGKILL.
- ``drain_timeout_s``, ``drain_quiet_s`` (double): on SIGINT or SIGTERM the recorder keeps
  taking the messages already delivered to it until no message came for ``drain_quiet_s``
  (or ``drain_timeout_s`` passed, or a second signal came), then finalizes the bag
  (summary, footer, metadata.yaml) and logs the message count of every topic.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ur5_smfc.bag.errors import BagWriteError
from ur5_smfc.bag.writer import DEFAULT_CHUNK_SIZE_BYTES, MSGTYPE_PATTERN, BagConnection, BagWriter
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.nodes.qos import LOCKSTEP_QOS
from ur5_smfc.nodes.runtime import StopFlag

__all__ = [
    "DEFAULT_TOPICS",
    "RECORD_QOS",
    "RECORD_QOS_BEST_EFFORT",
    "BagRecorder",
    "TopicSpec",
    "main",
    "parse_topic_spec",
]

DEFAULT_TOPICS: tuple[str, ...] = (
    "/clock:rosgraph_msgs/msg/Clock",
    "/joint_states:sensor_msgs/msg/JointState",
    "/effort_command:sensor_msgs/msg/JointState",
    "/forward_effort_controller/commands:std_msgs/msg/Float64MultiArray",
    "/cartesian_reference:geometry_msgs/msg/PoseStamped",
    "/cartesian_path:nav_msgs/msg/Path",
    "/joint_reference:trajectory_msgs/msg/JointTrajectory",
    "/tcp_pose:geometry_msgs/msg/PoseStamped",
    "/tcp_path:nav_msgs/msg/Path",
    "/diagnostics:diagnostic_msgs/msg/DiagnosticArray",
)
"""Every topic of the stack (see docs DESIGN.md), as ``name:package/msg/Type``."""

# Reliable + KEEP_ALL for the recorded streams. A recorder must not drop what it was
# delivered: with KEEP_LAST(depth) a 1 kHz stream loses every sample beyond `depth` as soon
# as the recorder lags `depth` ms behind (a chunk write, a GC pause, a busy core), while
# with KEEP_ALL the reader history holds everything not yet taken, and once the DDS
# resource limits are reached the reliable protocol throttles the writer instead of losing
# samples. A reliable reader matches reliable writers only; VOLATILE matches both
# durabilities. The depth field is ignored under KEEP_ALL.
RECORD_QOS = LOCKSTEP_QOS
"""QoS of the recorder's subscriptions (reliable, keep all, volatile: the stack's lockstep QoS)."""

# Best effort for topics whose publishers are best effort: the standard clock QoS
# (rclcpp::ClockQoS, rclpy's TimeSource: KEEP_LAST(1), BEST_EFFORT) and sensor-data QoS.
# A reliable reader would not match such a writer at all; a best-effort reader matches
# writers of either reliability. KEEP_ALL so that the recorder's own history never drops.
RECORD_QOS_BEST_EFFORT = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""QoS of the subscriptions listed in ``best_effort_topics``."""

_COMPRESSIONS = ("none", "lz4", "zstd")
_SPIN_SLICE_S = 0.1  # longest time the main loop spends in the executor between checks


@dataclass(frozen=True)
class TopicSpec:
    """One topic to record: name (absolute or relative) and ROS 2 type name."""

    name: str
    msgtype: str

    def __post_init__(self) -> None:
        if not self.name or self.name.endswith("/") or "//" in self.name or any(c.isspace() for c in self.name):
            raise ConfigurationError("topics", f"{self.name}:{self.msgtype}", "a valid topic name before ':'")
        if not MSGTYPE_PATTERN.match(self.msgtype):
            raise ConfigurationError(
                "topics",
                f"{self.name}:{self.msgtype}",
                "a type 'package/msg/Type' after ':', e.g. sensor_msgs/msg/JointState",
            )


def parse_topic_spec(text: str) -> TopicSpec:
    """Parse ``"name:package/msg/Type"`` (e.g. ``/joint_states:sensor_msgs/msg/JointState``).

    Raises:
        ConfigurationError: not of that form.
    """
    name, sep, msgtype = text.partition(":")
    if not sep:
        raise ConfigurationError("topics", text, "entries 'name:package/msg/Type'")
    return TopicSpec(name.strip(), msgtype.strip())


def _message_class(spec: TopicSpec) -> type:
    package, _, type_name = spec.msgtype.split("/")
    try:
        module = importlib.import_module(f"{package}.msg")
        cls = getattr(module, type_name)
    except (ImportError, AttributeError):
        raise ConfigurationError(
            "topics", f"{spec.name}:{spec.msgtype}", "a message type installed in this environment"
        ) from None
    return cls


def _descriptor(description: str, kind: int, **ranges: Any) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, type=kind, read_only=True, **ranges)


class BagRecorder(Node):
    """Node recording raw messages of configured topics into one bag (see module doc).

    Args:
        node_name: default node name (remappable with ``-r __node:=...``).
        **kwargs: passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``...).

    Raises:
        ConfigurationError: a parameter is invalid.
        BagWriteError: the bag cannot be created (e.g. ``bag_path`` exists).
    """

    def __init__(self, node_name: str = "bag_recorder", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        string, strings = ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_STRING_ARRAY
        integer, double = ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE
        bag_path = self.declare_parameter(
            "bag_path", "", _descriptor("bag directory to create (empty: rosbag2_<date-time> here)", string)
        ).value
        topics = self.declare_parameter(
            "topics", list(DEFAULT_TOPICS), _descriptor("topics to record, 'name:package/msg/Type'", strings)
        ).value
        best_effort = self.declare_parameter(
            "best_effort_topics", ["/clock"], _descriptor("topics subscribed best effort", strings)
        ).value
        chunk_size = self.declare_parameter(
            "chunk_size_bytes",
            DEFAULT_CHUNK_SIZE_BYTES,
            _descriptor(
                "MCAP chunk size [bytes]; at most one chunk is lost on SIGKILL",
                integer,
                integer_range=[IntegerRange(from_value=1024, to_value=64 * 2**20, step=1)],
            ),
        ).value
        compression = self.declare_parameter(
            "compression", "none", _descriptor("MCAP chunk compression: none, lz4 or zstd", string)
        ).value
        self._flush_period_s = self.declare_parameter(
            "flush_period_s",
            0.5,
            _descriptor(
                "longest time [s] a message waits in memory before its chunk is written",
                double,
                floating_point_range=[FloatingPointRange(from_value=0.01, to_value=60.0, step=0.0)],
            ),
        ).value
        self.drain_timeout_s = self.declare_parameter(
            "drain_timeout_s",
            2.0,
            _descriptor(
                "longest time [s] spent taking pending messages after SIGINT/SIGTERM",
                double,
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=60.0, step=0.0)],
            ),
        ).value
        self.drain_quiet_s = self.declare_parameter(
            "drain_quiet_s",
            0.2,
            _descriptor(
                "the drain ends once no message came for this long [s]",
                double,
                floating_point_range=[FloatingPointRange(from_value=0.01, to_value=10.0, step=0.0)],
            ),
        ).value
        if compression not in _COMPRESSIONS:
            raise ConfigurationError("compression", compression, f"one of {list(_COMPRESSIONS)}")
        specs = [parse_topic_spec(t) for t in topics]
        if not specs:
            raise ConfigurationError("topics", topics, "at least one 'name:package/msg/Type' entry")
        resolved = [self.resolve_topic_name(s.name) for s in specs]
        if len(set(resolved)) != len(resolved):
            raise ConfigurationError("topics", topics, "each topic once")
        # Entries not recorded are harmless (the default names /clock, which a custom topic
        # list may leave out), so they are only reported, not rejected.
        best_effort_resolved = {self.resolve_topic_name(t) for t in best_effort}
        if unused := sorted(best_effort_resolved - set(resolved)):
            self.get_logger().debug(f"best_effort_topics not recorded: {unused}")
        classes = [_message_class(s) for s in specs]

        path = Path(bag_path) if bag_path else Path(datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
        self.bag = BagWriter(
            path,
            chunk_size_bytes=chunk_size,
            compression=compression,
            custom_data={"recorder": self.get_fully_qualified_name()},
        )
        self.bag.open()
        self._last_message_s = time.monotonic()
        self._last_flush_s = time.monotonic()
        try:
            for spec, topic, cls in zip(specs, resolved, classes, strict=True):
                connection = self.bag.add_connection(topic, spec.msgtype)
                qos = RECORD_QOS_BEST_EFFORT if topic in best_effort_resolved else RECORD_QOS
                self.create_subscription(cls, topic, self._recording_callback(connection), qos, raw=True)
        except BaseException:
            self.bag.close()
            raise
        self.get_logger().info(
            f"recording {len(specs)} topics to {path} (chunks of {chunk_size} bytes, "
            f"flushed at least every {self._flush_period_s} s)"
        )

    def _recording_callback(self, connection: BagConnection) -> Callable[[bytes], None]:
        write = self.bag.write
        now = self.get_clock().now
        monotonic = time.monotonic

        def on_message(data: bytes) -> None:
            write(connection, now().nanoseconds, data)
            self._last_message_s = monotonic()

        return on_message

    @property
    def seconds_since_last_message(self) -> float:
        """Wall time [s] since the last message was recorded (or since start)."""
        return time.monotonic() - self._last_message_s

    def flush_if_due(self) -> None:
        """Write the pending chunk once ``flush_period_s`` has passed since the last flush."""
        now = time.monotonic()
        if self.bag.is_open and now - self._last_flush_s >= self._flush_period_s:
            self.bag.flush()
            self._last_flush_s = now

    def finish(self) -> dict[str, int]:
        """Finalize the bag (idempotent) and return the message count of every topic."""
        counts = self.bag.counts
        self.bag.close()
        return counts


def _spin(executor: Any, stop: StopFlag, recorder: BagRecorder) -> None:
    """Record until a stop signal, then drain what was already delivered."""
    never = Future()
    while stop.count == 0:
        executor.spin_until_future_complete(never, timeout_sec=_SPIN_SLICE_S)
        recorder.flush_if_due()
    recorder.get_logger().info(f"{stop.signal_name} received: taking the messages still pending")
    deadline = time.monotonic() + recorder.drain_timeout_s
    while stop.count == 1 and time.monotonic() < deadline:
        if recorder.seconds_since_last_message >= recorder.drain_quiet_s:
            break
        executor.spin_once(timeout_sec=min(recorder.drain_quiet_s, max(0.0, deadline - time.monotonic())))


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``bag_recorder``: record until SIGINT/SIGTERM, then finalize the bag.

    Returns:
        Exit status: 0 on a clean stop, 1 on a configuration or bag error.
    """
    stop = StopFlag()
    stop.install()  # before rclpy.init, which is told not to install its own handlers
    rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    recorder: BagRecorder | None = None
    executor: Any = None
    status = 0
    try:
        recorder = BagRecorder()
        executor = EventsExecutor()
        executor.add_node(recorder)
        _spin(executor, stop, recorder)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigurationError, BagWriteError) as err:
        get_logger("bag_recorder").error(str(err))
        status = 1
    finally:
        if recorder is not None:
            counts = recorder.finish()
            listing = ", ".join(f"{topic} {count}" for topic, count in counts.items())
            recorder.get_logger().info(
                f"bag {recorder.bag.path} closed: {sum(counts.values())} messages ({listing})"
            )
            if executor is not None:
                executor.remove_node(recorder)
            recorder.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return status


if __name__ == "__main__":
    raise SystemExit(main())
