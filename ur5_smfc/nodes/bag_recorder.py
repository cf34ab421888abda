"""bag_recorder: record the stack's topics into a rosbag2 MCAP bag directory, viewer topics included.

The counterpart of ``ros2 bag record -s mcap`` (no rosbag2 binary in a PyPI install): topics
subscribed ``raw=True``, their CDR bytes written by :class:`~ur5_smfc.bag.writer.BagWriter`
with the node clock's receive time [ns]; a topic's connection is added with its publishers'
offered QoS profiles. ``bag_recorder: recording`` on /diagnostics counts, per topic, the
messages recorded, lost (as DDS reports it) and published (as its publisher reports it).
It writes ``/robot_description`` at its start and derives ``/tf``, ``/tf_static`` and
``/tcp_markers`` when it finalizes (:mod:`ur5_smfc.bag.visualization`). On SIGINT or
SIGTERM it takes what was delivered (``drain_quiet_s``, ``drain_timeout_s``), then
finalizes; a SIGKILL loses at most the pending chunk (``chunk_size_bytes``,
``flush_period_s``). Every parameter is declared with its description and range.

See ``docs/bags.md`` (the parameters and their defaults, completeness, stopping).
"""

from __future__ import annotations

import importlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from ur5_smfc.bag.errors import BagReadError, BagWriteError
from ur5_smfc.bag.visualization import ROBOT_DESCRIPTION_TOPIC, add_visualization, write_robot_description
from ur5_smfc.bag.writer import MSGTYPE_PATTERN, BagConnection, BagWriter
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.urdf import urdf_from_parameters
from ur5_smfc.nodes.parameters import node_options, Param, declare_parameters, help_text, section  # noqa: I001
from ur5_smfc.nodes.diagnostics import LEVELS, Status, diagnostic_array
from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, LOCKSTEP_QOS
from ur5_smfc.nodes.runtime import (StopFlag, configuration_error, init_node_process, release_executor, wall_timer,
                                    wants_help)
from ur5_smfc.nodes.settings import BAG_RECORDER, RECORDED_TOPICS, ROBOT_DESCRIPTION_SOURCES, SUMMARIES

__all__ = [
    "DEFAULT_TOPICS",
    "PARAMETERS",
    "RECORD_QOS",
    "RECORD_QOS_BEST_EFFORT",
    "RECORD_QOS_TRANSIENT_LOCAL",
    "ROBOT_DESCRIPTION_SOURCES",
    "BagRecorder",
    "TopicSpec",
    "main",
    "offered_qos",
    "parse_topic_spec",
]

DEFAULT_TOPICS: tuple[str, ...] = RECORDED_TOPICS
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

# Transient local for latched topics (/robot_description from robot_state_publisher or the
# hardware, /tf_static): the publisher keeps its last sample and hands it to a transient-
# local reader that joins later, as rosbag2 requests when every publisher offers it. Such a
# reader does not match volatile publishers.
RECORD_QOS_TRANSIENT_LOCAL = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""QoS of the subscriptions listed in ``transient_local_topics``."""

PARAMETERS: tuple[Param, ...] = BAG_RECORDER
"""The recorder's parameters (``bag_recorder --help``), besides its ``robot.*`` section."""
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


