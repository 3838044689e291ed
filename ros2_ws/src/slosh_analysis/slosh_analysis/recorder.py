"""Record the slosh topics as serialized CDR and write them to one MCAP file.

The recorder subscribes with ``raw=True`` (the callbacks get the CDR bytes, nothing is
deserialized while the run goes on), keeps every message in memory with its receive time, and
writes ``recording.mcap`` at the end in the ROS 2 profile: schema encoding ``ros2msg`` with
the full concatenated definitions (:mod:`slosh_analysis.message_definitions`), message encoding
``cdr``, log time = receive time (wall clock, ns), publish time = the header stamp (plant time)
where the message has one. Foxglove and PlotJuggler open the file directly, and
``mcap_ros2.reader.read_ros2_messages`` decodes it.

The latest ``/joint_states`` stamp is tracked all the time, so the scenario knows the plant
time; messages are kept only between :meth:`Recorder.start` and :meth:`Recorder.stop`.
"""

from __future__ import annotations

import heapq
import importlib
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from slosh_analysis.message_definitions import full_definition
from slosh_common.serialized import leading_stamp_ns

__all__ = ['RECORDED_TOPICS', 'Recorder', 'TopicSpec', 'message_class']


@dataclass(frozen=True)
class TopicSpec:
    """A recorded topic: its name, its ``pkg/msg/Type`` and whether it starts with a stamp."""

    name: str
    type_name: str
    stamped: bool


RECORDED_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec('/joint_states', 'sensor_msgs/msg/JointState', True),
    TopicSpec('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray', False),
    TopicSpec('/slosh_plant_sim/liquid_state', 'slosh_msgs/msg/LiquidState', True),
    TopicSpec('/slosh_controller/status', 'slosh_msgs/msg/ControllerStatus', True),
    TopicSpec('/clock', 'rosgraph_msgs/msg/Clock', True),
)
"""Every topic of a pour (docs/INTERFACES.md). Header stamps and Clock's ``clock`` both sit right
after the 4-byte CDR encapsulation header."""

RECORDER_DEPTH = 1000
"""Reader history depth: room for a burst while the callback thread is busy."""

