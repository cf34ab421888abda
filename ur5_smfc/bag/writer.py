"""Write rosbag2 bag directories (metadata.yaml version 9, storage ``mcap``) from CDR bytes.

:class:`BagWriter` writes the layout of ``ros2 bag record -s mcap`` on Jazzy: a directory
holding ``<dir name>.mcap`` and ``metadata.yaml``, every channel with its full message
definition (``ros2msg``, by default from the Jazzy typestore, :func:`jazzy_typestore`), its
type hash (RIHS01) and its publishers' offered QoS profiles, the metadata in rosbag2 Jazzy's
form (:func:`rosbag2_metadata`). rosbags' rosbag2 writer owns the rosbag2 side; the MCAP
file is written by the ``mcap`` package's writer, so that chunking is under control here.
A chunk is written, with its CRC, and flushed to the OS once it holds ``chunk_size_bytes``
(:data:`DEFAULT_CHUNK_SIZE_BYTES`, 64 KiB) and at each :meth:`BagWriter.flush`: a SIGKILL
loses at most the pending chunk. Only :meth:`BagWriter.close` writes the summary, the
footer and metadata.yaml.

See ``docs/bags.md`` (why not rosbags' own MCAP storage, crash safety).
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from importlib.metadata import version as _package_version
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapFileWriter
from rosbags.interfaces import Connection, ConnectionExtRosbag2, MessageDefinitionFormat, Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ur5_smfc.bag.errors import BagWriteError
from ur5_smfc.bag.qos import qos_yaml

__all__ = [
    "BagConnection",
    "BagWriter",
    "ChunkCompression",
    "DEFAULT_CHUNK_SIZE_BYTES",
    "MSGTYPE_PATTERN",
    "ROS_DISTRO",
    "jazzy_typestore",
    "rosbag2_metadata",
]

BagConnection = Connection
"""Handle of one (topic, message type) connection, returned by :meth:`BagWriter.add_connection`."""

ChunkCompression = Literal["none", "lz4", "zstd"]
"""Compression of MCAP chunks; ``none`` keeps the hot path cheapest."""

DEFAULT_CHUNK_SIZE_BYTES: int = 64 * 1024
"""Uncompressed payload [bytes] after which a chunk is closed and flushed to the OS."""

MSGTYPE_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*/(msg|srv|action)/[A-Z][A-Za-z0-9_]*$")
"""ROS 2 interface names as rosbag2 stores them, e.g. ``sensor_msgs/msg/JointState``."""

ROS_DISTRO = "jazzy"
"""``ros_distro`` of the bags written here: the message definitions are ROS 2 Jazzy's."""

_MESSAGE_RECORD_OVERHEAD_BYTES = 31  # opcode 1 + length 8 + channel 2 + sequence 4 + times 16
_NEVER = 2**62  # chunk size handed to mcap's writer: chunks are closed by this module only
_COMPRESSION = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}

_JAZZY: Typestore | None = None


_METADATA_KEYS = (  # rosbag2 Jazzy's order (rosbag2_storage/yaml.hpp)
    "version", "storage_identifier", "duration", "starting_time", "message_count", "topics_with_message_count",
    "compression_format", "compression_mode", "relative_file_paths", "files", "custom_data", "ros_distro",
)
_TOPIC_KEYS = ("name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash")
_QOS_KEYS = (
    "history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
    "liveliness_lease_duration", "avoid_ros_namespace_conventions",
)


_FILE_KEYS = ("path", "starting_time", "duration", "message_count")


def _ordered(mapping: Mapping[str, Any], keys: Sequence[str]) -> dict[str, Any]:
    """``mapping`` with ``keys`` first, in that order, then any others."""
    return {**{k: mapping[k] for k in keys if k in mapping}, **{k: v for k, v in mapping.items() if k not in keys}}


