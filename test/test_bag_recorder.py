"""bag_recorder end to end: its own process and domain, exact counts, SIGINT/SIGTERM/SIGKILL."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from ur5_smfc.bag.errors import BagReadError, BagRecoveryWarning
from ur5_smfc.bag.reader import DEFAULT_JOINT_NAMES, BagReader
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.launch.environment import DomainLease, acquire_domain
from ur5_smfc.launch.process import NodeProcess

pytestmark = pytest.mark.stack

TOPICS = [
    "/joint_states:sensor_msgs/msg/JointState",
    "/tcp_pose:geometry_msgs/msg/PoseStamped",
    "/clock:rosgraph_msgs/msg/Clock",
]
DEADLINE_S = 15.0


@pytest.fixture()
def lease() -> Iterator[DomainLease]:
    """A ROS domain of this test's own."""
    with acquire_domain() as held:
        yield held


@pytest.fixture()
def probe(lease: DomainLease) -> Iterator[Any]:
    """The test's publisher node (a readiness probe on the test's domain)."""
    from ur5_smfc.launch.readiness import ReadinessProbe

    with ReadinessProbe(lease, node_name="test_publisher") as p:
        yield p


def _publishers(probe: Any) -> dict[str, Any]:
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    # Reliable and keep-all, so that what the recorder is sent is all delivered to it;
    # /clock with the standard clock QoS (best effort, depth 1) as the hardware uses it.
    reliable = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    clock_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    node = probe.node
    return {
        "/joint_states": node.create_publisher(JointState, "/joint_states", reliable),
        "/tcp_pose": node.create_publisher(PoseStamped, "/tcp_pose", reliable),
        "/clock": node.create_publisher(Clock, "/clock", clock_qos),
    }


def _start_recorder(lease: DomainLease, tmp_path: Path, **parameters: Any) -> tuple[NodeProcess, Path]:
    bag = tmp_path / "bag"
    recorder = NodeProcess(
        "bag_recorder",
        domain=lease,
        log_dir=tmp_path / "logs",
        node_name="recorder",
        parameters={"bag_path": str(bag), "topics": TOPICS, **parameters},
    )
    recorder.start()
    return recorder, bag


def _connect(probe: Any, pubs: dict[str, Any], recorder: NodeProcess) -> None:
    """Wait until the recorder's subscription matched each publisher (the probe's own
    subscriptions of a topic count as matches too: they are added to the count)."""
    probe.wait_for_nodes(["/recorder"], timeout_s=DEADLINE_S, watch=[recorder])
    for pub in pubs.values():
        own = sum(1 for sub in probe.node.subscriptions if sub.topic_name == pub.topic_name)
        probe.wait_for_subscribers(pub, own + 1, timeout_s=DEADLINE_S, watch=[recorder])


def _publish(pubs: dict[str, Any], n: int, *, clock_every: int = 1) -> float:
    """Publish ``n`` numbered messages on each reliable topic (and /clock); return the rate [msg/s]."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    js = JointState(name=list(DEFAULT_JOINT_NAMES))
    pose = PoseStamped()
    pose.header.frame_id = "base_link"
    clock = Clock()
    sent = 0
    start = time.perf_counter()
    for k in range(n):
        stamp = Time(sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
        js.header.stamp = stamp
        js.position = [float(k)] * 6
        js.velocity = [0.5 * k] * 6
        js.effort = [-float(k)] * 6
        pubs["/joint_states"].publish(js)
        pose.header.stamp = stamp
        pose.pose.position.x = float(k)
        pubs["/tcp_pose"].publish(pose)
        sent += 2
        if k % clock_every == 0:
            clock.clock = stamp
            pubs["/clock"].publish(clock)
            sent += 1
    return sent / (time.perf_counter() - start)


def _wait_acked(pubs: dict[str, Any]) -> None:
    from rclpy.duration import Duration

    for topic in ("/joint_states", "/tcp_pose"):
        assert pubs[topic].wait_for_all_acked(Duration(seconds=DEADLINE_S)), f"{topic} not acknowledged"


def _check_complete(bag: Path, n: int) -> float:
    """Every reliable message is in the bag, in order, with its values; return the recorder's rate."""
    with BagReader(bag) as reader:
        topics = reader.topics()
        js = reader.joint_states()
        pose = reader.poses()
        clock_count = topics["/clock"].count
        log = np.sort(np.concatenate([js.log_time_ns, pose.log_time_ns]))
    assert topics["/joint_states"].count == n and topics["/tcp_pose"].count == n
    k = np.arange(n, dtype=float)
    np.testing.assert_array_equal(js.position, np.repeat(k[:, None], 6, axis=1))
    np.testing.assert_array_equal(js.velocity[:, 0], 0.5 * k)
    np.testing.assert_array_equal(js.effort[:, 5], -k)
    np.testing.assert_array_equal(js.stamp_ns, (k * 1e6).astype(np.int64))
    np.testing.assert_array_equal(pose.position[:, 0], k)
    assert clock_count > 0  # a best-effort clock publisher is heard (exact counts: see below)
    span_s = (log[-1] - log[0]) * 1e-9
    return (len(log) + clock_count) / span_s if span_s > 0 else float("inf")


