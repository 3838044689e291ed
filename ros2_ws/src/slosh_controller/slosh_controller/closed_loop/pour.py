"""Offline model of a whole pour: forward tilt -> Pour -> backward tilt, on the 9-state plant.

The controller side is the node's, without ROS: a :class:`~slosh_controller.supervisor.
TiltSupervisor` runs the three goals on a :class:`~slosh_controller.law.ControlCycle` (the
compiled law), the pour designed by :func:`~slosh_controller.pour_action.prepare_pour` and
estimated by its :class:`~slosh_controller.volume_estimator.VolumeEstimator`; after the pour
the controller's model switches to the estimated volume, as the node's does. The plant is
the plant node's: eq. (1) with D, C, G at the current volume and docs/OUTPOURING.md's
``dV/dt = -Q(V, eta)`` in the same compiled RK4 step (``dynamics.volume_plant_step``, the
9-state x = [q, dq, V]). The load cell is ``(m_t + rho V) g`` plus Gaussian noise (its
standard deviation a fraction of the rim-full tank's weight), one sample per step.

The figures (:class:`PourRun`) follow docs/OUTPOURING.md: the *poured* volume is what left
from the start of phase II to the end of the run (the flow has stopped for good after the
backward tilt has settled and ``after`` s more), a *dribble* a flow that starts again after
it stopped, and what left in the forward tilt is a spill.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slosh_controller.law import ControlCycle
from slosh_controller.parameters import ControllerSettings
from slosh_controller.pour_action import (
    PourPhase,
    prepare_pour,
    resolve_pour_request,
)
from slosh_controller.supervisor import SUCCEEDED, Job, TiltSupervisor
from slosh_controller.tilt_action import BACKWARD, FORWARD, TiltOutcome, resolve_request
from slosh_model.description import initial_state, load_config
from slosh_model.dynamics import volume_coefficients, volume_plant_step
from slosh_model.liquid import at_volume, full_tank_weight, rest_volume, static_weight
from slosh_model.outpouring import outflow_rate
from slosh_model.parameters import ModelConfig, PouringSystem


@dataclass(frozen=True)
class PourRun:
    """Figures of one simulated pour cycle."""

    commanded_volume: float
    poured_volume: float
    """m^3 that left from the pour's start to the end (the plant's truth)."""
    estimated_poured_volume: float
    spilled_tilting: float
    """m^3 that left during the forward tilt."""
    dribbles: int
    peak_flow_rate: float
    forward_time: float
    """s from the start to the forward tilt's success."""
    pour_time: float
    """s of the Pour goal."""
    cutoff_time: float
    """s from the pour's start to its cut-off."""
    cycle_time: float
    """s from the start to the backward tilt's settling (inf if a goal failed)."""
    succeeded: bool
    message: str
    t: np.ndarray
    tank_angle: np.ndarray
    liquid_angle: np.ndarray
    flow_rate: np.ndarray
    volume: np.ndarray

    @property
    def pour_error(self) -> float:
        """(poured - V_cmd) / V_cmd."""
        return (self.poured_volume - self.commanded_volume) / self.commanded_volume


