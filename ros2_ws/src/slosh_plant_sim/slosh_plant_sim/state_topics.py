"""The plant's state publishers, each with one preallocated message refilled per publication.

:meth:`StateTopics.sample` takes the plant's state after a step; :meth:`StateTopics.publish`
sends it at the next deadline: ``/joint_states`` first (its stamp is the plant time the others
repeat), then ``/clock`` in lockstep (CDR bytes, ``messages.serialize_clock``, while a reader
of it is matched: a message nobody reads still costs its write), ``~/load_cell`` when
``load_cell.enabled`` (a :class:`~slosh_plant_sim.load_cell.LoadCell` reading of the sampled
volume), and a due ``~/liquid_state``. QoS: ``slosh_common.qos.STREAM_WRITER`` for all of them.
"""

from __future__ import annotations

import math
import time

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from slosh_common.qos import STREAM_WRITER
from slosh_model.parameters import JointMap, PouringSystem
from slosh_msgs.msg import LiquidState
from slosh_plant_sim.load_cell import LoadCell
from slosh_plant_sim.loop_stats import LoopStats
from slosh_plant_sim.messages import (
    fill_liquid_state,
    fill_load_cell,
    joint_state_encoder,
    load_cell_message,
    serialize_clock,
    serialize_joint_state,
)
from slosh_plant_sim.parameters import PlantSimSettings
from slosh_plant_sim.plant import PlantSimulator


class StateTopics:
    """Publish the plant's sampled state on every state topic of ``node``.

    Parameters
    ----------
    node : Node — the plant's node (``~/`` names are its).
    settings : PlantSimSettings — ``clock_mode`` (lockstep: ``/clock`` too) and ``load_cell.*``.
    system : PouringSystem — the tank and liquid the load cell weighs.
    stats : LoopStats — where the publication costs are recorded.
    joint_map : JointMap — the robot's joint names of ``/joint_states`` (the description's).
    """

    def __init__(self, node: Node, settings: PlantSimSettings, system: PouringSystem,
                 stats: LoopStats, joint_map: JointMap) -> None:
        lockstep = settings.clock_mode == 'lockstep'
        load_cell = (LoadCell(system, settings.load_cell_noise, settings.load_cell_seed)
                     if settings.load_cell_enabled else None)
        self.load_cell = load_cell
        self._stats = stats
        self._joint_pub = node.create_publisher(JointState, '/joint_states', STREAM_WRITER)
        self._liquid_pub = node.create_publisher(LiquidState, '~/liquid_state', STREAM_WRITER)
        self._clock_pub = (node.create_publisher(ClockMsg, '/clock', STREAM_WRITER)
                           if lockstep else None)
        self._load_cell_pub = (node.create_publisher(WrenchStamped, '~/load_cell', STREAM_WRITER)
                               if load_cell is not None else None)
        self._joint_encoder = joint_state_encoder(joint_map)
        self._liquid_msg = LiquidState()
        self._load_cell_msg = load_cell_message()

    def use(self, settings: PlantSimSettings, system: PouringSystem) -> None:
        """Take new ``load_cell.noise`` and the tank and liquid to weigh (after a reset)."""
        if self.load_cell is not None:
            self.load_cell.use(system)
            self.load_cell.noise = settings.load_cell_noise

    def sample(self, plant: PlantSimulator, liquid: bool) -> None:
        """Take the plant's state to publish next (its liquid state too if ``liquid``)."""
        self._joint = plant.joint_sample()
        self._volume = plant.volume
        self._liquid = plant.liquid_sample() if liquid else None

    def publish(self) -> None:
        """Publish the last sample: the joint state, then the other topics."""
        joint, liquid = self._joint, self._liquid
        begin = time.monotonic_ns()
        self._joint_pub.publish(serialize_joint_state(self._joint_encoder, joint))
        end = time.monotonic_ns()
        self._stats.joint_publish.add(end - begin)
        if self._clock_pub is not None and self._clock_pub.get_subscription_count():
            self._clock_pub.publish(serialize_clock(joint.time))
            self._stats.clock_publish.add(time.monotonic_ns() - end)
        if self._load_cell_pub is not None:
            weight = self.load_cell.reading(self._volume)
            if math.isfinite(weight):
                self._load_cell_pub.publish(fill_load_cell(self._load_cell_msg, joint.time,
                                                           weight))
        if liquid is not None:
            self._liquid_pub.publish(fill_liquid_state(self._liquid_msg, liquid))