def test_sigint_finalizes_a_bag_with_every_message(lease: DomainLease, probe: Any, tmp_path: Path) -> None:
    n = 5000
    recorder, bag = _start_recorder(lease, tmp_path)
    try:
        pubs = _publishers(probe)
        _connect(probe, pubs, recorder)
        publish_rate = _publish(pubs, n)
        _wait_acked(pubs)
        assert recorder.stop(timeout_s=DEADLINE_S) == 0
        assert recorder.ended_by == "SIGINT"
    finally:
        recorder.stop(timeout_s=2.0)
    assert (bag / "metadata.yaml").exists()
    record_rate = _check_complete(bag, n)
    log = recorder.stderr_path.read_text() + recorder.stdout_path.read_text()
    assert f"/joint_states {n}" in log and f"/tcp_pose {n}" in log
    with BagReader(bag) as reader:
        hashes = {name: t.type_hash for name, t in reader.topics().items()}
    live = {info.topic_type for info in probe.node.get_publishers_info_by_topic("/joint_states")}
    assert live == {"sensor_msgs/msg/JointState"}
    live_hash = str(probe.node.get_publishers_info_by_topic("/joint_states")[0].topic_type_hash)
    assert hashes["/joint_states"] == live_hash  # the bag's RIHS01 is the one the middleware uses
    print(f"\npublished {publish_rate:.0f} msg/s, recorder took {record_rate:.0f} msg/s, "
          f"peak RSS {recorder.peak_rss_mb:.0f} MiB")


def test_sigterm_finalizes_the_bag_too(lease: DomainLease, probe: Any, tmp_path: Path) -> None:
    n = 2000
    recorder, bag = _start_recorder(lease, tmp_path)
    try:
        pubs = _publishers(probe)
        _connect(probe, pubs, recorder)
        _publish(pubs, n)
        _wait_acked(pubs)
        recorder.send_signal(signal.SIGTERM)
        assert recorder.wait(timeout_s=DEADLINE_S) == 0
    finally:
        recorder.stop(timeout_s=2.0)
    _check_complete(bag, n)
    assert "SIGTERM received" in recorder.stderr_path.read_text() + recorder.stdout_path.read_text()


