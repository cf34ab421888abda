"""Fixed-layout CDR codecs of the 1 kHz topics, on bytes (no rclpy message objects).

The hardware's ``joint_states`` and the controller's ``effort_command`` (both
sensor_msgs/JointState) and the lockstep ``/clock`` (rosgraph_msgs/Clock) travel as the
serialized bytes rclpy's raw subscriptions deliver and ``Publisher.publish(bytes)`` sends.
Once the joint names are known, a JointState's layout is fixed: :class:`JointStateCodec`
builds it once (a template) and then only writes or reads the stamp and the doubles at
known offsets: about 1 us a joint state encoded or decoded, against 5 us for rclpy's
``serialize_message`` of a reused message object and 10 us for ``deserialize_message``
and ``joint_state_arrays`` (``test_state_codec`` prints the figures of the machine).

Layout (little-endian classic CDR, as in :mod:`ur5_smfc.bag.cdr`): the encapsulation header
``00 01 00 00``; each primitive aligned to its size counted from the end of that header;
a string as a uint32 length that counts its terminating NUL, then the bytes; a sequence as
a uint32 count, then the elements (float64 aligned to 8, no alignment for an empty one).
The encoders write zero padding and the exact length, which is what Fast DDS sends for a
published message object. ``rclpy.serialization.serialize_message`` gives the same bytes
except that it leaves the padding bytes uninitialized and, for a message with empty
float64 sequences (an effort command), appends slack bytes after the end (its size
estimate aligns the empty sequences); both decoders ignore padding and trailing bytes, as
rclpy's deserializer does.

Decoding has a fast path (the expected length, and header, frame, names and counts
byte-equal to the template's: only the stamp and the doubles are read) and a general path
(a bounds-checked parse of any JointState, any frame_id, any joint order), with the
validation and the error messages of :func:`ur5_smfc.nodes.conversions.joint_state_arrays`
and :func:`~ur5_smfc.nodes.conversions.effort_from_message`, and more: non-finite values
and stamps outside ``sec >= 0, nanosec < 10**9`` raise :class:`InvalidCommandError`.
Bytes that are not a message raise :class:`MalformedMessageError`, naming the field and
its byte offset: whatever rclpy's deserializer rejects, and also what it reads leniently
(a big-endian message, a string of length 0, not NUL-terminated, holding a NUL or not
UTF-8: rclpy cuts a string at its first NUL and replaces bad UTF-8). Its encapsulation
option bytes are ignored, as rclpy does.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ur5_smfc.core.errors import InvalidCommandError
from ur5_smfc.core.robot import JOINT_NAMES

__all__ = ["JointStateCodec", "MalformedMessageError"]

_NS_PER_S = 1_000_000_000
_STAMP_LIMIT_NS = 2**31 * _NS_PER_S  # builtin_interfaces/Time.sec is an int32
_LE_CDR = b"\x00\x01\x00\x00"
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_F8 = np.dtype("<f8")
_HEADER_SIZE = len(_LE_CDR)
_STAMP_END = _HEADER_SIZE + _TIME.size  # every message here starts with its stamp; a Clock ends there
_JOINT_STATE = "sensor_msgs/JointState"
_CLOCK = "rosgraph_msgs/Clock"


class MalformedMessageError(InvalidCommandError):
    """Bytes that are not a well-formed little-endian CDR message of the expected type.

    Attributes:
        msgtype: the type read, e.g. ``"sensor_msgs/JointState"``.
        field: the field that could not be read, e.g. ``"name[2] length"``.
        offset: where that field starts [bytes from the start of the data, header included;
            past the end by less than an alignment when the data ends before it].
    """

    def __init__(self, msgtype: str, field: str, offset: int, problem: str) -> None:
        self.msgtype, self.field, self.offset = msgtype, field, offset
        super().__init__(f"malformed {msgtype}: {field} at byte {offset}: {problem}")


class _Cursor:
    """Bounds-checked sequential reader of one little-endian CDR message."""

    __slots__ = ("data", "offset", "msgtype")

    def __init__(self, data: bytes | memoryview, msgtype: str) -> None:
        self.data = bytes(data)
        self.msgtype = msgtype
        if len(self.data) < _HEADER_SIZE or self.data[:2] != _LE_CDR[:2]:
            header = self.data[:4].hex(" ")
            raise MalformedMessageError(msgtype, "encapsulation header", 0,
                                        f"{header!r} is not a little-endian CDR header (00 01, 2 option bytes)")
        self.offset = _HEADER_SIZE

    def _error(self, field: str, offset: int, problem: str) -> MalformedMessageError:
        return MalformedMessageError(self.msgtype, field, offset, problem)

    def _take(self, field: str, size: int, align: int) -> int:
        """The offset of ``size`` bytes at the next multiple of ``align`` (counted from the
        end of the header), checked to lie inside the message; moves past them."""
        start = self.offset + (_HEADER_SIZE - self.offset) % align
        if start + size > len(self.data):
            left = max(len(self.data) - start, 0)
            raise self._error(field, start, f"needs {size} bytes, the message has {left} left")
        self.offset = start + size
        return start

    def _left(self) -> int:
        return len(self.data) - self.offset

    def uint32(self, field: str) -> int:
        """A uint32 (counts and lengths)."""
        return _U32.unpack_from(self.data, self._take(field, 4, 4))[0]

    def time(self, field: str) -> tuple[int, int]:
        """A builtin_interfaces/Time: (sec, nanosec), unchecked."""
        return _TIME.unpack_from(self.data, self._take(field, _TIME.size, 4))

    def string(self, field: str) -> str:
        """A string: NUL-terminated, no other NUL, UTF-8."""
        length = self.uint32(f"{field} length")
        start = self.offset
        if length == 0 or length > self._left():
            raise self._error(field, start, f"length {length} is not within 1 .. {self._left()} (the bytes left)")
        raw = self.data[start : start + length]
        nul = raw.find(0)
        if nul != length - 1:
            raise self._error(field, start, "holds a NUL before its end" if nul >= 0 else "is not NUL-terminated")
        try:
            text = raw[:-1].decode()
        except UnicodeDecodeError as err:
            raise self._error(field, start, f"is not UTF-8 ({err.reason} at byte {start + err.start})") from None
        self.offset = start + length
        return text

    def strings(self, field: str) -> list[str]:
        """A sequence<string>; its count is checked against the bytes left (5 at least a string)."""
        count = self.uint32(f"{field} count")
        if count > self._left() // 5:
            raise self._error(f"{field} count", self.offset - 4, f"{count} strings cannot fit in {self._left()} bytes")
        return [self.string(f"{field}[{i}]") for i in range(count)]

    def float64s(self, field: str) -> tuple[int, int]:
        """A sequence<float64>, bounds checked but not read: (offset of its values, count)."""
        count = self.uint32(f"{field} count")
        if count == 0:
            return self.offset, 0
        if count > self._left() // 8:
            raise self._error(f"{field} count", self.offset - 4, f"{count} float64 cannot fit in {self._left()} bytes")
        return self._take(field, 8 * count, 8), count


class _JointStateFields(NamedTuple):
    """A parsed JointState: its bytes, stamp, names and where its float64 sequences lie."""

    data: bytes
    sec: int
    nanosec: int
    names: list[str]
    position: tuple[int, int]  # (offset, count)
    velocity: tuple[int, int]
    effort: tuple[int, int]


def _parse_joint_state(data: bytes | memoryview) -> _JointStateFields:
    """The general path: every field of a JointState, bounds checked.

    Raises:
        MalformedMessageError: bytes that do not hold one.
    """
    cursor = _Cursor(data, _JOINT_STATE)
    sec, nanosec = cursor.time("header.stamp")
    cursor.string("header.frame_id")
    names = cursor.strings("name")
    position = cursor.float64s("position")
    velocity = cursor.float64s("velocity")
    effort = cursor.float64s("effort")
    return _JointStateFields(cursor.data, sec, nanosec, names, position, velocity, effort)


def _joint_state_layout(names: Sequence[str], counts: tuple[int, int, int]) -> tuple[bytes, int, list[int]]:
    """(template, mask, offsets) of a JointState with an empty frame_id, these names and
    these numbers of positions, velocities and efforts: the template has zero stamp,
    padding and values; the mask (a little-endian integer over the whole message) has
    all-ones bytes where every such message holds the template's bytes (header, lengths,
    names, counts), zero bytes elsewhere; offsets [bytes] are those of the three
    sequences' values."""
    body, fixed = bytearray(), bytearray()

    def put(raw: bytes, align: int, constant: bool = True) -> int:
        pad = bytes(-len(body) % align)
        body.extend(pad + raw)
        fixed.extend(pad + (b"\xff" if constant else b"\x00") * len(raw))
        return _HEADER_SIZE + len(body) - len(raw)

    def put_string(text: str) -> None:
        raw = text.encode() + b"\x00"
        put(_U32.pack(len(raw)), 4)
        put(raw, 1)

    put(bytes(_TIME.size), 4, constant=False)
    put_string("")
    put(_U32.pack(len(names)), 4)
    for name in names:
        put_string(name)
    offsets = []
    for count in counts:
        put(_U32.pack(count), 4)
        offsets.append(put(bytes(8 * count), 8, constant=False) if count else _HEADER_SIZE + len(body))
    template = _LE_CDR + bytes(body)
    return template, int.from_bytes(b"\xff" * _HEADER_SIZE + fixed, "little"), offsets


