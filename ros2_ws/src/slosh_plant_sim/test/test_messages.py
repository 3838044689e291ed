"""Unit tests of the message packing and the diagnostics decisions (message types, no DDS)."""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from slosh_model.description import initial_state, load_config
from slosh_model.parameters import DEFAULT_JOINT_NAMES
from slosh_msgs.msg import LiquidState
from slosh_plant_sim.loop_stats import LoopStats
from slosh_plant_sim.messages import (
    diagnostic_values,
    fill_liquid_state,
    fill_load_cell,
    joint_state_encoder,
    load_cell_message,
    plant_condition,
    serialize_clock,
    serialize_joint_state,
    split_time,
)
from slosh_plant_sim.plant import PlantSimulator

MS = 1_000_000


@pytest.fixture
def plant() -> PlantSimulator:
    config = load_config()
    q0, q_dot0 = initial_state('section_iv', config)
    return PlantSimulator(config, 1e-3, q0, q_dot0)


@pytest.mark.parametrize('seconds, expected', [
    (0.0, (0, 0)), (1.5, (1, 500_000_000)), (0.001, (0, 1_000_000)),
    (123456 * 1e-3, (123, 456_000_000)), (2.9999999999, (3, 0))])
def test_split_time_rounds_to_the_nanosecond(seconds, expected):
    assert split_time(seconds) == expected


def test_joint_state_carries_names_stamp_and_the_sample(plant):
    plant.set_command([1.0, 2.0, 0.5])
    for _ in range(7):
        plant.step()
    sample = plant.joint_sample()
    msg = deserialize_message(serialize_joint_state(joint_state_encoder(plant.joint_map), sample),
                              JointState)
    assert list(msg.name) == list(DEFAULT_JOINT_NAMES)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 7 * MS)
    np.testing.assert_array_equal(msg.position, sample.position)
    np.testing.assert_array_equal(msg.velocity, sample.velocity)
    assert list(msg.effort) == [1.0, 2.0, 0.5]


def test_liquid_state_copies_every_field(plant):
    plant.reset(q=[1.0, -1.0, -0.6, 0.0], volume=[2.5e-3])  # past the onset: it pours
    plant.step()
    liquid = plant.liquid_sample()
    assert liquid.outflow_rate > 0.0 and liquid.poured_volume > 0.0
    msg = fill_liquid_state(LiquidState(), liquid)
    for name in ('liquid_angle', 'liquid_rate', 'eta', 'eta_margin', 'tank_margin',
                 'spilling', 'spill_episodes', 'spill_duration', 'volume', 'head',
                 'outflow_rate', 'poured_volume'):
        assert getattr(msg, name) == getattr(liquid, name), name


def test_load_cell_is_a_force_along_gravity_at_plant_time():
    msg = load_cell_message()
    assert fill_load_cell(msg, 1.25, 43.3) is msg
    assert msg.header.frame_id == 'load_cell'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 250 * MS)
    assert (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z) == (0.0, 0.0, 43.3)


def test_clock_is_plant_time_in_the_bytes_rclpy_writes():
    data = serialize_clock(2.003)
    msg = deserialize_message(data, Clock)
    assert (msg.clock.sec, msg.clock.nanosec) == (2, 3 * MS)
    reference = Clock()
    reference.clock.sec, reference.clock.nanosec = 2, 3 * MS
    assert data == serialize_message(reference)  # Clock has no padding: the same 12 bytes


def test_diagnostics_carry_counters_and_percentiles_as_strings(plant):
    stats = LoopStats(MS)
    for k in range(1, 11):
        stats.record_publication(k * MS + 10_000, k * MS)
    plant.set_command([float('nan'), 0.0, 0.0])
    values = diagnostic_values(plant, stats, {'clock_mode': 'realtime'})
    assert next(iter(values)) == 'clock_mode'
    assert all(isinstance(v, str) for v in values.values())
    assert values['rejected_commands'] == '1' and 'non-finite' in values['last_rejection']
    assert values['period_count'] == '9' and values['period_p50_us'] == '1000.0'
    assert values['lateness_max_us'] == '10.0'
    assert plant_condition(plant, stats) == (DiagnosticStatus.OK, 'running')
    stats.record_skip(3)
    assert plant_condition(plant, stats) == (DiagnosticStatus.WARN, 'missed periods')


def test_brakes_are_a_warning(plant):
    for _ in range(60):  # 50 ms without a command
        plant.step()
    assert plant.brake_engaged
    assert plant_condition(plant, LoopStats(MS))[0] == DiagnosticStatus.WARN
