"""The serialized (CDR) forms of the two 1 kHz messages, written and read without rclpy's messages.

The 1 kHz loop carries ``sensor_msgs/JointState`` (plant -> ``/joint_states`` -> controller) and
``std_msgs/Float64MultiArray`` (controller -> ``/effort_controller/commands`` -> plant). rclpy's
conversion of a message between Python and C costs a large share of each cycle, so the nodes
publish ``bytes`` (``Publisher.publish(bytes)``) and subscribe with ``raw=True`` (the callback
gets the serialized message as ``bytes``). This module makes and reads those bytes:

- :class:`JointStateEncoder` and :class:`Float64ArrayEncoder`: a template for one fixed name
  list (array size), filled by a single ``struct`` call per message.
- :class:`JointStateDecoder` and :func:`decode_float64_array`: check and read one message; bytes
  that are not a well-formed message give a one-line reason, never an exception.
- :func:`encode_clock`: a ``rosgraph_msgs/Clock`` (the plant's ``/clock``, 1 kHz in lockstep).
- :func:`leading_stamp_ns`: the stamp of any message that starts with one (a Header, Clock),
  read without deserializing the rest (the recorder's and the tests' index of a topic).

Wire format. A serialized message is a 4-byte encapsulation header, then the XCDR1 body:
primitives aligned to their size counted from the first byte of the body, a string as a uint32
length (its terminating NUL included), the UTF-8 bytes and the NUL, a sequence as a uint32 count
and its elements. ``00 01`` in the header is little-endian CDR (what Fast DDS and Cyclone DDS
write on x86 and ARM); its option bytes (2-3) are not read.

- The encoders write little-endian CDR, padding zeroed, so the same input always gives the same
  bytes (rclpy's ``serialize_message`` leaves the padding uninitialised).
- The decoders read little-endian CDR with ``struct.unpack_from``. Any other encapsulation
  (big-endian CDR, XCDR2, ...) goes through ``rclpy.serialization.deserialize_message``, the
  rmw's typesupport, whose rules then apply (rmw_fastrtps takes a string's bytes as they are:
  no NUL check, invalid UTF-8 replaced, a NUL inside cuts the string short).

The little-endian reader is stricter than the rmw's. A message is malformed unless

- every string ends with a NUL, holds no other NUL, and is UTF-8;
- every count fits in the bytes that remain;
- at most 4 bytes per float64[] field of the type follow the last field (:data:`JOINT_STATE_SLACK`,
  :data:`FLOAT64_ARRAY_SLACK`). rmw_fastrtps's ``rmw_serialize``, hence ``serialize_message`` and
  a ``publish(bytes)`` of its result, sizes the message by an estimate that pads every float64[]
  to 8 bytes, even an empty one, and leaves the difference (uninitialised) at the end. More
  trailing bytes than that cannot be padding: the counts are wrong, and the message is rejected.

Usage, in a plant and a controller::

    encoder = JointStateEncoder(('joint_1', 'joint_2'))
    publisher.publish(encoder.encode(sec, nanosec, position, velocity, effort))

    decoder = JointStateDecoder()
    def on_joint_state(data: bytes) -> None:
        reason = decoder.read(data)
        if reason is not None:
            ...  # count it, report it, keep the previous state
        if decoder.names is not mapped_names:
            ...  # the joints changed: map them again
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

LITTLE_ENDIAN_CDR = b'\x00\x01\x00\x00'
"""The encapsulation header the encoders write: CDR, little-endian, no options."""

_LITTLE_ENDIAN_ID = LITTLE_ENDIAN_CDR[:2]
_BIG_ENDIAN_ID = b'\x00\x00'
_HEADER_SIZE = len(LITTLE_ENDIAN_CDR)

JOINT_STATE_SLACK = 12
"""bytes: the most that may follow a JointState's last field (4 per float64[] field)."""

FLOAT64_ARRAY_SLACK = 4
"""bytes: the most that may follow a Float64MultiArray's last field (4 per float64[] field)."""

_UINT32 = struct.Struct('<I')

