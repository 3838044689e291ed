"""The tuner's logic without ROS: request translation and refusals, the CLI's table, the worker.

The process tests (test_node.py) send one request per kind of check over the wire; every rule
is here.
"""

from __future__ import annotations

import math
import threading
import time

import pytest

from slosh_msgs.srv import TunePID
from slosh_tuner.apply_to import find_apply_to
from slosh_tuner.client import build_parser, format_response, make_request
from slosh_tuner.design import Report, TuneRequest, tune
from slosh_tuner.messages import blank_response, report_msg, request_from_msg
from slosh_tuner.worker import TuneWorker

QUICK = TuneRequest(seed=1, max_evaluations=600, skip_nonlinear_verification=True)


def message(**fields) -> TunePID.Request:
    request = TunePID.Request()
    for name, value in fields.items():
        setattr(request, name, value)
    return request


@pytest.mark.parametrize('fields, match', [
    ({'time_budget': -1.0}, 'time_budget'),
    ({'time_budget': math.nan}, 'time_budget'),
    ({'time_budget': math.inf}, 'time_budget'),
    ({'lower_bounds': [0.0, 0.0, 0.0], 'upper_bounds': [1.0, 0.0, 1.0]}, 'lower_bounds'),
    ({'lower_bounds': [0.0, 0.0], 'upper_bounds': [1.0, 1.0]}, '3 element'),
    ({'lower_bounds': [0.0, 0.0, 0.0]}, 'given together'),
    ({'torque_limits': [1.0, math.inf, 1.0]}, 'torque_limits'),
    ({'torque_limits': [1.0, 0.0, 1.0]}, 'torque_limits must be > 0'),
    ({'operating_point': [0.1, 0.2]}, 'operating_point'),
    ({'operating_point': [0.1]}, 'operating_point must lie in'),
    ({'max_imag': [math.nan]}, 'max_imag'),
    ({'max_imag': [-1.0]}, 'max_imag must be > 0'),
    ({'linear_model': 'rigid'}, 'linear_model'),
    ({'refine_evaluations': 10 ** 6}, 'refine_evaluations'),
    ({'backward_start_angle': [-0.7, -0.6]}, 'backward_start_angle'),
    ({'backward_start_angle': [0.7]}, 'backward_start_angle must lie in'),
    ({'backward_start_angle': [math.nan]}, 'backward_start_angle'),
])
def test_bad_requests_are_refused_with_the_field_named(fields, match):
    request, reason = request_from_msg(message(**fields))
    assert request is None and match in reason, reason


def test_a_valid_request_translates_field_by_field():
    request, reason = request_from_msg(message(
        seed=7, max_evaluations=300, time_budget=2.0, lower_bounds=[-1.0, -0.5, -1.0],
        upper_bounds=[1.0, 0.5, 1.0], operating_point=[-0.3], max_imag=[5.0],
        torque_limits=[10.0, 20.0, 30.0], linear_model='full', strict=True,
        skip_nonlinear_verification=True, refine_evaluations=8, skip_refinement=True,
        backward_start_angle=[-0.75]))
    assert reason == ''
    assert request == TuneRequest(
        seed=7, max_evaluations=300, time_budget=2.0, lower_bounds=(-1.0, -0.5, -1.0),
        upper_bounds=(1.0, 0.5, 1.0), operating_point=-0.3, max_imag=5.0,
        torque_limits=(10.0, 20.0, 30.0), linear_model='full', strict=True,
        skip_nonlinear_verification=True, refine_evaluations=8, skip_refinement=True,
        backward_start_angle=-0.75)
    # Empty fields are the defaults; an empty linear_model is 'locked'.
    assert request_from_msg(message()) == (TuneRequest(), '')


def test_a_refusal_carries_no_numbers():
    response = TunePID.Response()
    response.p = response.f1 = 1.0
    blank_response(response)
    assert not response.success
    assert all(math.isnan(v) for v in (response.p, response.i, response.d, response.f1,
                                       response.f2, response.f3))
    assert math.isnan(response.linear.settling_time) and not response.linear.feasible
    assert response.linear.violations == ''


def test_report_msg_keeps_every_figure():
    report = Report(True, 1.5, 0.1, 0.2, (1.0, 2.0, 3.0), 4.0, -0.5, 0.01, 0.02,
                    (0.1, 0.2, 0.3), ['eta', 'tank'])
    msg = report_msg(report)
    assert (msg.feasible, msg.settling_time, msg.max_abs_eta, msg.max_abs_tank_angle) == (
        True, 1.5, 0.1, 0.2)
    assert list(msg.max_abs_generalized_force) == [1.0, 2.0, 3.0]
    assert list(msg.torque_margin) == [0.1, 0.2, 0.3]
    assert msg.violations == 'eta,tank'