def _time_bytes(stamp_ns: int) -> bytes:
    """A builtin_interfaces/Time's 8 bytes from integer nanoseconds in [0, 2**31 s)."""
    ns = operator.index(stamp_ns)
    if not 0 <= ns < _STAMP_LIMIT_NS:
        raise ValueError(f"stamp_ns = {ns} is outside [0, 2**31 s) (builtin_interfaces/Time, sec >= 0)")
    return _TIME.pack(*divmod(ns, _NS_PER_S))


def _stamp_ns(sec: int, nanosec: int, field: str) -> int:
    """Integer nanoseconds of a received Time ``field``.

    Raises:
        InvalidCommandError: sec < 0 or nanosec >= 10**9.
    """
    if sec < 0:
        raise InvalidCommandError(f"{field}.sec = {sec} is negative")
    if nanosec >= _NS_PER_S:
        raise InvalidCommandError(f"{field}.nanosec = {nanosec} is not below 10**9")
    return sec * _NS_PER_S + nanosec


def _require_finite(field: str, values: np.ndarray) -> None:
    """Raise InvalidCommandError naming the joints (codec order) whose ``field`` is NaN or infinite."""
    finite = np.isfinite(values)
    if not finite.all():
        raise InvalidCommandError(f"{field} has non-finite values at joints {np.flatnonzero(~finite).tolist()}")