def _time(duration: Duration) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def offered_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile (as ``get_publishers_info_by_topic`` reports it) as rosbags' ``Qos``.

    Discovery reports history ``UNKNOWN`` and depth 0 (DDS does not propagate them) and
    unset durations as infinite, which is what rosbag2 records too.
    """
    return Qos(
        QosHistory(int(profile.history)),
        int(profile.depth),
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        _time(profile.deadline),
        _time(profile.lifespan),
        QosLiveliness(int(profile.liveliness)),
        _time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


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
        super().__init__(node_name, **{**node_options(), **kwargs})
        v = declare_parameters(self, PARAMETERS, sections=("robot",))  # robot.*, whatever the node's name
        bag_path, topics, best_effort = v["bag_path"], v["topics"], v["best_effort_topics"]
        transient_local, chunk_size, compression = v["transient_local_topics"], v["chunk_size_bytes"], v["compression"]
        self._flush_period_s = v["flush_period_s"]
        self.drain_timeout_s = v["drain_timeout_s"]
        self.drain_quiet_s = v["drain_quiet_s"]
        description_source = v["robot_description_source"]
        self.visualization = v["visualization"]
        specs = [parse_topic_spec(t) for t in topics]
        if description_source == "topic" and all(s.name != ROBOT_DESCRIPTION_TOPIC for s in specs):
            specs.append(TopicSpec(ROBOT_DESCRIPTION_TOPIC, "std_msgs/msg/String"))
        if not specs:
            raise ConfigurationError("topics", topics, "at least one 'name:package/msg/Type' entry")
        resolved = [self.resolve_topic_name(s.name) for s in specs]
        if len(set(resolved)) != len(resolved):
            raise ConfigurationError("topics", topics, "each topic once")
        if description_source == "parameters" and ROBOT_DESCRIPTION_TOPIC in resolved:
            raise ConfigurationError(
                "robot_description_source", description_source,
                f"'topic' when {ROBOT_DESCRIPTION_TOPIC} is among the recorded topics (one source of the URDF)",
            )
        urdf: str | None = None
        if description_source == "parameters":
            # the experiment parsers bring Pinocchio along (about 55 MB): only when needed
            from ur5_smfc.core.robot import robot_from_config

            urdf = urdf_from_parameters(robot_from_config(section(self, "robot")))
        # Entries not recorded are harmless (the default names /clock, which a custom topic
        # list may leave out), so they are only reported, not rejected.
        best_effort_resolved = {self.resolve_topic_name(t) for t in best_effort}
        self._best_effort = best_effort_resolved & set(resolved)  # reported with the counts
        transient_resolved = {self.resolve_topic_name(t) for t in transient_local}
        if unused := sorted((best_effort_resolved | transient_resolved) - set(resolved)):
            self.get_logger().debug(f"best_effort_topics / transient_local_topics not recorded: {unused}")
        if both := sorted(best_effort_resolved & transient_resolved):
            raise ConfigurationError("transient_local_topics", both, "topics not also in best_effort_topics")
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
        self._pending: dict[str, str] = {}  # topic -> type, until its connection is added
        self._connections: dict[str, BagConnection] = {}
        self._last_discovery_s = 0.0
        self.lost: dict[str, int] = {}  # topic -> messages DDS reports lost (total)
        self.published: dict[str, int] = {}  # topic -> messages its publishers last reported
        diagnostics_topic = self.resolve_topic_name("/diagnostics")
        try:
            if urdf is not None:
                write_robot_description(self.bag, urdf, self.get_clock().now().nanoseconds)
                self.bag.flush()  # on disk at once: recovery of a killed recording derives /tf from it
            for spec, topic, cls in zip(specs, resolved, classes, strict=True):
                self.bag.prepare(spec.msgtype)
                self._pending[topic] = spec.msgtype
                if topic in best_effort_resolved:
                    qos = RECORD_QOS_BEST_EFFORT
                elif topic in transient_resolved:
                    qos = RECORD_QOS_TRANSIENT_LOCAL
                else:
                    qos = RECORD_QOS
                callback = self._recording_callback(topic, spec.msgtype, reports=topic == diagnostics_topic)
                events = SubscriptionEventCallbacks(message_lost=self._lost_callback(topic))
                self.create_subscription(cls, topic, callback, qos, raw=True, event_callbacks=events)
            self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
            wall_timer(self, v["diagnostics_period_s"], self.publish_diagnostics)
        except BaseException:
            self.bag.close()
            raise
        self.get_logger().info(
            f"recording {len(specs)} topics to {path} (chunks of {chunk_size} bytes, "
            f"flushed at least every {self._flush_period_s} s; /robot_description: {description_source})"
        )

    def _connection(self, topic: str, msgtype: str, profiles: list[Qos] | None = None) -> BagConnection:
        """Add the connection of ``topic`` with the QoS profile each of its publishers offers."""
        if profiles is None:
            profiles = [offered_qos(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]
        self._pending.pop(topic, None)
        connection = self.bag.add_connection(topic, msgtype, offered_qos_profiles=profiles)
        self._connections[topic] = connection
        return connection

    def add_discovered_connections(self) -> None:
        """Add the connection of every pending topic whose publishers are discovered (as rosbag2
        subscribes when it discovers a topic); looked at once a ``flush_period_s`` at most."""
        now = time.monotonic()
        if not self._pending or now - self._last_discovery_s < self._flush_period_s:
            return
        self._last_discovery_s = now
        for topic, msgtype in list(self._pending.items()):
            if publishers := self.get_publishers_info_by_topic(topic):
                self._connection(topic, msgtype, [offered_qos(info.qos_profile) for info in publishers])

    def _recording_callback(self, topic: str, msgtype: str, reports: bool = False) -> Callable[[bytes], None]:
        write = self.bag.write
        now = self.get_clock().now
        monotonic = time.monotonic
        connections = self._connections

        def on_message(data: bytes) -> None:
            stamp_ns = now().nanoseconds
            connection = connections.get(topic)
            if connection is None:  # a message before discovery was looked at: its publishers now
                connection = self._connection(topic, msgtype)
            write(connection, stamp_ns, data)
            self._last_message_s = monotonic()
            if reports:
                self._take_counts(data)

        return on_message

    def _lost_callback(self, topic: str) -> Callable[[Any], None]:
        logged_at = [-math.inf]  # steady time of this topic's last warning [s]

        def on_lost(info: Any) -> None:
            # the change from the count held, not the event's own: events may come merged
            previous, total = self.lost.get(topic, 0), int(info.total_count)
            self.lost[topic] = total
            if total > previous and time.monotonic() - logged_at[0] >= 1.0:  # the first always, then 1 a second
                logged_at[0] = time.monotonic()
                self.get_logger().warn(f"{topic}: {total - previous} messages lost before they were recorded "
                                       f"({total} in all)")

        return on_lost

    def _take_counts(self, data: bytes) -> None:
        """Note the ``published <topic>`` counts of a /diagnostics message (1 Hz a node)."""
        for status in deserialize_message(data, DiagnosticArray).status:
            if status.name.endswith(": connections"):
                for kv in status.values:
                    if kv.key.startswith("published ") and kv.value.isdigit():
                        self.published[kv.key[len("published "):]] = int(kv.value)

    def recording_status(self) -> tuple[int, str, dict[str, object]]:
        """(level, message, values) of ``bag_recorder: recording``: per topic ``recorded``,
        ``lost`` (as DDS reports it), ``published`` (as its publisher last reported) and, for
        a topic subscribed best effort, ``best_effort`` (its losses are the QoS's, not a fault)."""
        counts = self.bag.counts if self.bag.is_open else {}
        values: dict[str, object] = {}
        for topic in sorted(set(counts) | set(self._pending) | set(self.lost)):
            values[f"recorded {topic}"] = counts.get(topic, 0)
            values[f"lost {topic}"] = self.lost.get(topic, 0)
            if topic in self.published:
                values[f"published {topic}"] = self.published[topic]
            if topic in self._best_effort:
                values[f"best_effort {topic}"] = True
        lost = sum(self.lost.values())
        if lost:
            return 1, f"{lost} messages lost before they were recorded", values
        return 0, f"{sum(counts.values())} messages recorded, none lost", values

    def publish_diagnostics(self) -> None:
        """Publish ``bag_recorder: recording`` (see :meth:`recording_status`)."""
        level, message, values = self.recording_status()
        self.pub_diag.publish(diagnostic_array(self.get_clock().now().to_msg(), [
            Status("bag_recorder: recording", "bag_recorder", LEVELS[("ok", "warn")[level]], message, values),
        ]))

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
        """Finalize the bag (idempotent) and return the message count of every topic.

        Topics that never had a message get their connection now; then, with
        ``visualization``, the viewer topics are derived from the bag (a failure there is
        logged and the bag is closed all the same).
        """
        if self.bag.is_open:
            for topic, msgtype in list(self._pending.items()):
                self._connection(topic, msgtype)
            if self.visualization:
                started = time.monotonic()
                try:
                    report = add_visualization(self.bag)
                except (BagReadError, BagWriteError, ConfigurationError, ValueError) as err:
                    self.get_logger().error(f"viewer topics not derived: {err}")
                else:
                    derived = ", ".join(f"{t} {n}" for t, n in report.written.items()) or "nothing"
                    notes = "".join(f"; {note}" for note in report.notes)
                    self.get_logger().info(f"derived {derived} in {time.monotonic() - started:.3f} s{notes}")
        counts = self.bag.counts
        self.bag.close()
        return counts


def _spin(executor: Any, stop: StopFlag, recorder: BagRecorder) -> None:
    """Record until a stop signal, then drain what was already delivered."""
    never = Future()
    while stop.count == 0:
        executor.spin_until_future_complete(never, timeout_sec=_SPIN_SLICE_S)
        recorder.flush_if_due()
        recorder.add_discovered_connections()
    recorder.get_logger().info(f"{stop.signal_name} received: taking the messages still pending")
    deadline = time.monotonic() + recorder.drain_timeout_s
    while stop.count == 1 and time.monotonic() < deadline:
        if recorder.seconds_since_last_message >= recorder.drain_quiet_s:
            break
        executor.spin_once(timeout_sec=min(recorder.drain_quiet_s, max(0.0, deadline - time.monotonic())))


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``bag_recorder``: record until SIGINT/SIGTERM, then finalize the bag.

    Returns:
        Exit status: 0 on a clean stop, 2 on a bad parameter (as every node), 1 on a bag error.
    """
    if wants_help(args):
        print(help_text("bag_recorder", SUMMARIES["bag_recorder"], PARAMETERS))
        return 0
    stop = StopFlag()
    stop.install()  # before rclpy.init, which is told not to install its own handlers
    refused = init_node_process("bag_recorder", args)
    if refused is not None:
        stop.restore()
        return refused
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
    except ConfigurationError as err:
        status = configuration_error("bag_recorder", err)
    except BagWriteError as err:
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
                release_executor(executor, recorder)
                executor = None  # before the node's entities (release_executor)
            recorder.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return status


if __name__ == "__main__":
    raise SystemExit(main())