def test_the_cli_builds_the_request_and_prints_the_table():
    args, _ = build_parser().parse_known_args(
        ['--seed', '1', '--max-evaluations', '400', '--skip-nonlinear', '--apply',
         '/slosh_controller', '--lower', '-1', '-0.5', '-1', '--upper', '1', '0.5', '1'])
    request = make_request(args)
    assert (request.seed, request.max_evaluations, request.apply_to) == (
        1, 400, '/slosh_controller')
    assert request.skip_nonlinear_verification and list(request.lower_bounds) == [-1, -0.5, -1]
    assert list(request.operating_point) == [] and list(request.max_imag) == []
    assert list(request.volume) == [] and list(request.backward_start_angle) == []
    # The pour's end state.
    end = make_request(build_parser().parse_args(['--volume', '2.2e-3',
                                                  '--backward-start-angle', '-0.75']))
    assert list(end.volume) == [2.2e-3] and list(end.backward_start_angle) == [-0.75]
    with pytest.raises(SystemExit):
        build_parser().parse_args(['--volume', '2.2e-3', '--liquid-level', '0.1'])

    response = TunePID.Response()
    blank_response(response)
    response.success, response.message = True, 'tuned'
    response.p, response.i, response.d = 1.25, 0.5, 0.75
    response.evaluations, response.feasible_evaluations = 400, 90
    response.applied, response.apply_message = False, '/slosh_controller rejected the gains: x'
    text = format_response(response)
    for expected in ('success: tuned', 'p = f1', '1.2500', 'i = f3', 'd = f2', 'paper',
                     'settling time', 'eta margin', 'evaluations 400, feasible 90',
                     'apply: NOT applied - /slosh_controller rejected the gains: x'):
        assert expected in text, text
    response.message = 'refused: time_budget must be finite'
    assert format_response(response) == 'FAILED: refused: time_budget must be finite'


@pytest.fixture(scope='module')
def worker():
    tuning = TuneWorker()
    yield tuning
    tuning.close()
    assert not tuning._process.is_alive()


def test_the_worker_returns_what_tune_returns_in_process(worker):
    progress, lines = [], []
    result = worker.run(QUICK, progress=progress.append, log=lines.append)
    expected = tune(QUICK)
    assert result.success and result.f == expected.f
    assert result.linear.settling_time == expected.linear.settling_time
    assert [entry.evaluations for entry in progress] == [
        entry.evaluations for entry in expected.history]
    assert any(line.startswith('search:') for line in lines), lines


def test_the_worker_reports_an_error_and_keeps_serving(worker):
    with pytest.raises(RuntimeError, match='time_budget'):
        worker.run(TuneRequest(time_budget=-1.0), progress=lambda _: None, log=lambda _: None)
    assert worker.run(QUICK, progress=lambda _: None, log=lambda _: None).success


def test_close_ends_a_running_tuning():
    """An hour's budget, closed after its first progress entry: the run and the child end."""
    tuning = TuneWorker()
    first = threading.Event()
    request = TuneRequest(seed=2, max_evaluations=2 ** 32 - 1, time_budget=3600.0,
                          skip_nonlinear_verification=True)
    outcome = {}

    def run() -> None:
        try:
            outcome['result'] = tuning.run(request, progress=lambda _: first.set(),
                                           log=lambda _: None)
        except RuntimeError as error:  # the child ended before its answer was read
            outcome['error'] = str(error)

    runner = threading.Thread(target=run)
    runner.start()
    assert first.wait(120.0), 'no progress entry'
    began = time.monotonic()
    tuning.close()
    runner.join(120.0)
    assert not runner.is_alive(), 'the closed tuning did not end'
    assert not tuning._process.is_alive()
    if 'result' in outcome:
        assert outcome['result'].stop_reason != 'evaluation budget', outcome
    else:
        assert outcome['error'].startswith('the tuning process exited'), outcome
    print(f'ended {time.monotonic() - began:.2f} s after close(): {sorted(outcome)}')


@pytest.mark.parametrize('name', ['~', '//', '/1abc', '/a/', 'bad name'])
def test_an_apply_to_that_no_node_can_have_is_refused_at_once(name):
    client, reason = find_apply_to(None, name)  # the name is checked before the graph
    assert client is None and 'is not a node name' in reason, reason
