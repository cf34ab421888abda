"""Read rosbag2 MCAP bags without ROS: topics, messages and numpy extraction of the stack's types.

Nothing here imports rclpy: :class:`BagReader` reads with rosbags' ``AnyReader`` (message
definitions from the bag itself) and gives topics with their offered QoS profiles, raw and
decoded messages, and arrays of joint states, poses (PoseStamped or nav_msgs/Path),
trajectory points and diagnostics. A missing, truncated or corrupt bag raises
:class:`BagReadError` naming the file and the damage; nothing is silently skipped.
Recovery: :func:`recover_bag` scans a killed recording's ``.mcap`` record by record
(:class:`~ur5_smfc.bag.scan.McapScan`, framing and chunk CRCs checked); every message of a
complete chunk goes into a new, complete bag (viewer topics derived, the source never
modified), and the report names what was left out (the chunk cut short, a chunk whose CRC
fails), with its message count and why. ``BagReader(path, recover=True)`` does so into
a temporary copy when the bag is damaged, with a :class:`BagRecoveryWarning`.

See ``docs/bags.md`` (what a recovery keeps and loses, why the explicit checks).
"""

from __future__ import annotations

import shutil
import struct
import tempfile
import warnings
import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
import yaml
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import ConnectionExtRosbag2, Qos
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.serde import SerdeError
from rosbags.typesys import TypesysError
from rosbags.typesys.store import Typestore

from ur5_smfc.bag.errors import BagReadError, BagRecoveryWarning, BagWriteError
from ur5_smfc.bag.scan import MCAP_MAGIC, LeftOutChunk, McapScan, schema_typestore
from ur5_smfc.bag.visualization import ROBOT_DESCRIPTION_TOPIC, add_visualization
from ur5_smfc.bag.writer import BagWriter, jazzy_typestore

__all__ = [
    "DEFAULT_JOINT_NAMES",
    "BagMessage",
    "BagReader",
    "DiagnosticStatusSeries",
    "JointStateSeries",
    "JointTrajectorySeries",
    "LeftOutChunk",
    "PoseSeries",
    "RawBagMessage",
    "RecoveryReport",
    "TopicSummary",
    "recover_bag",
]

DEFAULT_JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
"""UR5 joint names in the ros2_control / UR driver order used for every (N, 6) array."""

_FOOTER_BYTES = 9 + 20 + len(MCAP_MAGIC)  # footer record (opcode, length, 8+8+4) + magic

# Errors that, raised while reading, mean the file content is damaged.
_DAMAGE_ERRORS: tuple[type[BaseException], ...] = (
    AnyReaderError,
    ReaderError,
    SerdeError,
    TypesysError,
    McapError,
    struct.error,
    EOFError,
    ValueError,
    IndexError,
    KeyError,
    zlib.error,
)


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag: name, message type, message count, type hash (RIHS01) and the QoS
    profiles its publishers offered (rosbags ``Qos``, one per publisher, as recorded)."""

    name: str
    msgtype: str
    count: int
    type_hash: str
    offered_qos_profiles: tuple[Qos, ...] = ()


@dataclass(frozen=True)
class RawBagMessage:
    """One serialized message: topic, type, receive time [ns] and CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True)
class BagMessage:
    """One deserialized message (a rosbags message dataclass) with its receive time [ns]."""

    topic: str
    msgtype: str
    log_time_ns: int
    message: Any


