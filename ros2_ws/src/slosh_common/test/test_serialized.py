"""The serialized JointState and Float64MultiArray against rmw's own serializer (no ROS graph).

Two independent references: ``rclpy.serialization`` (rmw_fastrtps's typesupport) and
:class:`CdrWriter` below, a field-by-field XCDR1 writer in either byte order that also records
where its padding is (rmw leaves those bytes uninitialised, so they are compared as zeros).
"""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState, Temperature
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from slosh_common.serialized import (
    FLOAT64_ARRAY_SLACK,
    JOINT_STATE_SLACK,
    LITTLE_ENDIAN_CDR,
    Float64ArrayEncoder,
    JointStateDecoder,
    JointStateEncoder,
    decode_float64_array,
    leading_stamp_ns,
)

PROPERTY = settings(deadline=None, derandomize=True, database=None)

# Text without NUL (a C string ends there, so rmw itself would not give it back) and without
# surrogates (not UTF-8, so not a possible message).
TEXT = st.text(st.characters(exclude_categories=('Cs',), exclude_characters='\x00'),
               max_size=12)
SPECIAL = [math.nan, -math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, 1.7976931348623157e308]
FLOATS = st.one_of(st.sampled_from(SPECIAL), st.floats())
FLOAT_LISTS = st.lists(FLOATS, max_size=6)
SEC = st.integers(-2**31, 2**31 - 1)
NANOSEC = st.integers(0, 2**32 - 1)
UINT32 = st.integers(0, 2**32 - 1)


def bits(values) -> list[bytes]:
    """Floats as their IEEE bytes: nan, -0.0 and friends compare exactly."""
    return [struct.pack('<d', value) for value in values]


class CdrWriter:
    """XCDR1 written field by field (the reference the codec is checked against)."""

    def __init__(self, byte_order: str = '<') -> None:
        self.byte_order = byte_order
        self.data = bytearray(LITTLE_ENDIAN_CDR if byte_order == '<' else b'\x00\x00\x00\x00')
        self.padding: list[int] = []

    def align(self, size: int) -> None:
        while (len(self.data) - 4) % size:
            self.padding.append(len(self.data))
            self.data.append(0)

    def put(self, code: str, value) -> None:
        self.align(struct.calcsize(code))
        self.data += struct.pack(self.byte_order + code, value)

    def raw_string(self, payload: bytes) -> None:
        """A string whose bytes after the length are `payload` (normally text + NUL)."""
        self.put('I', len(payload))
        self.data += payload

    def string(self, text: str) -> None:
        self.raw_string(text.encode() + b'\x00')

    def float64s(self, values) -> None:
        self.put('I', len(values))
        for value in values:
            self.put('d', value)


def joint_state_cdr(msg: JointState, byte_order: str = '<') -> CdrWriter:
    writer = CdrWriter(byte_order)
    writer.put('i', msg.header.stamp.sec)
    writer.put('I', msg.header.stamp.nanosec)
    writer.string(msg.header.frame_id)
    writer.put('I', len(msg.name))
    for name in msg.name:
        writer.string(name)
    for values in (msg.position, msg.velocity, msg.effort):
        writer.float64s(values)
    return writer


def float64_array_cdr(msg: Float64MultiArray, byte_order: str = '<') -> CdrWriter:
    writer = CdrWriter(byte_order)
    writer.put('I', len(msg.layout.dim))
    for dimension in msg.layout.dim:
        writer.string(dimension.label)
        writer.put('I', dimension.size)
        writer.put('I', dimension.stride)
    writer.put('I', msg.layout.data_offset)
    writer.float64s(msg.data)
    return writer


def joint_state(names=(), position=(), velocity=(), effort=(), sec=0, nanosec=0,
                frame_id='') -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame_id
    msg.name, msg.position, msg.velocity, msg.effort = (
        list(names), list(position), list(velocity), list(effort))
    return msg


