"""``CountedPublisher``: messages counted as published or as refused by the middleware,
never raised (a node must not die on a publish DDS refuses), and the ``connections``
status at WARN naming the topic and the reason.

The refusal is the real one: a keep-all reliable writer whose reader never takes a message
(a stuck subscriber) fills the reader's and then its own history (Fast DDS: 5,000 samples
each) and then ``publish`` fails with "cannot publish data" after its blocking time.
"""

from __future__ import annotations

import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.nodes.diagnostics import CountedPublisher, connection_status

pytestmark = pytest.mark.stack

KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE)


def test_a_publish_refused_behind_a_stuck_reader_is_counted_not_raised() -> None:
    import rclpy

    with acquire_domain() as lease:
        writer_context, reader_context = rclpy.Context(), rclpy.Context()
        rclpy.init(context=writer_context, domain_id=lease.domain_id)
        rclpy.init(context=reader_context, domain_id=lease.domain_id)
        try:
            writer = rclpy.create_node("counted_writer", context=writer_context)
            reader = rclpy.create_node("stuck_reader", context=reader_context)
            reader.create_subscription(String, "counted", lambda _msg: None, KEEP_ALL)  # never spun
            pub = CountedPublisher(writer.create_publisher(String, "counted", KEEP_ALL))
            deadline = time.monotonic() + 10.0
            while pub.get_subscription_count() == 0:
                assert time.monotonic() < deadline, "the reader never matched"
                time.sleep(0.01)
            status = connection_status("counted_writer", [pub], [])
            assert status.level == DiagnosticStatus.OK and "publish failures /counted" not in status.values
            deadline = time.monotonic() + 60.0
            while pub.failed == 0:
                assert time.monotonic() < deadline and pub.count < 100_000, "no publish was refused"
                pub.publish(String(data="x"))
            published = pub.count
            assert published >= 1000 and pub.failed == 1
            assert "cannot publish data" in pub.last_failure
            status = connection_status("counted_writer", [pub], [])
            assert status.level == DiagnosticStatus.WARN
            assert status.values["publish failures /counted"] == 1 and status.values["published /counted"] == published
            assert "/counted" in status.message and "cannot publish data" in status.message
        finally:
            rclpy.try_shutdown(context=writer_context)
            rclpy.try_shutdown(context=reader_context)