_STAMP = struct.Struct('<iI')  # builtin_interfaces/Time: sec, nanosec
_STAMP_BIG_ENDIAN = struct.Struct('>iI')
_SMALLEST_STRING = 5  # bytes: a length and the NUL
_SMALLEST_DIMENSION = _SMALLEST_STRING + 8  # a label, size and stride


class _Malformed(Exception):
    """Raised inside a decoder on bytes that break the wire format; its text is the reason."""


@functools.lru_cache(maxsize=32)
def _float64s(count: int) -> struct.Struct:
    """Return the little-endian layout of `count` float64s."""
    return struct.Struct(f'<{count}d')


def _stamp_ns(sec: int, nanosec: int) -> int:
    """Return a builtin_interfaces/Time as ns."""
    return sec * 1_000_000_000 + nanosec


def _padding(offset: int, alignment: int) -> int:
    """Bytes from `offset` in the message to the next multiple of `alignment` in its body."""
    return -(offset - _HEADER_SIZE) % alignment


# The encoders' templates: little-endian CDR appended to a bytearray, padding zeroed.

def _append_uint32(layout: bytearray, value: int) -> None:
    layout += bytes(_padding(len(layout), 4))
    layout += _UINT32.pack(value)


def _append_string(layout: bytearray, text: str, field: str) -> None:
    if not isinstance(text, str):
        raise TypeError(f'{field} must be a str, got {text!r}')
    if '\x00' in text:
        raise ValueError(f'{field} {text!r} holds a NUL, which a CDR string cannot carry')
    encoded = text.encode()
    _append_uint32(layout, len(encoded) + 1)
    layout += encoded + b'\x00'


def _append_float64s_count(layout: bytearray, count: int) -> None:
    """Append the count of a float64[] and, if it has elements, the padding before them."""
    _append_uint32(layout, count)
    if count:
        layout += bytes(_padding(len(layout), 8))


class JointStateEncoder:
    """Serializes the plant's ``sensor_msgs/JointState``s for one fixed list of joints.

    The header, frame_id, names and counts are laid out once; :meth:`encode` fills in the stamp
    and the values with one ``struct`` call and returns the message (little-endian CDR).

    Parameters
    ----------
    names : the joint names, in the order of the values given to :meth:`encode`.
    frame_id : the header's frame_id.
    """

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        count = len(names)
        layout = bytearray(LITTLE_ENDIAN_CDR) + bytes(_STAMP.size)
        fixed_parts = []  # what lies before the position, the velocity and the effort values
        start = len(layout)
        _append_string(layout, frame_id, 'frame_id')
        _append_uint32(layout, count)
        for index, name in enumerate(names):
            _append_string(layout, name, f'names[{index}]')
        for _ in range(3):
            _append_float64s_count(layout, count)
            fixed_parts.append(bytes(layout[start:]))
            layout += bytes(8 * count)
            start = len(layout)
        self._count = count
        self._before_position, self._before_velocity, self._before_effort = fixed_parts
        self._struct = struct.Struct('<4siI' + ''.join(f'{len(part)}s{count}d'
                                                      for part in fixed_parts))

    def encode(self, sec: int, nanosec: int, position: Sequence[float],
               velocity: Sequence[float], effort: Sequence[float]) -> bytes:
        """Serialize the JointState stamped ``sec`` s + ``nanosec`` ns with these values.

        Each sequence holds one value per joint name, else ValueError; a stamp outside int32 /
        uint32 or a value that is not a number is a ValueError too. Values are written as given.
        """
        count = self._count
        if len(position) != count or len(velocity) != count or len(effort) != count:
            raise ValueError(f'position, velocity and effort need {count} values each, got '
                             f'{len(position)}, {len(velocity)} and {len(effort)}')
        try:
            return self._struct.pack(LITTLE_ENDIAN_CDR, sec, nanosec, self._before_position,
                                     *position, self._before_velocity, *velocity,
                                     self._before_effort, *effort)
        except struct.error as error:
            raise ValueError(f'cannot serialize this JointState: {error}') from error