@st.composite
def joint_states(draw, equal_lengths: bool = False) -> JointState:
    names = draw(st.lists(TEXT, max_size=6))
    arrays = (st.lists(FLOATS, min_size=len(names), max_size=len(names)) if equal_lengths
              else FLOAT_LISTS)
    return joint_state(names, draw(arrays), draw(arrays), draw(arrays), draw(SEC),
                       draw(NANOSEC), draw(TEXT))


@st.composite
def float64_arrays(draw, with_layout: bool = True) -> Float64MultiArray:
    msg = Float64MultiArray()
    if with_layout:
        msg.layout.dim = [MultiArrayDimension(label=draw(TEXT), size=draw(UINT32),
                                              stride=draw(UINT32))
                          for _ in range(draw(st.integers(0, 3)))]
        msg.layout.data_offset = draw(UINT32)
    msg.data = draw(FLOAT_LISTS)
    return msg


def assert_read_as(decoder: JointStateDecoder, msg: JointState) -> None:
    assert decoder.names == tuple(msg.name)
    assert decoder.stamp_ns == msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    assert bits(decoder.position) == bits(msg.position)
    assert bits(decoder.velocity) == bits(msg.velocity)
    assert bits(decoder.effort) == bits(msg.effort)
    assert type(decoder.position) is tuple and type(decoder.velocity) is tuple
    assert type(decoder.effort) is tuple


def assert_same_joint_state(actual: JointState, expected: JointState) -> None:
    assert actual.header == expected.header
    assert actual.name == expected.name
    for field in ('position', 'velocity', 'effort'):
        assert bits(getattr(actual, field)) == bits(getattr(expected, field)), field


def assert_equal_but_padding(encoded: bytes, reference: CdrWriter, rmw_bytes: bytes,
                             slack: int) -> None:
    """`encoded` is the reference; rmw's bytes are too, padding zeroed, up to its end slack."""
    assert encoded == bytes(reference.data)
    rmw_zeroed = bytearray(rmw_bytes)
    for position in reference.padding:
        rmw_zeroed[position] = 0
    assert rmw_zeroed[:len(encoded)] == encoded
    assert 0 <= len(rmw_bytes) - len(encoded) <= slack


# --- decoding what rmw writes ----------------------------------------------------------------

@PROPERTY
@given(joint_states())
@example(joint_state(['joint_1', 'é', ''], [math.nan, math.inf, -0.0], [], [], -2**31,
                     2**32 - 1, 'world'))
@example(joint_state(['a'], [], [1.0], []))
@example(joint_state(['a'], [], [], [2.0]))
def test_joint_state_decoder_reads_what_rmw_serializes(msg):
    decoder = JointStateDecoder()
    assert decoder.read(serialize_message(msg)) is None
    assert_read_as(decoder, msg)


@PROPERTY
@given(float64_arrays())
@example(Float64MultiArray(data=[math.nan, -0.0, -math.inf]))
def test_float64_array_decoder_reads_what_rmw_serializes(msg):
    values = decode_float64_array(serialize_message(msg))
    assert type(values) is tuple
    assert bits(values) == bits(msg.data)


def test_empty_velocity_and_effort_are_legal():
    decoder = JointStateDecoder()
    msg = joint_state(['joint_1', 'joint_2'], [0.5, 0.25])
    assert decoder.read(serialize_message(msg)) is None
    assert (decoder.position, decoder.velocity, decoder.effort) == ((0.5, 0.25), (), ())


