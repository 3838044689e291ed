"""Packing the plant's samples into its messages, in place (message types only, no rclpy node).

The node preallocates one message per topic and refills it at every publication, so the hot
path allocates no message objects; ``/joint_states`` goes out serialized
(:func:`serialize_joint_state`), without rclpy's message conversion.
:func:`diagnostic_values` gathers the /diagnostics key-values from the plant's counters and
the loop statistics, :func:`plant_condition` decides their level and
:func:`diagnostic_array` wraps them.
"""

from __future__ import annotations

from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped

from slosh_common.serialized import JointStateEncoder, encode_clock
from slosh_model.parameters import JointMap
from slosh_msgs.msg import LiquidState
from slosh_plant_sim.loop_stats import LoopStats
from slosh_plant_sim.plant import JointSample, LiquidSample, PlantSimulator


def split_time(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) of a non-negative time in seconds, rounded to the nanosecond."""
    total = round(seconds * 1e9)
    return total // 1_000_000_000, total % 1_000_000_000


def joint_state_encoder(joint_map: JointMap) -> JointStateEncoder:
    """Make the serializer of the plant's JointStates: the robot's joint names, in order."""
    return JointStateEncoder(joint_map.names)


def serialize_joint_state(encoder: JointStateEncoder, sample: JointSample) -> bytes:
    """Serialize the JointState of ``sample``: stamp = plant time, position/velocity/effort."""
    sec, nanosec = split_time(sample.time)
    return encoder.encode(sec, nanosec, sample.position, sample.velocity, sample.effort)


def fill_liquid_state(msg: LiquidState, liquid: LiquidSample) -> LiquidState:
    """Write ``liquid`` into ``msg`` (field for field; stamp = plant time)."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = split_time(liquid.time)
    msg.liquid_angle = liquid.liquid_angle
    msg.liquid_rate = liquid.liquid_rate
    msg.eta = liquid.eta
    msg.eta_margin = liquid.eta_margin
    msg.tank_margin = liquid.tank_margin
    msg.spilling = liquid.spilling
    msg.spill_episodes = liquid.spill_episodes
    msg.spill_duration = liquid.spill_duration
    msg.volume = liquid.volume
    msg.head = liquid.head
    msg.outflow_rate = liquid.outflow_rate
    msg.poured_volume = liquid.poured_volume
    return msg


LOAD_CELL_FRAME = 'load_cell'
"""frame_id of ~/load_cell: the cell under the tank, its z axis along gravity (down)."""


def load_cell_message() -> WrenchStamped:
    """Make the WrenchStamped of ~/load_cell, to be filled by :func:`fill_load_cell`."""
    msg = WrenchStamped()
    msg.header.frame_id = LOAD_CELL_FRAME
    return msg


def fill_load_cell(msg: WrenchStamped, time: float, weight: float) -> WrenchStamped:
    """Write a reading into ``msg``: stamp = plant time, force.z = the weight (N)."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = split_time(time)
    msg.wrench.force.z = weight
    return msg


def serialize_clock(seconds: float) -> bytes:
    """Serialize the /clock message of plant time ``seconds`` (CDR bytes, no rclpy message)."""
    return encode_clock(*split_time(seconds))


def diagnostic_values(plant: PlantSimulator, stats: LoopStats,
                      extra: dict[str, Any]) -> dict[str, str]:
    """Gather the /diagnostics key-values, as strings.

    ``extra`` first, then the plant's counters and the loop's histograms (``<label>_count``,
    ``_p50_us``, ``_p99_us``, ``_max_us``).
    """
    counters = plant.counters
    liquid = plant.liquid_sample()
    values: dict[str, Any] = {
        **extra,
        'plant_time': f'{plant.time:.6f}',
        'steps': counters.steps,
        'brake_engaged': plant.brake_engaged,
        'brake_engagements': counters.brake_engagements,
        'diverged_steps': plant.diverged_steps,
        'accepted_commands': counters.accepted_commands,
        'rejected_commands': counters.rejected_commands,
        'last_rejection': plant.last_rejection,
        'resets': counters.resets,
        'spill_episodes': liquid.spill_episodes,
        'spill_duration': f'{liquid.spill_duration:.6f}',
        'late_periods': stats.late_periods,
        'missed_periods': stats.missed_periods,
        'resyncs': stats.resyncs,
    }
    for label, histogram in (('period', stats.period), ('lateness', stats.lateness),
                             ('step_cost', stats.step_cost),
                             ('joint_publish', stats.joint_publish),
                             ('clock_publish', stats.clock_publish)):
        summary = histogram.summary()
        values[f'{label}_count'] = summary.count
        for key in ('p50', 'p99', 'max'):
            values[f'{label}_{key}_us'] = f'{getattr(summary, key):.1f}'
    return {key: str(value) for key, value in values.items()}


def diagnostic_array(hardware_id: str, values: dict[str, str], level: int, message: str,
                     stamp: Time) -> DiagnosticArray:
    """Wrap the key-values in one DiagnosticStatus named ``<hardware_id>: plant``."""
    status = DiagnosticStatus(level=level, name=f'{hardware_id}: plant', message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=v) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array


def plant_diagnostics(hardware_id: str, plant: PlantSimulator, stats: LoopStats,
                      extra: dict[str, Any], stamp: Time) -> DiagnosticArray:
    """Wrap :func:`diagnostic_values` at :func:`plant_condition`'s level: the /diagnostics."""
    return diagnostic_array(hardware_id, diagnostic_values(plant, stats, extra),
                            *plant_condition(plant, stats), stamp)


def plant_condition(plant: PlantSimulator, stats: LoopStats) -> tuple[int, str]:
    """(DiagnosticStatus level, message): WARN while braked or once periods were missed."""
    if plant.brake_engaged:
        return DiagnosticStatus.WARN, 'brakes engaged: no valid command'
    if stats.missed_periods:
        return DiagnosticStatus.WARN, 'missed periods'
    return DiagnosticStatus.OK, 'running'