def test_best_effort_clock_is_recorded_in_order_without_duplicates(
    lease: DomainLease, probe: Any, tmp_path: Path
) -> None:
    # Best effort gives no delivery guarantee: what a busy machine drops is its own; what is
    # recorded is in order, once each, and as many as the bag's metadata says.
    n = 500
    recorder, bag = _start_recorder(lease, tmp_path)
    try:
        pubs = _publishers(probe)
        _connect(probe, pubs, recorder)
        from rosgraph_msgs.msg import Clock

        for k in range(n):
            msg = Clock()
            msg.clock.nanosec = k
            pubs["/clock"].publish(msg)
            time.sleep(0.0005)
        probe.spin_for(0.3)
        assert recorder.stop(timeout_s=DEADLINE_S) == 0
    finally:
        recorder.stop(timeout_s=2.0)
    with BagReader(bag) as reader:
        got = [m.message.clock.nanosec for m in reader.messages(["/clock"])]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in yaml.safe_load(
        (bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["topics_with_message_count"]}
    print(f"\nbest-effort /clock paced at about 2 kHz: {len(got)} of {n} recorded")
    assert 0 < len(got) == counts["/clock"] and got == sorted(set(got)) and set(got) <= set(range(n))


def test_sigkill_leaves_a_bag_readable_up_to_its_last_complete_chunk(
    lease: DomainLease, probe: Any, tmp_path: Path
) -> None:
    n = 3000
    chunk = 8192
    # No periodic flush during the test: only full chunks reach the disk before the kill.
    recorder, bag = _start_recorder(lease, tmp_path, chunk_size_bytes=chunk, flush_period_s=60.0)
    try:
        pubs = _publishers(probe)
        _connect(probe, pubs, recorder)
        _publish(pubs, n, clock_every=n + 1)  # one /clock message, so sizes are known
        _wait_acked(pubs)
        mcap = bag / "bag.mcap"
        size, stable_since, deadline = -1, time.monotonic(), time.monotonic() + DEADLINE_S
        while time.monotonic() - stable_since < 0.5:  # until the recorder has caught up
            assert time.monotonic() < deadline, "the recorder never caught up"
            if mcap.stat().st_size != size:
                size, stable_since = mcap.stat().st_size, time.monotonic()
            time.sleep(0.05)
        recorder.send_signal(signal.SIGKILL)
        assert recorder.wait(timeout_s=DEADLINE_S) == -signal.SIGKILL
    finally:
        recorder.stop(timeout_s=2.0)
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagReadError, match="metadata.yaml is missing"):
        BagReader(bag).open()
    with pytest.warns(BagRecoveryWarning, match="recovered"):
        reader = BagReader(bag, recover=True)
        reader.open()
    with reader:
        report = reader.recovery
        js = reader.joint_states()
        pose = reader.poses()
        raw_sizes = {m.topic: len(m.data) for m in reader.raw_messages(["/joint_states", "/tcp_pose"])}
    assert report is not None and not report.complete
    # the URDF written at the start survives, so the recovery derives the tf the recorder had not
    assert report.derived["/tf"] == len(js.position) and report.derived["/tf_static"] == 1
    # what is there is exactly the first messages of every stream, values intact
    np.testing.assert_array_equal(js.position[:, 0], np.arange(len(js.position), dtype=float))
    np.testing.assert_array_equal(pose.position[:, 0], np.arange(len(pose.position), dtype=float))
    assert len(js.position) > n // 2
    # and what is missing fits in the one chunk that was pending in memory
    lost_bytes = sum((n - count) * (raw_sizes[topic] + 31) for topic, count in
                     (("/joint_states", len(js.position)), ("/tcp_pose", len(pose.position))))
    assert 0 <= lost_bytes <= chunk + max(raw_sizes.values()) + 31
    print(f"\nSIGKILL: recovered {report.messages} messages, lost {2 * n + 1 - report.messages} "
          f"({lost_bytes} bytes) with chunks of {chunk} bytes")


def test_a_latched_robot_description_is_recorded_with_its_qos_and_gives_tf(
    lease: DomainLease, probe: Any, tmp_path: Path
) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from ur5_smfc.core.robot import robot_parameters
    from ur5_smfc.core.urdf import urdf_from_parameters

    # published (as robot_state_publisher does: transient local, depth 1) before the recorder starts
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    description = probe.node.create_publisher(String, "/robot_description", latched)
    urdf = urdf_from_parameters(robot_parameters("ur5_cb3"))
    description.publish(String(data=urdf))
    n = 300
    recorder, bag = _start_recorder(lease, tmp_path, robot_description_source="topic")
    try:
        pubs = _publishers(probe)
        _connect(probe, pubs, recorder)
        probe.wait_for_subscribers(description, 1, timeout_s=DEADLINE_S, watch=[recorder])
        _publish(pubs, n)
        _wait_acked(pubs)
        probe.spin_for(0.3)
        assert recorder.stop(timeout_s=DEADLINE_S) == 0
    finally:
        recorder.stop(timeout_s=2.0)
    with BagReader(bag) as reader:
        topics = reader.topics()
        (message,) = list(reader.messages(["/robot_description"]))
    assert message.message.data == urdf
    (offered,) = topics["/robot_description"].offered_qos_profiles
    assert offered.durability.name == "TRANSIENT_LOCAL" and offered.reliability.name == "RELIABLE"
    assert topics["/tf"].count == n and topics["/tf_static"].count == 1 and topics["/tcp_markers"].count > 0
    log = recorder.stderr_path.read_text() + recorder.stdout_path.read_text()
    assert f"derived /tf {n}, /tf_static 1" in log


