"""Building diagnostic_msgs/DiagnosticArray messages from plain values; publishers that count
what they publish (the ``published <topic>`` figures the bag's completeness is judged by)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.publisher import Publisher

from ur5_smfc.core.events import Event

__all__ = [
    "OK", "WARN", "ERROR", "LEVELS", "FINAL_FLUSH_TIMEOUT_S", "CountedPublisher", "Status", "connection_status",
    "diagnostic_array", "final_report", "flush",
    "report_events", "timing_values",
]

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
#: The core's level names (core.events) as DiagnosticStatus levels.
LEVELS = {"ok": OK, "info": OK, "warn": WARN, "error": ERROR}


@dataclass
class Status:
    """One DiagnosticStatus: ``name`` is "<node>: <aspect>", values are published as strings."""

    name: str
    hardware_id: str
    level: bytes = OK
    message: str = "ok"
    values: Mapping[str, object] = field(default_factory=dict)


def _text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def diagnostic_array(stamp: Time, statuses: Sequence[Status]) -> DiagnosticArray:
    """A DiagnosticArray stamped ``stamp`` holding ``statuses``."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    for st in statuses:
        out = DiagnosticStatus()
        out.name = st.name
        out.hardware_id = st.hardware_id
        out.level = st.level
        out.message = st.message
        out.values = [KeyValue(key=k, value=_text(v)) for k, v in st.values.items()]
        msg.status.append(out)
    return msg


class CountedPublisher:
    """An rclpy publisher that counts the messages it publishes (``count``).

    The counts go out as ``published <topic>`` in the node's ``connections`` status; set
    against the messages a bag holds they say exactly what the recording lacks
    (:mod:`ur5_smfc.bag.completeness`). Counting costs one integer addition a message.


    A publish that the middleware refuses (``RCLError``: e.g. a reliable writer whose history
    is full of samples a stuck reader never acknowledged) is counted in ``failed`` with its
    reason in ``last_failure``, not raised: the node goes on (the next message may pass) and
    its ``connections`` status says so at WARN.
    """

    __slots__ = ("publisher", "topic_name", "count", "failed", "last_failure")

    def __init__(self, publisher: Publisher) -> None:
        self.publisher = publisher
        self.topic_name: str = publisher.topic_name
        self.count = 0
        self.failed = 0
        self.last_failure = ""

    def publish(self, msg: object) -> None:
        """Publish ``msg`` and count it (as published, or as failed)."""
        try:
            self.publisher.publish(msg)
        except _rclpy.RCLError as exc:
            self.failed += 1
            self.last_failure = str(exc).splitlines()[0]
            return
        self.count += 1

    def get_subscription_count(self) -> int:
        """Matched subscriptions."""
        return self.publisher.get_subscription_count()

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` [s] until every reliable reader acknowledged every sample."""
        return bool(self.publisher.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9))))


def flush(publishers: Sequence[CountedPublisher | Publisher | None], timeout_s: float) -> bool:
    """Wait, at most ``timeout_s`` [s] in all, until the reliable readers of ``publishers``
    acknowledged every sample (before a node exits, so that the recorder holds them all).
    Returns whether all were acknowledged in time."""
    deadline = time.monotonic() + timeout_s
    acked = True
    for pub in publishers:
        if pub is None:
            continue
        left = max(0.0, deadline - time.monotonic())
        if isinstance(pub, CountedPublisher):
            acked = pub.wait_for_all_acked(left) and acked
        else:
            acked = bool(pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))) and acked
    return acked


FINAL_FLUSH_TIMEOUT_S = 0.2
"""How long a node shutting down waits for its readers to acknowledge every message [s]:
two heartbeat periods of the project's writers (``ur5_smfc.launch.environment``,
``WRITER_HEARTBEAT_PERIOD_S``, 0.1 s); live readers answer the first (about 50 ms here). A
reader that died never does: the wait is then this long, not the 1.5 s a node it was."""


def final_report(
    publishers: Sequence[CountedPublisher | Publisher | None], publish_diagnostics: Callable[[bool], None],
    diagnostics: Publisher, timeout_s: float = FINAL_FLUSH_TIMEOUT_S,
) -> None:
    """A node's last words as it shuts down: wait (``timeout_s`` [s] at most) until the
    readers of ``publishers`` have every message, publish the final counts
    (``publish_diagnostics(True)``), and wait as long again for those to be taken."""
    flush(publishers, timeout_s)
    publish_diagnostics(True)
    flush([diagnostics], timeout_s)


def connection_status(
    node_name: str, publishers: Sequence[CountedPublisher | Publisher], subscriptions: Sequence[object],
    final: bool = False,
) -> Status:
    """``<node>: connections``: matched endpoints of each of the node's streams, and counts.

    Keys ``pub <topic>`` (matched subscriptions of a publisher), ``sub <topic>`` (matched
    publishers of a subscription), ``published <topic>`` (messages published so far, for a
    :class:`CountedPublisher`) and ``publish failures <topic>`` (publishes the middleware refused, WARN) and ``final`` (true in the report a node publishes as it
    shuts down, after its last message: its counts are then the totals). Matching, unlike
    graph discovery, means that a reliable message published now will reach the other side,
    so the orchestrator starts time only once every expected count is reached.
    """
    values: dict[str, object] = {}
    for pub in publishers:
        values[f"pub {pub.topic_name}"] = pub.get_subscription_count()
    for sub in subscriptions:
        values[f"sub {sub.topic_name}"] = sub.get_publisher_count()
    level, message = OK, "matched endpoints, messages published"
    for pub in publishers:
        if isinstance(pub, CountedPublisher):
            values[f"published {pub.topic_name}"] = pub.count
            if pub.failed:
                values[f"publish failures {pub.topic_name}"] = pub.failed
                level, message = WARN, f"publish refused by the middleware on {pub.topic_name}: {pub.last_failure}"
    values["final"] = final
    return Status(f"{node_name}: connections", node_name, level, message, values)


def report_events(node: Node, events: Sequence[Event], warned: set[str]) -> bool:
    """Log each event of a core state machine at its level; a warning that can repeat every
    period (a rejection, a limit contact) is logged once until ``warned`` is cleared (once a
    diagnostics period). Returns whether anything was logged (then publish /diagnostics at once)."""
    logger = node.get_logger()
    logged = False
    for event in events:
        if event.level == "warn":
            if event.text in warned:
                continue
            warned.add(event.text)
            logger.warn(event.text)
        elif event.level == "error":
            logger.error(event.text)
        else:
            logger.info(event.text)
        logged = True
    return logged


def timing_values(stats: Mapping[str, object]) -> dict[str, float]:
    """``{"<name>_<figure>_us": value}`` of every :class:`~ur5_smfc.core.timing.DurationStats`
    in ``stats`` (by name): count, mean, p50, p99 and max in microseconds."""
    return {f"{name}_{k}": v for name, st in stats.items() for k, v in st.summary_us().items()}  # type: ignore[attr-defined]