def _finite_bits(offsets: Sequence[int]) -> tuple[int, int, int]:
    """(exponents, ones, carries): the masks with which :func:`_all_finite` checks the
    float64 at these byte offsets of a message read as one little-endian integer."""
    exponents = ones = carries = 0
    for offset in offsets:
        bit = 8 * offset
        exponents |= 0x7FF << (bit + 52)
        ones |= 1 << (bit + 52)
        carries |= 1 << (bit + 63)
    return exponents, ones, carries


def _all_finite(message: int, bits: tuple[int, int, int]) -> bool:
    """Whether the float64 of :func:`_finite_bits` are all finite, in three integer operations
    whatever their number: a float64 is NaN or infinite when its 11 exponent bits are all
    ones, exactly when adding 1 to them (the sign bit cleared) carries into the sign bit."""
    exponents, ones, carries = bits
    return not ((message & exponents) + ones) & carries


def _raise_non_finite(**vectors: np.ndarray | Sequence[float]) -> None:
    """Raise ValueError naming the first of the encoders' ``vectors`` with a NaN or infinite value."""
    for field, values in vectors.items():
        bad = np.flatnonzero(~np.isfinite(np.asarray(values, dtype=float))).tolist()
        if bad:
            raise ValueError(f"{field} has non-finite values at joints {bad} (the decoders would reject them)")