class Float64ArrayEncoder:
    """Serializes the controller's ``std_msgs/Float64MultiArray`` commands of one fixed size.

    The layout is empty (no dimensions, data_offset 0), as ros2_control's forward command
    controllers expect; :meth:`encode` fills in the data with one ``struct`` call.

    Parameters
    ----------
    size : the number of values in every message.
    """

    def __init__(self, size: int) -> None:
        if not isinstance(size, int) or size < 0:
            raise ValueError(f'size must be an int >= 0, got {size!r}')
        layout = bytearray(LITTLE_ENDIAN_CDR)
        _append_uint32(layout, 0)  # layout.dim: none
        _append_uint32(layout, 0)  # layout.data_offset
        _append_float64s_count(layout, size)
        self._size = size
        self._before_data = bytes(layout)
        self._struct = struct.Struct(f'<{len(layout)}s{size}d')

    def encode(self, values: Sequence[float]) -> bytes:
        """Serialize the Float64MultiArray of these values (``size`` of them, else ValueError)."""
        if len(values) != self._size:
            raise ValueError(f'{len(values)} values, the encoder takes {self._size}')
        try:
            return self._struct.pack(self._before_data, *values)
        except struct.error as error:
            raise ValueError(f'cannot serialize these values: {error}') from error


# The decoders' little-endian reads: each returns a value and the offset after it, or raises
# _Malformed; offsets count from the first byte of the message.

def _uint32(data: bytes, offset: int, field: str) -> tuple[int, int]:
    offset += _padding(offset, 4)
    end = offset + 4
    if end > len(data):
        raise _Malformed(f'{field}: the message ends at byte {len(data)}, before {end}')
    return _UINT32.unpack_from(data, offset)[0], end


def _string(data: bytes, offset: int, field: str) -> tuple[str, int]:
    size, offset = _uint32(data, offset, field)
    end = offset + size
    if end > len(data):
        raise _Malformed(f'{field}: a string of {size} bytes, {len(data) - offset} left')
    if data.find(0, offset, end) != end - 1:
        raise _Malformed(f'{field}: a string must end with its only NUL')
    try:
        return str(data[offset:end - 1], 'utf-8'), end
    except UnicodeDecodeError as error:
        raise _Malformed(f'{field}: not UTF-8 ({error.reason})') from None


def _strings(data: bytes, offset: int, field: str) -> tuple[tuple[str, ...], int]:
    count, offset = _uint32(data, offset, field)
    if count * _SMALLEST_STRING > len(data) - offset:
        raise _Malformed(f'{field}: {count} strings cannot fit in {len(data) - offset} bytes')
    texts = []
    for index in range(count):
        text, offset = _string(data, offset, f'{field}[{index}]')
        texts.append(text)
    return tuple(texts), offset


def _float64_array(data: bytes, offset: int, field: str) -> tuple[tuple[float, ...], int]:
    count, offset = _uint32(data, offset, field)
    if not count:
        return (), offset
    offset += _padding(offset, 8)
    end = offset + 8 * count
    if end > len(data):
        raise _Malformed(f'{field}: {count} float64s, {len(data) - offset} bytes left')
    return _float64s(count).unpack_from(data, offset), end


def _arrays_layout(offset: int, counts: Sequence[int]) -> struct.Struct:
    """Return the little-endian layout of float64[] fields with `counts` from `offset` on.

    Each is a uint32 count aligned to 4, then, if any, its float64s aligned to 8 (padding as
    ``x``): what :func:`_float64_array` reads one field at a time.
    """
    layout = ['<']
    for count in counts:
        layout.append('x' * _padding(offset, 4) + 'I')
        offset += _padding(offset, 4) + 4
        if count:
            layout.append('x' * _padding(offset, 8) + f'{count}d')
            offset += _padding(offset, 8) + 8 * count
    return struct.Struct(''.join(layout))


@dataclass(frozen=True)
class _JointStateShape:
    """Where the arrays of one little-endian JointState are, for the next of the same shape.

    A message of the same size whose bytes from the stamp to its arrays are ``prefix`` holds
    the same frame_id and names and its arrays at ``arrays_offset``; if its counts are
    ``counts``, ``arrays`` reads them all in one call, and it is well formed.
    """

    size: int
    prefix: bytes
    arrays_offset: int
    arrays: struct.Struct
    counts: tuple[int, int, int]


def _check_end(data: bytes, end: int, slack: int) -> None:
    trailing = len(data) - end
    if trailing > slack:
        raise _Malformed(f'{trailing} bytes after the last field, at most {slack} can be padding')