def test_messages_a_writer_drops_before_they_are_taken_are_counted_as_lost(
    lease: DomainLease, probe: Any, tmp_path: Path
) -> None:
    # A keep-last-5 writer and a stopped recorder: every sample but the newest few is dropped
    # from the writer's history before the recorder can take it. DDS tells the recorder
    # (message lost), which reports it on /diagnostics; with the writer's own count (a
    # connections status, as every node of the stack publishes) the bag's account is exact.
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from ur5_smfc.bag.completeness import bag_completeness

    n = 2000
    topics = ["/joint_states:sensor_msgs/msg/JointState", "/diagnostics:diagnostic_msgs/msg/DiagnosticArray"]
    recorder, bag = _start_recorder(lease, tmp_path, topics=topics, diagnostics_period_s=0.1)
    reports: list[dict[str, str]] = []
    try:
        node = probe.node
        pub = node.create_publisher(JointState, "/joint_states", QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE))
        diag = node.create_publisher(DiagnosticArray, "/diagnostics", 10)

        def on_diagnostics(msg: Any) -> None:
            reports.extend({kv.key: kv.value for kv in st.values} for st in msg.status
                           if st.name == "bag_recorder: recording")

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
        _connect(probe, {"js": pub, "diag": diag}, recorder)
        recorder.send_signal(signal.SIGSTOP)
        try:
            msg = JointState(name=list(DEFAULT_JOINT_NAMES))
            for k in range(n):
                msg.header.stamp.nanosec = k
                pub.publish(msg)
        finally:
            recorder.send_signal(signal.SIGCONT)
        status = DiagnosticStatus(name="writer: connections", values=[
            KeyValue(key="published /joint_states", value=str(n)), KeyValue(key="final", value="true")])
        # repeated, as every node of the stack repeats its connections status (one sample sent
        # while the resumed recorder drains its full transport port may wait for a repair)
        node.create_timer(0.5, lambda: diag.publish(DiagnosticArray(status=[status])))
        diag.publish(DiagnosticArray(status=[status]))

        def settled() -> bool:
            last = reports[-1] if reports else {}
            counted = int(last.get("recorded /joint_states", 0)) + int(last.get("lost /joint_states", 0))
            return counted == n and last.get("published /joint_states") == str(n)  # and the writer's count taken

        probe.spin_until(settled, timeout_s=DEADLINE_S, what="the recorder's account of every message",
                         missing=lambda: [str(reports[-1:])], watch=[recorder])
        assert recorder.stop(timeout_s=DEADLINE_S) == 0
    finally:
        recorder.stop(timeout_s=2.0)
    last = reports[-1]
    lost, recorded = int(last["lost /joint_states"]), int(last["recorded /joint_states"])
    # what survives is the writer's history and what the transport buffered for the stopped
    # reader (Fast DDS's shared-memory port: about 500 samples here)
    assert lost >= n // 2 and recorded + lost == n, last
    assert last["published /joint_states"] == str(n)
    account = bag_completeness(bag)["/joint_states"]
    assert (account.published, account.recorded, account.missing, account.exact) == (n, recorded, lost, True)
    assert account.lost_reported == lost
    log = recorder.stderr_path.read_text() + recorder.stdout_path.read_text()
    assert "messages lost before they were recorded" in log


def test_bad_parameters_exit_with_a_clear_error(lease: DomainLease, tmp_path: Path) -> None:
    for params, message in (
        ({"topics": ["/x:not_a_type"]}, "topics='/x:not_a_type' is invalid"),
        ({"topics": ["/x:nonexistent_pkg/msg/Foo"]}, "installed in this environment"),
        ({"compression": "bz2"}, "compression='bz2' is invalid"),
        ({"robot_description_source": "urdf"}, "robot_description_source='urdf' is invalid"),
        ({"topics": ["/robot_description:std_msgs/msg/String"]}, "'topic' when /robot_description is among"),
        ({"robot.parameter_set": "ur10"}, "robot.parameter_set='ur10' is invalid"),
        ({"chunk_size_bytes": 10}, "chunk_size_bytes=10 is invalid"),
    ):
        recorder = NodeProcess("bag_recorder", domain=lease, log_dir=tmp_path, label="bad",
                               parameters={"bag_path": str(tmp_path / "never"), **params})
        with recorder:
            assert recorder.wait(timeout_s=DEADLINE_S) == 2  # a bad parameter, as for every node
        log = recorder.stderr_path.read_text() + recorder.stdout_path.read_text()
        assert message in log and "invalid configuration: " in log and "Traceback" not in log
    existing = tmp_path / "exists"
    existing.mkdir()
    recorder = NodeProcess("bag_recorder", domain=lease, log_dir=tmp_path, label="exists",
                           parameters={"bag_path": str(existing)})
    with recorder:
        assert recorder.wait(timeout_s=DEADLINE_S) == 1
    assert "exists already" in recorder.stderr_path.read_text() + recorder.stdout_path.read_text()


def test_topic_spec_parsing() -> None:
    from ur5_smfc.nodes.bag_recorder import DEFAULT_TOPICS, parse_topic_spec

    spec = parse_topic_spec("/joint_states:sensor_msgs/msg/JointState")
    assert (spec.name, spec.msgtype) == ("/joint_states", "sensor_msgs/msg/JointState")
    assert len({parse_topic_spec(t).name for t in DEFAULT_TOPICS}) == len(DEFAULT_TOPICS) == 10
    for bad in ("/joint_states", "/a:sensor_msgs/JointState", ":std_msgs/msg/String", "/a/:std_msgs/msg/String"):
        with pytest.raises(ConfigurationError):
            parse_topic_spec(bad)
