"""recover_bag against an independent reader of the file, at 50 random cuts and on damage.

The bag is written by the project's own :class:`BagWriter` as the recorder writes one: the
URDF first and flushed, connections added mid-stream (on discovery), two sequenced 1 kHz
streams, a flush every so often (the recorder's flush period) besides the chunks closed
when full. A SIGKILL leaves such a file cut at any byte after the last write; so do the 50
copies cut at offsets drawn with a fixed seed. For each, the messages held in complete
chunks are counted by :func:`complete_chunks`, a reader of MCAP records by opcode and
length written here for the purpose (no ``mcap`` package, nothing of
``ur5_smfc.bag.scan``), and recovery must return exactly those, in order, each stream
gapless from 0, and say what it left out. Damage a kill cannot make (a CRC mismatch, zeros
after a power loss, a damaged length) is left out with its count and the reason.
"""

from __future__ import annotations

import random
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ur5_smfc.bag.errors import BagRecoveryWarning
from ur5_smfc.bag.reader import BagReader, recover_bag
from ur5_smfc.bag.writer import BagWriter, jazzy_typestore

TS = jazzy_typestore()
T = TS.types
MAGIC = b"\x89MCAP0\r\n"
OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 0x04, 0x05, 0x06, 0x07
STREAMS = ("/joint_states", "/effort_command")
N = 1500  # messages a stream
CUTS = 50
SEED = 29


@dataclass(frozen=True)
class IndependentChunk:
    """A chunk record whose every byte is in the file, as read by :func:`complete_chunks`."""

    offset: int
    end: int
    crc_ok: bool
    messages: tuple[tuple[str, int, bytes], ...]  # (topic, log time [ns], data), in record order


def complete_chunks(data: bytes) -> list[IndependentChunk]:
    """The complete chunk records of MCAP bytes ``data`` (uncompressed chunks), in file order.

    Reads the records by opcode (1 byte) and length (8 bytes, little endian) from the magic
    on; a chunk is complete when its whole record is in ``data``; its CRC is checked with
    zlib over its records. Channels are taken from the chunks' channel records.
    """
    assert data[: len(MAGIC)] == MAGIC
    topics: dict[int, str] = {}
    chunks: list[IndependentChunk] = []
    offset = len(MAGIC)
    while offset + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, offset)
        end = offset + 9 + length
        if end > len(data):
            break
        if opcode == OP_CHUNK:
            body = data[offset + 9 : end]
            _start, _end, size, crc = struct.unpack_from("<QQQI", body, 0)
            (name_len,) = struct.unpack_from("<I", body, 28)
            assert body[32 : 32 + name_len] == b""  # the test's bags are uncompressed
            (records_len,) = struct.unpack_from("<Q", body, 32 + name_len)
            records = body[40 + name_len : 40 + name_len + records_len]
            assert len(records) == records_len == size
            messages = []
            at = 0
            while at < len(records):
                inner, inner_len = struct.unpack_from("<BQ", records, at)
                payload = records[at + 9 : at + 9 + inner_len]
                if inner == OP_CHANNEL:
                    channel_id, _schema, topic_len = struct.unpack_from("<HHI", payload, 0)
                    topics[channel_id] = payload[8 : 8 + topic_len].decode()
                elif inner == OP_MESSAGE:
                    channel_id, _seq, log_time, _pub = struct.unpack_from("<HIQQ", payload, 0)
                    messages.append((topics[channel_id], log_time, payload[22:]))
                at += 9 + inner_len
            chunks.append(IndependentChunk(offset, end, zlib.crc32(records) == crc, tuple(messages)))
        offset = end
    return chunks


def _data_end(data: bytes) -> int:
    """The byte after the DataEnd record (opcode 0x0f) of a finished MCAP file: where its
    data section is complete."""
    offset = len(MAGIC)
    while True:
        opcode, length = struct.unpack_from("<BQ", data, offset)
        offset += 9 + length
        if opcode == 0x0F:
            return offset