def _deserialize_with_rmw(data: bytes, message_type: type) -> Any:
    """Deserialize `data` (any encapsulation) with rmw's typesupport, else raise _Malformed."""
    try:
        return deserialize_message(data, message_type)
    except Exception as error:  # rmw's errors, or anything its Python conversion raises
        reason = ' '.join(str(error).split())
        raise _Malformed(f'encapsulation {data[:2].hex()}, rmw: {type(error).__name__}: '
                         f'{reason}') from None


class JointStateDecoder:
    """Reads serialized ``sensor_msgs/JointState``s: the controller's view of the plant.

    :meth:`read` checks one message and, if it is well formed, sets the attributes below to its
    contents; a malformed message changes nothing. While the bytes of the names are those of
    the last message, they are not decoded again, and while the names are equal, :attr:`names`
    stays the *same* tuple object: ``decoder.names is not mapped`` says that the joints must be
    mapped again. A message shaped like the last one (a driver's stream: same size, frame_id,
    names and array lengths) is read with one ``struct`` call, the stamp and the arrays.

    Attributes
    ----------
    names : tuple[str, ...] — the joint names of the last message read.
    stamp_ns : int, ns — its stamp, sec * 10**9 + nanosec.
    position : tuple[float, ...] — its positions, as many as it holds (maybe not len(names)).
    velocity : tuple[float, ...] — its velocities, maybe none (legal; the caller decides).
    effort : tuple[float, ...] — its efforts, maybe none (a driver's torques in force).
    """

    def __init__(self) -> None:
        self.names: tuple[str, ...] = ()
        self.stamp_ns: int = 0
        self.position: tuple[float, ...] = ()
        self.velocity: tuple[float, ...] = ()
        self.effort: tuple[float, ...] = ()
        self._names_section: bytes | None = None
        """The little-endian bytes :attr:`names` was read from: count to the last NUL."""
        self._shape: _JointStateShape | None = None
        """The shape of the last little-endian message, for one read of the next."""

    def read(self, data: bytes) -> str | None:
        """Read one serialized JointState (``bytes``, as a raw subscription gives it).

        Returns None and sets the attributes, or returns a one-line reason why `data` is not a
        well-formed JointState (see the module docstring) and changes nothing. Never raises.
        """
        if len(data) < _HEADER_SIZE:
            return f'malformed JointState: {len(data)} bytes, no encapsulation header'
        try:
            if data[:2] != _LITTLE_ENDIAN_ID:
                self._read_with_rmw(data)
            elif not self._read_same_shape(data):
                self._read_little_endian(data)
        except _Malformed as malformed:
            return f'malformed JointState: {malformed}'
        return None

    def _read_same_shape(self, data: bytes) -> bool:
        """Read a message shaped like the last one in one call; False if it is not."""
        shape = self._shape
        if (shape is None or len(data) != shape.size
                or not data.startswith(shape.prefix, _HEADER_SIZE + _STAMP.size)):
            return False
        # values: count, positions..., count, velocities..., count, efforts...
        values = shape.arrays.unpack_from(data, shape.arrays_offset)
        positions, velocities, _ = shape.counts
        velocity_count = positions + 1
        effort_count = velocity_count + 1 + velocities
        if (values[0], values[velocity_count], values[effort_count]) != shape.counts:
            return False
        self.stamp_ns = _stamp_ns(*_STAMP.unpack_from(data, _HEADER_SIZE))
        self.position = values[1:velocity_count]
        self.velocity = values[velocity_count + 1:effort_count]
        self.effort = values[effort_count + 1:]
        return True

    def _read_little_endian(self, data: bytes) -> None:
        if len(data) < _HEADER_SIZE + _STAMP.size:
            raise _Malformed(f'header.stamp: the message ends at byte {len(data)}')
        sec, nanosec = _STAMP.unpack_from(data, _HEADER_SIZE)
        _, offset = _string(data, _HEADER_SIZE + _STAMP.size, 'header.frame_id')
        offset += _padding(offset, 4)
        section = self._names_section
        if section is not None and data.startswith(section, offset):
            names = self.names
            offset += len(section)
        else:  # new names, or only new padding between them
            start = offset
            names, offset = _strings(data, offset, 'name')
            if names == self.names:
                names = self.names
            section = data[start:offset]
        arrays_offset = offset
        position, offset = _float64_array(data, offset, 'position')
        velocity, offset = _float64_array(data, offset, 'velocity')
        effort, offset = _float64_array(data, offset, 'effort')
        _check_end(data, offset, JOINT_STATE_SLACK)
        counts = (len(position), len(velocity), len(effort))
        self._shape = _JointStateShape(
            len(data), data[_HEADER_SIZE + _STAMP.size:arrays_offset], arrays_offset,
            _arrays_layout(arrays_offset, counts), counts)
        self.names, self._names_section = names, section
        self.stamp_ns = _stamp_ns(sec, nanosec)
        self.position, self.velocity, self.effort = position, velocity, effort

    def _read_with_rmw(self, data: bytes) -> None:
        message = _deserialize_with_rmw(data, JointState)
        names = tuple(message.name)
        self._shape = None  # its prefix holds the names of before
        if names != self.names:
            self.names, self._names_section = names, None
        stamp = message.header.stamp
        self.stamp_ns = _stamp_ns(stamp.sec, stamp.nanosec)
        self.position, self.velocity = tuple(message.position), tuple(message.velocity)
        self.effort = tuple(message.effort)