def rosbag2_metadata(info: Mapping[str, Any]) -> dict[str, Any]:
    """rosbag2_bagfile_information ``info`` (as rosbags writes it) the way rosbag2 Jazzy writes it.

    The keys in rosbag2's order, ``ros_distro`` :data:`ROS_DISTRO`, ``custom_data`` a mapping
    (rosbags writes null for none, which rosbag2's reader refuses); the values unchanged.
    """
    out: dict[str, Any] = {key: info[key] for key in _METADATA_KEYS if key in info}
    out["custom_data"] = dict(info.get("custom_data") or {})
    out["ros_distro"] = ROS_DISTRO
    topics = []
    for entry in info.get("topics_with_message_count") or []:
        meta = entry["topic_metadata"]
        ordered = {key: meta[key] for key in _TOPIC_KEYS if key in meta}
        profiles = meta.get("offered_qos_profiles") or []
        if isinstance(profiles, list):
            ordered["offered_qos_profiles"] = [
                {k: (_ordered(p[k], ("sec", "nsec")) if isinstance(p[k], Mapping) else p[k]) for k in _QOS_KEYS if k in p}
                for p in profiles
            ]
        topics.append({"topic_metadata": ordered, "message_count": entry["message_count"]})
    out["topics_with_message_count"] = topics
    out["files"] = [_ordered(f, _FILE_KEYS) for f in info.get("files") or []]
    return {key: out[key] for key in _METADATA_KEYS if key in out}


def _yaml_text(data: Mapping[str, Any]) -> str:
    return str(yaml.safe_dump(dict(data), sort_keys=False, default_flow_style=False))


def jazzy_typestore() -> Typestore:
    """Return the (shared, lazily built) rosbags typestore of ROS 2 Jazzy's interfaces."""
    global _JAZZY
    if _JAZZY is None:
        _JAZZY = get_typestore(Stores.ROS2_JAZZY)
        _register_built(_JAZZY, "tf2_msgs/msg/TFMessage")
    return _JAZZY


def _register_built(store: Typestore, msgtype: str) -> None:
    """Take ``msgtype``'s definition from the interface package the set-up built into this
    environment (``share/<package>/msg/<Name>.msg``, scripts/build_interfaces.sh), so the
    bags carry the real type's definition and hash; rosbags' own stays where it is absent.
    A definition that differs from rosbags' is refused by the typestore (a wrong build)."""
    package, _, name = msgtype.split("/")
    path = Path(sys.prefix) / "share" / package / "msg" / f"{name}.msg"
    if path.is_file():
        store.register(get_types_from_msg(path.read_text(), msgtype))