def _cut_record(data: bytes, cut: int) -> tuple[int, int] | None:
    """(offset, opcode) of the record that a cut at byte ``cut`` goes through (None when the
    cut falls between records)."""
    offset = len(MAGIC)
    while offset + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, offset)
        end = offset + 9 + length
        if offset < cut < end:
            return offset, opcode
        if end >= cut:
            return None
        offset = end
    return None


def _state(k: int) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=k), frame_id=""),
        name=["a"] * 6, position=np.full(6, float(k)), velocity=np.zeros(0), effort=np.zeros(0),
    )
    return bytes(TS.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def _sequence(data: bytes) -> int:
    return int(TS.deserialize_cdr(data, "sensor_msgs/msg/JointState").position[0])


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """The bytes of a finished recording of the two sequenced streams (see the module doc)."""
    path = tmp_path_factory.mktemp("recording") / "bag"
    rng = random.Random(SEED)
    with BagWriter(path, chunk_size_bytes=8192) as bag:
        urdf = bag.add_connection("/robot_description", "std_msgs/msg/String")
        bag.write(urdf, 0, bytes(TS.serialize_cdr(T["std_msgs/msg/String"](data="<robot/>" * 50), "std_msgs/msg/String")))
        bag.flush()
        connections: dict[str, Any] = {}
        for k in range(N):
            for i, topic in enumerate(STREAMS):
                if topic not in connections and k >= 40 * i:  # the second stream discovered later
                    connections[topic] = bag.add_connection(topic, "sensor_msgs/msg/JointState")
                if topic in connections:
                    bag.write(connections[topic], k * 1_000_000 + i, _state(k if i == 0 else k - 40))
            if rng.random() < 0.01:  # the recorder's flush period: chunks of every size
                bag.flush()
    return (path / "bag.mcap").read_bytes()


def _cut_copy(data: bytes, cut: int, where: Path) -> Path:
    """A killed recording's directory: the file cut at ``cut`` bytes, no metadata.yaml."""
    where.mkdir()
    (where / f"{where.name}.mcap").write_bytes(data[:cut])
    return where


def _recovered(out: Path) -> list[tuple[str, int, bytes]]:
    with BagReader(out) as reader:  # strict: the recovered bag is complete
        return [(m.topic, m.log_time_ns, m.data) for m in reader.raw_messages()]


def test_at_50_random_cuts_recovery_returns_exactly_the_complete_chunks_messages(
    recording: bytes, tmp_path: Path
) -> None:
    data = recording
    assert len(complete_chunks(data)) > 40  # many chunks: the cuts land between and inside them
    rng = random.Random(SEED)
    header_end = len(MAGIC) + 9 + struct.unpack_from("<Q", data, len(MAGIC) + 1)[0]
    cuts = sorted(rng.randrange(header_end, len(data)) for _ in range(CUTS))
    inside_a_chunk = 0
    for i, cut in enumerate(cuts):
        chunks = complete_chunks(data[:cut])
        assert all(c.crc_ok for c in chunks)
        expected = [m for c in chunks for m in c.messages]
        report = recover_bag(_cut_copy(data, cut, tmp_path / f"cut{i}"), tmp_path / f"out{i}", visualization=False)
        got = _recovered(tmp_path / f"out{i}")
        assert got == sorted(expected, key=lambda m: m[1]), f"cut at byte {cut}: {report.describe()}"
        counts = {t: sum(1 for m in expected if m[0] == t) for t in {m[0] for m in expected}}
        assert {t: n for t, n in report.counts.items() if n} == counts, report.describe()
        assert report.chunks == len(chunks) and report.complete == (cut >= _data_end(data))
        for topic in STREAMS:
            sequence = [_sequence(d) for t, _, d in got if t == topic]
            assert sequence == list(range(len(sequence))), f"cut at byte {cut}: {topic} has a gap"
        # the chunk the cut went through (its 9-byte framing whole) is named as left out
        through = _cut_record(data, cut)
        if through is not None and through[1] == OP_CHUNK and cut >= through[0] + 9:
            inside_a_chunk += 1
            (item,) = report.left_out
            assert item.offset == through[0] and "cut short" in item.why, report.describe()
            assert f"chunk at byte {through[0]}: cut short" in report.describe()
        else:
            assert report.left_out == (), report.describe()
    assert inside_a_chunk >= CUTS // 2  # most bytes of the file are inside chunk records


def test_the_description_lists_every_topic_so_the_recorders_own_messages_show(recording: bytes, tmp_path: Path) -> None:
    """The recorder's own messages (its /robot_description here) are recovered like any:
    the description's total counts them, and its listing says which topic holds what."""
    cut = len(recording) // 2
    report = recover_bag(_cut_copy(recording, cut, tmp_path / "cut"), tmp_path / "out", visualization=False)
    expected = [m for c in complete_chunks(recording[:cut]) for m in c.messages]
    assert report.messages == len(expected)
    assert report.counts["/robot_description"] == 1
    text = report.describe()
    assert f"recovered {len(expected)} messages (" in text
    for topic in ("/robot_description", *STREAMS):
        assert f"{topic} {report.counts[topic]}" in text


def test_a_chunk_whose_crc_fails_is_left_out_with_its_count_and_the_chunks_after_it_recovered(
    recording: bytes, tmp_path: Path
) -> None:
    chunks = complete_chunks(recording)
    victim = chunks[len(chunks) // 2]
    damaged = bytearray(recording)
    damaged[victim.end - 10] ^= 0xFF  # inside its last message's data
    assert not complete_chunks(bytes(damaged))[len(chunks) // 2].crc_ok
    bag = _cut_copy(bytes(damaged), len(damaged), tmp_path / "bad")
    report = recover_bag(bag, tmp_path / "out", visualization=False)
    expected = [m for c in chunks if c is not victim for m in c.messages]
    assert _recovered(tmp_path / "out") == sorted(expected, key=lambda m: m[1])
    (item,) = report.left_out
    assert item.offset == victim.offset and "CRC mismatch" in item.why
    per_topic = {t: sum(1 for m in victim.messages if m[0] == t) for t in {m[0] for m in victim.messages}}
    assert item.messages == per_topic and report.messages_left_out == len(victim.messages)
    assert f"{len(victim.messages)} messages left out" in report.describe()
    assert not report.complete and "1 of its chunks are damaged" in report.reason
    with pytest.warns(BagRecoveryWarning, match="CRC mismatch"):
        with BagReader(bag, recover=True) as reader:
            assert len(list(reader.raw_messages())) == len(expected)


def test_zeros_after_a_power_loss_end_the_scan_where_they_start(recording: bytes, tmp_path: Path) -> None:
    chunks = complete_chunks(recording)
    keep = chunks[10].end + 5  # the file system kept the size but not the data after
    zeroed = recording[:keep] + bytes(len(recording) - keep)
    report = recover_bag(_cut_copy(zeroed, len(zeroed), tmp_path / "zeros"), tmp_path / "out", visualization=False)
    assert report.messages == sum(len(c.messages) for c in complete_chunks(zeroed))
    assert report.intact_bytes <= keep  # the zeros are never counted as intact
    assert "zero bytes" in report.reason or "damaged record" in report.reason, report.reason


def test_a_chunk_whose_length_is_damaged_ends_the_scan_saying_why(recording: bytes, tmp_path: Path) -> None:
    chunks = complete_chunks(recording)
    victim = chunks[5]
    damaged = bytearray(recording)
    struct.pack_into("<Q", damaged, victim.offset + 1, victim.end - victim.offset - 9 - 3)  # 3 bytes short
    report = recover_bag(_cut_copy(bytes(damaged), len(damaged), tmp_path / "len"), tmp_path / "out",
                         visualization=False)
    assert report.messages == sum(len(c.messages) for c in chunks[:5])
    assert "length cannot be trusted" in report.reason and f"at byte {victim.offset}" in report.reason