def message_class(type_name: str) -> type:
    """Import and return the Python class of ``pkg/msg/Type``."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def _stamp_or(data: bytes, default: int | None) -> int | None:
    """Return the stamp (ns) a serialized message starts with, or ``default`` if unreadable."""
    try:
        return leading_stamp_ns(data)
    except ValueError:
        return default


def _reader_qos(node: Node, topic: str) -> QoSProfile:
    """RELIABLE if every discovered writer is reliable (none yet: best effort), like rosbag2."""
    publishers = node.get_publishers_info_by_topic(topic)
    reliable = bool(publishers) and all(
        p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        history=HistoryPolicy.KEEP_LAST, depth=RECORDER_DEPTH,
        durability=DurabilityPolicy.VOLATILE)


class Recorder:
    """Raw subscriptions to the pour's topics, kept in memory and written as MCAP.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the subscriptions (spun elsewhere).
    topics : sequence of TopicSpec, optional
        What to record; default :data:`RECORDED_TOPICS`.
    """

    def __init__(self, node: Node, topics: Sequence[TopicSpec] = RECORDED_TOPICS) -> None:
        self.node = node
        self.topics = tuple(topics)
        self.messages: dict[str, list[tuple[int, bytes]]] = {t.name: [] for t in self.topics}
        self.reliability: dict[str, str] = {}
        self.seen: dict[str, int] = {t.name: 0 for t in self.topics}
        """Messages received per topic, kept or not."""
        self.latest_plant_time_ns: int | None = None
        self.latest_plant_time_wall = time.monotonic()
        self.latest: dict[str, bytes] = {}
        """The last CDR message of each topic, kept or not."""
        self.on_plant_time: Callable[[int, dict[str, bytes]], None] | None = None
        """Called (on the executor's thread) with each new /joint_states stamp (ns) and
        :attr:`latest`; it must return at once (the live view queues and leaves)."""
        self._recording = False
        self._lock = threading.Lock()
        self._subscriptions: list[Any] = []

    # -- subscriptions -----------------------------------------------------------------------
    def subscribe(self) -> None:
        """Create the raw subscriptions, matching each topic's writers' reliability."""
        for topic in self.topics:
            qos = _reader_qos(self.node, topic.name)
            self.reliability[topic.name] = qos.reliability.name.lower()
            callback = (self._on_joint_state if topic.name == '/joint_states'
                        else self._make_callback(topic.name))
            self._subscriptions.append(self.node.create_subscription(
                message_class(topic.type_name), topic.name, callback, qos, raw=True))

    def _make_callback(self, topic: str) -> Any:
        store = self.messages[topic]
        seen = self.seen

        latest = self.latest

        def on_message(data: bytes) -> None:
            seen[topic] += 1
            latest[topic] = data
            if self._recording:
                store.append((time.time_ns(), data))
        return on_message

    def _on_joint_state(self, data: bytes) -> None:
        received = time.time_ns()
        self.seen['/joint_states'] += 1
        stamp = _stamp_or(data, None)
        if stamp is None:  # not XCDR1, or too short: no plant time, and nothing to keep
            return
        self.latest['/joint_states'] = data
        if stamp != self.latest_plant_time_ns:
            self.latest_plant_time_ns = stamp
            self.latest_plant_time_wall = time.monotonic()
            if self.on_plant_time is not None:
                self.on_plant_time(stamp, self.latest)
        if self._recording:
            self.messages['/joint_states'].append((received, data))

    @property
    def plant_time(self) -> float | None:
        """Stamp of the latest /joint_states, s (None before the first)."""
        stamp = self.latest_plant_time_ns
        return None if stamp is None else stamp * 1e-9

    def start(self) -> None:
        """Start keeping messages."""
        self._recording = True

    def stop(self) -> None:
        """Stop keeping messages (the subscriptions stay)."""
        self._recording = False

    def counts(self) -> dict[str, int]:
        """Return the number of messages kept per topic."""
        return {name: len(kept) for name, kept in self.messages.items()}

    def wall_time_ns(self, plant_time_ns: np.ndarray) -> np.ndarray:
        """Return when (receive time, ns) the kept /joint_states reached each plant time (ns).

        Interpolated between the kept joint states, held at the ends: the log time of a
        message derived from the plant state, so it plays in step with the recorded topics.
        """
        kept = list(self.messages['/joint_states'])
        if not kept:
            return np.asarray(plant_time_ns, dtype=np.int64)
        stamps = np.array([leading_stamp_ns(d) for _, d in kept], dtype=float)  # all read
        received = np.array([t for t, _ in kept], dtype=float)
        order = np.argsort(stamps, kind='stable')
        return np.interp(np.asarray(plant_time_ns, dtype=float), stamps[order],
                         received[order]).round().astype(np.int64)

    # -- output ------------------------------------------------------------------------------
    def _ordered(self, extra_channels: Sequence[Any] = ()
                 ) -> Iterator[tuple[int, int, str, bytes, int | None]]:
        """Yield (log time, sequence, topic, data, publish time or None) in log-time order."""
        streams = [[(t, k, topic.name, d, None)
                    for k, (t, d) in enumerate(list(self.messages[topic.name]))]
                   for topic in self.topics]
        streams += [[(t, k, channel.topic, d, p) for k, (t, p, d) in enumerate(channel.messages)]
                    for channel in extra_channels]
        return heapq.merge(*streams, key=lambda m: m[:2])

    def write_mcap(self, path: str | Path, extra_channels: Sequence[Any] = ()
                   ) -> dict[str, int]:
        """Write every kept message to an MCAP file (ROS 2 profile, ``ros2msg`` + ``cdr``).

        Parameters
        ----------
        path : path-like
            The output file.
        extra_channels : sequence, optional
            Channels made after the run (the 3D scene), each with ``topic``, ``schema_name``,
            ``schema_encoding``, ``schema_data``, ``message_encoding`` and ``messages``, a
            list of (log time, publish time, data) in log-time order
            (:class:`slosh_analysis.scene.RecordedChannel`).

        Returns
        -------
        dict of str to int
            Messages written per topic.
        """
        stamped = {t.name: t.stamped for t in self.topics}
        written = {t.name: 0 for t in self.topics} | {c.topic: 0 for c in extra_channels}
        with open(path, 'wb') as stream:
            writer = Writer(stream, compression=CompressionType.ZSTD)
            writer.start(profile='ros2', library='slosh_analysis recorder')
            channels = {}
            for topic in self.topics:
                schema = writer.register_schema(
                    name=topic.type_name, encoding='ros2msg',
                    data=full_definition(topic.type_name).encode())
                channels[topic.name] = writer.register_channel(
                    topic=topic.name, message_encoding='cdr', schema_id=schema,
                    metadata={'offered_qos_reliability': self.reliability.get(topic.name, '')})
            for channel in extra_channels:
                schema = writer.register_schema(name=channel.schema_name,
                                                encoding=channel.schema_encoding,
                                                data=channel.schema_data)
                channels[channel.topic] = writer.register_channel(
                    topic=channel.topic, message_encoding=channel.message_encoding,
                    schema_id=schema)
            for log_time, sequence, name, data, publish_time in self._ordered(extra_channels):
                if publish_time is None:
                    publish_time = _stamp_or(data, log_time) if stamped[name] else log_time
                writer.add_message(channel_id=channels[name], log_time=log_time, data=data,
                                   publish_time=publish_time, sequence=sequence)
                written[name] += 1
            writer.finish()
        return written

    def decoded(self, topic: str) -> list[tuple[int, Any]]:
        """Return the kept messages of one topic deserialized, with their receive times.

        Parameters
        ----------
        topic : str
            One of the recorded topic names.

        Returns
        -------
        list of (int, message)
            Receive time (ns, wall clock) and the rclpy message object.
        """
        from rclpy.serialization import deserialize_message
        spec = next(t for t in self.topics if t.name == topic)
        cls = message_class(spec.type_name)
        return [(t, deserialize_message(d, cls)) for t, d in list(self.messages[topic])]
