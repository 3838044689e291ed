"""Feed the live Foxglove view from the pour's recorder, at 50 Hz of plant time.

The recorder calls :meth:`LiveFeed.on_plant_time` on each new ``/joint_states`` stamp with
the latest CDR message of every topic. When the stamp reaches the next 20 ms of plant time,
the feed hands the live view a function that deserializes those three messages; the view's
worker runs it. So the executor thread only compares two integers and queues; nothing here
touches the plant or the controller, whose 1 kHz loop runs in their own processes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from slosh_analysis.live import LiveView
from slosh_analysis.scene import SCENE_RATE
from slosh_analysis.track import Sample
from slosh_model.joint_space import generalized_arm_tank
from slosh_model.parameters import JointMap
from slosh_msgs.msg import ControllerStatus, LiquidState

__all__ = ['LiveFeed', 'sample_of']

LIQUID_TOPIC = '/slosh_plant_sim/liquid_state'
STATUS_TOPIC = '/slosh_controller/status'


def _stamp(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def sample_of(joint_state: bytes, liquid_state: bytes | None, status: bytes | None,
              joint_map: JointMap = JointMap()) -> Sample | None:
    """Return the Sample of the latest CDR messages (None without three joint positions).

    ``joint_map`` is the description's: the joint states are in the robot's convention.
    """
    joints = deserialize_message(joint_state, JointState)
    if len(joints.position) != 3:
        return None
    position, _ = joint_map.to_model(np.asarray(joints.position, dtype=float), np.zeros(3))
    q = generalized_arm_tank(position)
    nan = float('nan')
    liquid_angle = eta = volume = head = outflow_rate = nan
    if liquid_state is not None:
        liquid = deserialize_message(liquid_state, LiquidState)
        liquid_angle, eta = liquid.liquid_angle, liquid.eta
        volume, head, outflow_rate = liquid.volume, liquid.head, liquid.outflow_rate
    phase, reference, force = 0, nan, np.full(3, nan)
    if status is not None:
        state = deserialize_message(status, ControllerStatus)
        phase, reference = int(state.phase), state.tank_reference
        force = np.asarray(state.generalized_force, dtype=float)
    return Sample(t=_stamp(joints.header), q=q, liquid_angle=liquid_angle, eta=eta,
                  phase=phase, tank_reference=reference, generalized_force=force,
                  volume=volume, head=head, outflow_rate=outflow_rate)


class LiveFeed:
    """Samples the recorder's latest messages for ``view`` every 1/``rate`` s of plant time.

    Parameters
    ----------
    view : LiveView
        Where the samples go.
    rate : float
        Hz of plant time (default the scene's 50 Hz).
    """

    def __init__(self, view: LiveView, rate: float = SCENE_RATE,
                 joint_map: JointMap = JointMap()) -> None:
        self.view = view
        self.joint_map = joint_map
        self.period_ns = int(round(1e9 / rate))
        self.next_ns: int | None = None

    def on_plant_time(self, stamp_ns: int, latest: dict[str, bytes]) -> None:
        """Queue a sample when ``stamp_ns`` reached the next grid time (a reset restarts it)."""
        next_ns = self.next_ns
        if next_ns is not None and next_ns - self.period_ns <= stamp_ns < next_ns:
            return
        self.next_ns = (stamp_ns // self.period_ns + 1) * self.period_ns
        raw = (latest['/joint_states'], latest.get(LIQUID_TOPIC), latest.get(STATUS_TOPIC))
        self.view.submit(self._decoder(*raw))

    def _decoder(self, joint_state: bytes, liquid_state: bytes | None, status: bytes | None
                 ) -> Callable[[], Sample | None]:
        joint_map = self.joint_map
        return lambda: sample_of(joint_state, liquid_state, status, joint_map)
