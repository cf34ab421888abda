"""Fault injection on bag_recorder: SIGINT, SIGTERM and SIGKILL while the stack's streams flow.

The recorder runs with its default topics and settings, in a ROS domain of the test's own;
the test publishes numbered messages at about 1 kHz on ``/joint_states``,
``/effort_command`` and ``/tcp_pose`` with the stack's QoS (reliable, keep all), sends the
signal mid-stream, goes on publishing for a short while, then checks the bag:

- SIGINT, SIGTERM: the bag is complete (metadata.yaml, the strict reader opens it) and
  holds, on every topic, a gapless prefix 0, 1, 2, ... of what was published that reaches
  at least every message published before the signal;
- SIGKILL: the strict reader refuses the bag (no metadata.yaml); the documented recovery
  step (``recover_bag``, or ``BagReader(path, recover=True)``) gives a complete bag that
  holds a gapless prefix of every topic, and exactly the messages of the complete chunks
  on disk, counted per topic by an independent reader of the file
  (``test_bag_recovery.complete_chunks``), the recorder's own /robot_description and
  /diagnostics included.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_bag_recovery import complete_chunks

from ur5_smfc.bag.errors import BagReadError, BagRecoveryWarning
from ur5_smfc.bag.reader import BagReader, recover_bag
from ur5_smfc.launch.environment import DomainLease, acquire_domain
from ur5_smfc.launch.process import NodeProcess

pytestmark = pytest.mark.stack

DEADLINE_S = 30.0
TOPICS = ("/joint_states", "/effort_command", "/tcp_pose")


@pytest.fixture()
def lease() -> Iterator[DomainLease]:
    """A ROS domain of this test's own."""
    with acquire_domain() as held:
        yield held


def _stream(lease: DomainLease, tmp_path: Path, signum: int, before_s: float) -> dict[str, Any]:
    """Record the stream with a default recorder; send ``signum`` after ``before_s`` of it."""
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from ur5_smfc.launch.readiness import ReadinessProbe
    from ur5_smfc.nodes.conversions import ns_to_stamp
    from ur5_smfc.nodes.qos import LOCKSTEP_QOS

    bag = tmp_path / "bag"
    recorder = NodeProcess("bag_recorder", domain=lease, log_dir=tmp_path / "logs", node_name="bag_recorder",
                           parameters={"bag_path": str(bag)})
    sent_at: list[float] = []  # wall time [s] at which message k went out on every topic
    with recorder, ReadinessProbe(lease, node_name="stream") as probe:
        pubs = {
            "/joint_states": probe.node.create_publisher(JointState, "/joint_states", LOCKSTEP_QOS),
            "/effort_command": probe.node.create_publisher(JointState, "/effort_command", LOCKSTEP_QOS),
            "/tcp_pose": probe.node.create_publisher(PoseStamped, "/tcp_pose", LOCKSTEP_QOS),
        }
        for pub in pubs.values():
            probe.wait_for_subscribers(pub, 1, timeout_s=DEADLINE_S, watch=[recorder])
        probe.spin_for(0.3)  # matched on our side; let the recorder's side match and spin
        js, cmd, pose = JointState(name=["a"] * 6), JointState(name=["a"] * 6), PoseStamped()
        t0 = time.monotonic()
        signal_at = None
        k = 0
        while True:
            now = time.monotonic()
            if signal_at is None and now - t0 >= before_s:
                recorder.send_signal(signum)
                signal_at = now
            if signal_at is not None and now - signal_at >= 0.1:
                break
            stamp = ns_to_stamp(k * 1_000_000)
            js.header.stamp = cmd.header.stamp = pose.header.stamp = stamp
            js.position = [float(k)] * 6
            cmd.effort = [float(k)] * 6
            pose.pose.position.x = float(k)
            pubs["/joint_states"].publish(js)
            pubs["/effort_command"].publish(cmd)
            pubs["/tcp_pose"].publish(pose)
            sent_at.append(time.monotonic())
            k += 1
            time.sleep(max(0.0, t0 + k * 0.001 - time.monotonic()))
        code = recorder.wait(timeout_s=DEADLINE_S)
    sent = np.array(sent_at)
    return {"bag": bag, "code": code, "recorder": recorder, "sent": len(sent),
            "before_signal": int(np.sum(sent < signal_at)), "sent_at": sent, "signal_at": signal_at}