class JointStateCodec:
    """Encoder and decoder of the 1 kHz messages for one list of joint names, built once per
    node: joint states (position [rad], velocity [rad/s], effort [N m]), effort commands
    (effort [N m] only) and clocks, all stamped in integer nanoseconds.

    Attributes:
        names: the joint names, in the order of every array given or returned.

    Raises:
        ValueError: no names, duplicate names, or a name holding a NUL.
        TypeError: a name that is not a str.
    """

    def __init__(self, names: Sequence[str] = JOINT_NAMES) -> None:
        self.names: tuple[str, ...] = tuple(names)
        for name in self.names:
            if not isinstance(name, str):
                raise TypeError(f"joint names must be str, got {name!r}")
            if "\x00" in name:
                raise ValueError(f"joint name {name!r} holds a NUL")
        if not self.names or len(set(self.names)) != len(self.names):
            raise ValueError(f"joint names {list(self.names)} must be at least one, each once")
        n = self._n = len(self.names)
        self._name_list = list(self.names)
        self._name_set = frozenset(self.names)

        template, self._state_mask, (p, v, e) = _joint_state_layout(self.names, (n, n, n))
        self._state_size, self._state_expected = len(template), int.from_bytes(template, "little")
        self._state_parts = (template[_STAMP_END:p], template[p + 8 * n : v], template[v + 8 * n : e])
        # positions and velocities are read as one block of float64 (the velocity count and padding between)
        self._position_offset, self._velocity_index = p, (v - p) // 8
        self._state_block = self._velocity_index + n
        positions, velocities, efforts = (range(offset, offset + 8 * n, 8) for offset in (p, v, e))
        self._state_finite = _finite_bits([*positions, *velocities])
        self._encoded_finite = _finite_bits([*positions, *velocities, *efforts])

        template, self._effort_mask, (_, _, e) = _joint_state_layout(self.names, (0, 0, n))
        self._effort_size, self._effort_expected = len(template), int.from_bytes(template, "little")
        self._effort_head, self._effort_offset = template[_STAMP_END:e], e
        self._effort_finite = _finite_bits(range(e, e + 8 * n, 8))

    def _vector_bytes(self, field: str, values: np.ndarray | Sequence[float]) -> bytes:
        """The little-endian float64 bytes of one value a joint."""
        array = np.asarray(values, dtype=_F8)
        if array.shape != (self._n,):
            raise ValueError(f"{field} must hold {self._n} values, one a joint, got shape {array.shape}")
        return array.tobytes()

    def encode_state(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray, effort: np.ndarray) -> bytes:
        """The CDR bytes of the hardware's sensor_msgs/JointState: stamp [ns], empty frame_id,
        the codec's names, position ``q`` [rad], velocity ``qd`` [rad/s], effort [N m]
        (those of ``serialize_message(joint_state_message(stamp_ns, q, qd, effort, names))``
        with zero padding).

        Raises:
            ValueError: a stamp outside [0, 2**31 s), arrays not of one value a joint, or
                values that are not finite (the decoders reject them).
            TypeError: a stamp that is not an integer.
        """
        head, middle, tail = self._state_parts
        data = b"".join((_LE_CDR, _time_bytes(stamp_ns), head, self._vector_bytes("q", q), middle,
                         self._vector_bytes("qd", qd), tail, self._vector_bytes("effort", effort)))
        if not _all_finite(int.from_bytes(data, "little"), self._encoded_finite):
            _raise_non_finite(q=q, qd=qd, effort=effort)
        return data

    def encode_effort(self, stamp_ns: int, tau: np.ndarray) -> bytes:
        """The CDR bytes of the controller's effort command: a JointState stamped with the
        state it answers [ns], the codec's names, efforts ``tau`` [N m], empty position and
        velocity (those of ``serialize_message(effort_command_message(stamp_ns, tau, names))``
        with zero padding and without its trailing slack bytes).

        Raises:
            ValueError: a stamp outside [0, 2**31 s), not one torque a joint, or a torque
                that is not finite (the decoders reject them).
            TypeError: a stamp that is not an integer.
        """
        data = b"".join((_LE_CDR, _time_bytes(stamp_ns), self._effort_head, self._vector_bytes("tau", tau)))
        if not _all_finite(int.from_bytes(data, "little"), self._effort_finite):
            _raise_non_finite(tau=tau)
        return data

    def decode_state(self, data: bytes | memoryview) -> tuple[int, np.ndarray, np.ndarray]:
        """(stamp [ns], q [rad], qd [rad/s]) of a sensor_msgs/JointState's CDR bytes, in the
        codec's joint order: the results and checks of ``joint_state_arrays`` (a message
        without names holds the joints in the codec's order), and non-finite positions or
        velocities and bad stamps rejected. The effort field is checked well-formed, not read.
        q and qd are new writable arrays (on the fast path, two views of one new buffer).

        Raises:
            MalformedMessageError: bytes that do not hold a JointState (see the module).
            InvalidCommandError: unknown, missing or duplicate names, wrong lengths (the
                messages of ``joint_state_arrays``), non-finite values, stamp sec < 0 or
                nanosec >= 10**9.
        """
        if len(data) == self._state_size:
            message = int.from_bytes(data, "little")
            if message & self._state_mask == self._state_expected:
                values = np.frombuffer(data, _F8, self._state_block, self._position_offset).copy()
                q, qd = values[: self._n], values[self._velocity_index :]
                if not _all_finite(message, self._state_finite):
                    _require_finite("position", q)
                    _require_finite("velocity", qd)
                sec, nanosec = _TIME.unpack_from(data, _HEADER_SIZE)
                return _stamp_ns(sec, nanosec, "header.stamp"), q, qd
        fields = _parse_joint_state(data)
        order = self._order(fields.names)
        q = self._values(fields, "position", fields.position, order)
        qd = self._values(fields, "velocity", fields.velocity, order)
        _require_finite("position", q)
        _require_finite("velocity", qd)
        return _stamp_ns(fields.sec, fields.nanosec, "header.stamp"), q, qd

    def decode_effort(self, data: bytes | memoryview) -> tuple[int, np.ndarray]:
        """(stamp [ns], tau [N m]) of an effort command's CDR bytes, in the codec's joint
        order: the results and checks of ``effort_from_message``, and more: non-finite
        efforts are rejected here (the arm rejects them too, with its own message), and bad
        stamps. Position and velocity are checked well-formed, not read.

        Raises:
            MalformedMessageError: bytes that do not hold a JointState (see the module).
            InvalidCommandError: unknown, missing or duplicate names, a wrong number of
                efforts (the messages of ``effort_from_message``), non-finite efforts, stamp
                sec < 0 or nanosec >= 10**9.
        """
        if len(data) == self._effort_size:
            message = int.from_bytes(data, "little")
            if message & self._effort_mask == self._effort_expected:
                tau = np.frombuffer(data, _F8, self._n, self._effort_offset).copy()
                if not _all_finite(message, self._effort_finite):
                    _require_finite("effort", tau)
                sec, nanosec = _TIME.unpack_from(data, _HEADER_SIZE)
                return _stamp_ns(sec, nanosec, "header.stamp"), tau
        fields = _parse_joint_state(data)
        tau = self._values(fields, "effort", fields.effort, self._order(fields.names))
        _require_finite("effort", tau)
        return _stamp_ns(fields.sec, fields.nanosec, "header.stamp"), tau

    @staticmethod
    def stamp_of(data: bytes | memoryview) -> int | None:
        """The header stamp [ns] of a message's CDR bytes, read without checking the rest
        (the stamp a rejected message claimed); None where the bytes hold no valid stamp."""
        if len(data) < _STAMP_END or bytes(data[:2]) != _LE_CDR[:2]:
            return None
        sec, nanosec = _TIME.unpack_from(data, _HEADER_SIZE)
        return sec * _NS_PER_S + nanosec if sec >= 0 and nanosec < _NS_PER_S else None

    @staticmethod
    def encode_clock(stamp_ns: int) -> bytes:
        """The CDR bytes of a rosgraph_msgs/Clock at ``stamp_ns`` [ns].

        Raises:
            ValueError: a stamp outside [0, 2**31 s).
            TypeError: a stamp that is not an integer.
        """
        return _LE_CDR + _time_bytes(stamp_ns)

    @staticmethod
    def decode_clock(data: bytes | memoryview) -> int:
        """The time [ns] of a rosgraph_msgs/Clock's CDR bytes.

        Raises:
            MalformedMessageError: not little-endian CDR, or shorter than a Clock.
            InvalidCommandError: clock sec < 0 or nanosec >= 10**9.
        """
        if len(data) == _STAMP_END and data[:4] == _LE_CDR:
            sec, nanosec = _TIME.unpack_from(data, _HEADER_SIZE)
        else:
            sec, nanosec = _Cursor(data, _CLOCK).time("clock")
        return _stamp_ns(sec, nanosec, "clock")

    def _order(self, msg_names: list[str]) -> list[int] | None:
        """The indices that put a message's values in the codec's order; None when they
        are already (the same names, or none).

        Raises:
            InvalidCommandError: unknown names, or names that are not each of the codec's once.
        """
        if not msg_names or msg_names == self._name_list:
            return None
        unknown = sorted(set(msg_names) - self._name_set)
        if unknown:
            raise InvalidCommandError(f"unknown joint names {unknown}")
        if len(msg_names) != len(set(msg_names)) or len(msg_names) != self._n:
            raise InvalidCommandError(f"joint names {msg_names} must name each of the {self._n} joints once")
        index = {name: i for i, name in enumerate(msg_names)}
        return [index[name] for name in self.names]

    def _values(self, fields: _JointStateFields, field: str, sequence: tuple[int, int], order: list[int] | None
                ) -> np.ndarray:
        """One float64 sequence of a parsed message, one value a joint in the codec's order (a copy).

        Raises:
            InvalidCommandError: not one value a joint.
        """
        offset, count = sequence
        if count != self._n:
            if not fields.names:
                raise InvalidCommandError(f"{field} has {count} values, expected {self._n} (no joint names given)")
            raise InvalidCommandError(f"{field} has {count} values for {len(fields.names)} joints")
        values = np.frombuffer(fields.data, _F8, count, offset)
        return values[order] if order is not None else values.copy()
