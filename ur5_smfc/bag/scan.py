"""A record-by-record scan of an MCAP file's intact prefix (no index, no footer needed).

The scan reads from the start: every record's framing is checked against the file size,
each chunk's CRC and decompressed size are verified. A chunk that fails them but whose
length leads to a well-formed record (or to the end of the file) is left out and the scan
goes on after it; its message count comes from the message indexes that follow it. The scan
stops at the first record that is truncated or whose framing is damaged (a DataEnd record
or the footer ends the scan of a complete file). Everything left out is listed
(:class:`LeftOutChunk`) with its message count where the file still tells it, and why. It serves the recovery of killed recordings (:func:`ur5_smfc.bag.reader.recover_bag`)
and the recorder's own read-back of what it wrote (:mod:`ur5_smfc.bag.visualization`):
``mcap``'s stream reader reads short records without complaint, hence the explicit checks.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Schema
from rosbags.typesys import TypesysError, get_types_from_idl, get_types_from_msg
from rosbags.typesys.store import Typestore

from ur5_smfc.bag.errors import BagReadError
from ur5_smfc.bag.writer import jazzy_typestore

__all__ = ["MCAP_MAGIC", "LeftOutChunk", "McapScan", "schema_typestore"]

MCAP_MAGIC = b"\x89MCAP0\r\n"
"""The 8 bytes that open (and close) every MCAP file."""

_RECORD_HEADER = struct.Struct("<BQ")
_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time (then the data)


# Opcodes of the MCAP specification; 0x00 is reserved (and is what a file holds where space
# was allocated but never written), 0x80 and above are private records, skipped.
_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
_MAX_RECORD_BYTES = 1 << 40  # a sanity bound on a record length read from a damaged file
_ORPHANS = "messages on channels declared only in a chunk left out before (topic and type unknown)"


class _Damage(Exception):
    """Internal: the scan met a truncated or damaged record."""


@dataclass
class LeftOutChunk:
    """A chunk of the file (or a run of messages) that a recovery could not take.

    Attributes:
        offset: byte offset of its record in the file.
        why: why its content cannot be trusted (a CRC mismatch, cut short, ...).
        messages: messages it held per channel topic, as the file's own message indexes
            (or, for a chunk cut short, its complete message records) tell; None where the
            file no longer says.
    """

    offset: int
    why: str
    messages: dict[str, int] | None = None

    @property
    def count(self) -> int | None:
        """Messages left out (None when unknown)."""
        return None if self.messages is None else sum(self.messages.values())

    def describe(self) -> str:
        """``chunk at byte N: <why>: M messages left out (/topic k, ...)``."""
        if self.messages is None:
            what = "its message count is unknown"
        else:
            listing = ", ".join(f"{t} {n}" for t, n in sorted(self.messages.items()))
            what = f"{self.count} messages left out" + (f" ({listing})" if listing else "")
        return f"chunk at byte {self.offset}: {self.why}: {what}"


def _iter_framed(data: bytes, what: str) -> Iterator[tuple[int, int, bytes]]:
    """(opcode, offset, body) of the records packed in ``data``, framing checked."""
    offset = 0
    size = len(data)
    while offset < size:
        if size - offset < _RECORD_HEADER.size:
            raise _Damage(f"{what}: truncated record header at byte {offset}")
        opcode, length = _RECORD_HEADER.unpack_from(data, offset)
        end = offset + _RECORD_HEADER.size + length
        if end > size:
            raise _Damage(f"{what}: record 0x{opcode:02x} at byte {offset} overruns its container")
        yield opcode, offset, data[offset + _RECORD_HEADER.size : end]
        offset = end


def _plausible_record(header: bytes) -> bool:
    """Whether the 9 bytes ``header`` read as the framing of an MCAP record."""
    if len(header) < _RECORD_HEADER.size:
        return False
    opcode, length = _RECORD_HEADER.unpack(header)
    return (opcode in _KNOWN_OPCODES or opcode >= 0x80) and length <= _MAX_RECORD_BYTES


def _partial_chunk_messages(body: bytes) -> dict[int, int] | None:
    """Channel id -> complete message records in the present part of a chunk cut short (None
    when its records are compressed, or its header is cut too)."""
    try:
        stream = ReadDataStream(BytesIO(body))
        stream.read8()
        stream.read8()
        stream.read8()
        stream.read4()
        compression = stream.read_prefixed_string()
        stream.read8()
    except (McapError, struct.error, UnicodeDecodeError, EOFError, ValueError):
        return None
    if compression != "":
        return None
    data, offset, counts = body[stream.count :], 0, {}
    while len(data) - offset >= _RECORD_HEADER.size + 2:
        opcode, length = _RECORD_HEADER.unpack_from(data, offset)
        start = offset + _RECORD_HEADER.size
        offset = start + length
        if offset > len(data):
            break
        if opcode == Opcode.MESSAGE and length >= 2:
            (channel_id,) = struct.unpack_from("<H", data, start)
            counts[channel_id] = counts.get(channel_id, 0) + 1
    return counts


def _message_index_count(body: bytes) -> tuple[int, int]:
    """(channel id, number of entries) of a MessageIndex record body."""
    channel_id, size = struct.unpack_from("<HI", body)
    if size % 16 or 6 + size != len(body):
        raise _Damage(f"message index of {len(body)} bytes declares {size} bytes of entries")
    return channel_id, size // 16


def _decode_chunk(body: bytes, offset: int) -> bytes:
    """The uncompressed records of a chunk record body, size and CRC checked."""
    stream = ReadDataStream(BytesIO(body))
    chunk = Chunk.read(stream)
    if stream.count != len(body):
        raise _Damage(f"chunk at byte {offset}: inner lengths disagree with the record length")
    if chunk.compression == "":
        raw = chunk.data
    elif chunk.compression == "lz4":
        import lz4.frame

        try:
            raw = lz4.frame.decompress(chunk.data)
        except RuntimeError as err:
            raise _Damage(f"chunk at byte {offset}: lz4 data does not decompress ({err})") from err
    elif chunk.compression == "zstd":
        import zstandard

        try:
            raw = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        except zstandard.ZstdError as err:
            raise _Damage(f"chunk at byte {offset}: zstd data does not decompress ({err})") from err
    else:
        raise _Damage(f"chunk at byte {offset}: unknown compression {chunk.compression!r}")
    if len(raw) != chunk.uncompressed_size:
        raise _Damage(f"chunk at byte {offset}: {len(raw)} bytes where {chunk.uncompressed_size} were declared")
    if chunk.uncompressed_crc and zlib.crc32(raw) != chunk.uncompressed_crc:
        raise _Damage(f"chunk at byte {offset}: CRC mismatch")
    return raw


class McapScan:
    """Scan of an MCAP file's intact prefix, collecting schemas, channels and messages.

    Args:
        path: the ``.mcap`` file (named in errors).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks = 0
        self.intact_bytes = 0
        self.file_bytes = 0
        self.complete = False
        self.reason = ""
        self.left_out: list[LeftOutChunk] = []
        """Chunks (and messages) the scan could not take, in file order."""
        self._offset = 0  # offset of the record being parsed

    def _topic(self, channel_id: int) -> str:
        channel = self.channels.get(channel_id)
        return channel.topic if channel is not None else f"channel {channel_id}"

    def _records(self, opcode: int, body: bytes, where: str) -> list[Channel | Message]:
        """Parse one schema, channel or message record; channels and messages are returned."""
        if opcode == Opcode.SCHEMA:
            schema = Schema.read(ReadDataStream(BytesIO(body)))
            self.schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            channel = Channel.read(ReadDataStream(BytesIO(body)))
            if channel.schema_id not in self.schemas:
                raise _Damage(f"{where}: channel {channel.topic} refers to undeclared schema {channel.schema_id}")
            self.channels[channel.id] = channel
            return [channel]
        elif opcode == Opcode.MESSAGE:
            if len(body) < 22:
                raise _Damage(f"{where}: message record of {len(body)} bytes")
            channel_id, sequence, log_time, publish_time = _MESSAGE_HEADER.unpack_from(body)
            message = Message(channel_id, log_time, body[_MESSAGE_HEADER.size :], publish_time, sequence)
            if message.channel_id not in self.channels:
                if self.left_out:  # declared, most likely, in a chunk left out before
                    self._orphan(message.channel_id)
                    return []
                raise _Damage(f"{where}: message on undeclared channel {message.channel_id}")
            return [message]
        return []

    def _orphan(self, channel_id: int) -> None:
        """Count a message whose channel was declared only in a chunk left out before."""
        key = f"channel {channel_id}"
        last = self.left_out[-1]
        if last.offset != self._offset or last.messages is None or not last.why.startswith(_ORPHANS):
            last = LeftOutChunk(self._offset, _ORPHANS, {})
            self.left_out.append(last)
        assert last.messages is not None
        last.messages[key] = last.messages.get(key, 0) + 1

    def records(self, f: BinaryIO) -> Iterator[Channel | Message]:
        """Yield the channels and messages of every intact record, in file order.

        Sets the outcome attributes (``reason``, ``intact_bytes``, ...) when exhausted.
        """
        self.file_bytes = f.seek(0, 2)
        f.seek(0)
        magic = f.read(len(MCAP_MAGIC))
        if self.file_bytes == 0:
            raise BagReadError(self.path, "the MCAP file is empty: nothing to recover")
        if magic != MCAP_MAGIC:
            raise BagReadError(self.path, "not an MCAP file (bad magic at byte 0): nothing to recover")
        offset = len(MCAP_MAGIC)
        self.intact_bytes = offset
        skipped: LeftOutChunk | None = None  # the chunk just left out: the message indexes after it are its
        while True:
            if offset == self.file_bytes:
                self.reason = "the file ends without MCAP footer"
                return
            header = f.read(_RECORD_HEADER.size)
            if len(header) < _RECORD_HEADER.size:
                self.reason = f"truncated record header at byte {offset}"
                return
            opcode, length = _RECORD_HEADER.unpack(header)
            if opcode == 0:
                self.reason = (
                    f"zero bytes at byte {offset} (opcode 0x00 is reserved: space allocated but never written, "
                    "as a power loss leaves it)"
                )
                return
            end = offset + _RECORD_HEADER.size + length
            if end > self.file_bytes:
                present = self.file_bytes - offset - _RECORD_HEADER.size
                self.reason = f"record 0x{opcode:02x} at byte {offset} is truncated ({present} of {length} bytes present)"
                if opcode == Opcode.CHUNK:
                    counts = _partial_chunk_messages(f.read(present))
                    self.left_out.append(LeftOutChunk(
                        offset, f"cut short ({present} of {length} bytes present): no CRC covers the message "
                        "records that are there", None if counts is None else {self._topic(c): n for c, n in counts.items()},
                    ))
                return
            body = f.read(length)
            self._offset = offset
            try:
                if opcode == Opcode.HEADER:
                    profile = Header.read(ReadDataStream(BytesIO(body))).profile
                    if profile != "ros2":
                        raise BagReadError(self.path, f"MCAP profile {profile!r} is not 'ros2'")
                    batch: list[Channel | Message] = []
                elif opcode == Opcode.CHUNK:
                    batch = []
                    try:
                        raw = _decode_chunk(body, offset)
                    except (_Damage, McapError, struct.error, UnicodeDecodeError, ValueError, zlib.error) as err:
                        following = f.read(_RECORD_HEADER.size)
                        f.seek(end)
                        if end < self.file_bytes and not _plausible_record(following):
                            raise _Damage(f"{err}; no record follows it, so its length cannot be trusted either")
                        skipped = LeftOutChunk(offset, f"integrity not established ({str(err).split(': ', 1)[-1]})")
                        self.left_out.append(skipped)
                        offset = end
                        self.intact_bytes = offset
                        continue
                    for inner_op, inner_off, inner in _iter_framed(raw, f"chunk at byte {offset}"):
                        batch += self._records(inner_op, inner, f"chunk at byte {offset}+{inner_off}")
                    self.chunks += 1
                    skipped = None
                elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
                    self.complete = not self.left_out
                    self.intact_bytes = self.file_bytes
                    self.reason = "the MCAP data section is complete" + (
                        "" if self.complete else f", but {len(self.left_out)} of its chunks are damaged"
                    )
                    return
                elif opcode == Opcode.MESSAGE_INDEX:
                    channel_id, count = _message_index_count(body)  # its framing checked too
                    batch = []
                    if skipped is None:
                        pass
                    elif skipped.messages is None:
                        skipped.messages = {self._topic(channel_id): count}
                    else:
                        topic = self._topic(channel_id)
                        skipped.messages[topic] = skipped.messages.get(topic, 0) + count
                else:
                    batch = self._records(opcode, body, f"record at byte {offset}")
            except (_Damage, McapError, struct.error, UnicodeDecodeError, ValueError, zlib.error) as err:
                self.reason = f"damaged record 0x{opcode:02x} at byte {offset}: {err}"
                return
            yield from batch  # a chunk's messages only once the whole chunk has checked out
            offset = end
            self.intact_bytes = offset


def schema_typestore(schema: Schema, path: Path) -> Typestore:
    """A typestore holding the type of ``schema`` from its own definition text."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.EMPTY)
    text = schema.data.decode()
    try:
        if schema.encoding == "ros2msg":
            store.register(get_types_from_msg(text, schema.name))
        elif schema.encoding == "ros2idl":
            sep = "=" * 80 + "\n"
            parts = [p.split("\n", 1)[1] for p in text.split(sep)[1:]] if text.startswith(sep) else [text]
            for idl in parts:
                store.register(get_types_from_idl(idl))
        else:
            return jazzy_typestore()
    except (TypesysError, IndexError) as err:
        raise BagReadError(path, f"schema {schema.name!r} does not parse: {err}") from err
    return store


