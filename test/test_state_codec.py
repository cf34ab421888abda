"""JointStateCodec (``ur5_smfc.nodes.state_codec``) against rclpy's serializer and the message path.

No DDS: only ``rclpy.serialization``. rclpy's serializer leaves CDR padding bytes
uninitialized and appends slack bytes after an effort command, so byte identity is checked
on the bytes rclpy's deserializer reads (found by flipping each byte of a serialized
message): the codec must write the same there and zeros elsewhere, and end where the
message ends. Every generator has a fixed seed.
"""

from __future__ import annotations

import itertools
import struct
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ur5_smfc.bag.cdr import CdrReader
from ur5_smfc.core.errors import InvalidCommandError
from ur5_smfc.core.robot import JOINT_NAMES
from ur5_smfc.nodes import state_codec
from ur5_smfc.nodes.conversions import (effort_command_message, effort_from_message, joint_state_arrays,
                                        joint_state_message, ns_to_stamp)
from ur5_smfc.nodes.state_codec import JointStateCodec, MalformedMessageError

NS = 1_000_000_000
MAX_STAMP_NS = (2**31 - 1) * NS + NS - 1
N = len(JOINT_NAMES)
CODEC = JointStateCodec()
OTHER_NAMES = (["a"], ["ab", "cde", "f"], ["ジョイント_1", "é", "joint_with_a_longer_name"],
               [f"j{'x' * i}" for i in range(12)])  # every alignment of the names' ends


# ---------------------------------------------------------------------- generators
def _values(rng: np.random.Generator, n: int) -> np.ndarray:
    """n finite float64 of one kind: ordinary, special (signed zeros, subnormals, extremes) or any bit pattern."""
    kind = rng.integers(3)
    if kind == 0:
        return rng.normal(scale=10.0 ** rng.integers(-3, 4), size=n)
    if kind == 1:
        special = np.array([0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, -1.1e-308, 1.7976931348623157e308,
                            -1.7976931348623157e308, 1e300, -3e307, 1.0, -1.0])
        return rng.choice(special, size=n) * rng.choice([1.0, rng.uniform(0.5, 1.0)])
    bits = rng.integers(0, 2**64, size=n, dtype=np.uint64, endpoint=False).view(np.float64)
    return np.where(np.isfinite(bits), bits, -0.0)


def _stamp(rng: np.random.Generator) -> int:
    """A stamp [ns]: 0, the largest, near 2**31 s, nanosec at its edges, or any."""
    sec = int(rng.choice([0, 2**31 - 1, 2**31 - int(rng.integers(1, 1000)), int(rng.integers(0, 2**31))]))
    nanosec = int(rng.choice([0, NS - 1, int(rng.integers(0, NS))]))
    return sec * NS + nanosec


def _frame(rng: np.random.Generator) -> str:
    """A frame_id of 0 to 9 characters, some of them beyond ASCII."""
    return "".join(rng.choice(list("base_linkäß日"), size=int(rng.integers(0, 10))))


def _state_msg(rng: np.random.Generator, names: list[str], n_values: tuple[int, int, int] | None = None,
               frame: str = "") -> JointState:
    """A JointState with random stamp and values: ``n_values`` (positions, velocities, efforts),
    one a name by default."""
    msg = JointState(name=names)
    msg.header.stamp = ns_to_stamp(_stamp(rng))
    msg.header.frame_id = frame
    counts = n_values or (len(names),) * 3
    msg.position, msg.velocity, msg.effort = (_values(rng, k).tolist() for k in counts)
    return msg


# ---------------------------------------------------------------------- oracles
def _significant(data: bytes, msgtype: type) -> np.ndarray:
    """Which bytes of a serialized message rclpy's deserializer reads: flipping any other
    (padding, encapsulation options, trailing slack) leaves the message it gives unchanged."""
    reference = deserialize_message(data, msgtype)
    out = np.zeros(len(data), dtype=bool)
    for i in range(len(data)):
        flipped = bytearray(data)
        flipped[i] ^= 0xFF
        try:
            out[i] = deserialize_message(bytes(flipped), msgtype) != reference
        except RuntimeError:  # rclpy's RMWError
            out[i] = True
    return out


