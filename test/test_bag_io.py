"""BagWriter / BagReader round trips, damage detection and recovery (no ROS needed)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ur5_smfc.bag.errors import BagReadError, BagRecoveryWarning, BagWriteError
from ur5_smfc.bag.reader import DEFAULT_JOINT_NAMES, BagReader, recover_bag
from ur5_smfc.bag.writer import BagWriter, jazzy_typestore
from ur5_smfc.core.errors import Ur5SmfcError

TS = jazzy_typestore()
T = TS.types
N = 300  # messages per stream
CHUNK = 2048  # small chunks: many of them, so truncation lands between and inside chunks


def _time(ns: int) -> Any:
    return T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns: int, frame: str = "base") -> Any:
    return T["std_msgs/msg/Header"](stamp=_time(ns), frame_id=frame)


# Joint order inside the messages differs from DEFAULT_JOINT_NAMES: the reader must reorder.
MSG_ORDER = (5, 3, 1, 0, 2, 4)
MSG_NAMES = [DEFAULT_JOINT_NAMES[i] for i in MSG_ORDER]


def _joint_state(k: int, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> Any:
    perm = list(MSG_ORDER)
    return T["sensor_msgs/msg/JointState"](
        header=_header(k * 1_000_000),
        name=MSG_NAMES + ["gripper_joint"],  # an extra joint the reader must ignore
        position=np.append(q[perm], 9.0),
        velocity=np.append(qd[perm], 9.0),
        effort=np.append(tau[perm], 9.0),
    )


def _pose(k: int, p: np.ndarray, quat_wxyz: np.ndarray) -> Any:
    g = T
    return g["geometry_msgs/msg/PoseStamped"](
        header=_header(k * 1_000_000, "base_link"),
        pose=g["geometry_msgs/msg/Pose"](
            position=g["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=g["geometry_msgs/msg/Quaternion"](
                x=quat_wxyz[1], y=quat_wxyz[2], z=quat_wxyz[3], w=quat_wxyz[0]
            ),
        ),
    )


def _trajectory(k: int, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, points: int = 1) -> Any:
    perm = list(MSG_ORDER)
    point = T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=q[perm],
        velocities=qd[perm],
        accelerations=qdd[perm],
        effort=np.array([], dtype=float),
        time_from_start=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=1000 * k),
    )
    return T["trajectory_msgs/msg/JointTrajectory"](
        header=_header(k * 1_000_000), joint_names=MSG_NAMES, points=[point] * points
    )


def _diagnostics(k: int) -> Any:
    kv = T["diagnostic_msgs/msg/KeyValue"]
    status = T["diagnostic_msgs/msg/DiagnosticStatus"]
    return T["diagnostic_msgs/msg/DiagnosticArray"](
        header=_header(k * 1_000_000),
        status=[
            status(level=0, name="hw: timing", message="ok", hardware_id="ur5",
                   values=[kv(key="period_ms", value=str(1.0 + k)), kv(key="mode", value="lockstep")]),
            status(level=1 if k % 2 else 0, name="ik", message=f"iter {k}", hardware_id="ekf",
                   values=[kv(key="iterations", value=str(k))]),
        ],
    )


def _ser(msg: Any) -> bytes:
    return bytes(TS.serialize_cdr(msg, msg.__msgtype__))


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A bag with every extracted type plus the values and bytes written into it."""
    rng = np.random.default_rng(20240611)
    q, qd, tau, qdd = (rng.normal(size=(N, 6)) for _ in range(4))
    p = rng.normal(size=(N, 3))
    quat = rng.normal(size=(N, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    path = tmp_path_factory.mktemp("io") / "ref"
    written: list[tuple[str, int, bytes]] = []
    with BagWriter(path, chunk_size_bytes=CHUNK) as bag:
        conns = {
            "/joint_states": bag.add_connection("/joint_states", "sensor_msgs/msg/JointState"),
            "/tcp_pose": bag.add_connection("/tcp_pose", "geometry_msgs/msg/PoseStamped"),
            "/joint_reference": bag.add_connection("/joint_reference", "trajectory_msgs/msg/JointTrajectory"),
            "/diagnostics": bag.add_connection("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
            "/clock": bag.add_connection("/clock", "rosgraph_msgs/msg/Clock"),
            "/unused": bag.add_connection("/unused", "std_msgs/msg/Float64MultiArray"),
        }
        for k in range(N):
            t = 1_000_000_000 + 10_000 * k
            msgs = {
                "/clock": T["rosgraph_msgs/msg/Clock"](clock=_time(k * 1_000_000)),
                "/joint_states": _joint_state(k, q[k], qd[k], tau[k]),
                "/tcp_pose": _pose(k, p[k], quat[k]),
                "/joint_reference": _trajectory(k, q[k], qd[k], qdd[k]),
            }
            if k % 10 == 0:
                msgs["/diagnostics"] = _diagnostics(k)
            for i, (topic, msg) in enumerate(msgs.items()):
                data = _ser(msg)
                bag.write(conns[topic], t + i, data)
                written.append((topic, t + i, data))
    return {"path": path, "q": q, "qd": qd, "tau": tau, "qdd": qdd, "p": p, "quat": quat, "written": written}


def _damaged_copy(reference: dict[str, Any], tmp_path: Path, keep_bytes: int, metadata: bool) -> Path:
    src: Path = reference["path"]
    dst = tmp_path / "ref"  # same directory name: metadata.yaml names ref.mcap
    dst.mkdir()
    data = (src / "ref.mcap").read_bytes()
    (dst / "ref.mcap").write_bytes(data[:keep_bytes])
    if metadata:
        shutil.copy(src / "metadata.yaml", dst / "metadata.yaml")
    return dst


def _complete_chunk_messages(reference: dict[str, Any], cut: int) -> int:
    """Messages in the chunks that end at or before byte ``cut`` (per the MCAP index)."""
    with open(reference["path"] / "ref.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return sum(
        _messages_in_chunk(index)
        for index in summary.chunk_indexes
        if index.chunk_start_offset + index.chunk_length <= cut
    )


def _messages_in_chunk(index: Any) -> int:
    """Messages of one chunk, from the sizes of its message index records (16 bytes each)."""
    offsets = sorted(index.message_index_offsets.values()) + [
        index.chunk_start_offset + index.chunk_length + index.message_index_length
    ]
    return sum((b - a - 15) // 16 for a, b in zip(offsets, offsets[1:]))


# ---------------------------------------------------------------------- round trip
def test_layout_is_a_rosbag2_v9_mcap_directory(reference: dict[str, Any]) -> None:
    path: Path = reference["path"]
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "ref.mcap"]
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["message_count"] == len(reference["written"])
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {"/joint_states": N, "/tcp_pose": N, "/joint_reference": N,
                      "/diagnostics": N // 10, "/clock": N, "/unused": 0}
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in info["topics_with_message_count"]}
    assert hashes["/joint_states"] == TS.hash_rihs01("sensor_msgs/msg/JointState")


def test_reader_topics_and_raw_bytes(reference: dict[str, Any]) -> None:
    with BagReader(reference["path"]) as bag:
        topics = bag.topics()
        assert {n: t.count for n, t in topics.items()}["/joint_states"] == N
        assert topics["/tcp_pose"].msgtype == "geometry_msgs/msg/PoseStamped"
        assert topics["/unused"].count == 0
        assert topics["/clock"].type_hash == TS.hash_rihs01("rosgraph_msgs/msg/Clock")
        raw = [(m.topic, m.log_time_ns, m.data) for m in bag.raw_messages()]
        assert bag.message_count == len(reference["written"])
    assert raw == reference["written"]  # receive-time order is write order here


def test_reader_extracts_arrays_in_joint_order(reference: dict[str, Any]) -> None:
    r = reference
    with BagReader(r["path"]) as bag:
        js = bag.joint_states()
        pose = bag.poses("/tcp_pose")
        traj = bag.joint_trajectory_points("/joint_reference")
        diag = bag.diagnostics()
        reversed_js = bag.joint_states(joint_names=DEFAULT_JOINT_NAMES[::-1])
    k = np.arange(N)
    np.testing.assert_array_equal(js.stamp_ns, k * 1_000_000)
    np.testing.assert_allclose(js.stamp_s, k * 1e-3, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(js.position, r["q"])
    np.testing.assert_array_equal(js.velocity, r["qd"])
    np.testing.assert_array_equal(js.effort, r["tau"])
    np.testing.assert_array_equal(reversed_js.position, r["q"][:, ::-1])
    assert js.position.shape == (N, 6) and js.joint_names == DEFAULT_JOINT_NAMES
    np.testing.assert_array_equal(pose.position, r["p"])
    np.testing.assert_array_equal(pose.quaternion_wxyz, r["quat"])
    assert pose.frame_ids == ("base_link",)
    np.testing.assert_array_equal(traj.positions, r["q"])
    np.testing.assert_array_equal(traj.velocities, r["qd"])
    np.testing.assert_array_equal(traj.accelerations, r["qdd"])
    np.testing.assert_allclose(traj.time_from_start_s, k * 1e-6)
    # a point is the reference for header.stamp + time_from_start, in exact integer ns
    np.testing.assert_array_equal(traj.header_stamp_ns, k * 1_000_000)
    np.testing.assert_array_equal(traj.time_from_start_ns, k * 1000)
    np.testing.assert_array_equal(traj.stamp_ns, k * 1_000_000 + k * 1000)
    assert traj.stamp_ns.dtype == np.int64
    assert np.all(np.diff(js.log_time_ns) > 0)
    assert sorted(diag) == ["hw: timing", "ik"]
    timing = diag["hw: timing"]
    assert len(timing.message) == N // 10 and timing.hardware_id == ("ur5",)
    np.testing.assert_array_equal(timing.numeric("period_ms"), 1.0 + k[::10])
    np.testing.assert_array_equal(diag["ik"].level, (k[::10] % 2).astype(np.uint8))
    assert timing.values[0] == (("period_ms", "1.0"), ("mode", "lockstep"))
    assert timing.keys() == ("period_ms", "mode")
    with pytest.raises(ValueError, match="not a number"):
        timing.numeric("mode")
    with pytest.raises(KeyError, match="no key"):
        timing.numeric("absent")


def test_rosbags_anyreader_decodes_the_same_values(reference: dict[str, Any]) -> None:
    with AnyReader([reference["path"]]) as reader:  # no default typestore: definitions from the bag
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        positions = [reader.deserialize(raw, c.msgtype).position for c, _, raw in reader.messages(conns)]
    perm = np.argsort(MSG_ORDER)
    got = np.array(positions)[:, :6][:, perm]
    np.testing.assert_array_equal(got, reference["q"])


def test_mcap_reader_decodes_with_the_embedded_schemas(reference: dict[str, Any]) -> None:
    with open(reference["path"] / "ref.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == "ros2"
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == len(reference["written"])
        assert len(summary.chunk_indexes) > 10  # the small chunk size took effect
        decoded: dict[str, list[Any]] = {}
        store = get_typestore(Stores.EMPTY)  # knows nothing: every type from the file
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            assert schema is not None and schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            if schema.name not in store.types:
                store.register(get_types_from_msg(schema.data.decode(), schema.name))
            decoded.setdefault(channel.topic, []).append(store.deserialize_cdr(message.data, schema.name))
    poses = decoded["/tcp_pose"]
    np.testing.assert_array_equal([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in poses],
                                  reference["p"])
    assert [m.clock.nanosec for m in decoded["/clock"]] == [(k * 1_000_000) % 10**9 for k in range(N)]
    assert len(decoded["/diagnostics"]) == N // 10


@pytest.mark.stack
def test_read_path_imports_no_rclpy(reference: dict[str, Any]) -> None:
    code = textwrap.dedent(
        f"""
        import sys
        from ur5_smfc.bag.reader import BagReader, recover_bag
        with BagReader({str(reference["path"])!r}) as bag:
            assert bag.joint_states().position.shape == ({N}, 6)
            bag.diagnostics()
        assert 'rclpy' not in sys.modules, sorted(m for m in sys.modules if m.startswith('rcl'))
        print('ok')
        """
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


# ---------------------------------------------------------------------- writer errors
def test_writer_refuses_bad_input(tmp_path: Path) -> None:
    existing = tmp_path / "exists"
    existing.mkdir()
    with pytest.raises(BagWriteError, match="exists already"):
        BagWriter(existing)
    with pytest.raises(BagWriteError, match="chunk_size_bytes"):
        BagWriter(tmp_path / "a", chunk_size_bytes=0)
    with pytest.raises(BagWriteError, match="compression"):
        BagWriter(tmp_path / "a", compression="bz2")  # type: ignore[arg-type]
    bag = BagWriter(tmp_path / "b")
    with pytest.raises(BagWriteError, match="not opened"):
        bag.add_connection("/x", "std_msgs/msg/String")
    with bag:
        with pytest.raises(BagWriteError, match="unknown message type 'my_msgs/msg/Nope'"):
            bag.add_connection("/x", "my_msgs/msg/Nope")
        with pytest.raises(BagWriteError, match="package/msg/Type"):
            bag.add_connection("/x", "std_msgs/String")
        with pytest.raises(BagWriteError, match="fully qualified"):
            bag.add_connection("x", "std_msgs/msg/String")
        conn = bag.add_connection("/x", "std_msgs/msg/String")
        with pytest.raises(BagWriteError, match="added twice"):
            bag.add_connection("/x", "std_msgs/msg/String")
        with pytest.raises(BagWriteError, match="negative"):
            bag.write(conn, -1, b"")
        bag.write(conn, 5, _ser(T["std_msgs/msg/String"](data="hi")))
        with pytest.raises(BagWriteError, match="twice"):
            bag.open()
    assert bag.counts == {"/x": 1}
    with pytest.raises(BagWriteError, match="closed"):
        bag.write(conn, 6, b"")
    assert issubclass(BagWriteError, Ur5SmfcError) and issubclass(BagReadError, Ur5SmfcError)


def test_writer_keeps_what_was_written_when_leaving_on_an_exception(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError):
        with BagWriter(tmp_path / "c") as bag:
            conn = bag.add_connection("/x", "std_msgs/msg/String")
            bag.write(conn, 1, _ser(T["std_msgs/msg/String"](data="kept")))
            raise RuntimeError("boom")
    with BagReader(tmp_path / "c") as reader:
        assert [m.message.data for m in reader.messages()] == ["kept"]


# ---------------------------------------------------------------------- reader errors
def test_missing_and_foreign_paths(tmp_path: Path) -> None:
    with pytest.raises(BagReadError, match="no such file") as err:
        BagReader(tmp_path / "nope").open()
    assert err.value.path == tmp_path / "nope"
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(BagReadError, match="metadata.yaml is missing, and no .mcap"):
        BagReader(tmp_path / "empty_dir").open()
    (tmp_path / "x.db3").write_bytes(b"")
    with pytest.raises(BagReadError, match="not a rosbag2 directory"):
        BagReader(tmp_path / "x.db3").open()
    (tmp_path / "bad.mcap").write_bytes(b"not an mcap file at all, but long enough to have a footer..")
    with pytest.raises(BagReadError, match="bad magic"):
        BagReader(tmp_path / "bad.mcap").open()
    with pytest.raises(BagReadError, match="bad magic.*nothing to recover"):
        BagReader(tmp_path / "bad.mcap", recover=True).open()
    (tmp_path / "zero.mcap").write_bytes(b"")
    with pytest.raises(BagReadError, match="empty"):
        BagReader(tmp_path / "zero.mcap", recover=True).open()


def test_extraction_refuses_inconsistent_messages(tmp_path: Path, reference: dict[str, Any]) -> None:
    path = tmp_path / "odd"
    with BagWriter(path) as bag:
        js = bag.add_connection("/joint_states", "sensor_msgs/msg/JointState")
        short = bag.add_connection("/short", "sensor_msgs/msg/JointState")
        traj = bag.add_connection("/joint_reference", "trajectory_msgs/msg/JointTrajectory")
        z = np.zeros(6)
        bag.write(js, 1, _ser(_joint_state(0, z, z, z)))
        msg = _joint_state(1, z, z, z)
        msg.name = msg.name[1:]  # lacks shoulder... (first in MSG_NAMES): wrist_3_joint
        bag.write(short, 2, _ser(msg))
        bag.write(traj, 3, _ser(_trajectory(0, z, z, z, points=0)))
    with BagReader(path) as reader:
        with pytest.raises(BagReadError, match="lacks joints \\['wrist_3_joint'\\]"):
            reader.joint_states("/short")
        with pytest.raises(BagReadError, match="message 0 on /joint_reference has no points") as err:
            reader.joint_trajectory_points()
        assert err.value.path == path
        with pytest.raises(
            BagReadError,
            match="has type sensor_msgs/msg/JointState, expected geometry_msgs/msg/PoseStamped or nav_msgs/msg/Path",
        ):
            reader.poses("/joint_states")
        with pytest.raises(BagReadError, match="'/tcp_pose' is not in the bag"):
            reader.poses()
        with pytest.raises(BagReadError, match="not in the bag"):
            list(reader.messages(["/nope"]))
        broken = reader.joint_states(joint_names=["gripper_joint", "elbow_joint"])
        np.testing.assert_array_equal(broken.position, [[9.0, 0.0]])


def test_field_length_mismatch_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "len"
    with BagWriter(path) as bag:
        js = bag.add_connection("/joint_states", "sensor_msgs/msg/JointState")
        msg = T["sensor_msgs/msg/JointState"](
            header=_header(0), name=list(DEFAULT_JOINT_NAMES), position=np.zeros(6),
            velocity=np.zeros(5), effort=np.array([], dtype=float),
        )
        bag.write(js, 1, _ser(msg))
    with BagReader(path) as reader:
        with pytest.raises(BagReadError, match="velocity has 5 values for 6 joint names"):
            reader.joint_states()
    msg.velocity = np.zeros(6)
    # an empty field means "not available": NaN, not an error
    path2 = tmp_path / "empty_effort"
    with BagWriter(path2) as bag:
        js = bag.add_connection("/joint_states", "sensor_msgs/msg/JointState")
        bag.write(js, 1, _ser(msg))
    with BagReader(path2) as reader:
        series = reader.joint_states()
    assert np.isnan(series.effort).all() and not np.isnan(series.velocity).any()


# ---------------------------------------------------------------------- damage and recovery
@pytest.mark.parametrize("fraction", [0.3, 0.71])
def test_truncated_bag_names_the_file_and_recovers_complete_chunks(
    reference: dict[str, Any], tmp_path: Path, fraction: float
) -> None:
    full = (reference["path"] / "ref.mcap").stat().st_size
    cut = int(full * fraction)
    bag = _damaged_copy(reference, tmp_path, cut, metadata=True)
    with pytest.raises(BagReadError, match="ends without its footer") as err:
        BagReader(bag).open()
    assert err.value.path == bag / "ref.mcap"
    assert "ref.mcap" in str(err.value) and "recover=True" in str(err.value)

    expected = _complete_chunk_messages(reference, cut)
    assert 0 < expected < len(reference["written"])
    with pytest.warns(BagRecoveryWarning, match=r"ends without its footer.*recovered \d+ messages"):
        reader = BagReader(bag, recover=True)
        reader.open()
    with reader:
        raw = [(m.topic, m.log_time_ns, m.data) for m in reader.raw_messages()]
        report = reader.recovery
        assert report is not None and report.source == bag / "ref.mcap"
        assert report.messages == expected and report.intact_bytes <= cut and not report.complete
        # every topic is still there, also those whose messages were all lost
        assert set(reader.topics()) == {"/joint_states", "/tcp_pose", "/joint_reference", "/diagnostics",
                                        "/clock", "/unused"}
        js = reader.joint_states()
    assert raw == reference["written"][:expected]  # exactly a prefix: nothing invented, no gap
    np.testing.assert_array_equal(js.position, reference["q"][: len(js.position)])
    assert not (bag / "metadata.yaml").read_text() == ""  # the damaged bag was left alone
    assert (bag / "ref.mcap").stat().st_size == cut


def test_killed_recording_without_metadata(reference: dict[str, Any], tmp_path: Path) -> None:
    full = (reference["path"] / "ref.mcap").stat().st_size
    cut = full // 2
    bag = _damaged_copy(reference, tmp_path, cut, metadata=False)
    with pytest.raises(BagReadError, match="metadata.yaml is missing, the recording was not closed") as err:
        BagReader(bag).open()
    assert err.value.path == bag
    out = tmp_path / "recovered"
    report = recover_bag(bag, out)
    assert report.messages == _complete_chunk_messages(reference, cut)
    assert "truncated" in report.reason
    assert not (bag / "metadata.yaml").exists()
    with BagReader(out) as reader:  # a complete bag now: strict reading works
        assert reader.message_count == report.messages
        assert sum(t.count for t in reader.topics().values()) == report.messages
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"]["recovered_from"] == str((bag / "ref.mcap").resolve())
    with pytest.raises(BagWriteError, match="exists already"):
        recover_bag(bag, out)


def test_complete_mcap_without_metadata_recovers_everything(reference: dict[str, Any], tmp_path: Path) -> None:
    full = (reference["path"] / "ref.mcap").stat().st_size
    bag = _damaged_copy(reference, tmp_path, full, metadata=False)
    with pytest.warns(BagRecoveryWarning, match="metadata.yaml is missing"):
        reader = BagReader(bag, recover=True)
        reader.open()
    with reader:
        assert reader.recovery is not None and reader.recovery.complete
        assert [(m.topic, m.log_time_ns, m.data) for m in reader.raw_messages()] == reference["written"]


def test_corrupt_chunk_is_detected_and_left_out_alone(
    reference: dict[str, Any], tmp_path: Path
) -> None:
    src = reference["path"] / "ref.mcap"
    with open(src, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    index = summary.chunk_indexes[5]
    data = bytearray(src.read_bytes())
    data[index.chunk_start_offset + index.chunk_length - 10] ^= 0xFF  # inside the chunk's records
    bag = tmp_path / "ref"
    bag.mkdir()
    (bag / "ref.mcap").write_bytes(bytes(data))
    shutil.copy(reference["path"] / "metadata.yaml", bag)
    with BagReader(bag) as reader:  # the footer is intact: the damage shows while reading
        with pytest.raises(BagReadError, match="damaged record") as err:
            list(reader.raw_messages())
    assert err.value.path == bag / "ref.mcap"
    before = sum(_messages_in_chunk(i) for i in summary.chunk_indexes[:5])
    damaged = _messages_in_chunk(index)
    # the chunk's framing is intact, so the chunks after it are recovered; it is left out,
    # with the count its message indexes give
    with pytest.warns(BagRecoveryWarning, match=rf"CRC mismatch\): {damaged} messages left out"):
        reader = BagReader(bag, recover=True)
        reader.open()
    with reader:
        raw = [(m.topic, m.log_time_ns, m.data) for m in reader.raw_messages()]
        assert reader.recovery is not None and reader.recovery.messages_left_out == damaged
    assert raw == reference["written"][:before] + reference["written"][before + damaged :]


def test_reader_must_be_open(reference: dict[str, Any]) -> None:
    reader = BagReader(reference["path"])
    with pytest.raises(BagReadError, match="not open"):
        reader.topics()
    reader.open()
    with pytest.raises(BagReadError, match="twice"):
        reader.open()
    reader.close()
    reader.close()  # idempotent