class _McapStorage:
    """rosbags storage plugin writing the ``.mcap`` file with the ``mcap`` package.

    Implements rosbags' ``StorageWriter`` protocol (``add_msgtype``, ``add_connection``,
    ``write``, ``close``, ``abort``) with chunk closing under this module's control.
    """

    def __init__(
        self,
        path: Path,
        compression: CompressionMode,
        *,
        chunk_size_bytes: int,
        chunk_compression: ChunkCompression,
    ) -> None:
        if compression != CompressionMode.NONE:
            raise WriterError("rosbag2 file/message compression is not supported; use chunk compression")
        self.path = path / f"{path.name}.mcap"
        self._file: IO[bytes] = self.path.open("xb")
        self._mcap = McapFileWriter(
            self._file,
            chunk_size=_NEVER,
            compression=_COMPRESSION[chunk_compression],
            enable_crcs=True,
        )
        library = f"ur5_smfc; rosbags-{_package_version('rosbags')}; mcap-{_package_version('mcap')}"
        self._mcap.start(profile="ros2", library=library)
        self._file.flush()
        self._chunk_size_bytes = chunk_size_bytes
        self._pending_bytes = 0
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[int, int] = {}
        self.bag_metadata: dict[str, Any] | None = None
        """The rosbag2 metadata written at :meth:`close` (rosbag2 Jazzy's form)."""

    def add_msgtype(self, connection: Connection) -> None:
        """Register the schema (message definition) of ``connection.msgtype``."""
        encoding = "ros2msg" if connection.msgdef.format == MessageDefinitionFormat.MSG else "ros2idl"
        self._schema_ids[connection.msgtype] = self._mcap.register_schema(
            name=connection.msgtype, encoding=encoding, data=connection.msgdef.data.encode()
        )

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Register an MCAP channel for ``connection`` (metadata as rosbag2 Jazzy writes it:
        the offered QoS profiles as a YAML string in its key order, and the type hash)."""
        del offered_qos_profiles  # rosbags' dump (keys sorted); rosbag2's order is written instead
        ext = connection.ext
        assert isinstance(ext, ConnectionExtRosbag2)
        profiles = [p for p in ext.offered_qos_profiles if isinstance(p, Qos)]
        self._channel_ids[connection.id] = self._mcap.register_channel(
            topic=connection.topic,
            message_encoding=ext.serialization_format,
            schema_id=self._schema_ids[connection.msgtype],
            metadata={"offered_qos_profiles": qos_yaml(profiles), "topic_type_hash": connection.digest},
        )

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Append one message to the pending chunk; close the chunk once it is full."""
        self._mcap.add_message(
            channel_id=self._channel_ids[connection.id],
            log_time=timestamp,
            data=data,  # type: ignore[arg-type]  # mcap writes any buffer
            publish_time=timestamp,
        )
        self._pending_bytes += len(data) + _MESSAGE_RECORD_OVERHEAD_BYTES
        if self._pending_bytes >= self._chunk_size_bytes:
            self.flush()

    def flush(self) -> None:
        """Close the pending chunk (if it holds messages) and hand the bytes to the OS."""
        self._mcap.flush()
        self._pending_bytes = 0

    def close(self, version: int, metadata: str) -> None:
        """Write the last chunk, the rosbag2 metadata record (rosbag2's form of rosbags'
        ``metadata``), summary and footer; fsync."""
        del version
        self.flush()
        self.bag_metadata = rosbag2_metadata(yaml.safe_load(metadata))
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _yaml_text(self.bag_metadata)})
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()

    def abort(self) -> None:
        """Close the file as it is (no summary): readable only through recovery."""
        self._file.close()