def _assert_same_bytes(ours: bytes, theirs: bytes, significant: np.ndarray) -> None:
    """``ours`` equals rclpy's ``theirs`` where rclpy's deserializer reads, is zero elsewhere, and
    ends where rclpy's read ends (what follows in ``theirs`` is slack)."""
    assert len(ours) <= len(theirs) and not significant[len(ours):].any()
    a, b, sig = np.frombuffer(ours, np.uint8), np.frombuffer(theirs, np.uint8)[: len(ours)], significant[: len(ours)]
    assert np.array_equal(a[sig], b[sig]), f"differs at bytes {np.flatnonzero(sig & (a != b)).tolist()}"
    assert not a[~sig].any(), "padding not zero"


def _strict(data: bytes) -> bool:
    """Whether bytes rclpy reads as a JointState are also strict CDR: little-endian (any option
    bytes) and every string NUL-terminated UTF-8 without another NUL (rclpy cuts a string at
    its first NUL and replaces bad UTF-8). Read with the bag's own CdrReader."""
    if data[:2] != b"\x00\x01":
        return False
    reader = CdrReader(b"\x00\x01\x00\x00" + data[4:])

    def string_ok() -> bool:
        text = reader.string()
        return reader.data[reader.offset - 1] == 0 and "\x00" not in text

    try:
        reader.time_ns()
        ok = string_ok()
        for _ in range(reader.uint32()):
            ok = string_ok() and ok
        for _ in range(3):
            reader.float64_array(reader.uint32())
    except ValueError:
        return False
    return ok


def _reference(data: bytes, read: Callable[[JointState], tuple]) -> tuple[str, Any]:
    """The verdict on ``data`` of rclpy's deserializer and the message path ``read``, with the
    codec's extra checks: ("malformed", None), ("invalid", the message path's error),
    ("bad value", None) for non-finite values or a bad stamp, or ("valid", the result)."""
    try:
        msg = deserialize_message(data, JointState)
    except RuntimeError:  # rclpy's RMWError
        return "malformed", None
    if not _strict(data):
        return "malformed", None
    try:
        result = read(msg)
    except InvalidCommandError as err:
        return "invalid", str(err)
    stamp = msg.header.stamp
    if stamp.sec < 0 or stamp.nanosec >= NS or not all(np.isfinite(a).all() for a in result[1:]):
        return "bad value", None
    return "valid", result


def _outcome(decode: Callable[[bytes], tuple], data: bytes) -> tuple[str, Any]:
    """The codec's verdict, in the terms of :func:`_reference`."""
    try:
        result = decode(data)
    except MalformedMessageError as err:
        # a field's offset lies in the data, or past its end by less than an alignment (8 bytes)
        assert f"at byte {err.offset}" in str(err) and 0 <= err.offset < len(data) + 8, str(err)
        return "malformed", None
    except InvalidCommandError as err:
        return "invalid", str(err)
    return "valid", result


def _agrees(expected: tuple[str, Any], got: tuple[str, Any]) -> bool:
    """Whether the codec's verdict ``got`` is the one :func:`_reference` ``expected``: the same
    result, MalformedMessageError for malformed bytes, the message path's very error, and
    InvalidCommandError for bad values."""
    if expected[0] == "valid":
        return got[0] == "valid" and _same(got[1], expected[1])
    if expected[0] in ("malformed", "invalid"):
        return got == expected
    return got[0] == "invalid"


def _same(a: tuple, b: tuple) -> bool:
    """Equal stamps and bit-identical float64 arrays."""
    return a[0] == b[0] and len(a) == len(b) and all(
        x.dtype == np.float64 and x.shape == y.shape and x.tobytes() == y.tobytes() for x, y in zip(a[1:], b[1:]))


# ---------------------------------------------------------------------- 1. byte identity
def test_encoders_write_the_bytes_rclpy_serializes() -> None:
    rng = np.random.default_rng(1)
    cases = 0
    for names in (list(JOINT_NAMES), *OTHER_NAMES):
        codec = JointStateCodec(names)
        n = len(names)
        ones = np.full(n, 1.5)
        state_sig = _significant(serialize_message(joint_state_message(1, ones, ones, ones, names)), JointState)
        effort_sig = _significant(serialize_message(effort_command_message(1, ones, names)), JointState)
        for _ in range(3000 if n == N else 150):
            stamp, q, qd, effort = _stamp(rng), _values(rng, n), _values(rng, n), _values(rng, n)
            ours = codec.encode_state(stamp, q, qd, effort)
            _assert_same_bytes(ours, serialize_message(joint_state_message(stamp, q, qd, effort, names)), state_sig)
            ours = codec.encode_effort(stamp, effort)
            _assert_same_bytes(ours, serialize_message(effort_command_message(stamp, effort, names)), effort_sig)
            cases += 2
    for stamp in [0, MAX_STAMP_NS, *(_stamp(rng) for _ in range(3000))]:
        ours = CODEC.encode_clock(stamp)
        assert ours == serialize_message(Clock(clock=ns_to_stamp(stamp)))
        assert CODEC.decode_clock(ours) == stamp
        cases += 1
    assert cases > 9000


