"""The Tilt goal state machine without ROS (slosh_controller/supervisor.py).

Each test closes the node's cycle by hand, as ``ControllerNode._on_joint_state`` does
(StateInput -> begin_cycle -> ControlCycle -> end_cycle), on the plant of eq. (1) stepped
in lockstep, so the outcomes are those of the node at plant time.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from slosh_controller.law import ControlCycle
from slosh_controller.parameters import ControllerSettings
from slosh_controller.state_input import StateInput
from slosh_controller.supervisor import ABORTED, CANCELED, SUCCEEDED, Job, TiltSupervisor
from slosh_controller.tilt_action import BACKWARD, FORWARD, resolve_request
from slosh_model import joint_space
from slosh_model.dynamics import chain_coefficients, plant_step
from slosh_model.parameters import initial_state, load_config

CONFIG = load_config()
DT = 1e-3


class Loop:
    """The node's cycle without ROS, on a lockstep plant; records what the jobs receive."""

    def __init__(self, **settings) -> None:
        self.settings = ControllerSettings.from_values(settings)
        self.law = ControlCycle(CONFIG.system, self.settings.law_settings())
        self.input = StateInput(self.settings.joint_names, DT)
        self.wall = 0.0
        self.supervisor = TiltSupervisor(self.law, CONFIG, lambda: self.settings,
                                         clock=lambda: self.wall)
        q, q_dot = initial_state('section_iv')
        self.x = np.concatenate([q, q_dot])
        self.step_count = 0
        self.endings: dict[str, tuple[str, object]] = {}
        self.feedback: dict[str, list[float]] = {}
        self.plant = chain_coefficients(CONFIG.system)

    def job(self, direction: int = FORWARD, timeout: float = 0.0, label: str = 'goal',
            **request) -> Job:
        resolved = resolve_request(direction, [], [], [], 0.0, timeout, config=CONFIG,
                                   default_timeout=30.0)
        resolved = dataclasses.replace(resolved, **request)
        self.feedback[label] = []
        return Job(resolved, label, lambda *ending: self.endings.__setitem__(label, ending),
                   lambda t, *rest: self.feedback[label].append(t), key=label)

    def cycle(self) -> float:
        """One state -> one command -> one plant step; returns the phase time."""
        theta = joint_space.joint_positions(self.x[:4])
        rate = joint_space.joint_positions(self.x[4:])
        assert self.input.read(list(self.settings.joint_names), theta, rate,
                               self.step_count * 1_000_000) is None
        state = self.input
        phase_time = self.supervisor.begin_cycle(state.stamp_ns, state.q_bar, state.dt)
        assert self.law(state.q_bar, state.q_bar_dot, phase_time, state.dt)
        self.supervisor.end_cycle(phase_time, state.q_bar[2], state.q_bar_dot[2])
        u = joint_space.generalized_forces(np.array(self.law.effort))
        self.x = plant_step(self.x, u, DT, self.plant)
        self.step_count += 1
        self.wall += DT
        return phase_time

    def run(self, cycles: int) -> None:
        for _ in range(cycles):
            self.cycle()

    def run_until(self, label: str, limit: int = 40_000) -> tuple[str, object]:
        for _ in range(limit):
            if label in self.endings:
                return self.endings[label]
            self.cycle()
        raise AssertionError(f'{label} did not end in {limit} cycles')

    def table(self) -> np.ndarray:
        return self.law._table


def test_a_forward_tilt_settles_and_its_law_runs_on():
    loop = Loop(settle_tolerance=0.05, settle_dwell=0.1)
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


def test_feedback_follows_the_feedback_period_in_wall_time():
    loop = Loop(feedback_period=0.1)
    loop.supervisor.submit(loop.job())
    loop.run(1001)
    times = np.array(loop.feedback['goal'])
    assert times[0] == 0.0 and len(times) >= 10
    gaps = np.diff(times)  # the first cycle at least feedback_period after the last one
    assert np.all(gaps >= 0.1 - 1e-12) and np.all(gaps <= 0.1 + DT + 1e-12)


def test_a_new_goal_preempts_the_running_one():
    loop = Loop()
    loop.supervisor.submit(loop.job(label='first'))
    loop.run(300)
    loop.supervisor.submit(loop.job(BACKWARD, label='second'))
    assert 'first' not in loop.endings
    loop.cycle()
    status, outcome = loop.endings['first']
    assert status == ABORTED and outcome.message == 'preempted by second'
    assert loop.supervisor.job.label == 'second'
    assert loop.supervisor.phase.start_stamp_ns == (loop.step_count - 1) * 1_000_000


def test_a_goal_waiting_to_start_is_preempted_by_the_next():
    loop = Loop()
    loop.supervisor.submit(loop.job(label='first'))
    loop.supervisor.submit(loop.job(label='second'))
    status, outcome = loop.endings['first']
    assert status == ABORTED and 'before it started' in outcome.message
    loop.cycle()
    assert loop.supervisor.job.label == 'second'


def test_cancel_before_the_goal_starts():
    loop = Loop()
    loop.run(3)
    loop.supervisor.submit(loop.job())
    loop.supervisor.cancel('goal')
    loop.cycle()
    status, outcome = loop.endings['goal']
    assert status == CANCELED and outcome.message == 'canceled before it started'
    assert outcome.settle_time == math.inf and loop.supervisor.job is None


def test_cancel_holds_the_pose_of_the_cancel_cycle():
    loop = Loop()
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


def test_a_goal_that_never_settles_times_out_in_phase_time():
    loop = Loop(settle_tolerance=1e-9)
    loop.supervisor.submit(loop.job(timeout=2.5))
    loop.cycle()
    start = loop.step_count - 1
    status, outcome = loop.run_until('goal')
    assert status == ABORTED and 'timed out after 2.5 s' in outcome.message
    assert loop.step_count - 1 - start == 2500  # ends at the state at phase time 2.5 s


def test_stale_state_aborts_the_goal_and_a_new_hold_starts():
    loop = Loop()
    loop.supervisor.submit(loop.job())
    loop.run(200)
    loop.supervisor.abort('joint states stale for 0.2 s: tilt aborted')
    status, outcome = loop.endings['goal']
    assert status == ABORTED and 'stale' in outcome.message
    assert 0.0 < outcome.max_abs_tank_angle
    q = loop.x[:3].copy()
    assert loop.cycle() == 0.0  # a new hold's time base
    assert loop.table()[0]['tank_command'] == pytest.approx(q[2], abs=1e-15)