class _Rosbag2Writer(Writer):
    """rosbags' rosbag2 writer with the MCAP storage of this module."""

    def __init__(self, path: Path, storage_factory: Callable[[Path, CompressionMode], _McapStorage]) -> None:
        super().__init__(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.STORAGE_PLUGINS = {StoragePlugin.MCAP: storage_factory}  # type: ignore[misc,dict-item]


class BagWriter:
    """Writer of one rosbag2 MCAP bag directory from already-serialized CDR messages.

    Use as a context manager (or call :meth:`open` and :meth:`close`)::

        with BagWriter("out/bag") as bag:
            js = bag.add_connection("/joint_states", "sensor_msgs/msg/JointState")
            bag.write(js, receive_time_ns, cdr_bytes)

    Args:
        path: bag directory to create; it must not exist (its parent is created).
        chunk_size_bytes: uncompressed chunk payload [bytes] after which the chunk is
            written and flushed; at most this much is lost on SIGKILL (see module doc).
        compression: chunk compression, ``"none"`` (default), ``"lz4"`` or ``"zstd"``.
        custom_data: string key/value pairs stored in metadata.yaml's ``custom_data``.

    Raises:
        BagWriteError: ``path`` exists, or an argument is out of range.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
        compression: ChunkCompression = "none",
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        if isinstance(chunk_size_bytes, bool) or not isinstance(chunk_size_bytes, int) or chunk_size_bytes < 1:
            raise BagWriteError(self.path, f"chunk_size_bytes={chunk_size_bytes!r}: expected an int >= 1")
        if compression not in _COMPRESSION:
            raise BagWriteError(self.path, f"compression={compression!r}: expected one of {sorted(_COMPRESSION)}")
        self._check_absent()
        self.chunk_size_bytes = chunk_size_bytes
        self.compression: ChunkCompression = compression
        self._custom_data = dict(custom_data or {})
        self._writer: _Rosbag2Writer | None = None
        self._storage: _McapStorage | None = None
        self._connections: dict[tuple[str, str], Connection] = {}
        self._definitions: dict[tuple[int, str], tuple[str, str]] = {}
        self._closed = False

    def _check_absent(self) -> None:
        if self.path.exists():
            raise BagWriteError(
                self.path, "the directory exists already; bags are never overwritten, choose a new path"
            )

    def _make_storage(self, path: Path, compression: CompressionMode) -> _McapStorage:
        self._storage = _McapStorage(
            path, compression, chunk_size_bytes=self.chunk_size_bytes, chunk_compression=self.compression
        )
        return self._storage

    @property
    def is_open(self) -> bool:
        """Whether the bag is open for writing."""
        return self._writer is not None

    @property
    def mcap_path(self) -> Path:
        """Path of the ``.mcap`` storage file inside the bag directory."""
        return self.path / f"{self.path.name}.mcap"

    def open(self) -> None:
        """Create the bag directory and the MCAP file (header written and flushed).

        Raises:
            BagWriteError: already opened once, or the directory exists.
        """
        if self._writer is not None or self._closed:
            raise BagWriteError(self.path, "open() called twice; a BagWriter writes one bag")
        self._check_absent()
        writer = _Rosbag2Writer(self.path, self._make_storage)
        for key, value in self._custom_data.items():
            try:
                writer.set_custom_data(str(key), value)
            except WriterError as err:
                raise BagWriteError(self.path, f"custom_data[{key!r}]: {err}") from None
        try:
            writer.open()
        except (WriterError, OSError) as err:
            raise BagWriteError(self.path, str(err)) from err
        self._writer = writer

    def _require_open(self) -> _Rosbag2Writer:
        if self._writer is None:
            state = "closed" if self._closed else "not opened"
            raise BagWriteError(self.path, f"the writer is {state}")
        return self._writer

    def add_connection(
        self,
        topic: str,
        msgtype: str,
        *,
        typestore: Typestore | None = None,
        offered_qos_profiles: Sequence[Qos] = (),
    ) -> BagConnection:
        """Add the connection (topic, msgtype) and return its handle for :meth:`write`.

        Args:
            topic: fully qualified topic name, e.g. ``/joint_states``.
            msgtype: ROS 2 type name, e.g. ``sensor_msgs/msg/JointState``.
            typestore: where the message definition comes from (default: ROS 2 Jazzy).
            offered_qos_profiles: the QoS profile each publisher of the topic offered, as
                rosbag2 records them (metadata.yaml and the MCAP channel).

        Raises:
            BagWriteError: writer not open, malformed or unknown type, duplicate connection,
                or a profile that is not a rosbags ``Qos``.
        """
        writer = self._require_open()
        if not all(isinstance(p, Qos) for p in offered_qos_profiles):
            raise BagWriteError(self.path, f"offered_qos_profiles of {topic}: expected rosbags Qos profiles")
        if not isinstance(topic, str) or not topic.startswith("/") or topic.endswith("/") or "//" in topic:
            raise BagWriteError(self.path, f"topic {topic!r}: expected a fully qualified name like '/joint_states'")
        if not isinstance(msgtype, str) or not MSGTYPE_PATTERN.match(msgtype):
            raise BagWriteError(
                self.path, f"message type {msgtype!r}: expected 'package/msg/Type', e.g. 'sensor_msgs/msg/JointState'"
            )
        store = typestore if typestore is not None else jazzy_typestore()
        if msgtype not in store.fielddefs:
            which = "the ROS 2 Jazzy typestore" if typestore is None else "the given typestore"
            raise BagWriteError(self.path, f"unknown message type {msgtype!r}: not in {which}")
        if (topic, msgtype) in self._connections:
            raise BagWriteError(self.path, f"connection ({topic}, {msgtype}) added twice")
        try:
            msgdef, digest = self._definition(store, msgtype)
            connection = writer.add_connection(
                topic, msgtype, msgdef=msgdef, rihs01=digest, offered_qos_profiles=tuple(offered_qos_profiles)
            )
        except WriterError as err:
            raise BagWriteError(self.path, str(err)) from err
        self._connections[(topic, msgtype)] = connection
        return connection

    def _definition(self, store: Typestore, msgtype: str) -> tuple[str, str]:
        """(message definition, RIHS01 hash) of ``msgtype``, generated once per typestore and type."""
        key = (id(store), msgtype)
        if key not in self._definitions:
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            self._definitions[key] = (msgdef, store.hash_rihs01(msgtype))
        return self._definitions[key]

    def prepare(self, msgtype: str, *, typestore: Typestore | None = None) -> None:
        """Generate the definition of ``msgtype`` now, so that a later :meth:`add_connection`
        (on the first message of a topic) costs no more than registering the channel.

        Raises:
            BagWriteError: a malformed or unknown type.
        """
        store = typestore if typestore is not None else jazzy_typestore()
        if not isinstance(msgtype, str) or not MSGTYPE_PATTERN.match(msgtype) or msgtype not in store.fielddefs:
            raise BagWriteError(self.path, f"unknown message type {msgtype!r}")
        self._definition(store, msgtype)

    def connection(self, topic: str, msgtype: str) -> BagConnection | None:
        """The handle of connection (topic, msgtype), or None if it was not added."""
        return self._connections.get((topic, msgtype))

    def write(self, connection: BagConnection, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized CDR message received at ``timestamp_ns`` [ns].

        Args:
            connection: handle from :meth:`add_connection` of this writer.
            timestamp_ns: receive (log) time [ns], >= 0.
            data: the message serialized as CDR (with its 4-byte encapsulation header).

        Raises:
            BagWriteError: writer not open, foreign connection or negative timestamp.
        """
        writer = self._writer
        if writer is None:
            self._require_open()
            return
        if timestamp_ns < 0:
            raise BagWriteError(self.path, f"timestamp {timestamp_ns} ns is negative")
        try:
            writer.write(connection, timestamp_ns, data)
        except WriterError as err:
            raise BagWriteError(self.path, str(err)) from err

    def flush(self) -> None:
        """Close the pending chunk (if it holds messages) and flush it to the OS (no fsync)."""
        self._require_open()
        assert self._storage is not None
        self._storage.flush()

    @property
    def first_log_time_ns(self) -> int | None:
        """The earliest receive time [ns] written so far (None before the first message)."""
        writer = self._writer
        if writer is None or not any(writer.counts.values()):
            return None
        return int(writer.min_timestamp)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far per topic (all types of a topic summed)."""
        totals: dict[str, int] = {}
        writer = self._writer
        for (topic, _), connection in self._connections.items():
            count = writer.counts[connection.id] if writer is not None else connection.msgcount
            totals[topic] = totals.get(topic, 0) + count
        return totals

    def close(self) -> None:
        """Write the last chunk, the MCAP summary and footer, then metadata.yaml.

        Idempotent once closed.
        """
        writer = self._writer
        if writer is None:
            return
        counts = dict(writer.counts)
        try:
            writer.close()
            self._write_metadata_yaml()
        except BaseException:
            with suppress(Exception):
                writer.abort()
            raise
        finally:
            self._writer = None
            self._closed = True
            self._connections = {k: c._replace(msgcount=counts[c.id]) for k, c in self._connections.items()}

    def _write_metadata_yaml(self) -> None:
        """Replace rosbags' metadata.yaml by rosbag2 Jazzy's form of the same content."""
        assert self._storage is not None and self._storage.bag_metadata is not None
        meta = self.path / "metadata.yaml"
        tmp = meta.with_suffix(".yaml.tmp")
        tmp.write_text(_yaml_text({"rosbag2_bagfile_information": self._storage.bag_metadata}), "utf8")
        tmp.replace(meta)

    @property
    def metadata(self) -> dict[str, Any] | None:
        """The rosbag2_bagfile_information written by :meth:`close` (None before)."""
        return None if self._storage is None else self._storage.bag_metadata

    def __enter__(self) -> BagWriter:
        """Open the bag."""
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> Literal[False]:
        """Close the bag, also when leaving on an exception: what was written stays valid."""
        self.close()
        return False
