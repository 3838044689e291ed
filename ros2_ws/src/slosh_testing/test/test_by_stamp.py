"""SerializedByStamp: a record of a stamped topic kept serialized (no ROS graph needed)."""

from __future__ import annotations

from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from slosh_testing.by_stamp import SerializedByStamp


def joint_state(sec: int, nanosec: int, position: float) -> bytes:
    msg = JointState(name=['a'], position=[position])
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return serialize_message(msg)


def test_messages_are_found_by_stamp_and_read_back_whole():
    record = SerializedByStamp(JointState)
    for sec, nanosec, position in [(2, 5, 0.5), (1, 999_999_999, 0.25), (3, 0, 1.0)]:
        record.add(joint_state(sec, nanosec, position))
    assert sorted(record) == [1_999_999_999, 2_000_000_005, 3_000_000_000]
    assert record.newest == 3_000_000_000
    assert record[2_000_000_005].position.tolist() == [0.5]
    assert record.latest().position.tolist() == [1.0]
    assert 1_999_999_999 in record and 5 not in record and len(record) == 3


def test_a_later_message_with_the_same_stamp_replaces_the_one_looked_up():
    record = SerializedByStamp(JointState)
    record.add(joint_state(1, 0, 0.5))
    assert record[10**9].position.tolist() == [0.5]
    record.add(joint_state(1, 0, 0.75))
    assert record[10**9].position.tolist() == [0.75]


def test_bytes_without_a_stamp_are_counted_and_change_nothing():
    record = SerializedByStamp(JointState)
    record.add(joint_state(1, 0, 0.5))
    record.add(b'\x00\x01\x00\x00\x01')
    assert record.unreadable == 1 and list(record) == [10**9] and record.newest == 10**9


def test_clear_forgets_everything():
    record = SerializedByStamp(JointState)
    record.add(joint_state(1, 0, 0.5))
    record.clear()
    assert len(record) == 0 and record.newest is None and record.latest() is None