def _numbers(reader: BagReader) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {t: [] for t in TOPICS}
    for m in reader.messages(list(TOPICS)):
        msg = m.message
        value = msg.pose.position.x if m.topic == "/tcp_pose" else (
            msg.position[0] if m.topic == "/joint_states" else msg.effort[0])
        out[m.topic].append(int(value))
    return out


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_mid_stream_leaves_a_complete_bag(lease: DomainLease, tmp_path: Path, signum: int) -> None:
    run = _stream(lease, tmp_path, signum, before_s=0.8)
    assert run["code"] == 0
    assert (run["bag"] / "metadata.yaml").is_file()
    with BagReader(run["bag"]) as reader:  # strict: complete, no recovery needed
        numbers = _numbers(reader)
    for topic, got in numbers.items():
        assert got == list(range(len(got))), f"{topic}: not a gapless prefix"
        assert run["before_signal"] <= len(got) <= run["sent"], (topic, len(got), run["before_signal"])
    log = run["recorder"].stderr_path.read_text()
    assert f"{signal.Signals(signum).name} received: taking the messages still pending" in log
    print(f"\n{signal.Signals(signum).name}: {run['before_signal']} messages a topic before the signal, "
          f"{len(numbers['/joint_states'])} in the bag, {run['sent']} sent")


def test_sigkill_mid_stream_leaves_a_bag_recoverable_up_to_its_last_chunk(lease: DomainLease, tmp_path: Path) -> None:
    run = _stream(lease, tmp_path, signal.SIGKILL, before_s=1.5)
    assert run["code"] == -signal.SIGKILL
    bag = run["bag"]
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagReadError, match="metadata.yaml is missing"):
        BagReader(bag).open()
    # what the file holds in complete chunks, by a reader of its records independent of recovery
    on_disk = [m for c in complete_chunks(next(bag.glob("*.mcap")).read_bytes()) for m in c.messages]
    per_topic = {t: sum(1 for m in on_disk if m[0] == t) for t in {m[0] for m in on_disk}}
    # the documented recovery step: a new, complete bag from the intact chunks
    report = recover_bag(bag, tmp_path / "recovered")
    assert {t: n for t, n in report.counts.items() if n} == per_topic, report.describe()
    assert not report.complete and report.chunks >= 1
    with BagReader(tmp_path / "recovered") as reader:  # strict open succeeds
        numbers = _numbers(reader)
    # How much of the stream had reached a complete chunk by the kill depends on the machine
    # (delivery, the flush period): the recovered bag is a gapless prefix of what was sent
    # before the signal, of at least one chunk, whatever the machine.
    for topic, got in numbers.items():
        assert got == list(range(len(got))), f"{topic}: not a gapless prefix"
        assert 0 < len(got) <= run["before_signal"], (topic, len(got))
        assert report.counts[topic] == len(got)
    # BagReader(recover=True) does the same on the fly, with a warning saying what was lost
    with pytest.warns(BagRecoveryWarning, match="recovered"):
        with BagReader(bag, recover=True) as reader:
            assert _numbers(reader) == numbers
    lost = run["before_signal"] - len(numbers["/joint_states"])
    print(f"\nSIGKILL: {run['before_signal']} messages a topic before the kill, {len(numbers['/joint_states'])} "
          f"recovered ({lost} lost, {lost * 1e-3:.2f} s of stream at 1 kHz); in complete chunks on disk, by the "
          f"independent reader: {len(on_disk)} messages {dict(sorted(per_topic.items()))}; {report.describe()}")
