"""A test's record of a 1 kHz topic: messages kept serialized, by header stamp.

A free-running lockstep loop steps several times faster than 1 kHz. A normally scheduled test
process that deserializes every message of ``/joint_states`` or ``~/liquid_state`` then falls
behind, and with an EventsExecutor its own action and service answers wait behind thousands of
queued messages. Reading only the stamp keeps up; a message is deserialized when a test looks
it up.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message

from slosh_common.serialized import leading_stamp_ns


class SerializedByStamp(Mapping[int, Any]):
    """Messages of one stamped topic by header stamp (ns), deserialized on first lookup.

    Feed it with :meth:`add` (the callback of a ``raw=True`` subscription), or let
    :meth:`subscribe` make that subscription. A later message with the same stamp replaces the
    earlier one. A message looked up is kept deserialized: a test that scans the record again
    pays only for the new ones.

    Attributes
    ----------
    newest : int | None, ns — the largest stamp kept (None before the first message).
    unreadable : int — messages dropped because they hold no stamp (a test's malformed input).
    """

    def __init__(self, message_type: type) -> None:
        self._type = message_type
        self._data: dict[int, bytes] = {}
        self._messages: dict[int, Any] = {}
        self.newest: int | None = None
        self.unreadable = 0

    @classmethod
    def subscribe(cls, node: Any, message_type: type, topic: str,
                  qos: QoSProfile | int) -> SerializedByStamp:
        """Return a record of ``topic`` that ``node`` fills from a raw subscription."""
        record = cls(message_type)
        node.create_subscription(message_type, topic, record.add, qos, raw=True)
        return record

    def add(self, data: bytes) -> None:
        """Keep one serialized message under its stamp."""
        try:
            stamp = leading_stamp_ns(data)
        except ValueError:
            self.unreadable += 1
            return
        self._data[stamp] = data
        self._messages.pop(stamp, None)
        if self.newest is None or stamp > self.newest:
            self.newest = stamp

    def latest(self) -> Any | None:
        """Return the message with the largest stamp, or None before the first."""
        return None if self.newest is None else self[self.newest]

    def __getitem__(self, stamp: int) -> Any:
        message = self._messages.get(stamp)
        if message is None:
            message = self._messages[stamp] = deserialize_message(self._data[stamp], self._type)
        return message

    def __contains__(self, stamp: object) -> bool:
        return stamp in self._data

    def __iter__(self) -> Iterator[int]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def clear(self) -> None:
        """Forget every message kept so far."""
        self._data.clear()
        self._messages.clear()
        self.newest = None
