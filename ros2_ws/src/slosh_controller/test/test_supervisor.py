"""The Tilt goal state machine without ROS (slosh_controller/supervisor.py).

Each test closes the node's cycle by hand (``node_loop.Loop``) on the plant of eq. (1) in
lockstep, so the outcomes are those of the node at plant time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from slosh_controller.closed_loop import forward_tilt, simulate_tilt
from slosh_controller.closed_loop.scenarios import TiltScenario
from slosh_controller.law import PhaseReference
from slosh_controller.supervisor import ABORTED, CANCELED, SUCCEEDED
from slosh_controller.tilt_action import BACKWARD
from slosh_model.description import load_config
from slosh_model.tank_reference import FORWARD_SHAPING

CONFIG = load_config()

DT = 1e-3

def test_a_forward_tilt_settles_and_its_law_runs_on(make_loop):
    loop = make_loop(settle_tolerance=0.05, settle_dwell=0.1)
    loop.run(5)
    loop.supervisor.submit(loop.job())
    status, outcome = loop.run_until('goal')
    assert status == SUCCEEDED and outcome.success, outcome.message
    assert 2.0 < outcome.settle_time < 10.0 and abs(outcome.final_tank_error) <= 0.05
    assert outcome.torque_limits_held
    # After the success the phase's law runs on: same table, same time base, PID on.
    table, phase_time = loop.table(), loop.cycle()
    assert len(table) > 1 and table[-1]['tank_pid'] == 1
    assert phase_time == pytest.approx(outcome.settle_time + 0.1, abs=2e-3)
    target = loop.job().request.target
    loop.run(8000)
    assert abs(loop.x[2] - target) < 0.01  # still converging to the goal's target


def test_a_motor_limit_that_binds_clips_tau_and_the_goal_reports_it(make_loop):
    """The motor_limits parameter below what the u limits need: tau is clipped there."""
    motors = (40.0, 204.65, 12.96)
    loop = make_loop(settle_tolerance=0.05, settle_dwell=0.1, motor_limits=motors)
    loop.supervisor.submit(loop.job())
    clipped = 0
    for _ in range(3000):
        loop.cycle()
        assert np.all(np.abs(loop.law.effort) <= motors)
        clipped += int(loop.law.motor_saturated[0])
    status, outcome = loop.run_until('goal')
    assert clipped > 0 and not outcome.torque_limits_held, (status, outcome.message)


def test_feedback_follows_the_feedback_period_in_wall_time(make_loop):
    loop = make_loop(feedback_period=0.1)
    loop.supervisor.submit(loop.job())
    loop.run(1001)
    times = np.array(loop.feedback['goal'])
    assert times[0] == 0.0 and len(times) >= 10
    gaps = np.diff(times)  # the first cycle at least feedback_period after the last one
    assert np.all(gaps >= 0.1 - 1e-12) and np.all(gaps <= 0.1 + DT + 1e-12)


def test_a_new_goal_preempts_the_running_one(make_loop):
    loop = make_loop()
    loop.supervisor.submit(loop.job(label='first'))
    loop.run(300)
    loop.supervisor.submit(loop.job(BACKWARD, label='second'))
    assert 'first' not in loop.endings
    loop.cycle()
    status, outcome = loop.endings['first']
    assert status == ABORTED and outcome.message == 'preempted by second'
    assert loop.supervisor.job.label == 'second'
    assert loop.supervisor.phase.start_stamp_ns == (loop.step_count - 1) * 1_000_000


def test_a_goal_waiting_to_start_is_preempted_by_the_next(make_loop):
    loop = make_loop()
    loop.supervisor.submit(loop.job(label='first'))
    loop.supervisor.submit(loop.job(label='second'))
    status, outcome = loop.endings['first']
    assert status == ABORTED and 'before it started' in outcome.message
    loop.cycle()
    assert loop.supervisor.job.label == 'second'


def test_cancel_before_the_goal_starts(make_loop):
    loop = make_loop()
    loop.run(3)
    loop.supervisor.submit(loop.job())
    loop.supervisor.cancel('goal')
    loop.cycle()
    status, outcome = loop.endings['goal']
    assert status == CANCELED and outcome.message == 'canceled before it started'
    assert outcome.settle_time == math.inf and loop.supervisor.job is None


def test_cancel_holds_the_pose_of_the_cancel_cycle(make_loop):
    loop = make_loop()
    loop.supervisor.submit(loop.job())
    loop.run(500)
    loop.supervisor.cancel('someone else')  # another goal's key: nothing happens
    loop.cycle()
    assert loop.supervisor.job is not None
    loop.supervisor.cancel('goal')
    q = loop.x[:3].copy()
    loop.cycle()
    status, outcome = loop.endings['goal']
    assert status == CANCELED and 'holding the pose' in outcome.message
    table = loop.table()
    assert len(table) == 1 and table[0]['tank_pid'] == 0
    np.testing.assert_array_equal(table[0]['arm_position'], q[:2])
    assert table[0]['tank_command'] == pytest.approx(q[2], abs=1e-15)  # via joint space
    np.testing.assert_array_equal(table[0]['arm_velocity'], 0.0)


def test_a_goal_that_never_settles_times_out_in_phase_time(make_loop):
    loop = make_loop(settle_tolerance=1e-9)
    loop.supervisor.submit(loop.job(timeout=2.5))
    loop.cycle()
    start = loop.step_count - 1
    status, outcome = loop.run_until('goal')
    assert status == ABORTED and 'timed out after 2.5 s' in outcome.message
    assert loop.step_count - 1 - start == 2500  # ends at the state at phase time 2.5 s


def test_stale_state_aborts_the_goal_and_a_new_hold_starts(make_loop):
    loop = make_loop()
    loop.supervisor.submit(loop.job())
    loop.run(200)
    loop.supervisor.abort('joint states stale for 0.2 s: tilt aborted')
    status, outcome = loop.endings['goal']
    assert status == ABORTED and 'stale' in outcome.message
    assert 0.0 < outcome.max_abs_tank_angle
    q = loop.x[:3].copy()
    assert loop.cycle() == 0.0  # a new hold's time base
    assert loop.table()[0]['tank_command'] == pytest.approx(q[2], abs=1e-15)


def test_a_zvd_goal_runs_the_model_designed_reference_of_its_start(make_loop):
    """A zvd goal runs the shaped reference designed from its own start.

    The node designs it from the measured q_t(0), the target, the model and its gains (never
    the liquid), tabulates it until it is constant, settles only after the desired motion,
    and runs exactly the offline closed loop of that design.
    """
    stiff = {'gains.p': 8.0, 'gains.d': 2.4191, 'gains.i': 10.0}
    loop = make_loop(settle_tolerance=0.01, settle_dwell=0.1, **stiff)
    loop.run(3)
    q0, q_dot0 = loop.x[:4].copy(), loop.x[4:].copy()
    job = loop.job(tank_reference='zvd', shaping=FORWARD_SHAPING)
    loop.supervisor.submit(job)
    states = []
    while 'goal' not in loop.endings:
        states.append(loop.x[:4].copy())
        loop.cycle()
    status, outcome = loop.endings['goal']
    assert status == SUCCEEDED and outcome.torque_limits_held, outcome.message
    designed = job.request.tank_command(float(q0[2]), CONFIG, loop.settings.tank_loop())
    assert outcome.settle_time >= designed.motion_end > job.request.duration
    table = loop.table()
    assert len(table) == round(designed.horizon / DT) + 1
    grid = np.arange(len(table)) * DT
    np.testing.assert_allclose(table['tank_command'], designed(grid)[0], atol=1e-12)
    scenario = forward_tilt(CONFIG, q0=q0, q_dot0=q_dot0, horizon=(len(states) - 1) * DT)
    offline = simulate_tilt(loop.settings.gains, TiltScenario(
        scenario.name, q0, q_dot0, PhaseReference(scenario.reference.arm, designed),
        scenario.horizon), config=CONFIG, settings=loop.settings.law_settings())
    assert np.abs(np.array(states) - offline.q).max() <= 1e-6
    assert bool(offline.constraints_held)


def test_stop_ends_the_waiting_and_the_running_goal_and_holds_the_measured_pose(make_loop):
    """A deactivation: both goals end with the reason, the next cycle holds where it is."""
    loop = make_loop()
    loop.supervisor.submit(loop.job(label='running'))
    loop.run(300)
    loop.supervisor.submit(loop.job(BACKWARD, label='waiting'))
    loop.supervisor.stop('controller deactivated: goal aborted')
    for label in ('running', 'waiting'):
        status, outcome = loop.endings[label]
        assert status == ABORTED and outcome.message == 'controller deactivated: goal aborted'
    assert not loop.supervisor.busy
    loop.cycle()
    held = loop.table()
    assert len(held) == 1 and held[0]['tank_pid'] == 0
    # The hold's references are the pose this cycle measured, not the goal's path.
    np.testing.assert_array_equal(held[0]['arm_position'], loop.input.q_bar[:2])
    assert held[0]['tank_command'] == loop.input.q_bar[2]
    assert loop.supervisor.job is None
