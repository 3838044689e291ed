"""The pour's scenario as ROS calls: tune (or set gains), reset, tilt forward, pour, tilt back.

Phase II is the controller's Pour action (``/slosh_controller/pour``) for a volume; with
``volume`` None the scenario is the paper's, phases I and III only, with a hold at -eta_c
between them instead.

Every step prints a progress line and returns its numbers. Waits poll with wall-clock
deadlines and watch the node processes; a plant time that stops advancing is reported as a
stall instead of waiting out the whole deadline.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from rclpy.action import ActionClient
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from slosh_analysis.recorder import Recorder
from slosh_bringup.progress import ProgressBar, step_line
from slosh_bringup.stage_timer import StageTimer
from slosh_common.polling import poll_until
from slosh_common.ros_session import RosSession, Watchdog
from slosh_msgs.action import Pour, Tilt
from slosh_msgs.msg import TuneProgress
from slosh_msgs.srv import ResetPlant, TunePID

__all__ = ['CONTROLLER', 'STAGE_OF_STEP', 'PourClients', 'ScenarioOptions', 'StepRecord',
           'run_scenario']

CONTROLLER = '/slosh_controller'
DIRECTION_NAMES = {Tilt.Goal.FORWARD: 'forward', Tilt.Goal.BACKWARD: 'backward'}
STAGE_OF_STEP = {'tune': 'tuning', 'set_gains': 'tuning', 'reset': 'forward',
                 'forward': 'forward', 'pour': 'pour', 'hold': 'pour', 'backward': 'backward'}
"""The timing stage (``summary.json``'s ``timing``) each step's wall seconds count in: the
reset readies the forward tilt, the hold of ``--no-outpour`` stands in for phase II."""


@dataclass(frozen=True)
class ScenarioOptions:
    """What the scenario does and how long it waits (wall seconds unless noted)."""

    seed: int = 1
    gains: tuple[float, float, float] | None = None
    """(p, i, d) to set instead of tuning."""
    hold_time: float = 3.0
    """Plant seconds at -eta_c between the tilts."""
    tune_max_evaluations: int = 0
    tune_time_budget: float = 0.0
    tune_timeout: float = 1800.0
    service_timeout: float = 30.0
    tilt_timeout: float = 900.0
    stall_timeout: float = 20.0
    """Wall seconds without plant-time progress before a step fails as stalled."""
    tank_reference: str = 'zvd'
    """Tank reference of the tuning and both tilts ('step': the paper's)."""
    volume: float | None = None
    """m^3 to pour in phase II (the Pour goal); None: no phase II, hold instead."""
    flow_rate: float = 0.0
    """m^3/s of the Pour goal; 0 = the controller's pour.flow_rate."""
    pour_timeout: float = 0.0
    """s of the Pour goal's own timeout; 0 = the controller's pour.timeout."""


@dataclass
class StepRecord:
    """Numbers of one scenario step."""

    name: str
    wall_start: float
    wall_elapsed: float = 0.0
    plant_start: float | None = None
    plant_end: float | None = None
    details: dict[str, Any] = field(default_factory=dict)


class PourClients:
    """The clients of the scenario, on the session's node.

    Parameters
    ----------
    session : RosSession
        The orchestrator's node and executor.
    """

    def __init__(self, session: RosSession) -> None:
        node = session.node
        self.session = session
        self.tune = node.create_client(TunePID, '/slosh_tuner/tune_pid')
        self.reset = node.create_client(ResetPlant, '/slosh_plant_sim/reset')
        self.tilt = ActionClient(node, Tilt, f'{CONTROLLER}/tilt')
        self.pour = ActionClient(node, Pour, f'{CONTROLLER}/pour')
        self.controller_parameters = AsyncParameterClient(node, CONTROLLER)
        self.latest_progress: TuneProgress | None = None
        self._progress_sub = node.create_subscription(
            TuneProgress, '/slosh_tuner/progress', self._on_progress, 10)

    def destroy(self) -> None:
        """Destroy the action client.

        ``Node.destroy_node`` leaves it, and with it the DDS participant and its
        shared-memory files, alive.
        """
        self.tilt.destroy()
        self.pour.destroy()

    def _on_progress(self, msg: TuneProgress) -> None:
        self.latest_progress = msg

    def get_controller_parameters(self, names: list[str], timeout: float,
                                  check: Any = None) -> dict[str, Any]:
        """Return the controller's parameters by name (Python values)."""
        future = self.controller_parameters.get_parameters(names)
        response = self.session.result(future, timeout,
                                       f'{CONTROLLER} get_parameters {names}', check)
        return {name: parameter_value_to_python(value)
                for name, value in zip(names, response.values)}


def _plant_clock(recorder: Recorder, watchdog: Watchdog, stall_timeout: float, what: str):
    """Return a check that fails when the plant time has not advanced for ``stall_timeout``."""
    def check() -> None:
        watchdog.check()
        idle = time.monotonic() - recorder.latest_plant_time_wall
        if idle > stall_timeout:
            raise RuntimeError(
                f'{what}: plant time stopped at {recorder.plant_time} s for {idle:.0f} s of '
                'wall time (is slosh_plant_sim stepping and slosh_controller answering?)')
    return check


def _tune(clients: PourClients, options: ScenarioOptions, watchdog: Watchdog,
          record: StepRecord) -> tuple[float, float, float]:
    request = TunePID.Request(seed=options.seed, apply_to=CONTROLLER,
                              max_evaluations=options.tune_max_evaluations,
                              time_budget=options.tune_time_budget,
                              tank_reference=options.tank_reference)
    step_line(f'1/5 tuning the PID gains (TunePID, seed {options.seed}, tank_reference '
              f"'{options.tank_reference}', apply_to '{CONTROLLER}')")
    future = clients.tune.call_async(request)
    bar = ProgressBar('tuning', plain_interval=5.0)

    def checks() -> None:
        watchdog.check()
        clients.session.check()

    def show_progress() -> None:
        progress = clients.latest_progress
        if progress is not None:
            fraction = (progress.evaluations / options.tune_max_evaluations
                        if options.tune_max_evaluations else
                        progress.elapsed / options.tune_time_budget
                        if options.tune_time_budget else None)
            best = progress.best_settling_time
            bar.update(fraction, f'{progress.evaluations} evaluations '
                       f'({progress.feasible_evaluations} feasible), best settling '
                       f'{best:.3f} s, {progress.elapsed:.1f} s')
        time.sleep(0.02)
    try:
        if not poll_until(future.done, options.tune_timeout, check=checks,
                          pause=show_progress):
            raise TimeoutError(f'slosh_tuner: no TunePID response within '
                               f'{options.tune_timeout:g} s')
    finally:
        bar.close()
    if future.exception() is not None:
        raise RuntimeError(f'TunePID failed: {future.exception()!r}')
    response = future.result()
    details = tune_details(response)
    record.details.update(details)
    if not response.success:
        message = response.message
        if len(message) > 400:
            message = message[:400] + ' ... (the full text is in summary.json)'
        raise RuntimeError(f'slosh_tuner: tuning failed: {message}')
    if not response.applied:
        raise RuntimeError(f'slosh_tuner: gains not applied to {CONTROLLER}: '
                           f'{response.apply_message}')
    step_line(f'    tuned p = {response.p:.4f}, i = {response.i:.4f}, d = {response.d:.4f} '
              f'in {response.elapsed:.1f} s, {response.evaluations} evaluations '
              f'({response.feasible_evaluations} feasible); applied: {response.apply_message}')
    return response.p, response.i, response.d


def _report(report: Any) -> dict[str, Any]:
    return {
        'feasible': bool(report.feasible),
        'settling_time': _finite_or_none(report.settling_time),
        'max_abs_eta': float(report.max_abs_eta),
        'max_abs_tank_angle': float(report.max_abs_tank_angle),
        'max_abs_generalized_force': [float(v) for v in report.max_abs_generalized_force],
    }


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def tune_details(response: TunePID.Response) -> dict[str, Any]:
    """Return the numbers of a TunePID response as JSON-ready values."""
    reports = ('linear', 'nonlinear_forward', 'nonlinear_backward', 'paper_linear',
               'paper_nonlinear_forward', 'paper_nonlinear_backward')
    return {
        'success': bool(response.success), 'message': response.message,
        'p': response.p, 'i': response.i, 'd': response.d,
        'elapsed': response.elapsed, 'evaluations': int(response.evaluations),
        'feasible_evaluations': int(response.feasible_evaluations),
        'applied': bool(response.applied), 'apply_message': response.apply_message,
        'tank_reference': response.tank_reference,
        'forward_shaping': [float(v) for v in response.forward_shaping],
        'backward_shaping': [float(v) for v in response.backward_shaping],
        **{name: _report(getattr(response, name)) for name in reports},
    }


def _set_gains(clients: PourClients, gains: tuple[float, float, float],
               options: ScenarioOptions, watchdog: Watchdog) -> None:
    p, i, d = gains
    step_line(f'1/5 setting the gains p = {p:g}, i = {i:g}, d = {d:g} on {CONTROLLER} '
              '(--gains: no tuning)')
    parameters = [Parameter(f'gains.{name}', Parameter.Type.DOUBLE, float(value))
                  for name, value in zip('pid', gains)]
    future = clients.controller_parameters.set_parameters_atomically(parameters)
    response = clients.session.result(future, options.service_timeout,
                                      f'{CONTROLLER} set_parameters_atomically', watchdog.check)
    if not response.result.successful:
        raise RuntimeError(f'{CONTROLLER} rejected the gains: {response.result.reason}')


def _reset(clients: PourClients, options: ScenarioOptions, watchdog: Watchdog,
           record: StepRecord) -> None:
    step_line('2/5 resetting the plant to the Section IV initial values (ResetPlant, empty '
              'arrays)')
    future = clients.reset.call_async(ResetPlant.Request())
    response = clients.session.result(future, options.service_timeout,
                                      '/slosh_plant_sim/reset', watchdog.check)
    record.details['message'] = response.message
    if not response.success:
        raise RuntimeError(f'slosh_plant_sim: reset failed: {response.message}')
    step_line(f'    {response.message}')


def _run_goal(client: ActionClient, goal: Any, what: str, clients: PourClients,
              options: ScenarioOptions, recorder: Recorder, watchdog: Watchdog,
              record: StepRecord, show: Any) -> Any:
    """Send an action goal, wait for its result and return the wrapped result.

    ``show(bar, feedback, force)`` draws the latest feedback on the progress bar. The wait
    fails when a node dies, the plant time stalls or ``options.tilt_timeout`` passes.
    """
    check = _plant_clock(recorder, watchdog, options.stall_timeout, what)
    latest: dict[str, Any] = {}
    send = clients.session.in_spin_thread(lambda: client.send_goal_async(
        goal, feedback_callback=lambda message: latest.__setitem__('feedback', message.feedback)))
    handle = clients.session.result(send, options.service_timeout,
                                    f'the {what} goal to be accepted', check)
    if not handle.accepted:
        raise RuntimeError(f'slosh_controller rejected the {what} goal')
    record.plant_start = recorder.plant_time
    result_future = clients.session.in_spin_thread(handle.get_result_async)
    bar = ProgressBar(what)

    def checks() -> None:
        check()
        clients.session.check()

    def show_feedback() -> None:
        if 'feedback' in latest:
            show(bar, latest['feedback'], False)
        time.sleep(0.01)
    try:
        if not poll_until(result_future.done, options.tilt_timeout, check=checks,
                          pause=show_feedback):
            raise TimeoutError(f'slosh_controller: the {what} gave no result within '
                               f'{options.tilt_timeout:g} s')
        if 'feedback' in latest:
            show(bar, latest['feedback'], True)
    finally:
        bar.close()
    record.plant_end = recorder.plant_time
    return result_future.result()


def _tilt(clients: PourClients, direction: int, number: int, options: ScenarioOptions,
          recorder: Recorder, watchdog: Watchdog, record: StepRecord) -> None:
    name = DIRECTION_NAMES[direction]
    step_line(f'{number}/5 tilting {name} (/slosh_controller/tilt, default goal, tank_reference '
              f"'{options.tank_reference}')")
    first_error: list[float] = []

    def show(bar: ProgressBar, feedback: Any, force: bool) -> None:
        if not first_error and abs(feedback.tank_error) > 0.0:
            first_error.append(abs(feedback.tank_error))
        fraction = (1.0 - abs(feedback.tank_error) / first_error[0] if first_error
                    else float(force))
        bar.update(fraction, f't = {feedback.phase_time:6.3f} s  q_t = '
                   f'{feedback.tank_angle:+.4f} rad  error {feedback.tank_error:+.2e}',
                   force=force)

    goal = Tilt.Goal(direction=direction, tank_reference=options.tank_reference)
    wrapped = _run_goal(clients.tilt, goal, f'tilt {name}', clients, options, recorder,
                        watchdog, record, show)
    result = wrapped.result
    record.details.update({
        'status': int(wrapped.status), 'success': bool(result.success),
        'message': result.message, 'max_abs_tank_angle': result.max_abs_tank_angle,
        'max_abs_generalized_force': [float(v) for v in result.max_abs_generalized_force],
        'torque_limits_held': bool(result.torque_limits_held),
        'final_tank_error': result.final_tank_error,
        'settle_time': _finite_or_none(result.settle_time),
    })
    step_line(f'    {name}: success {result.success}, settle time {result.settle_time:.3f} s, '
              f'final tank error {result.final_tank_error:+.2e} rad, max |q_t| '
              f'{result.max_abs_tank_angle:.4f} rad: {result.message}')


def _pour(clients: PourClients, options: ScenarioOptions, recorder: Recorder,
          watchdog: Watchdog, record: StepRecord) -> None:
    """Phase II: the Pour goal for ``options.volume``; its result in the record."""
    rate = f'{options.flow_rate:g} m^3/s' if options.flow_rate else "the controller's default"
    step_line(f'4/5 pouring {options.volume:.4e} m^3 (/slosh_controller/pour, flow rate '
              f'{rate})')

    def show(bar: ProgressBar, feedback: Any, force: bool) -> None:
        bar.update(feedback.estimated_poured_volume / options.volume,
                   f'{feedback.estimated_poured_volume:.3e} m^3 at '
                   f'{feedback.estimated_flow_rate:.2e} m^3/s, q_t = '
                   f'{feedback.tank_angle:+.4f} rad', force=force)

    goal = Pour.Goal(volume=float(options.volume), flow_rate=float(options.flow_rate),
                     timeout=float(options.pour_timeout))
    wrapped = _run_goal(clients.pour, goal, 'pour', clients, options, recorder, watchdog,
                        record, show)
    result = wrapped.result
    record.details.update({
        'status': int(wrapped.status), 'success': bool(result.success),
        'message': result.message, 'volume': float(options.volume),
        'flow_rate': float(options.flow_rate),
        'estimated_poured_volume': float(result.estimated_poured_volume),
        'duration': float(result.duration),
    })
    step_line(f'    pour: success {result.success}, estimated '
              f'{result.estimated_poured_volume:.4e} m^3 in {result.duration:.3f} s: '
              f'{result.message}')


def _hold(options: ScenarioOptions, recorder: Recorder, watchdog: Watchdog,
          record: StepRecord) -> None:
    step_line(f'4/5 holding at -eta_c for {options.hold_time:g} s of plant time (stands in '
              'for the outpouring phase)')
    check = _plant_clock(recorder, watchdog, options.stall_timeout, 'hold')
    start = recorder.plant_time or 0.0
    record.plant_start = start
    bar = ProgressBar('hold')
    try:
        def held() -> bool:
            elapsed = (recorder.plant_time or 0.0) - start
            bar.update(elapsed / options.hold_time if options.hold_time else 1.0,
                       f'{elapsed:6.3f} / {options.hold_time:g} s')
            return elapsed >= options.hold_time
        recorder_session_wait(held, options, check)
    finally:
        bar.close()
    record.plant_end = recorder.plant_time


def recorder_session_wait(predicate: Any, options: ScenarioOptions, check: Any) -> None:
    """Poll ``predicate`` every 10 ms, calling ``check``, within ``options.tilt_timeout``.

    Raises
    ------
    TimeoutError
        If ``predicate`` stayed falsy for ``options.tilt_timeout`` s.
    """
    if not poll_until(predicate, options.tilt_timeout, interval=0.01, check=check):
        raise TimeoutError(f'no progress within {options.tilt_timeout:g} s')


def run_scenario(clients: PourClients, recorder: Recorder, watchdog: Watchdog,
                 options: ScenarioOptions, timer: StageTimer | None = None) -> list[StepRecord]:
    """Run the five steps and return their records.

    Parameters
    ----------
    clients : PourClients
        Ready clients (see :mod:`slosh_common.readiness`).
    recorder : Recorder
        Subscribed; it starts keeping messages right before the reset.
    watchdog : Watchdog
        Watches the node processes.
    options : ScenarioOptions
        What to do.
    timer : StageTimer, optional
        Where each step's wall seconds go (:data:`STAGE_OF_STEP`); default a timer of its own.

    Returns
    -------
    list of StepRecord
        ``tune`` (or ``set_gains``), ``reset``, ``forward``, ``pour`` (``hold`` without a
        volume), ``backward``.
    """
    records: list[StepRecord] = []
    timer = timer or StageTimer()

    @contextmanager
    def step(name: str) -> Iterator[StepRecord]:
        record = StepRecord(name, wall_start=time.monotonic(), plant_start=recorder.plant_time)
        records.append(record)
        with timer.stage(STAGE_OF_STEP[name]) as lap:
            yield record
        record.wall_elapsed = lap.seconds
        if record.plant_end is None:
            record.plant_end = recorder.plant_time

    with step('tune' if options.gains is None else 'set_gains') as record:
        if options.gains is None:
            gains = _tune(clients, options, watchdog, record)
        else:
            _set_gains(clients, options.gains, options, watchdog)
            gains = options.gains
        in_force = clients.get_controller_parameters(
            ['gains.p', 'gains.i', 'gains.d', 'torque_limits', 'zvd.forward', 'zvd.backward'],
            options.service_timeout,
            watchdog.check)
        record.details['gains_requested'] = dict(zip('pid', map(float, gains)))
        record.details['controller_parameters'] = {
            k: (list(v) if isinstance(v, (list, tuple)) or hasattr(v, 'tolist') else v)
            for k, v in in_force.items()}

    recorder.start()
    with step('reset') as record:
        _reset(clients, options, watchdog, record)
    for direction, number in ((Tilt.Goal.FORWARD, 3), (None, 4), (Tilt.Goal.BACKWARD, 5)):
        if direction is None and options.volume is not None:
            with step('pour') as record:
                _pour(clients, options, recorder, watchdog, record)
        elif direction is None:
            with step('hold') as record:
                _hold(options, recorder, watchdog, record)
        else:
            with step(DIRECTION_NAMES[direction]) as record:
                _tilt(clients, direction, number, options, recorder, watchdog, record)
    recorder.stop()
    return records

