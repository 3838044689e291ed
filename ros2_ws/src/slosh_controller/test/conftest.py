"""Fixtures of the controller's tests: the node's control cycle without ROS.

``make_loop`` gives :class:`Loop`, which closes the cycle as
``ControllerNode._on_joint_state`` does (StateInput ->
TiltSupervisor.begin_cycle -> ControlCycle -> end_cycle), so the unit tests see what the
node does at plant time, with any state period or stamp jitter. The plant may be another
than the controller's model (``plant``, a detuned one) and may report its joints in a robot
convention (``robot``, a ``JointMap``) other than the one the controller reads them with
(``joint_map``), as a description with a wrong sign makes it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from slosh_controller.law import ControlCycle
from slosh_controller.parameters import ControllerSettings
from slosh_controller.state_input import StateInput
from slosh_controller.supervisor import Job, TiltSupervisor
from slosh_controller.tilt_action import FORWARD, resolve_request
from slosh_model import joint_space
from slosh_model.description import initial_state, load_config
from slosh_model.dynamics import chain_coefficients, plant_step
from slosh_model.parameters import JointMap, PouringSystem

CONFIG = load_config()
DT = 1e-3
"""s: the default state period."""


class Loop:
    """The node's cycle without ROS, on a lockstep plant; records what the jobs receive."""

    def __init__(self, period: float = DT, jitter: float = 0.0, seed: int = 0, *,
                 joint_map: JointMap = JointMap(), robot: JointMap | None = None,
                 plant: PouringSystem | None = None, **settings) -> None:
        self.settings = ControllerSettings.from_values(settings)
        self.period, self.jitter = period, jitter
        self.rng = np.random.default_rng(seed)
        self.stamp_ns = 0
        self.law = ControlCycle(CONFIG.system, self.settings.law_settings())
        self.input = StateInput(joint_map.names, DT, joint_map)
        self.robot = joint_map if robot is None else robot
        self.wall = 0.0
        self.errors: list[str] = []
        self.supervisor = TiltSupervisor(self.law, CONFIG, lambda: self.settings,
                                         clock=lambda: self.wall,
                                         log_error=self.errors.append)
        q, q_dot = initial_state('section_iv')
        self.x = np.concatenate([q, q_dot])
        self.step_count = 0
        self.endings: dict[str, tuple[str, object]] = {}
        self.feedback: dict[str, list[float]] = {}
        self.plant = chain_coefficients(CONFIG.system if plant is None else plant)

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
        theta, rate = self.robot.to_robot(joint_space.joint_positions(self.x[:4]),
                                          joint_space.joint_positions(self.x[4:]))
        assert self.input.read(list(self.robot.names), theta, rate, self.stamp_ns) is None
        state = self.input
        phase_time = self.supervisor.begin_cycle(state.stamp_ns, state.q_bar, state.dt)
        assert self.law(state.q_bar, state.q_bar_dot, phase_time, state.dt)
        self.supervisor.end_cycle(phase_time, state.q_bar, state.q_bar_dot, state.dt,
                                 not state.after_gap)
        tau = np.asarray(self.robot.signs) * self.input.robot_effort(self.law.effort)
        u = joint_space.generalized_forces(tau)
        step = self.period * (1.0 + self.jitter * self.rng.uniform(-1.0, 1.0))
        step_ns = round(step * 1e9)
        self.x = plant_step(self.x, u, step_ns * 1e-9, self.plant)
        self.step_count += 1
        self.stamp_ns += step_ns
        self.wall += step_ns * 1e-9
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


@pytest.fixture
def make_loop() -> type[Loop]:
    """:class:`Loop`: ``make_loop(period=..., jitter=..., **parameters)``."""
    return Loop