@dataclass(frozen=True)
class JointStateSeries:
    """sensor_msgs/JointState messages of one topic as arrays, joints in ``joint_names`` order.

    Attributes:
        joint_names: column order of the (N, n_joints) arrays.
        log_time_ns: receive time of each message [ns], shape (N,).
        stamp_ns: header stamp [ns], shape (N,), exact (use it to pair messages).
        stamp_s: header stamp [s], shape (N,).
        position: joint positions [rad], (N, n_joints); NaN where a message has no position.
        velocity: joint velocities [rad/s], (N, n_joints); NaN where absent.
        effort: joint efforts [N m], (N, n_joints); NaN where absent.
    """

    joint_names: tuple[str, ...]
    log_time_ns: np.ndarray
    stamp_ns: np.ndarray
    stamp_s: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class PoseSeries:
    """The stamped poses of one topic as arrays, one row per pose (N poses).

    A geometry_msgs/PoseStamped topic gives one row per message; a nav_msgs/Path topic
    (a batch of PoseStamped) gives one row per element of ``Path.poses``, in message order,
    each with its own header stamp.

    Attributes:
        log_time_ns: receive time of the message carrying the pose [ns], (N,).
        stamp_ns: the pose's header stamp [ns], (N,).
        stamp_s: header stamp [s], (N,).
        position: positions [m], (N, 3).
        quaternion_wxyz: unit quaternions, scalar first (w, x, y, z), (N, 4).
        frame_ids: the header frame ids found, in order of first appearance.
    """

    log_time_ns: np.ndarray
    stamp_ns: np.ndarray
    stamp_s: np.ndarray
    position: np.ndarray
    quaternion_wxyz: np.ndarray
    frame_ids: tuple[str, ...]


@dataclass(frozen=True)
class JointTrajectorySeries:
    """The points of trajectory_msgs/JointTrajectory messages as arrays (joint references).

    One row per point (N points over all messages), in message order and, within a
    message, in point order. Point i of a message is the reference for the instant
    ``header.stamp + points[i].time_from_start``, computed in exact integer nanoseconds;
    a single-point message with ``time_from_start`` 0 (the stack's unbatched form) gives
    its header stamp.

    Attributes:
        joint_names: column order of the (N, n_joints) arrays.
        log_time_ns: receive time of the message carrying the point [ns], (N,).
        stamp_ns: the point's instant, header stamp + time_from_start [ns], (N,).
        stamp_s: the same [s], (N,).
        time_from_start_s: the point's time_from_start [s], (N,).
        positions: [rad], (N, n_joints); velocities [rad/s] and accelerations [rad/s^2]
            likewise, NaN where a point leaves the field empty.
        header_stamp_ns: header stamp of the message carrying the point [ns], (N,).
        time_from_start_ns: the point's time_from_start [ns], (N,), exact.
    """

    joint_names: tuple[str, ...]
    log_time_ns: np.ndarray
    stamp_ns: np.ndarray
    stamp_s: np.ndarray
    time_from_start_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    header_stamp_ns: np.ndarray
    time_from_start_ns: np.ndarray