def test_the_decoders_accept_rmws_trailing_slack_and_no_more():
    # Empty float64[] fields are where rmw_serialize leaves the most after the message.
    msg = joint_state(frame_id='world')
    exact = bytes(joint_state_cdr(msg).data)
    rmw_bytes = serialize_message(msg)
    assert len(rmw_bytes) - len(exact) == JOINT_STATE_SLACK  # the worst case, seen
    decoder = JointStateDecoder()
    assert decoder.read(exact + bytes(JOINT_STATE_SLACK)) is None
    assert 'at most 12' in decoder.read(exact + bytes(JOINT_STATE_SLACK + 1))

    command = bytes(float64_array_cdr(Float64MultiArray()).data)
    assert len(serialize_message(Float64MultiArray())) - len(command) == FLOAT64_ARRAY_SLACK
    assert decode_float64_array(command + bytes(FLOAT64_ARRAY_SLACK)) == ()
    # One value too few in the count: the 8 bytes left are a value, not padding.
    short = bytearray(Float64ArrayEncoder(2).encode([1.0, 2.0]))
    short[12:16] = struct.pack('<I', 1)
    assert 'at most 4' in decode_float64_array(bytes(short))


# --- encoding --------------------------------------------------------------------------------

@PROPERTY
@given(joint_states(equal_lengths=True))
@example(joint_state())
def test_joint_state_encoder_writes_rmws_message_with_zero_padding(msg):
    encoder = JointStateEncoder(msg.name, msg.header.frame_id)
    encoded = encoder.encode(msg.header.stamp.sec, msg.header.stamp.nanosec, msg.position,
                             msg.velocity, msg.effort)
    assert type(encoded) is bytes
    assert_same_joint_state(deserialize_message(encoded, JointState), msg)
    assert_equal_but_padding(encoded, joint_state_cdr(msg), serialize_message(msg),
                             JOINT_STATE_SLACK)


@PROPERTY
@given(float64_arrays(with_layout=False))
def test_float64_array_encoder_writes_rmws_message_with_zero_padding(msg):
    encoded = Float64ArrayEncoder(len(msg.data)).encode(msg.data)
    assert type(encoded) is bytes
    decoded = deserialize_message(encoded, Float64MultiArray)
    assert decoded.layout == msg.layout and bits(decoded.data) == bits(msg.data)
    assert_equal_but_padding(encoded, float64_array_cdr(msg), serialize_message(msg),
                             FLOAT64_ARRAY_SLACK)