def encode_clock(sec: int, nanosec: int) -> bytes:
    """Return a serialized ``rosgraph_msgs/Clock``: the header and its one Time, 12 bytes.

    The plant's ``/clock`` each lockstep step, written without rclpy's message conversion.
    """
    return LITTLE_ENDIAN_CDR + _STAMP.pack(sec, nanosec)


def leading_stamp_ns(data: bytes) -> int:
    """Return the builtin_interfaces/Time a serialized message starts with, in ns.

    That is a Header's stamp (JointState, LiquidState, ...) or Clock's ``clock``: the body's
    first 8 bytes, read in place from little- or big-endian CDR; nothing after them is read.
    Raises ValueError on another encapsulation or bytes too short for a stamp.
    """
    if len(data) < _HEADER_SIZE + _STAMP.size:
        raise ValueError(f'no stamp: the message ends at byte {len(data)}')
    layout = {_LITTLE_ENDIAN_ID: _STAMP, _BIG_ENDIAN_ID: _STAMP_BIG_ENDIAN}.get(data[:2])
    if layout is None:
        raise ValueError(f'encapsulation {data[:2].hex()}: not XCDR1, the stamp is not read')
    return _stamp_ns(*layout.unpack_from(data, _HEADER_SIZE))


def decode_float64_array(data: bytes) -> tuple[float, ...] | str:
    """Decode the data of one serialized ``std_msgs/Float64MultiArray``: an effort command.

    Returns the values, or a one-line reason why `data` is not a well-formed
    Float64MultiArray (see the module docstring). A layout is checked and ignored: the
    values are taken as one flat array, as ros2_control's forward command controllers do.
    Never raises.
    """
    if len(data) < _HEADER_SIZE:
        return f'malformed Float64MultiArray: {len(data)} bytes, no encapsulation header'
    try:
        if data[:2] != _LITTLE_ENDIAN_ID:
            return tuple(_deserialize_with_rmw(data, Float64MultiArray).data)
        dimensions, offset = _uint32(data, _HEADER_SIZE, 'layout.dim')
        if dimensions * _SMALLEST_DIMENSION > len(data) - offset:
            raise _Malformed(f'layout.dim: {dimensions} dimensions cannot fit in '
                             f'{len(data) - offset} bytes')
        for index in range(dimensions):
            _, offset = _string(data, offset, f'layout.dim[{index}].label')
            _, offset = _uint32(data, offset, f'layout.dim[{index}].size')
            _, offset = _uint32(data, offset, f'layout.dim[{index}].stride')
        _, offset = _uint32(data, offset, 'layout.data_offset')
        values, offset = _float64_array(data, offset, 'data')
        _check_end(data, offset, FLOAT64_ARRAY_SLACK)
    except _Malformed as malformed:
        return f'malformed Float64MultiArray: {malformed}'
    return values