@dataclass(frozen=True)
class DiagnosticStatusSeries:
    """Every diagnostic_msgs/DiagnosticStatus of one status name, in receive order.

    Attributes:
        name: the status name (e.g. ``ur5_hardware: timing``).
        hardware_id: hardware ids seen, in order of first appearance.
        log_time_ns: receive time of the DiagnosticArray [ns], (M,).
        stamp_ns: header stamp of the DiagnosticArray [ns], (M,).
        stamp_s: the same [s], (M,).
        level: status level (0 OK, 1 WARN, 2 ERROR, 3 STALE), (M,) uint8.
        message: status message texts, length M.
        values: key/value pairs of each status, length M, in message order.
    """

    name: str
    hardware_id: tuple[str, ...]
    log_time_ns: np.ndarray
    stamp_ns: np.ndarray
    stamp_s: np.ndarray
    level: np.ndarray
    message: tuple[str, ...]
    values: tuple[tuple[tuple[str, str], ...], ...]

    def keys(self) -> tuple[str, ...]:
        """All keys seen in ``values``, in order of first appearance."""
        seen: dict[str, None] = {}
        for pairs in self.values:
            for key, _ in pairs:
                seen.setdefault(key, None)
        return tuple(seen)

    def numeric(self, key: str) -> np.ndarray:
        """The values of ``key`` as floats, shape (M,); NaN where a status lacks the key.

        Raises:
            KeyError: no status has ``key``.
            ValueError: a value of ``key`` is not a number.
        """
        out = np.full(len(self.values), np.nan)
        found = False
        for i, pairs in enumerate(self.values):
            for k, v in pairs:
                if k == key:
                    found = True
                    try:
                        out[i] = float(v)
                    except ValueError:
                        raise ValueError(f"diagnostic {self.name!r} value {key}={v!r} is not a number") from None
        if not found:
            raise KeyError(f"diagnostic {self.name!r} has no key {key!r}; keys: {list(self.keys())}")
        return out


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover_bag` found and wrote.

    Attributes:
        source: the damaged ``.mcap`` file that was scanned.
        output: the recovered bag directory written.
        reason: what was wrong with the source.
        file_bytes: size of the source file [bytes].
        intact_bytes: bytes from the start of the file that were read as intact [bytes].
        chunks: complete chunks recovered.
        counts: recovered messages per topic.
        complete: True when the MCAP data section was complete (only metadata missing).
        derived: messages per topic derived for viewers after the recovered ones
            (:func:`~ur5_smfc.bag.visualization.add_visualization`: ``/tf``, ``/tf_static``,
            markers, which a killed recorder had not written yet).
        left_out: what the file held but could not be recovered, in file order: the chunk
            cut short by the kill, chunks whose CRC or sizes fail (the scan goes on after
            them while their length leads to a well-formed record), each with its message
            count where the file still tells it and why it was left out.
    """

    source: Path
    output: Path
    reason: str
    file_bytes: int
    intact_bytes: int
    chunks: int
    counts: dict[str, int] = field(default_factory=dict)
    complete: bool = False
    derived: dict[str, int] = field(default_factory=dict)
    left_out: tuple[LeftOutChunk, ...] = ()

    @property
    def messages(self) -> int:
        """Messages recovered in total (every topic, the recorder's own included)."""
        return sum(self.counts.values())

    @property
    def messages_left_out(self) -> int | None:
        """Messages known to be left out (None when a left-out chunk's count is unknown)."""
        counts = [item.count for item in self.left_out]
        return None if None in counts else sum(c for c in counts if c is not None)

    def describe(self) -> str:
        """One line for logs and warnings: what was wrong, what was recovered per topic, and
        what was left out, with its count and why."""
        lost = self.file_bytes - self.intact_bytes
        listing = ", ".join(f"{t} {n}" for t, n in sorted(self.counts.items()))
        text = (
            f"{self.source}: {self.reason}; recovered {self.messages} messages ({listing}) in {self.chunks} "
            f"complete chunks from the first {self.intact_bytes} of {self.file_bytes} bytes "
            f"({lost} bytes after the damage discarded)"
        )
        if self.left_out:
            text += "; left out: " + "; ".join(item.describe() for item in self.left_out)
        return text


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _duration_s(duration: Any) -> float:
    return float(duration.sec) + float(duration.nanosec) * 1e-9


def _duration_ns(duration: Any) -> int:
    return int(duration.sec) * 1_000_000_000 + int(duration.nanosec)


def _storage_files(bag: Path) -> list[Path]:
    """The storage files of a bag directory (from metadata.yaml when readable)."""
    meta = bag / "metadata.yaml"
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            return [bag / Path(p).name for p in info["relative_file_paths"]]
        except (OSError, yaml.YAMLError, KeyError, TypeError):
            pass
    return sorted(bag.glob("*.mcap"))


def _check_mcap_ends(path: Path) -> None:
    """Raise BagReadError when ``path`` does not start and end like a complete MCAP file."""
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
            if size >= _FOOTER_BYTES + len(MCAP_MAGIC):
                f.seek(size - _FOOTER_BYTES)
                tail = f.read(_FOOTER_BYTES)
            else:
                tail = b""
    except OSError as err:
        raise BagReadError(path, f"cannot open the storage file: {err.strerror or err}") from err
    if size == 0:
        raise BagReadError(path, "the MCAP file is empty (the recorder died before writing)")
    if head != MCAP_MAGIC[: len(head)] or len(head) < len(MCAP_MAGIC):
        raise BagReadError(path, "not an MCAP file (bad magic at byte 0)")
    if not tail.endswith(MCAP_MAGIC) or tail[0] != Opcode.FOOTER:
        raise BagReadError(
            path,
            f"the MCAP file ({size} bytes) ends without its footer: the recording was cut short "
            "(SIGKILL, crash, full disk); BagReader(path, recover=True) or recover_bag() reads "
            "the complete chunks before the cut",
        )


def _open_any_reader(path: Path) -> AnyReader:
    """Open ``path`` (bag directory or .mcap file) strictly with rosbags' AnyReader."""
    if not path.exists():
        raise BagReadError(path, "no such file or directory")
    if path.is_dir():
        files = _storage_files(path)
        if not (path / "metadata.yaml").is_file():
            what = (
                "and no .mcap file either: not a bag directory"
                if not files
                else "the recording was not closed (killed or crashed); BagReader(path, recover=True) "
                "or recover_bag() rebuilds it from the .mcap file"
            )
            raise BagReadError(path, f"metadata.yaml is missing, {what}")
        for storage in files:
            if not storage.is_file():
                raise BagReadError(storage, "the storage file listed in metadata.yaml is missing")
            if storage.suffix == ".mcap":
                _check_mcap_ends(storage)
    elif path.suffix == ".mcap":
        _check_mcap_ends(path)
    else:
        raise BagReadError(path, "not a rosbag2 directory or an .mcap file")
    try:
        reader = AnyReader([path], default_typestore=jazzy_typestore())
        reader.open()
    except FileNotFoundError as err:
        raise BagReadError(path, str(err)) from err
    except _DAMAGE_ERRORS as err:
        raise BagReadError(path, f"unreadable ({type(err).__name__}: {err})") from err
    return reader


class BagReader:
    """Reader of one rosbag2 MCAP bag directory (or a bare ``.mcap`` file); no ROS needed.

    Use as a context manager::

        with BagReader("runs/x/bag") as bag:
            js = bag.joint_states()          # JointStateSeries, (N, 6) arrays

    Args:
        path: bag directory (or ``.mcap`` file).
        recover: when the bag is damaged, read what the recovery path finds (see the
            module docstring) with a :class:`BagRecoveryWarning` instead of raising.

    Raises:
        BagReadError: on open, when the bag is missing, truncated or corrupt (and
            ``recover`` is False or nothing can be recovered); while reading, when a
            damaged record is met.
    """

    def __init__(self, path: str | Path, *, recover: bool = False) -> None:
        self.path = Path(path)
        self.recover = recover
        self.recovery: RecoveryReport | None = None
        """Set when the bag was read through the recovery path."""
        self._reader: AnyReader | None = None
        self._tmpdir: Path | None = None

    # ------------------------------------------------------------------ open / close
    def open(self) -> None:
        """Open the bag (recovering into a temporary copy if asked and needed).

        Raises:
            BagReadError: see the class docstring.
        """
        if self._reader is not None:
            raise BagReadError(self.path, "open() called twice")
        try:
            reader = _open_any_reader(self.path)
            if self.recover:
                self._verify(reader)
        except BagReadError as err:
            if not self.recover:
                raise
            reader = self._open_recovered(err)
        self._reader = reader

    def _verify(self, reader: AnyReader) -> None:
        """Read every record once (no deserialization) so damage shows up now."""
        try:
            for _ in reader.messages():
                pass
        except _DAMAGE_ERRORS as err:
            reader.close()
            raise BagReadError(self.path, f"damaged record ({type(err).__name__}: {err})") from err

    def _open_recovered(self, cause: BagReadError) -> AnyReader:
        self._tmpdir = Path(tempfile.mkdtemp(prefix="ur5_smfc-recovered-"))
        try:
            report = recover_bag(self.path, self._tmpdir / "bag")
            reader = _open_any_reader(report.output)
        except BaseException:
            self._remove_tmpdir()
            raise
        self.recovery = report
        warnings.warn(
            BagRecoveryWarning(f"{cause}; read through recovery instead: {report.describe()}"), stacklevel=3
        )
        return reader

    def _remove_tmpdir(self) -> None:
        if self._tmpdir is not None:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            self._tmpdir = None

    def close(self) -> None:
        """Close the bag (and remove a temporary recovered copy). Idempotent."""
        reader, self._reader = self._reader, None
        try:
            if reader is not None:
                reader.close()
        finally:
            self._remove_tmpdir()

    def __enter__(self) -> BagReader:
        """Open the bag (unless already opened with :meth:`open`)."""
        if self._reader is None:
            self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> Literal[False]:
        """Close the bag."""
        self.close()
        return False

    def _require(self) -> AnyReader:
        if self._reader is None:
            raise BagReadError(self.path, "the reader is not open (use `with BagReader(...)` or open())")
        return self._reader

    # ------------------------------------------------------------------ contents
    def topics(self) -> dict[str, TopicSummary]:
        """Topics of the bag with their message type and count, sorted by name."""
        reader = self._require()
        out: dict[str, TopicSummary] = {}
        for name, info in sorted(reader.topics.items()):
            hashes = {c.digest for c in info.connections if c.digest}
            profiles = tuple(
                q for c in info.connections if isinstance(c.ext, ConnectionExtRosbag2) for q in c.ext.offered_qos_profiles
            )
            out[name] = TopicSummary(
                name=name,
                msgtype=info.msgtype or "",
                count=int(info.msgcount),
                type_hash=hashes.pop() if len(hashes) == 1 else "",
                offered_qos_profiles=profiles,
            )
        return out

    @property
    def ros_distro(self) -> str | None:
        """The ``ros_distro`` the bag's metadata names (``jazzy`` for ours), or None."""
        distros = {getattr(r, "ros_distro", None) for r in self._require().readers}
        distros.discard(None)
        return distros.pop() if len(distros) == 1 else None

    @property
    def message_count(self) -> int:
        """Messages in the bag."""
        return int(self._require().message_count)

    def _connections(self, topics: Iterable[str] | None) -> list[Any]:
        reader = self._require()
        if topics is None:
            return list(reader.connections)
        if isinstance(topics, str):
            topics = [topics]
        wanted = list(topics)
        have = {c.topic for c in reader.connections}
        if missing := [t for t in wanted if t not in have]:
            raise BagReadError(self.path, f"topics {missing} are not in the bag; it has {sorted(have)}")
        return [c for c in reader.connections if c.topic in wanted]

    def raw_messages(self, topics: Iterable[str] | None = None) -> Iterator[RawBagMessage]:
        """Serialized messages of ``topics`` (all if None) in receive-time order.

        Raises:
            BagReadError: a requested topic is not in the bag, or a record is damaged.
        """
        reader = self._require()
        connections = self._connections(topics)
        if not connections:
            return
        try:
            for conn, timestamp, data in reader.messages(connections=connections):
                yield RawBagMessage(conn.topic, conn.msgtype, int(timestamp), bytes(data))
        except _DAMAGE_ERRORS as err:
            raise BagReadError(self._blame(), f"damaged record while reading ({type(err).__name__}: {err})") from err

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Deserialized messages of ``topics`` (all if None) in receive-time order.

        Messages are rosbags dataclasses built from the definitions stored in the bag
        (numeric arrays as numpy arrays).

        Raises:
            BagReadError: a requested topic is not in the bag, or a record is damaged.
        """
        reader = self._require()
        for raw in self.raw_messages(topics):
            try:
                message = reader.deserialize(raw.data, raw.msgtype)
            except _DAMAGE_ERRORS as err:
                raise BagReadError(
                    self._blame(),
                    f"message on {raw.topic} at {raw.log_time_ns} ns does not deserialize as {raw.msgtype}: {err}",
                ) from err
            yield BagMessage(raw.topic, raw.msgtype, raw.log_time_ns, message)

    def _blame(self) -> Path:
        if self.recovery is not None:
            return self.recovery.source
        if self.path.is_dir():
            files = _storage_files(self.path)
            if len(files) == 1:
                return files[0]
        return self.path

    def _typed(self, topic: str, *msgtypes: str) -> Iterator[BagMessage]:
        """The messages of ``topic``, after checking that its type is one of ``msgtypes``."""
        info = self.topics().get(topic)
        if info is None:
            raise BagReadError(self.path, f"topic {topic!r} is not in the bag; it has {sorted(self.topics())}")
        if info.msgtype not in msgtypes:
            raise BagReadError(
                self.path, f"topic {topic!r} has type {info.msgtype}, expected {' or '.join(msgtypes)}"
            )
        return self.messages([topic])

    # ------------------------------------------------------------------ extraction
    def _columns(self, topic: str, index: int, names: Sequence[str], joint_names: tuple[str, ...]) -> np.ndarray:
        position = {n: i for i, n in enumerate(names)}
        if missing := [j for j in joint_names if j not in position]:
            raise BagReadError(
                self.path, f"message {index} on {topic} lacks joints {missing} (it has {list(names)})"
            )
        return np.array([position[j] for j in joint_names], dtype=np.intp)

    def _field(
        self, values: Any, columns: np.ndarray, n_names: int, topic: str, index: int | str, what: str
    ) -> np.ndarray:
        array = np.asarray(values, dtype=float)
        if array.size == 0:
            return np.full(len(columns), np.nan)
        if array.shape != (n_names,):
            raise BagReadError(
                self.path, f"message {index} on {topic}: {what} has {array.size} values for {n_names} joint names"
            )
        return array[columns]

    def joint_states(
        self, topic: str = "/joint_states", joint_names: Sequence[str] = DEFAULT_JOINT_NAMES
    ) -> JointStateSeries:
        """sensor_msgs/JointState messages of ``topic`` as arrays in ``joint_names`` order.

        Joints a message carries beyond ``joint_names`` are ignored; an empty position,
        velocity or effort field gives a NaN row (the message says "not available").

        Raises:
            BagReadError: topic missing or of another type, a message lacks a joint, or a
                field's length differs from the number of names.
        """
        names = tuple(joint_names)
        rows: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]] = []
        for i, item in enumerate(self._typed(topic, "sensor_msgs/msg/JointState")):
            msg = item.message
            cols = self._columns(topic, i, msg.name, names)
            n = len(msg.name)
            rows.append(
                (
                    item.log_time_ns,
                    _stamp_ns(msg.header),
                    self._field(msg.position, cols, n, topic, i, "position"),
                    self._field(msg.velocity, cols, n, topic, i, "velocity"),
                    self._field(msg.effort, cols, n, topic, i, "effort"),
                )
            )
        log, stamp = _times(rows)
        return JointStateSeries(
            joint_names=names,
            log_time_ns=log,
            stamp_ns=stamp,
            stamp_s=stamp * 1e-9,
            position=_stack(rows, 2, len(names)),
            velocity=_stack(rows, 3, len(names)),
            effort=_stack(rows, 4, len(names)),
        )

    def poses(self, topic: str = "/tcp_pose") -> PoseSeries:
        """The stamped poses of ``topic`` as arrays (quaternions w first), one row per pose.

        ``topic`` is either geometry_msgs/PoseStamped (one pose per message) or nav_msgs/Path
        (a batch: one row per element of ``Path.poses``, in order, with that element's own
        header stamp and frame id; an element with an empty frame id takes the Path's).

        Raises:
            BagReadError: topic missing or of another type, or a Path message without poses.
        """
        log: list[int] = []
        stamp: list[int] = []
        pos: list[tuple[float, float, float]] = []
        quat: list[tuple[float, float, float, float]] = []
        frames: dict[str, None] = {}

        def add(log_time_ns: int, pose_stamped: Any, default_frame: str) -> None:
            p, q = pose_stamped.pose.position, pose_stamped.pose.orientation
            log.append(log_time_ns)
            stamp.append(_stamp_ns(pose_stamped.header))
            pos.append((p.x, p.y, p.z))
            quat.append((q.w, q.x, q.y, q.z))
            frames.setdefault(pose_stamped.header.frame_id or default_frame, None)

        for i, item in enumerate(self._typed(topic, "geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Path")):
            msg = item.message
            if item.msgtype == "nav_msgs/msg/Path":
                if len(msg.poses) == 0:
                    raise BagReadError(
                        self.path, f"message {i} on {topic} is a nav_msgs/msg/Path without poses (at least one needed)"
                    )
                for element in msg.poses:
                    add(item.log_time_ns, element, msg.header.frame_id)
            else:
                add(item.log_time_ns, msg, "")
        stamp_ns = np.array(stamp, dtype=np.int64)
        return PoseSeries(
            log_time_ns=np.array(log, dtype=np.int64),
            stamp_ns=stamp_ns,
            stamp_s=stamp_ns * 1e-9,
            position=np.array(pos, dtype=float).reshape(-1, 3),
            quaternion_wxyz=np.array(quat, dtype=float).reshape(-1, 4),
            frame_ids=tuple(frames),
        )

    def joint_trajectory_points(
        self, topic: str = "/joint_reference", joint_names: Sequence[str] = DEFAULT_JOINT_NAMES
    ) -> JointTrajectorySeries:
        """The points of the trajectory_msgs/JointTrajectory messages of ``topic`` as arrays.

        Every message carries N >= 1 points; each point gives one row, stamped
        ``header.stamp + time_from_start`` [ns] (see :class:`JointTrajectorySeries`).

        Raises:
            BagReadError: topic missing or of another type, a message without points, points
                whose time_from_start does not increase strictly, a missing joint, or a field
                whose length differs from the number of joint names.
        """
        names = tuple(joint_names)
        rows: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray, float, int, int]] = []
        for i, item in enumerate(self._typed(topic, "trajectory_msgs/msg/JointTrajectory")):
            msg = item.message
            n_points = len(msg.points)
            if n_points == 0:
                raise BagReadError(self.path, f"message {i} on {topic} has no points (at least one needed)")
            cols = self._columns(topic, i, msg.joint_names, names)
            n = len(msg.joint_names)
            header_ns = _stamp_ns(msg.header)
            previous_ns: int | None = None
            for j, point in enumerate(msg.points):
                offset_ns = _duration_ns(point.time_from_start)
                if previous_ns is not None and offset_ns <= previous_ns:
                    raise BagReadError(
                        self.path,
                        f"message {i} on {topic}: point {j} of {n_points} has time_from_start {offset_ns} ns, "
                        f"not after point {j - 1}'s {previous_ns} ns",
                    )
                previous_ns = offset_ns
                where = "" if n_points == 1 else f"point {j} of {n_points} "
                rows.append(
                    (
                        item.log_time_ns,
                        header_ns + offset_ns,
                        self._field(point.positions, cols, n, topic, i, f"{where}positions"),
                        self._field(point.velocities, cols, n, topic, i, f"{where}velocities"),
                        self._field(point.accelerations, cols, n, topic, i, f"{where}accelerations"),
                        _duration_s(point.time_from_start),
                        header_ns,
                        offset_ns,
                    )
                )
        log, stamp = _times(rows)
        return JointTrajectorySeries(
            joint_names=names,
            log_time_ns=log,
            stamp_ns=stamp,
            stamp_s=stamp * 1e-9,
            time_from_start_s=np.array([r[5] for r in rows], dtype=float),
            positions=_stack(rows, 2, len(names)),
            velocities=_stack(rows, 3, len(names)),
            accelerations=_stack(rows, 4, len(names)),
            header_stamp_ns=np.array([r[6] for r in rows], dtype=np.int64),
            time_from_start_ns=np.array([r[7] for r in rows], dtype=np.int64),
        )

    def diagnostics(self, topic: str = "/diagnostics") -> dict[str, DiagnosticStatusSeries]:
        """diagnostic_msgs/DiagnosticArray messages of ``topic``, grouped by status name.

        Raises:
            BagReadError: topic missing or of another type.
        """
        groups: dict[str, dict[str, list[Any]]] = {}
        for item in self._typed(topic, "diagnostic_msgs/msg/DiagnosticArray"):
            msg = item.message
            stamp = _stamp_ns(msg.header)
            for status in msg.status:
                g = groups.setdefault(
                    status.name, {"hw": [], "log": [], "stamp": [], "level": [], "message": [], "values": []}
                )
                if status.hardware_id not in g["hw"]:
                    g["hw"].append(status.hardware_id)
                g["log"].append(item.log_time_ns)
                g["stamp"].append(stamp)
                g["level"].append(int(status.level))
                g["message"].append(status.message)
                g["values"].append(tuple((kv.key, kv.value) for kv in status.values))
        out: dict[str, DiagnosticStatusSeries] = {}
        for name, g in groups.items():
            stamp_ns = np.array(g["stamp"], dtype=np.int64)
            out[name] = DiagnosticStatusSeries(
                name=name,
                hardware_id=tuple(g["hw"]),
                log_time_ns=np.array(g["log"], dtype=np.int64),
                stamp_ns=stamp_ns,
                stamp_s=stamp_ns * 1e-9,
                level=np.array(g["level"], dtype=np.uint8),
                message=tuple(g["message"]),
                values=tuple(g["values"]),
            )
        return out


def _times(rows: Sequence[tuple[Any, ...]]) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.array([r[0] for r in rows], dtype=np.int64),
        np.array([r[1] for r in rows], dtype=np.int64),
    )


def _stack(rows: Sequence[tuple[Any, ...]], index: int, width: int) -> np.ndarray:
    if not rows:
        return np.empty((0, width))
    return np.vstack([r[index] for r in rows])


# ---------------------------------------------------------------------- recovery
def _damaged_file(source: Path) -> Path:
    if source.is_dir():
        files = [f for f in _storage_files(source) if f.suffix == ".mcap" and f.is_file()]
        files = files or sorted(f for f in source.glob("*.mcap") if f.is_file())
        if len(files) != 1:
            raise BagReadError(
                source, f"recovery needs exactly one .mcap file in the bag directory, found {[f.name for f in files]}"
            )
        return files[0]
    if source.suffix == ".mcap" and source.is_file():
        return source
    raise BagReadError(source, "not a bag directory or an .mcap file: nothing to recover")


def recover_bag(source: str | Path, output: str | Path, *, visualization: bool = True) -> RecoveryReport:
    """Rewrite the intact part of a damaged bag into a new, complete bag directory.

    See the module docstring for what counts as intact. ``source`` is never modified. Each
    topic keeps the offered QoS profiles of its MCAP channel. With ``visualization``, a bag
    that holds a ``/robot_description`` (the recorder writes one at its start) gets what a
    killed recorder would have derived at its end (``/tf``, ``/tf_static``, the TCP markers),
    unless present.

    Args:
        source: the damaged bag directory (or its ``.mcap`` file).
        output: the bag directory to create (must not exist).
        visualization: add the derived topics (:func:`~ur5_smfc.bag.visualization.add_visualization`).

    Returns:
        What was found and written.

    Raises:
        BagReadError: no MCAP file, not an MCAP file, or a schema that does not parse.
        BagWriteError: ``output`` exists.
    """
    source = Path(source)
    output = Path(output)
    mcap_file = _damaged_file(source)
    scan = McapScan(mcap_file)
    handles: dict[int, Any] = {}
    by_key: dict[tuple[str, str], Any] = {}
    stores: dict[int, Typestore] = {}
    with mcap_file.open("rb") as f:
        writer = BagWriter(output, custom_data={"recovered_from": str(mcap_file.resolve())})
        writer.open()
        try:
            for record in scan.records(f):
                if isinstance(record, Channel):
                    if record.id in handles:
                        continue
                    schema = scan.schemas[record.schema_id]
                    key = (record.topic, schema.name)
                    if key not in by_key:
                        if schema.id not in stores:
                            stores[schema.id] = schema_typestore(schema, mcap_file)
                        by_key[key] = writer.add_connection(
                            record.topic, schema.name, typestore=stores[schema.id],
                            offered_qos_profiles=_channel_qos(record, mcap_file),
                        )
                    handles[record.id] = by_key[key]
                else:
                    writer.write(handles[record.channel_id], record.log_time, record.data)
            counts = writer.counts
            derived: dict[str, int] = {}
            if visualization and counts.get(ROBOT_DESCRIPTION_TOPIC):
                derived = add_visualization(writer).written
        except BagWriteError as err:
            raise BagReadError(mcap_file, f"recovered content cannot be rewritten: {err.reason}") from err
        finally:
            writer.close()
    return RecoveryReport(
        source=mcap_file,
        output=output,
        reason=scan.reason,
        file_bytes=scan.file_bytes,
        intact_bytes=scan.intact_bytes,
        chunks=scan.chunks,
        counts=counts,
        complete=scan.complete,
        derived=derived,
        left_out=tuple(scan.left_out),
    )


def _channel_qos(channel: Channel, path: Path) -> list[Qos]:
    """The offered QoS profiles in an MCAP channel's metadata (none if absent).

    Raises:
        BagReadError: the metadata is not a QoS list.
    """
    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        return parse_qos(text)
    except (ReaderError, KeyError, TypeError) as err:
        raise BagReadError(path, f"channel {channel.topic}: offered_qos_profiles do not parse: {err}") from err
