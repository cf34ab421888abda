"""Batched reference streams: multi-point /joint_reference and nav_msgs/Path /cartesian_path.

The 1 kHz stack may send several reference instants per message: JointTrajectory point i
is the reference for header.stamp + points[i].time_from_start, and every element of a
nav_msgs/Path carries its own stamp. The reader expands them into one sample per instant
and the analysis then gives exactly (``==``) the metrics of the same run written one
instant per message. Bags are written with BagWriter and rosbags' Jazzy typestore.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from test_analysis import (
    DIAG_EVERY,
    DT_NS,
    LIMITS,
    MSG_NAMES,
    MSG_ORDER,
    N_STEPS,
    TS,
    Run,
    T,
    _diag,
    _header,
    _js,
    _pose,
    _time,
    check_figures,
    expected,
    write_bag,
)
from ur5_smfc.analysis.bag_analysis import BagAnalysisError, BagAnalysisWarning, TopicNames, analyze_bag
from ur5_smfc.bag.errors import BagReadError
from ur5_smfc.bag.reader import BagReader
from ur5_smfc.bag.writer import BagWriter, jazzy_typestore
from ur5_smfc.core.rotations import matrix_to_quaternion

TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/cartesian_reference": "geometry_msgs/msg/PoseStamped",
    "/cartesian_path": "nav_msgs/msg/Path",
    "/joint_reference": "trajectory_msgs/msg/JointTrajectory",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/tcp_pose": "geometry_msgs/msg/PoseStamped",
    "/effort_command": "sensor_msgs/msg/JointState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
EMPTY = np.array([], dtype=float)
MIXED = (1, 10, 3, 7, 10, 2, 10, 5)  # batch sizes, cycled


def _duration(ns: int) -> Any:
    return T["builtin_interfaces/msg/Duration"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _point(offset_ns: int, q: np.ndarray, qd: np.ndarray | None, qdd: np.ndarray | None) -> Any:
    return T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=q[MSG_ORDER],
        velocities=EMPTY if qd is None else qd[MSG_ORDER],
        accelerations=EMPTY if qdd is None else qdd[MSG_ORDER],
        effort=EMPTY,
        time_from_start=_duration(offset_ns),
    )


def _trajectory(header_ns: int, points: Sequence[Any], names: Sequence[str] = MSG_NAMES) -> Any:
    return T["trajectory_msgs/msg/JointTrajectory"](
        header=_header(header_ns), joint_names=list(names), points=list(points)
    )


def _path(header_ns: int, poses: Sequence[Any], frame: str = "base") -> Any:
    return T["nav_msgs/msg/Path"](header=_header(header_ns, frame), poses=list(poses))


def _ser(msg: Any) -> bytes:
    return bytes(TS.serialize_cdr(msg, msg.__msgtype__))


def batches(sizes: Sequence[int], steps: Sequence[int]) -> list[list[int]]:
    """``steps`` cut into consecutive batches of the sizes ``sizes`` (cycled)."""
    out, steps = [], list(steps)
    for size in itertools.cycle(sizes):
        if not steps:
            return out
        out.append(steps[:size])
        steps = steps[size:]
    raise AssertionError("unreachable")


def q_ref_rates(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """d/dt and d2/dt2 of Run.q_ref [rad/s, rad/s^2] (closed form)."""
    t = run.t()[:, None]
    phase = 2.0 * t + np.arange(6)
    return 0.6 * np.cos(phase), -1.2 * np.sin(phase)


def write_batched_bag(
    path: Path,
    run: Run | None = None,
    *,
    joint_messages: Sequence[Sequence[int]] | None = None,
    joint_offset_rad: Callable[[int, int], float] | None = None,
    joint_extra: Sequence[Any] = (),
    pose_steps: Collection[int] | None = None,
    path_messages: Sequence[Sequence[int]] = (),
    path_offset_m: np.ndarray | None = None,
    path_log_shift_ns: int = 0,
    path_topic: str = "/cartesian_path",
) -> Path:
    """The synthetic run of test_analysis with its references batched.

    Args:
        joint_messages: the steps of each /joint_reference message, in point order (header
            stamp = the first step's instant, time_from_start = the offset from it); default
            one message per step.
        joint_offset_rad: (message index, point index) -> added to that point's positions
            (to tell copies apart).
        joint_extra: JointTrajectory messages received after everything else.
        pose_steps: steps sent as PoseStamped on /cartesian_reference (default all when no
            ``path_messages``, else none).
        path_messages: the steps of each nav_msgs/Path message on ``path_topic``.
        path_offset_m: added to the Path positions (to tell copies apart).
        path_log_shift_ns: added to the receive times of the Path messages.
    Every message is received at its first step's time; the other streams are test_analysis'.
    """
    run = run or Run()
    steps = range(run.steps)
    joint_messages = [[k] for k in steps] if joint_messages is None else joint_messages
    pose_steps = set((steps if not path_messages else ()) if pose_steps is None else pose_steps)
    joint_offset = joint_offset_rad or (lambda m, j: 0.0)
    p_offset = np.zeros(3) if path_offset_m is None else path_offset_m
    pd, Rd, Ra, qr, q, tc = run.p_desired(), run.R_desired(), run.R_actual(), run.q_ref(), run.q(), run.tau_command()
    qdr, qddr = q_ref_rates(run)
    applied = np.clip(tc, -LIMITS, LIMITS)
    types = dict(TYPES)
    types[path_topic] = types.pop("/cartesian_path")
    out: list[tuple[int, str, Any]] = []  # (receive time, topic, message)

    def log(k: int, topic: str) -> int:
        return 10_000_000_000 + k * DT_NS + 1000 * list(types).index(topic)

    for k in steps:
        ns = k * DT_NS
        prev = applied[k - 1] if k else np.zeros(6)
        out += [
            (log(k, "/clock"), "/clock", T["rosgraph_msgs/msg/Clock"](clock=_time(ns))),
            (log(k, "/joint_states"), "/joint_states", _js(ns, q[k], np.full(6, 0.1), prev)),
            (log(k, "/tcp_pose"), "/tcp_pose", _pose(ns, pd[k] + run.offset_m, Ra[k])),
            (log(k, "/effort_command"), "/effort_command", _js(ns, None, None, tc[k])),
        ]
        if k in pose_steps:
            out.append((log(k, "/cartesian_reference"), "/cartesian_reference", _pose(ns, pd[k], Rd[k])))
        if k % DIAG_EVERY == DIAG_EVERY - 1 or k == run.steps - 1:
            out.append((log(k, "/diagnostics"), "/diagnostics", _diag(ns, k, "smfc")))
    for m, group in enumerate(joint_messages):
        head = group[0] * DT_NS
        points = [_point(k * DT_NS - head, qr[k] + joint_offset(m, j), qdr[k], qddr[k]) for j, k in enumerate(group)]
        out.append((log(group[0], "/joint_reference"), "/joint_reference", _trajectory(head, points)))
    for i, message in enumerate(joint_extra):
        out.append((log(run.steps, "/joint_reference") + i, "/joint_reference", message))
    for group in path_messages:
        poses = [_pose(k * DT_NS, pd[k] + p_offset, Rd[k]) for k in group]
        message = _path(group[0] * DT_NS, poses)
        out.append((log(group[0], path_topic) + path_log_shift_ns, path_topic, message))
    present = {topic for _, topic, _ in out}
    with BagWriter(path, custom_data={"law": "smfc"}) as bag:
        conns = {t: bag.add_connection(t, m) for t, m in types.items() if t in present}
        for log_ns, topic, message in sorted(out, key=lambda item: item[0]):
            bag.write(conns[topic], log_ns, bytes(TS.serialize_cdr(message, types[topic])))
    return path


def comparable(m: Mapping[str, Any], rename: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The metrics without what names the bag itself (its path, its topics' types and message
    counts), with ``rename``'s topics under their new names (stream entries and warnings)."""
    out = {k: v for k, v in m.items() if k not in ("bag", "topics")}
    rename = rename or {}
    out["streams"] = {rename.get(t, t): s for t, s in m["streams"].items()}
    warnings_ = []
    for text in m["warnings"]:
        for old, new in rename.items():
            text = text.replace(old, new)
        warnings_.append(text)
    out["warnings"] = warnings_
    return out


def assert_same_run(a: Any, b: Any) -> None:
    """Two AlignedRuns hold identical arrays (bit for bit)."""
    for name in ("stamp_ns", "t_s", "q", "qd", "q_ref", "qd_ref", "p_ref", "R_ref", "p", "R", "tau", "saturated"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)


@pytest.fixture(scope="module")
def single(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The analysis of the run written one instant per message (PoseStamped, one point)."""
    bag = write_batched_bag(tmp_path_factory.mktemp("single") / "single")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return analyze_bag(bag)


# ---------------------------------------------------------------------- reader
def test_multi_point_trajectories_expand_to_one_sample_per_point(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    epoch = 1_700_000_001_000_000_000 - 5 * DT_NS  # 5 ms before a whole second: stamps cross it
    # (header stamp [ns], time_from_start of each point [ns]); a point one second ahead (sec=1)
    layout = [
        (epoch, [0]),
        (epoch + DT_NS, [DT_NS * j for j in range(10)]),
        (epoch + 11 * DT_NS, [2 * DT_NS, 3 * DT_NS, 1_000_000_000 + 4 * DT_NS]),
        (epoch + 12 * DT_NS, [3 * DT_NS]),  # one point, time_from_start not zero
        (epoch + 20 * DT_NS, [DT_NS * j for j in range(7)]),
    ]
    n = sum(len(offsets) for _, offsets in layout)
    q, qd, qdd = (rng.normal(size=(n, 6)) for _ in range(3))
    path = tmp_path / "traj"
    rows = iter(range(n))
    with BagWriter(path) as bag:
        conn = bag.add_connection("/joint_reference", TYPES["/joint_reference"])
        for m, (head, offsets) in enumerate(layout):
            idx = [next(rows) for _ in offsets]
            points = [_point(off, q[i], qd[i], qdd[i]) for off, i in zip(offsets, idx)]
            bag.write(conn, 5_000 + m, _ser(_trajectory(head, points)))
    with BagReader(path) as reader:
        traj = reader.joint_trajectory_points()
    heads = np.concatenate([[head] * len(offsets) for head, offsets in layout]).astype(np.int64)
    offsets = np.concatenate([offsets for _, offsets in layout]).astype(np.int64)
    assert traj.stamp_ns.dtype == np.int64 and traj.stamp_ns.shape == (n,)
    np.testing.assert_array_equal(traj.stamp_ns, heads + offsets)  # exact integers, no float round-off
    np.testing.assert_array_equal(traj.header_stamp_ns, heads)
    np.testing.assert_array_equal(traj.time_from_start_ns, offsets)
    np.testing.assert_allclose(traj.time_from_start_s, offsets * 1e-9, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(traj.log_time_ns, np.repeat(5_000 + np.arange(len(layout)),
                                                              [len(o) for _, o in layout]))
    # point order kept, columns in joint order, every field of every point
    np.testing.assert_array_equal(traj.positions, q)
    np.testing.assert_array_equal(traj.velocities, qd)
    np.testing.assert_array_equal(traj.accelerations, qdd)
    assert traj.stamp_ns[4] - traj.stamp_ns[0] == 4 * DT_NS  # message 1, point 3: 4 ms after message 0
    assert int(traj.stamp_ns[-1]) == epoch + 26 * DT_NS


def test_points_without_velocities_give_nan_rows(tmp_path: Path) -> None:
    path = tmp_path / "partial"
    q = np.arange(12.0).reshape(2, 6)
    with BagWriter(path) as bag:
        conn = bag.add_connection("/joint_reference", TYPES["/joint_reference"])
        bag.write(conn, 1, _ser(_trajectory(0, [_point(0, q[0], q[0], None), _point(DT_NS, q[1], None, None)])))
    with BagReader(path) as reader:
        traj = reader.joint_trajectory_points()
    np.testing.assert_array_equal(traj.positions, q)
    assert not np.isnan(traj.velocities[0]).any() and np.isnan(traj.velocities[1]).all()
    assert np.isnan(traj.accelerations).all()


def _bad_trajectory(case: str) -> Any:
    z = np.zeros(6)
    good = [_point(j * DT_NS, z, z, z) for j in range(10)]
    if case == "no points":
        return _trajectory(DT_NS, [])
    if case == "short positions":
        bad = _point(3 * DT_NS, z, z, z)
        bad.positions = np.zeros(5)
        return _trajectory(DT_NS, good[:3] + [bad] + good[4:])
    if case == "long accelerations":
        bad = _point(9 * DT_NS, z, z, z)
        bad.accelerations = np.zeros(7)
        return _trajectory(DT_NS, good[:9] + [bad])
    if case == "repeated time_from_start":
        return _trajectory(DT_NS, good[:5] + [_point(4 * DT_NS, z, z, z)] + good[6:])
    if case == "decreasing time_from_start":
        return _trajectory(DT_NS, [good[2], good[1]])
    if case == "missing joint":
        return _trajectory(DT_NS, [p for p in good], names=MSG_NAMES[:5] + ["gripper_joint"])
    raise AssertionError(case)


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("no points", r"message 1 on /joint_reference has no points"),
        ("short positions", r"message 1 on /joint_reference: point 3 of 10 positions has 5 values for 6 joint names"),
        ("long accelerations", r"message 1 on /joint_reference: point 9 of 10 accelerations has 7 values for 6 joint"),
        ("repeated time_from_start", (r"message 1 on /joint_reference: point 5 of 10 has time_from_start 4000000 "
                                      r"ns, not after point 4's 4000000 ns")),
        ("decreasing time_from_start", r"message 1 on /joint_reference: point 1 of 2 has time_from_start 1000000 ns"),
        ("missing joint", r"message 1 on /joint_reference lacks joints \['" + MSG_NAMES[5] + r"'\]"),
    ],
)
def test_malformed_multi_point_message_is_refused_naming_bag_and_topic(tmp_path: Path, case: str, match: str) -> None:
    path = tmp_path / "bad"
    z = np.zeros(6)
    with BagWriter(path) as bag:
        conn = bag.add_connection("/joint_reference", TYPES["/joint_reference"])
        bag.write(conn, 1, _ser(_trajectory(0, [_point(j * DT_NS, z, z, z) for j in range(10)])))  # fine
        bag.write(conn, 2, _ser(_bad_trajectory(case)))
    with BagReader(path) as reader, pytest.raises(BagReadError, match=match) as err:
        reader.joint_trajectory_points()
    assert err.value.path == path and str(path) in str(err.value)
    # the analysis of a whole run refuses it too (it does not skip the message)
    run = write_batched_bag(tmp_path / "run", joint_messages=batches((10,), range(N_STEPS)),
                            joint_extra=[_bad_trajectory(case)])
    with pytest.raises(BagReadError, match=match.replace("message 1 ", f"message {N_STEPS // 10} ")) as err:
        analyze_bag(run)
    assert err.value.path == run


def test_path_poses_expand_with_their_own_stamps_and_frames(tmp_path: Path) -> None:
    run = Run(steps=30)
    pd, Rd = run.p_desired(), run.R_desired()
    path = tmp_path / "path"
    groups = batches((10, 1, 9, 10), range(30))
    with BagWriter(path) as bag:
        conn = bag.add_connection("/cartesian_path", TYPES["/cartesian_path"])
        for m, group in enumerate(groups):
            poses = [_pose(7 + k * DT_NS, pd[k], Rd[k]) for k in group]
            poses[0].header.frame_id = "world" if m == 2 else poses[0].header.frame_id
            poses[-1].header.frame_id = "" if m == 3 else poses[-1].header.frame_id  # empty: the Path's frame
            bag.write(conn, 100 + m, _ser(_path(123, poses, frame="path_frame")))
    with BagReader(path) as reader:
        series = reader.poses("/cartesian_path")
    k = np.arange(30)
    np.testing.assert_array_equal(series.stamp_ns, 7 + k * DT_NS)  # each pose's own stamp, not the Path's
    np.testing.assert_array_equal(series.position, pd)
    np.testing.assert_array_equal(series.quaternion_wxyz, [matrix_to_quaternion(R) for R in Rd])
    np.testing.assert_array_equal(series.log_time_ns, np.repeat(100 + np.arange(4), [len(g) for g in groups]))
    assert series.frame_ids == ("base", "world", "path_frame")


def test_path_without_poses_and_wrong_types_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "empty_path"
    with BagWriter(path) as bag:
        conn = bag.add_connection("/cartesian_path", TYPES["/cartesian_path"])
        bag.write(conn, 1, _ser(_path(0, [_pose(0, np.zeros(3), np.eye(3))])))
        bag.write(conn, 2, _ser(_path(DT_NS, [])))
        traj = bag.add_connection("/joint_reference", TYPES["/joint_reference"])
        bag.write(traj, 3, _ser(_trajectory(0, [_point(0, np.zeros(6), None, None)])))
    with BagReader(path) as reader:
        with pytest.raises(BagReadError, match="message 1 on /cartesian_path is a nav_msgs/msg/Path without poses"):
            reader.poses("/cartesian_path")
        with pytest.raises(BagReadError, match="'/joint_reference' has type trajectory_msgs/msg/JointTrajectory, "
                                               "expected geometry_msgs/msg/PoseStamped or nav_msgs/msg/Path"):
            reader.poses("/joint_reference")
        with pytest.raises(BagReadError, match="'/cartesian_path' has type nav_msgs/msg/Path, expected trajectory"):
            reader.joint_trajectory_points("/cartesian_path")


def test_batched_types_decode_with_the_jazzy_typestore_and_from_the_bag(tmp_path: Path) -> None:
    store = jazzy_typestore()
    assert "nav_msgs/msg/Path" in store.types and "trajectory_msgs/msg/JointTrajectory" in store.types
    bag = write_batched_bag(tmp_path / "b", Run(steps=20), joint_messages=batches((10,), range(20)),
                            path_messages=batches((10,), range(20)))
    with open(bag / "b.mcap", "rb") as f:
        schemas = {s.name: s.encoding for s in make_reader(f).get_summary().schemas.values()}
    assert schemas["nav_msgs/msg/Path"] == "ros2msg"
    with AnyReader([bag]) as reader:  # no default typestore: the definitions stored in the bag
        conns = [c for c in reader.connections if c.topic in ("/cartesian_path", "/joint_reference")]
        decoded = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(conns)]
    paths = [m for t, m in decoded if t == "/cartesian_path"]
    trajs = [m for t, m in decoded if t == "/joint_reference"]
    assert [len(m.poses) for m in paths] == [10, 10] and [len(m.points) for m in trajs] == [10, 10]
    assert paths[1].poses[3].header.stamp.nanosec == 13 * DT_NS
    assert trajs[1].points[9].time_from_start.nanosec == 9 * DT_NS and trajs[1].header.stamp.nanosec == 10 * DT_NS


# ---------------------------------------------------------------------- analysis
def test_the_one_instant_writer_gives_the_closed_form_and_test_analysis_figures(single: Any, tmp_path: Path) -> None:
    check_figures(single.metrics, expected(Run()))
    np.testing.assert_array_equal(single.run.qd_ref, q_ref_rates(Run())[0])
    reference = analyze_bag(write_bag(tmp_path / "ref" / "bag", custom_data={"law": "smfc"}))
    # test_analysis' bag differs only in its zero reference velocities (not a metric)
    assert comparable(single.metrics) == comparable(reference.metrics)


@pytest.mark.parametrize(
    ("joints", "path"),
    [
        (10, 10),  # both batched, 10 instants per message
        (MIXED, MIXED[::-1]),  # mixed batch sizes, different on the two streams
        (10, None),  # joints batched, Cartesian reference as PoseStamped
        (None, 10),  # joints one point per message, Cartesian reference as a Path
        (N_STEPS, 1),  # one trajectory message with every point; one pose per Path
    ],
)
def test_batched_bag_gives_exactly_the_metrics_of_the_one_instant_bag(
    single: Any, tmp_path: Path, joints: int | Sequence[int] | None, path: int | Sequence[int] | None
) -> None:
    def sizes(value: int | Sequence[int]) -> Sequence[int]:
        return (value,) if isinstance(value, int) else value

    steps = range(N_STEPS)
    bag = write_batched_bag(
        tmp_path / "batched",
        joint_messages=None if joints is None else batches(sizes(joints), steps),
        path_messages=() if path is None else batches(sizes(path), steps),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # batched, complete and aligned: no warning either
        analysis = analyze_bag(bag)
    m = analysis.metrics
    rename = {"/cartesian_path": "/cartesian_reference"}
    assert comparable(m, rename) == comparable(single.metrics)  # every figure, exactly
    assert_same_run(analysis.run, single.run)
    assert ("/cartesian_path" in m["streams"]) == (path is not None)
    assert ("/cartesian_reference" in m["streams"]) == (path is None)
    # the streams count samples (instants); the topics count messages
    n_joint_messages = N_STEPS if joints is None else len(batches(sizes(joints), steps))
    assert m["streams"]["/joint_reference"] == {"samples": N_STEPS, "duplicates": 0, "dropped": 0}
    assert m["topics"]["/joint_reference"]["messages"] == n_joint_messages
    if path is not None:
        assert m["topics"]["/cartesian_path"] == {
            "type": "nav_msgs/msg/Path", "messages": len(batches(sizes(path), steps))}


def test_lost_batches_drop_their_instants_as_lost_single_messages_do(tmp_path: Path) -> None:
    steps = range(N_STEPS)
    joint = batches(MIXED, steps)
    cart = batches((10,), steps)
    lost_joint, lost_cart = joint[4], cart[30]  # a 10-point trajectory and a 10-pose Path
    assert len(lost_joint) == 10 and lost_joint[0] == 21
    batched = write_batched_bag(
        tmp_path / "batched",
        joint_messages=[g for g in joint if g is not lost_joint],
        path_messages=[g for g in cart if g is not lost_cart],
    )
    single = write_batched_bag(
        tmp_path / "single",
        joint_messages=[[k] for k in steps if k not in lost_joint],
        pose_steps=[k for k in steps if k not in lost_cart],
    )
    with pytest.warns(BagAnalysisWarning) as record_b:
        b = analyze_bag(batched)
    with pytest.warns(BagAnalysisWarning) as record_s:
        s = analyze_bag(single)
    assert comparable(b.metrics, {"/cartesian_path": "/cartesian_reference"}) == comparable(s.metrics)
    assert_same_run(b.run, s.run)
    keep = np.array([k for k in steps if k not in lost_joint and k not in lost_cart])
    check_figures(b.metrics, expected(Run(), keep))
    assert b.metrics["streams"]["/cartesian_path"] == {"samples": N_STEPS - 10, "duplicates": 0,
                                                        "dropped": N_STEPS - 10 - keep.size}
    assert b.metrics["steps"]["missing_steps"] == len(lost_joint) + len(lost_cart)
    assert [str(w.message) for w in record_b] == [
        str(w.message).replace("/cartesian_reference", "/cartesian_path") for w in record_s]


def test_overlapping_batches_keep_the_first_copy_of_each_instant(single: Any, tmp_path: Path) -> None:
    # Receding horizon: every message holds 10 instants and starts 5 after the previous one,
    # so each instant (but the first 5) is sent twice; the later copies (the first half of
    # every message but the first) are 1 rad off.
    steps = list(range(N_STEPS))
    starts = range(0, N_STEPS, 5)
    horizon = [steps[s : s + 10] for s in starts]
    bag = write_batched_bag(
        tmp_path / "overlap",
        joint_messages=horizon,
        joint_offset_rad=lambda m, j: 1.0 if m >= 1 and j < 5 else 0.0,
        path_messages=horizon[0::2],  # every other one: each instant once
    )
    with pytest.warns(BagAnalysisWarning, match="repeat an earlier stamp") as record:
        analysis = analyze_bag(bag)
    m = analysis.metrics
    # the first copy of every instant is kept: exactly the one-instant run
    check_figures(m, expected(Run()))
    assert_same_run(analysis.run, single.run)
    sent = sum(len(h) for h in horizon)
    assert m["streams"]["/joint_reference"] == {"samples": sent, "duplicates": sent - N_STEPS,
                                                "dropped": sent - N_STEPS}
    assert m["streams"]["/cartesian_path"] == {"samples": N_STEPS, "duplicates": 0, "dropped": 0}
    assert [str(w.message) for w in record] == [
        (f"/joint_reference: {sent - N_STEPS} of its {sent} samples are not used (not every stream has their stamp) "
         f"({sent - N_STEPS} repeat an earlier stamp)")]


def test_both_cartesian_topics_are_merged(single: Any, tmp_path: Path) -> None:
    steps = list(range(N_STEPS))
    # the run switches from PoseStamped to Path batches half way: together they cover every step
    half = write_batched_bag(tmp_path / "half", pose_steps=steps[:250], path_messages=batches(MIXED, steps[250:]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        analysis = analyze_bag(half)
    m = analysis.metrics
    assert_same_run(analysis.run, single.run)
    check_figures(m, expected(Run()))
    assert m["streams"]["/cartesian_reference"] == {"samples": 250, "duplicates": 0, "dropped": 0}
    assert m["streams"]["/cartesian_path"] == {"samples": 250, "duplicates": 0, "dropped": 0}
    assert {k: v for k, v in comparable(m).items() if k != "streams"} == {
        k: v for k, v in comparable(single.metrics).items() if k != "streams"}


@pytest.mark.parametrize("path_first", [False, True])
def test_merged_topics_keep_the_first_received_copy_of_an_instant(
    single: Any, tmp_path: Path, path_first: bool
) -> None:
    # both topics carry every step; the Path poses are 1 m off and received after the last
    # PoseStamped of their batch (or 1 ms before the first): the first received copy is
    # kept, the other counted as a duplicate
    offset = np.array([1.0, 0.0, 0.0])
    bag = write_batched_bag(
        tmp_path / "both",
        pose_steps=range(N_STEPS),
        path_messages=batches((10,), range(N_STEPS)),
        path_offset_m=offset,
        path_log_shift_ns=-DT_NS if path_first else 10 * DT_NS,
    )
    kept, other = ("/cartesian_path", "/cartesian_reference") if path_first else ("/cartesian_reference",
                                                                                  "/cartesian_path")
    with pytest.warns(BagAnalysisWarning) as record:
        analysis = analyze_bag(bag)
    m = analysis.metrics
    assert [str(w.message) for w in record] == [
        f"{other}: {N_STEPS} of its {N_STEPS} samples are not used (not every stream has their stamp) "
        f"({N_STEPS} repeat an earlier stamp)"]
    assert m["streams"][kept] == {"samples": N_STEPS, "duplicates": 0, "dropped": 0}
    assert m["streams"][other] == {"samples": N_STEPS, "duplicates": N_STEPS, "dropped": N_STEPS}
    p_ref = single.run.p_ref + (offset if path_first else 0.0)
    np.testing.assert_array_equal(analysis.run.p_ref, p_ref)
    np.testing.assert_array_equal(analysis.run.R_ref, single.run.R_ref)
    if path_first:
        assert m["E_p"] == pytest.approx(float(np.mean(np.linalg.norm(p_ref - single.run.p, axis=1))), rel=1e-12)
    else:
        assert comparable(m)["tracking"] == comparable(single.metrics)["tracking"]


def test_custom_path_topic_and_missing_desired_poses(tmp_path: Path, single: Any) -> None:
    assert TopicNames().cartesian_path == "/cartesian_path"
    with pytest.raises(ValueError, match="must differ"):
        TopicNames(cartesian_path="/cartesian_reference")
    with pytest.raises(ValueError, match="fully qualified"):
        TopicNames(cartesian_path="cartesian_path")
    bag = write_batched_bag(tmp_path / "custom", path_messages=batches((10,), range(N_STEPS)), path_topic="/ref_path")
    m = analyze_bag(bag, topics=TopicNames(cartesian_path="/ref_path")).metrics
    assert comparable(m, {"/ref_path": "/cartesian_reference"}) == comparable(single.metrics)
    # under the default names the Path is not a desired pose: joint-space figures only
    with pytest.warns(BagAnalysisWarning) as record:
        m = analyze_bag(bag).metrics
    reason = m["cartesian"]["reason"]
    assert m["E_p"] is None and m["cartesian"]["available"] is False
    assert reason == ("position and orientation figures need /cartesian_reference or /cartesian_path (the desired "
                      "pose): /cartesian_reference is not in the bag, /cartesian_path is not in the bag")
    assert [str(w.message) for w in record] == [reason]
    assert m["tracking"]["joint_error_rms_rad"] == single.metrics["tracking"]["joint_error_rms_rad"]


def test_batched_bag_without_joint_reference_or_tcp_pose(tmp_path: Path) -> None:
    bag = write_batched_bag(tmp_path / "no_refs", joint_messages=[], path_messages=batches((10,), range(N_STEPS)))
    with pytest.warns(BagAnalysisWarning, match="need /joint_reference"):
        m = analyze_bag(bag).metrics
    assert m["tracking"]["joint_error_rms_rad"] is None
    assert m["E_p"] == pytest.approx(expected(Run())["E_p"], rel=1e-9)
    refused = pytest.raises(
        BagAnalysisError, match=r"neither /joint_reference nor both /cartesian_reference \(or /cartesian_path\) "
                                r"and /absent")
    with pytest.warns(BagAnalysisWarning), refused:
        analyze_bag(bag, topics=TopicNames(tcp_pose="/absent"))