def simulate_pour(command: float, *, config: ModelConfig | None = None,
                  settings: ControllerSettings | None = None,
                  plant: PouringSystem | None = None, fill: float | None = None,
                  q0: np.ndarray | None = None, q_dot0: np.ndarray | None = None,
                  load_cell_noise: float = 0.005, seed: int = 0, dt: float = 1e-3,
                  after: float = 1.0, horizon: float = 40.0,
                  record_every: int = 10) -> PourRun:
    """Run the forward tilt, a Pour of ``command`` m^3 and the backward tilt offline.

    Parameters
    ----------
    config : the description (default Table I). settings : the controller's parameters
        (``volume_feedback`` selects the load cell). plant : the simulated plant at the
        description's level (default ``config.system``; its C_d, c, m_t may differ).
    fill : m^3 in the tank at the start (default the description's); the controller is told
        it (its model is ``at_volume(config, fill)``), as a user fills a known volume.
    q0, q_dot0 : the start (default Section IV's). load_cell_noise : standard deviation of a
        sample, fraction of the full tank's weight. seed : of the noise.
    """
    config = config or load_config()
    settings = settings or ControllerSettings.from_values({'tank_reference': 'zvd'})
    plant = plant or config.system
    fill = rest_volume(config.system) if fill is None else fill
    model = {'config': at_volume(config, fill)}
    law = ControlCycle(model['config'].system, settings.law_settings())
    supervisor = TiltSupervisor(law, model['config'], lambda: settings, clock=lambda: 0.0)

    def use_model(volume: float) -> None:
        model['config'] = at_volume(model['config'], volume)
        law.use_system(model['config'].system)
        supervisor.config = model['config']

    supervisor.on_volume = use_model
    endings: list[tuple[str, object]] = []

    def submit(request: object, label: str, pour: PourPhase | None = None) -> None:
        supervisor.submit(Job(request, label, lambda *ending: endings.append(ending),
                              lambda *values: None, pour=pour))

    def tilt(direction: int) -> object:
        return resolve_request(direction, [], [], [], 0.0, 0.0, config=model['config'],
                               default_timeout=settings.default_tilt_timeout,
                               default_reference=settings.tank_reference,
                               shaping=settings.shaping)

    q_default, q_dot_default = initial_state('section_iv', config)
    x = np.concatenate([q_default if q0 is None else q0,
                        q_dot_default if q_dot0 is None else q_dot0, [fill]]).astype(float)
    rng, weights, coefficients = np.random.default_rng(seed), [], volume_coefficients(plant)
    noise = load_cell_noise * full_tank_weight(plant)
    load_cell = settings.volume_feedback == 'load_cell'
    submit(tilt(FORWARD), 'forward')
    stage, marks = 'forward', {}
    spilled = poured = peak = 0.0
    dribbles, flowing, stopped_once = 0, False, False
    rate = 0.0
    pour_phase: PourPhase | None = None
    records: list[tuple[float, float, float, float]] = []
    steps = int(round(horizon / dt))
    for k in range(steps):
        now = k * dt
        q_bar, q_bar_dot = (x[0], x[1], x[2]), (x[4], x[5], x[6])
        phase_time = supervisor.begin_cycle(k * round(dt * 1e9), q_bar, dt)
        law(q_bar, q_bar_dot, phase_time, dt)
        force = law.output['generalized_force'].copy()
        supervisor.end_cycle(phase_time, q_bar, q_bar_dot, dt)
        while endings:
            status, outcome = endings.pop(0)
            if status != SUCCEEDED:
                return _run(command, poured, pour_phase, spilled, dribbles, peak, marks,
                            math.inf, False, f'{stage}: {outcome.message}', records)
            marks[stage] = now
            if stage == 'forward':
                request = resolve_pour_request(command, 0.0, 0.0, contents=fill,
                                               default_flow_rate=settings.pour_flow_rate,
                                               default_timeout=settings.pour_timeout)
                pour_phase = prepare_pour(request, q_bar, q_bar_dot, model['config'],
                                          settings, dt, weights)
                submit(request, 'pour', pour_phase)
                stage = 'pour'
            elif stage == 'pour':
                submit(tilt(BACKWARD), 'backward')
                stage = 'backward'
            elif stage == 'backward':
                assert isinstance(outcome, TiltOutcome)
                marks['settled'] = marks['pour'] + outcome.settle_time
                stage = 'after'
        if stage == 'after' and now >= marks['backward'] + after:
            break
        volume = x[8]
        x = volume_plant_step(x, force, dt, coefficients)
        left, volume = volume - x[8], x[8]
        rate = outflow_rate(volume, x[3] - x[2], plant)
        peak = max(peak, rate) if stage != 'forward' else peak
        if stage == 'forward':
            spilled += left
        else:
            poured += left
            if rate > 0.0 and not flowing and stopped_once:
                dribbles += 1
            if flowing and rate <= 0.0:
                stopped_once = True
        flowing = rate > 0.0
        if load_cell:
            weight = static_weight(plant, volume) + noise * rng.standard_normal()
            if pour_phase is not None and supervisor.phase is pour_phase:
                pour_phase.estimator.correct(weight)
            else:
                weights.append(weight)
        if k % record_every == 0:
            records.append((now, x[2], x[3], rate, volume))
    settled = marks.get('settled', math.inf)
    return _run(command, poured, pour_phase, spilled, dribbles, peak, marks, settled,
                'settled' in marks, 'settled' if 'settled' in marks else 'horizon reached',
                records)


def _run(command: float, poured: float, phase: PourPhase | None, spilled: float,
         dribbles: int, peak: float, marks: dict[str, float], settled: float,
         succeeded: bool, message: str, records: list[tuple[float, ...]]) -> PourRun:
    series = np.array(records) if records else np.zeros((0, 5))
    forward = marks.get('forward', math.inf)
    return PourRun(commanded_volume=command, poured_volume=poured,
                   estimated_poured_volume=(phase.estimator.poured if phase is not None
                                            else 0.0),
                   spilled_tilting=spilled, dribbles=dribbles, peak_flow_rate=peak,
                   forward_time=forward, pour_time=marks.get('pour', math.inf) - forward,
                   cutoff_time=phase.cutoff if phase is not None else math.inf,
                   cycle_time=settled, succeeded=succeeded, message=message,
                   t=series[:, 0], tank_angle=series[:, 1], liquid_angle=series[:, 2],
                   flow_rate=series[:, 3], volume=series[:, 4])


__all__ = ['PourRun', 'simulate_pour']