def test_encoded_messages_read_back_through_rclpy() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        stamp, q, qd, effort = _stamp(rng), _values(rng, N), _values(rng, N), _values(rng, N)
        msg = deserialize_message(CODEC.encode_state(stamp, q, qd, effort), JointState)
        assert msg.header.frame_id == "" and list(msg.name) == list(JOINT_NAMES)
        assert _same(joint_state_arrays(msg), (stamp, q, qd))
        assert np.asarray(msg.effort).tobytes() == effort.tobytes()
        assert _same(effort_from_message(deserialize_message(CODEC.encode_effort(stamp, effort), JointState)),
                     (stamp, effort))


# ---------------------------------------------------------------------- 2. round trips
def test_decoders_match_the_message_path_in_every_joint_order(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    general = []
    parse = state_codec._parse_joint_state
    monkeypatch.setattr(state_codec, "_parse_joint_state", lambda data: general.append(1) or parse(data))
    for order in itertools.permutations(JOINT_NAMES):
        frame = _frame(rng) if rng.random() < 0.7 else ""
        msg = _state_msg(rng, list(order), frame=frame)
        data = serialize_message(msg)
        before = len(general)
        assert _same(CODEC.decode_state(data), joint_state_arrays(msg))
        assert _same(CODEC.decode_effort(data), effort_from_message(msg))
        assert _same(CODEC.decode_state(memoryview(data)), joint_state_arrays(msg))
        fast = order == JOINT_NAMES and frame == ""
        assert len(general) == before + (1 if fast else 3)  # an effort decoder reads a joint state in general
    # no names: the values are in the codec's order
    msg = _state_msg(rng, [], (N, N, 0))
    assert _same(CODEC.decode_state(serialize_message(msg)), joint_state_arrays(msg))
    msg = _state_msg(rng, [], (0, 0, N))
    assert _same(CODEC.decode_effort(serialize_message(msg)), effort_from_message(msg))


def test_fast_and_general_paths_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(4)
    general = []
    parse = state_codec._parse_joint_state
    monkeypatch.setattr(state_codec, "_parse_joint_state", lambda data: general.append(1) or parse(data))
    for _ in range(500):
        stamp, q, qd, effort = _stamp(rng), _values(rng, N), _values(rng, N), _values(rng, N)
        fast_state = CODEC.encode_state(stamp, q, qd, effort)
        fast_effort = CODEC.encode_effort(stamp, effort)
        from_rclpy = serialize_message(joint_state_message(stamp, q, qd, effort))  # garbage in its padding
        msg = joint_state_message(stamp, q, qd, effort)
        msg.header.frame_id = _frame(rng) or "base"
        framed = serialize_message(msg)
        assert _same(CODEC.decode_state(fast_state), (stamp, q, qd))
        assert _same(CODEC.decode_state(from_rclpy), (stamp, q, qd))
        assert _same(CODEC.decode_effort(fast_effort), (stamp, effort))
        assert not general
        assert _same(CODEC.decode_state(framed), (stamp, q, qd))
        assert _same(CODEC.decode_effort(framed), (stamp, effort))
        # rclpy's effort command ends with slack bytes: read by the general path, as trailing bytes
        assert _same(CODEC.decode_effort(serialize_message(effort_command_message(stamp, effort))), (stamp, effort))
        assert _same(CODEC.decode_state(fast_state + b"trailing"), (stamp, q, qd))
        assert len(general) == 4
        general.clear()


def test_decoders_give_the_message_paths_errors() -> None:
    rng = np.random.default_rng(5)
    names = list(JOINT_NAMES)
    cases = [
        (names, (N, 0, N)), ([], (N, 0, 0)), (names, (N - 1, N, N)), ([], (N + 1, N, N)),
        (names[:5], (5, 5, 5)), (names[:5] + ["gripper_joint"], (N, N, N)), (names[:5] + names[:1], (N, N, N)),
        (names + ["extra"], (7, 7, 7)), (names[::-1], (N, N - 1, N)), (names, (N, N, N - 1)),
    ]
    for msg_names, counts in cases:
        data = serialize_message(_state_msg(rng, msg_names, counts))
        verdicts = set()
        for decode, read in ((CODEC.decode_state, joint_state_arrays), (CODEC.decode_effort, effort_from_message)):
            expected = _reference(data, read)
            assert _agrees(expected, _outcome(decode, data)), (msg_names, counts, expected)
            verdicts.add(expected[0])
        assert "invalid" in verdicts


# ---------------------------------------------------------------------- 3. malformed
def _count_fields(data: bytes) -> list[int]:
    """Offsets of the uint32 lengths and counts of a JointState (frame_id, names, name lengths, sequences)."""
    reader = CdrReader(data)
    reader.time_ns()
    offsets = []

    def uint32() -> int:
        value = reader.uint32()
        offsets.append(reader.offset - 4)
        return value

    def skip_string() -> None:
        length = uint32()
        reader.offset += length

    skip_string()
    for _ in range(uint32()):
        skip_string()
    for _ in range(3):
        reader.float64_array(uint32())
    return offsets


def _mutations(rng: np.random.Generator, total: int) -> list[tuple[str, bytes, bool]]:
    """(kind, bytes, whether an effort command) of ``total`` messages made from valid ones."""
    names = list(JOINT_NAMES)
    states = [CODEC.encode_state(_stamp(rng), _values(rng, N), _values(rng, N), _values(rng, N)),
              serialize_message(_state_msg(rng, names)),
              serialize_message(_state_msg(rng, list(rng.permutation(names)), frame=_frame(rng) or "world"))]
    efforts = [CODEC.encode_effort(_stamp(rng), _values(rng, N)), serialize_message(_state_msg(rng, names, (0, 0, N)))]
    bases = [(d, False) for d in states] + [(d, True) for d in efforts]
    out: list[tuple[str, bytes, bool]] = []
    for data, effort in bases:
        out += [("truncated", data[:k], effort) for k in range(len(data))]
        for offset in _count_fields(data):
            (value,) = struct.unpack_from("<I", data, offset)
            for bad in (0, value - 1, value + 1, 2**31 - 1, 2**31, 2**32 - 1, len(data)):
                out.append(("count", data[:offset] + struct.pack("<I", bad % 2**32) + data[offset + 4 :], effort))
        for header in (b"\x00\x00\x00\x00", b"\x01\x01\x00\x00", b"\x00\x02\x00\x00", b"\x00\x01\x00\x03",
                       b"\x00\x01\x01\x00", bytes(rng.integers(0, 256, 4, dtype=np.uint8))):
            out.append(("header", header + data[4:], effort))
        out.append(("header", data[4:], effort))
        for sec, nanosec in ((-1, 0), (-(2**31), 5), (0, NS), (7, 2**32 - 1), (2**31 - 1, NS - 1)):
            out.append(("stamp", data[:4] + struct.pack("<iI", sec, nanosec) + data[12:], effort))
    bad_names = [names[:5], names[:5] + ["gripper_joint"], names[:5] + ["shoulder_pan_joinT"], names[:5] + names[4:5],
                 names + ["extra"], [], ["shoulder_pan_joint"] * 6, list(reversed(names[1:])) + ["bad\x7f"]]
    while len(out) < total // 2:
        msg_names = bad_names[rng.integers(len(bad_names))] if rng.random() < 0.4 else list(rng.permutation(names))
        counts = [len(msg_names) if msg_names else N] * 3
        if rng.random() < 0.5:
            counts[rng.integers(3)] = int(rng.choice([0, N - 1, N + 1]))
        msg = _state_msg(rng, msg_names, tuple(counts), frame=_frame(rng))
        for field in (msg.position, msg.velocity, msg.effort):
            if len(field) and rng.random() < 0.3:
                field[rng.integers(len(field))] = float(rng.choice([np.nan, np.inf, -np.inf]))
        out.append(("message", serialize_message(msg), bool(rng.random() < 0.3)))
    while len(out) < total:
        data, effort = bases[rng.integers(len(bases))]
        flipped = bytearray(data)
        for at in rng.integers(0, len(data), size=int(rng.integers(1, 4))):
            flipped[at] ^= int(rng.integers(1, 256))
        out.append(("flip", bytes(flipped), effort))
    return out


def test_malformed_and_invalid_messages_are_rejected() -> None:
    rng = np.random.default_rng(6)
    mutations = _mutations(rng, 10_000)
    assert len(mutations) == 10_000
    invalid = rejected = valid = 0
    failures = []
    for kind, data, effort in mutations:
        decode, read = ((CODEC.decode_effort, effort_from_message) if effort
                        else (CODEC.decode_state, joint_state_arrays))
        expected, got = _reference(data, read), _outcome(decode, data)
        valid += expected[0] == "valid"
        invalid += expected[0] != "valid"
        rejected += expected[0] != "valid" and got[0] != "valid"
        if not _agrees(expected, got):
            failures.append((kind, data.hex(), expected, got))
    print(f"\n{len(mutations)} mutated messages: {invalid} invalid, all rejected; "
          f"{valid} still valid, decoded as rclpy")
    assert not failures, f"{len(failures)} failures, first: {failures[:3]}"
    assert rejected == invalid > 5000 and valid > 100


def test_malformed_errors_name_the_field_and_offset() -> None:
    data = CODEC.encode_state(3, np.zeros(N), np.zeros(N), np.zeros(N))
    cases = [
        (b"", "encapsulation header", 0),
        (b"\x00\x00\x00\x00" + data[4:], "encapsulation header", 0),
        (data[:10], "header.stamp", 4),
        (data[:14], "header.frame_id length", 12),
        (data[:16], "header.frame_id", 16),
        (data[:12] + struct.pack("<I", 2**31) + data[16:], "header.frame_id", 16),
        (data[:16] + b"x" + data[17:], "header.frame_id", 16),
        (data[:20] + struct.pack("<I", 2**31) + data[24:], "name count", 20),
        (data[:28] + b"\x00" + data[29:], "name[0]", 28),
        (data[:28] + b"\xff" + data[29:], "name[0]", 28),
        (data[:148] + struct.pack("<I", 2**32 - 1) + data[152:], "position count", 148),
        (data[:260] + struct.pack("<I", 7) + data[264:], "effort count", 260),
        (data[:300], "effort count", 260),
        (data[:312], "effort", 268),
    ]
    for bad, field, offset in cases:
        with pytest.raises(MalformedMessageError) as info:
            CODEC.decode_state(bad)
        assert (info.value.field, info.value.offset, info.value.msgtype) == (field, offset, "sensor_msgs/JointState")
        assert str(info.value).startswith(f"malformed sensor_msgs/JointState: {field} at byte {offset}: ")
    for bad in (b"", b"\x00\x01\x00\x00" + bytes(7), b"\x00\x00\x00\x00" + bytes(8)):
        with pytest.raises(MalformedMessageError, match="rosgraph_msgs/Clock"):
            CODEC.decode_clock(bad)
    assert CODEC.decode_clock(CODEC.encode_clock(5) + b"slack") == 5  # trailing bytes, as rclpy
    for sec, nanosec, words in ((-1, 0, "clock.sec = -1 is negative"), (0, NS, "clock.nanosec = 1000000000")):
        with pytest.raises(InvalidCommandError, match=words):
            CODEC.decode_clock(b"\x00\x01\x00\x00" + struct.pack("<iI", sec, nanosec))


def test_non_finite_values_are_rejected_naming_the_joints() -> None:
    q = np.zeros(N)
    bad = q.copy()
    bad[[1, 4]] = np.nan, -np.inf
    for field, decode, msg in (("position", CODEC.decode_state, joint_state_message(1, bad, q, q)),
                               ("velocity", CODEC.decode_state, joint_state_message(1, q, bad, q)),
                               ("effort", CODEC.decode_effort, effort_command_message(1, bad))):
        fast = serialize_message(msg)[: 316 if decode == CODEC.decode_state else 212]  # no slack: the fast path
        msg.header.frame_id = "base"
        for data in (fast, serialize_message(msg)):
            with pytest.raises(InvalidCommandError, match=rf"^{field} has non-finite values at joints \[1, 4\]$"):
                decode(data)
    assert _same(CODEC.decode_state(serialize_message(joint_state_message(1, q, q, bad))), (1, q, q))  # effort not read


# ---------------------------------------------------------------------- 4. encoder input
@pytest.mark.parametrize("values", [np.zeros(N - 1), np.zeros(N + 1), np.zeros((2, 3)), 0.0, [], ["a"] * N])
def test_encoders_refuse_arrays_not_of_one_value_a_joint(values: Any) -> None:
    good = np.zeros(N)
    with pytest.raises(ValueError):
        CODEC.encode_state(0, values, good, good)
    with pytest.raises(ValueError):
        CODEC.encode_state(0, good, good, values)
    with pytest.raises(ValueError):
        CODEC.encode_effort(0, values)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_encoders_refuse_non_finite_values(value: float) -> None:
    good, bad = np.zeros(N), np.zeros(N)
    bad[2] = value
    for args, field in (((bad, good, good), "q"), ((good, bad, good), "qd"), ((good, good, bad), "effort")):
        with pytest.raises(ValueError, match=rf"^{field} has non-finite values at joints \[2\]"):
            CODEC.encode_state(0, *args)
    with pytest.raises(ValueError, match=r"^tau has non-finite values at joints \[2\]"):
        CODEC.encode_effort(0, bad)


def test_encoders_refuse_stamps_outside_the_time_range_and_accept_lists_and_numpy_ints() -> None:
    good = np.zeros(N)
    for stamp in (-1, -NS, MAX_STAMP_NS + 1):
        for encode in (lambda s: CODEC.encode_state(s, good, good, good), lambda s: CODEC.encode_effort(s, good),
                       CODEC.encode_clock):
            with pytest.raises(ValueError, match="outside"):
                encode(stamp)
    for stamp in (1.0, "1", None):
        with pytest.raises(TypeError):
            CODEC.encode_clock(stamp)
    assert CODEC.encode_state(np.int64(7), [0.0] * N, good, good) == CODEC.encode_state(7, good, good, good)
    assert CODEC.encode_clock(MAX_STAMP_NS) == b"\x00\x01\x00\x00" + struct.pack("<iI", 2**31 - 1, NS - 1)


def test_codec_refuses_bad_joint_names() -> None:
    for names, error in (([], ValueError), (["a", "b", "a"], ValueError), (["a\x00b"], ValueError),
                         ([1, 2], TypeError)):
        with pytest.raises(error):
            JointStateCodec(names)
    assert JointStateCodec().names == JOINT_NAMES


# ---------------------------------------------------------------------- 5. timing
def test_timing_against_rclpy() -> None:
    """Prints the cost of each call [us] (best of 3 runs of 2000); asserts nothing about it."""
    rng = np.random.default_rng(7)
    q, qd, effort = rng.normal(size=N), rng.normal(size=N), rng.normal(size=N)
    stamp = 1_700_000_000_123_456_789
    state_msg, command_msg = JointState(name=list(JOINT_NAMES)), JointState(name=list(JOINT_NAMES))
    state, command, clock = (serialize_message(joint_state_message(stamp, q, qd, effort)),
                             CODEC.encode_effort(stamp, effort), CODEC.encode_clock(stamp))

    def cost_us(call: Callable[[], object]) -> float:
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(2000):
                call()
            best = min(best, (time.perf_counter() - t0) / 2000)
        return best * 1e6

    rows = [
        ("encode_state", lambda: CODEC.encode_state(stamp, q, qd, effort),
         lambda: serialize_message(joint_state_message(stamp, q, qd, effort, out=state_msg))),
        ("decode_state", lambda: CODEC.decode_state(state),
         lambda: joint_state_arrays(deserialize_message(state, JointState))),
        ("encode_effort", lambda: CODEC.encode_effort(stamp, effort),
         lambda: serialize_message(effort_command_message(stamp, effort, out=command_msg))),
        ("decode_effort", lambda: CODEC.decode_effort(command),
         lambda: effort_from_message(deserialize_message(command, JointState))),
        ("encode_clock", lambda: CODEC.encode_clock(stamp), lambda: serialize_message(Clock(clock=ns_to_stamp(stamp)))),
        ("decode_clock", lambda: CODEC.decode_clock(clock), lambda: deserialize_message(clock, Clock)),
    ]
    print("\ncall            codec [us]   rclpy message path [us]")
    for name, ours, theirs in rows:
        print(f"{name:15s} {cost_us(ours):10.2f}   {cost_us(theirs):10.2f}")
