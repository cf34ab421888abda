"""The bag's account per topic: published counts from the nodes' diagnostics against the bag."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from ur5_smfc.bag.completeness import (
    RECORDER_STATUS, TopicCompleteness, bag_completeness, completeness_summary, topic_completeness,
)
from ur5_smfc.bag.reader import DiagnosticStatusSeries
from ur5_smfc.bag.writer import BagWriter

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def _series(name: str, reports: list[dict[str, str]]) -> DiagnosticStatusSeries:
    m = len(reports)
    stamps = np.arange(m, dtype=np.int64) * 1_000_000_000
    return DiagnosticStatusSeries(
        name=name, hardware_id=(name.split(":")[0],), log_time_ns=stamps, stamp_ns=stamps, stamp_s=stamps * 1e-9,
        level=np.zeros(m, dtype=np.uint8), message=("",) * m,
        values=tuple(tuple(r.items()) for r in reports),
    )


def test_final_reports_give_exact_counts_and_the_missing_messages() -> None:
    diagnostics = {
        "ur5_hardware: connections": _series("ur5_hardware: connections", [
            {"pub /joint_states": "3", "published /joint_states": "1000", "final": "false"},
            {"pub /joint_states": "2", "published /joint_states": "2501", "published /clock": "251", "final": "true"},
        ]),
        "smfc_controller: connections": _series("smfc_controller: connections", [
            {"published /effort_command": "2501", "final": "true"},
        ]),
        "ur5_hardware: timing": _series("ur5_hardware: timing", [{"published /joint_states": "7"}]),  # not counted
    }
    accounts = topic_completeness({"/joint_states": 2499, "/effort_command": 2501, "/clock": 251}, diagnostics)
    assert list(accounts) == ["/clock", "/effort_command", "/joint_states"]
    js = accounts["/joint_states"]
    assert (js.published, js.recorded, js.missing, js.exact, js.publishers) == (2501, 2499, 2, True, ("ur5_hardware",))
    assert js.fraction == pytest.approx(2499 / 2501)
    summary = completeness_summary(accounts)
    assert not summary["complete"] and summary["exact"]
    assert summary["topics"]["/effort_command"] == {
        "published": 2501, "recorded": 2501, "missing": 0, "fraction": 1.0, "exact": True,
        "publishers": ["smfc_controller"], "lost_reported": 0, "best_effort": False,
    }


def test_a_node_without_a_final_report_gives_a_lower_bound() -> None:
    # killed: its last periodic report counts, and the figures say it is not final
    diagnostics = {"ur5_hardware: connections": _series("ur5_hardware: connections", [
        {"published /joint_states": "900", "final": "false"}, {"published /joint_states": "1900", "final": "false"},
    ])}
    js = topic_completeness({"/joint_states": 1950}, diagnostics)["/joint_states"]
    assert (js.published, js.exact, js.missing) == (1900, False, -50)
    summary = completeness_summary({"/joint_states": js})
    assert summary["complete"] and not summary["exact"]


def test_counts_of_several_publishers_add_up_and_the_recorder_reports_losses() -> None:
    diagnostics = {
        "a: connections": _series("a: connections", [{"published /x": "10", "final": "true"}]),
        "b: connections": _series("b: connections", [{"published /x": "5", "final": "false"}]),
        RECORDER_STATUS: _series(RECORDER_STATUS, [{"recorded /x": "3", "lost /x": "0"},
                                                   {"recorded /x": "12", "lost /x": "3"}]),
    }
    x = topic_completeness({"/x": 12}, diagnostics)["/x"]
    assert (x.published, x.recorded, x.missing, x.exact, x.publishers, x.lost_reported) == (15, 12, 3, False, ("a", "b"), 3)


def test_nothing_published_is_complete_and_unreported_topics_are_left_out() -> None:
    assert topic_completeness({"/joint_states": 5}, {}) == {}
    empty = TopicCompleteness("/y", published=0, recorded=0, exact=True, publishers=("n",))
    assert empty.fraction == 1.0 and empty.missing == 0
    assert completeness_summary({}) == {"complete": True, "exact": True, "topics": {}}


def _status(name: str, values: dict[str, str]) -> Any:
    kv = T["diagnostic_msgs/msg/KeyValue"]
    return T["diagnostic_msgs/msg/DiagnosticStatus"](
        level=0, name=name, message="", hardware_id=name.split(":")[0],
        values=[kv(key=k, value=v) for k, v in values.items()],
    )


def _array(k: int, statuses: list[Any]) -> bytes:
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="")
    msg = T["diagnostic_msgs/msg/DiagnosticArray"](header=header, status=statuses)
    return bytes(TS.serialize_cdr(msg, msg.__msgtype__))


def _state(k: int) -> bytes:
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=k * 1_000_000), frame_id="")
    msg = T["sensor_msgs/msg/JointState"](header=header, name=["a"], position=np.array([float(k)]),
                                          velocity=np.array([0.0]), effort=np.array([0.0]))
    return bytes(TS.serialize_cdr(msg, msg.__msgtype__))


def test_a_written_bag_is_accounted_for_when_read_back(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with BagWriter(bag) as writer:
        js = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState")
        diag = writer.add_connection("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for k in range(40):
            if k != 17:  # one state lost on the way
                writer.write(js, k * 1_000_000, _state(k))
        writer.write(diag, 10**9, _array(1, [_status("hw: connections", {"published /joint_states": "20",
                                                                          "final": "false"})]))
        writer.write(diag, 2 * 10**9, _array(2, [_status("hw: connections", {"published /joint_states": "40",
                                                                              "final": "true"})]))
    account = bag_completeness(bag)["/joint_states"]
    assert (account.published, account.recorded, account.missing, account.exact) == (40, 39, 1, True)


def test_a_best_effort_topics_losses_leave_the_bag_complete_and_are_still_counted() -> None:
    # the recorder says which topics it took best effort (the clock QoS): their losses are the QoS's
    diagnostics = {
        "ur5_hardware: connections": _series("ur5_hardware: connections", [
            {"published /joint_states": "300", "published /clock": "30", "final": "true"}]),
        "bag_recorder: recording": _series("bag_recorder: recording", [
            {"recorded /clock": "26", "lost /clock": "4", "best_effort /clock": "true", "recorded /joint_states": "300"}]),
    }
    accounts = topic_completeness({"/joint_states": 300, "/clock": 26}, diagnostics)
    clock = accounts["/clock"]
    assert (clock.best_effort, clock.missing, clock.lost_reported) == (True, 4, 4)
    assert not accounts["/joint_states"].best_effort
    summary = completeness_summary(accounts)
    assert summary["complete"] and summary["exact"] and summary["topics"]["/clock"]["missing"] == 4
    # the same loss on a topic taken reliably makes the bag incomplete
    reliable = topic_completeness({"/joint_states": 296, "/clock": 30}, diagnostics)
    assert not completeness_summary(reliable)["complete"]