def test_the_same_input_gives_the_same_bytes():
    names = ['arm_joint_1', 'arm_joint_2', 'tank_joint']
    values = ([0.1, -0.0, math.nan], [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    first = JointStateEncoder(names, 'world')
    second = JointStateEncoder(names, 'world')
    assert first.encode(7, 8, *values) == first.encode(7, 8, *values) == second.encode(7, 8,
                                                                                        *values)
    assert Float64ArrayEncoder(3).encode(values[0]) == Float64ArrayEncoder(3).encode(values[0])


def test_the_decoders_read_what_the_encoders_write():
    decoder = JointStateDecoder()
    encoder = JointStateEncoder(['joint_1', 'joint_2'], 'base')
    assert decoder.read(encoder.encode(3, 4, [1.0, 2.0], [3.0, 4.0], [5.0, 6.0])) is None
    assert_read_as(decoder, joint_state(['joint_1', 'joint_2'], [1.0, 2.0], [3.0, 4.0],
                                        [5.0, 6.0], 3, 4))
    assert decode_float64_array(Float64ArrayEncoder(2).encode([-1.5, 2.5])) == (-1.5, 2.5)
    assert decode_float64_array(Float64ArrayEncoder(0).encode([])) == ()


@pytest.mark.parametrize('call, match', [
    (lambda: JointStateEncoder(['a', 'b']).encode(0, 0, [1.0], [1.0, 2.0], [1.0, 2.0]),
     'need 2 values each'),
    (lambda: JointStateEncoder(['a']).encode(0, 0, [1.0], [1.0], []), 'need 1 values each'),
    (lambda: JointStateEncoder(['a']).encode(2**31, 0, [1.0], [1.0], [1.0]), 'cannot serialize'),
    (lambda: JointStateEncoder(['a']).encode(0, -1, [1.0], [1.0], [1.0]), 'cannot serialize'),
    (lambda: JointStateEncoder(['a']).encode(0, 0, ['x'], [1.0], [1.0]), 'cannot serialize'),
    (lambda: JointStateEncoder(['a\x00b']), 'NUL'),
    (lambda: JointStateEncoder(['a'], 'frame\x00'), 'NUL'),
    (lambda: Float64ArrayEncoder(2).encode([1.0]), '1 values, the encoder takes 2'),
    (lambda: Float64ArrayEncoder(1).encode([None]), 'cannot serialize'),
    (lambda: Float64ArrayEncoder(-1), 'size must be'),
])
def test_bad_encoder_input_is_a_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_a_name_that_is_not_text_is_a_type_error():
    with pytest.raises(TypeError, match='names\\[1\\] must be a str'):
        JointStateEncoder(['a', 3])


# --- the names tuple -------------------------------------------------------------------------

def with_dirty_padding(writer: CdrWriter) -> bytes:
    """The writer's message with garbage in its padding, as rmw_serialize may leave it."""
    data = bytearray(writer.data)
    for position in writer.padding:
        data[position] = 0xA5
    return bytes(data)


def test_names_stay_the_same_tuple_while_their_bytes_do():
    names = ['arm_joint_1', 'tank', 'gripper']  # padding after 'tank'
    decoder = JointStateDecoder()
    zeros = [0.0, 0.0, 0.0]
    assert decoder.read(JointStateEncoder(names).encode(0, 0, zeros, zeros, zeros)) is None
    first = decoder.names
    assert first == tuple(names)
    for message in (
            JointStateEncoder(names).encode(5, 6, [3.0, 4.0, 5.0], zeros, zeros),
            with_dirty_padding(joint_state_cdr(joint_state(names, [1.0]))),
            b'\x00\x01\x00\x00 not a joint state',  # rejected, so nothing changes
            bytes(joint_state_cdr(joint_state(names, [9.0]), '>').data),  # rmw's path
            serialize_message(joint_state(names, [1.0, 2.0])),
            JointStateEncoder(names, 'a_longer_frame').encode(0, 0, zeros, zeros, zeros),
    ):
        assert decoder.read(message) is None or message.endswith(b'not a joint state')
        assert decoder.names is first

    renamed = ['arm_joint_1', 'tank', 'grippe_']  # same count and sizes, one byte differs
    assert decoder.read(JointStateEncoder(renamed).encode(0, 0, zeros, zeros, zeros)) is None
    assert decoder.names == tuple(renamed) and decoder.names is not first
    second = decoder.names
    assert decoder.read(serialize_message(joint_state(renamed))) is None
    assert decoder.names is second
    assert decoder.read(JointStateEncoder(names[:2]).encode(0, 0, *[zeros[:2]] * 3)) is None
    assert decoder.names == tuple(names[:2])


def test_names_read_by_rmw_replace_the_little_endian_ones():
    decoder = JointStateDecoder()
    little_endian = JointStateEncoder(['a']).encode(0, 0, [1.0], [0.0], [0.0])
    assert decoder.read(little_endian) is None
    first = decoder.names
    assert decoder.read(bytes(joint_state_cdr(joint_state(['b']), '>').data)) is None
    assert decoder.names == ('b',)
    assert decoder.read(little_endian) is None
    assert decoder.names == ('a',) and decoder.names is not first


# One decoder reads a stream: a message shaped like the one before (same size, frame_id,
# names and counts) is read in one call, anything else field by field. Shapes repeat here, and
# (3, 0, 0), (0, 3, 0), (0, 0, 3) are the same size with the same names: only the counts differ.
STREAM_NAMES = st.sampled_from([('a', 'b', 'c'), ('a', 'b', 'c'), ('x',), ()])
STREAM_COUNTS = st.sampled_from([(3, 3, 3), (3, 3, 3), (3, 0, 0), (0, 3, 0), (0, 0, 3),
                                 (2, 3, 1)])


@st.composite
def stream_items(draw) -> tuple[JointState, bytes, bool]:
    """A message, its bytes (rmw's, ours, big-endian, or damaged), and whether it is valid."""
    counts = draw(STREAM_COUNTS)
    msg = joint_state(draw(STREAM_NAMES),
                      *(draw(st.lists(FLOATS, min_size=c, max_size=c)) for c in counts),
                      draw(SEC), draw(NANOSEC), draw(st.sampled_from(['', 'world'])))
    form = draw(st.sampled_from(['rmw', 'rmw', 'ours', 'big-endian', 'truncated']))
    if form == 'rmw':
        return msg, serialize_message(msg), True
    if form == 'big-endian':
        return msg, bytes(joint_state_cdr(msg, '>').data), True
    data = bytes(joint_state_cdr(msg).data)
    if form == 'ours':
        return msg, data, True
    return msg, data[:-draw(st.integers(1, 8))], False


@PROPERTY
@given(st.lists(stream_items(), min_size=1, max_size=16))
def test_one_decoder_reads_a_stream_of_shapes_as_rmw_does(items):
    decoder = JointStateDecoder()
    for msg, data, valid in items:
        before = (decoder.names, decoder.stamp_ns, decoder.position, decoder.velocity)
        reason = decoder.read(data)
        if valid:
            assert reason is None, reason
            assert_read_as(decoder, msg)
        else:
            assert reason is not None
            assert (decoder.names, decoder.stamp_ns, decoder.position,
                    decoder.velocity) == before


# --- big-endian: rmw's typesupport -----------------------------------------------------------

@PROPERTY
@given(joint_states())
def test_big_endian_joint_state_goes_through_rmw(msg):
    decoder = JointStateDecoder()
    assert decoder.read(bytes(joint_state_cdr(msg, '>').data)) is None
    assert_read_as(decoder, msg)


@PROPERTY
@given(float64_arrays())
def test_big_endian_float64_array_goes_through_rmw(msg):
    assert bits(decode_float64_array(bytes(float64_array_cdr(msg, '>').data))) == bits(msg.data)


# --- the header stamp alone --------------------------------------------------------------------

@PROPERTY
@given(SEC, NANOSEC, TEXT, FLOATS)
def test_the_stamp_of_any_stamped_message_rmw_serializes(sec, nanosec, frame_id, value):
    msg = Temperature(temperature=value)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame_id
    assert leading_stamp_ns(serialize_message(msg)) == sec * 10**9 + nanosec


@PROPERTY
@given(joint_states())
def test_the_stamp_of_a_big_endian_message(msg):
    stamp = msg.header.stamp
    assert (leading_stamp_ns(bytes(joint_state_cdr(msg, '>').data))
            == stamp.sec * 10**9 + stamp.nanosec)


@pytest.mark.parametrize('data', [b'', LITTLE_ENDIAN_CDR + bytes(7),
                                  b'\x00\x07\x00\x00' + bytes(8)])
def test_bytes_without_a_readable_stamp_are_a_value_error(data):
    with pytest.raises(ValueError):
        leading_stamp_ns(data)


def test_an_encapsulation_rmw_rejects_is_a_reason():
    body = JointStateEncoder(['a']).encode(0, 0, [1.0], [0.0], [0.0])[4:]
    reason = JointStateDecoder().read(b'\x01\x00\x00\x00' + body)
    assert reason.startswith('malformed JointState: encapsulation 0100, rmw: ')
    assert '\n' not in reason
    assert decode_float64_array(b'\x01\x00\x00\x00' + body).startswith(
        'malformed Float64MultiArray: encapsulation 0100, rmw: ')


# --- malformed bytes -------------------------------------------------------------------------

VALID_JOINT_STATES = {
    'encoder': JointStateEncoder(['joint_1', 'ü'], 'world').encode(1, 2, [1.0, 2.0],
                                                                    [3.0, 4.0], [5.0, 6.0]),
    'empty arrays': bytes(joint_state_cdr(joint_state(['joint_1'], frame_id='w')).data),
    'big-endian': bytes(joint_state_cdr(joint_state(['joint_1'], [1.0], [2.0], [3.0], 1, 2,
                                                    'world'), '>').data),
}
VALID_FLOAT64_ARRAYS = {
    'encoder': Float64ArrayEncoder(3).encode([1.0, 2.0, 3.0]),
    'layout': bytes(float64_array_cdr(Float64MultiArray(
        layout=MultiArrayLayout(dim=[MultiArrayDimension(label='joints', size=2, stride=2)],
                                data_offset=1),
        data=[1.0, 2.0])).data),
    'big-endian': bytes(float64_array_cdr(Float64MultiArray(data=[1.0, 2.0]), '>').data),
}


@pytest.mark.parametrize('name', VALID_JOINT_STATES)
def test_every_truncated_joint_state_is_a_reason(name):
    valid = VALID_JOINT_STATES[name]
    decoder = JointStateDecoder()
    assert decoder.read(valid) is None
    before = (decoder.names, decoder.stamp_ns, decoder.position, decoder.velocity)
    for length in range(len(valid)):
        reason = decoder.read(valid[:length])
        assert isinstance(reason, str) and reason.startswith('malformed JointState: '), length
        assert (decoder.names, decoder.stamp_ns, decoder.position, decoder.velocity) == before


@pytest.mark.parametrize('name', VALID_FLOAT64_ARRAYS)
def test_every_truncated_float64_array_is_a_reason(name):
    valid = VALID_FLOAT64_ARRAYS[name]
    assert type(decode_float64_array(valid)) is tuple
    for length in range(len(valid)):
        reason = decode_float64_array(valid[:length])
        assert isinstance(reason, str), length
        assert reason.startswith('malformed Float64MultiArray: '), length


def joint_state_with_name(payload: bytes) -> bytes:
    """A little-endian JointState whose one name's bytes after its length are `payload`."""
    writer = CdrWriter()
    writer.put('i', 0)
    writer.put('I', 0)
    writer.string('')
    writer.put('I', 1)
    writer.raw_string(payload)
    for _ in range(3):
        writer.float64s([])
    return bytes(writer.data)


def with_uint32(message: bytes, offset: int, value: int) -> bytes:
    return message[:offset] + struct.pack('<I', value) + message[offset + 4:]


# rmw_too: rmw's typesupport rejects it as well (it does not check a string's NUL or UTF-8).
@pytest.mark.parametrize('message, reason, rmw_too', [
    (joint_state_with_name(b'joint\x00'), None, False),
    (joint_state_with_name(b'joint'), 'name[0]: a string must end with its only NUL', False),
    (joint_state_with_name(b''), 'name[0]: a string must end with its only NUL', False),
    (joint_state_with_name(b'jo\x00nt\x00'), 'name[0]: a string must end with its only NUL',
     False),
    (joint_state_with_name(b'\xffjoint\x00'), 'name[0]: not UTF-8', False),
    (joint_state_with_name(b'\xed\xa0\x80\x00'), 'name[0]: not UTF-8', False),  # a surrogate
    (with_uint32(joint_state_with_name(b'j\x00'), 12, 2**32 - 1),
     'header.frame_id: a string of 4294967295 bytes', True),
    (with_uint32(joint_state_with_name(b'j\x00'), 20, 2**32 - 1),
     'name: 4294967295 strings cannot fit', True),
    (with_uint32(joint_state_with_name(b'j\x00'), 32, 2), 'position: 2 float64s, 8 bytes left',
     True),
    (with_uint32(joint_state_with_name(b'j\x00'), 32, 2**32 - 1), 'position: 4294967295', True),
    (b'\x00\x01\x00\x00' + bytes(7), 'header.stamp: the message ends at byte 11', True),
    (b'\x00\x01\x00', 'malformed JointState: 3 bytes, no encapsulation header', True),
])
def test_malformed_joint_states_give_their_reason(message, reason, rmw_too):
    result = JointStateDecoder().read(message)
    if reason is None:
        assert result is None
    else:
        assert reason in result
    try:
        deserialize_message(message, JointState)
    except Exception:
        assert rmw_too
    else:
        assert not rmw_too


@pytest.mark.parametrize('message, reason', [
    (bytes(float64_array_cdr(Float64MultiArray(layout=MultiArrayLayout(dim=[
        MultiArrayDimension(label='gelenk_ü', size=3, stride=3)]), data=[1.0])).data), None),
    (with_uint32(Float64ArrayEncoder(1).encode([1.0]), 4, 2**32 - 1),
     'layout.dim: 4294967295 dimensions cannot fit in'),
    (with_uint32(Float64ArrayEncoder(1).encode([1.0]), 12, 2), 'data: 2 float64s, 8 bytes left'),
    (with_uint32(bytes(float64_array_cdr(Float64MultiArray(layout=MultiArrayLayout(dim=[
        MultiArrayDimension(label='joints')]))).data), 12, 0x6f6a),
     'layout.dim[0].label: a string must end with its only NUL'),
    (b'', 'malformed Float64MultiArray: 0 bytes, no encapsulation header'),
])
def test_malformed_float64_arrays_give_their_reason(message, reason):
    result = decode_float64_array(message)
    if reason is None:
        assert type(result) is tuple
    else:
        assert reason in result


def test_a_label_that_is_not_utf8_is_a_reason():
    writer = CdrWriter()
    writer.put('I', 1)
    writer.raw_string(b'\xff\x00')
    writer.put('I', 0)
    writer.put('I', 0)
    writer.put('I', 0)
    writer.float64s([1.0])
    assert 'layout.dim[0].label: not UTF-8' in decode_float64_array(bytes(writer.data))


# --- fuzzing: never raise, and agree with rmw on what is accepted ----------------------------

@PROPERTY
@given(st.binary(max_size=200))
def test_any_bytes_give_a_state_or_a_reason(data):
    assert_decoded_or_reason(data)


@PROPERTY
@given(st.binary(max_size=200))
def test_any_little_endian_body_gives_a_state_or_a_reason(body):
    assert_decoded_or_reason(LITTLE_ENDIAN_CDR + body)


@PROPERTY
@given(st.sampled_from([*VALID_JOINT_STATES.values(), *VALID_FLOAT64_ARRAYS.values()]),
       st.data())
def test_damaged_messages_give_a_state_or_a_reason(valid, data):
    start = data.draw(st.integers(0, len(valid)))
    end = data.draw(st.integers(start, min(len(valid), start + 8)))
    damaged = valid[:start] + data.draw(st.binary(max_size=8)) + valid[end:]
    assert_decoded_or_reason(damaged)


def assert_decoded_or_reason(data: bytes) -> None:
    """Neither decoder raises; what the little-endian reader accepts, rmw reads the same."""
    decoder = JointStateDecoder()
    reason = decoder.read(data)
    if reason is None:
        if data[:2] == LITTLE_ENDIAN_CDR[:2]:
            rmw_msg = deserialize_message(data, JointState)
            assert_read_as(decoder, rmw_msg)
        assert all(type(name) is str for name in decoder.names)
    else:
        assert isinstance(reason, str) and '\n' not in reason

    values = decode_float64_array(data)
    if isinstance(values, tuple):
        if data[:2] == LITTLE_ENDIAN_CDR[:2]:
            assert bits(values) == bits(deserialize_message(data, Float64MultiArray).data)
        assert all(type(value) is float for value in values)
    else:
        assert isinstance(values, str) and '\n' not in values
