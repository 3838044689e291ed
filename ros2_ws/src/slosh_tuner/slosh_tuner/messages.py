"""``slosh_msgs/srv/TunePID`` to and from :mod:`slosh_tuner.design`, without a node.

:func:`request_from_msg` translates and checks a request (a bad one gives the reason for its
refusal), :func:`blank_response` fills a response with NaN until the figures are known, and
:func:`fill_response` writes a :class:`~slosh_tuner.design.TuneResult` into it.
"""

from __future__ import annotations

import math
from typing import Any

from slosh_msgs.msg import ConstraintReport
from slosh_msgs.srv import TunePID
from slosh_tuner.design import Report, TuneRequest, TuneResult, check_request

REPORTS = ('linear', 'nonlinear_forward', 'nonlinear_backward', 'paper_linear',
           'paper_nonlinear_forward', 'paper_nonlinear_backward')
"""The ConstraintReport fields of a TunePID response (and of a TuneResult)."""


def request_from_msg(msg: TunePID.Request) -> tuple[TuneRequest | None, str]:
    """Translate the service request; return (request, '') or (None, reason)."""
    def optional(values, name: str, length: int):
        values = [float(v) for v in values]
        if not values:
            return None, ''
        if len(values) != length:
            return None, f'{name} must have {length} element(s) or none, got {len(values)}'
        return (tuple(values) if length > 1 else values[0]), ''

    fields: dict[str, Any] = {}
    for name, length in (('lower_bounds', 3), ('upper_bounds', 3), ('torque_limits', 3),
                         ('operating_point', 1), ('max_imag', 1), ('backward_start_angle', 1)):
        value, reason = optional(getattr(msg, name), name, length)
        if reason:
            return None, reason
        fields[name] = value
    request = TuneRequest(seed=int(msg.seed), max_evaluations=int(msg.max_evaluations),
                          time_budget=float(msg.time_budget),
                          linear_model=msg.linear_model or 'locked',
                          skip_nonlinear_verification=bool(msg.skip_nonlinear_verification),
                          strict=bool(msg.strict),
                          refine_evaluations=int(msg.refine_evaluations),
                          skip_refinement=bool(msg.skip_refinement),
                          return_candidates=bool(msg.return_candidates),
                          tank_reference=str(msg.tank_reference), **fields)
    reason = check_request(request)
    return (None, reason) if reason else (request, '')


def report_msg(report: Report) -> ConstraintReport:
    """ConstraintReport of a :class:`~slosh_tuner.design.Report`."""
    return ConstraintReport(
        feasible=report.feasible, settling_time=report.settling_time,
        max_abs_eta=report.max_abs_eta, max_abs_tank_angle=report.max_abs_tank_angle,
        max_abs_generalized_force=list(report.max_abs_generalized_force),
        max_abs_imag=report.max_abs_imag, slowest_real_part=report.slowest_real_part,
        eta_margin=report.eta_margin, tank_margin=report.tank_margin,
        torque_margin=list(report.torque_margin), violations=','.join(report.violations))


def blank_response(response: TunePID.Response) -> None:
    """NaN figures until they are known (a refusal carries no numbers)."""
    response.success = False
    response.p = response.i = response.d = math.nan
    response.f1 = response.f2 = response.f3 = math.nan
    for name in REPORTS:
        setattr(response, name, report_msg(Report.not_run('')))


def shaping_values(shape) -> list[float]:
    """[delay, duration, offset] of one tilt's ZVD shaping (the controller's zvd.* order)."""
    return [float(shape.delay), float(shape.duration), float(shape.offset)]


def fill_response(response: TunePID.Response, request: TuneRequest,
                  result: TuneResult) -> None:
    """Write ``result`` into ``response``: the verdict, the reports, f and p/i/d, the shaping.

    p = f1, i = f3, d = f2 (eq. (4)); the candidates and the search history only when the
    request asked for them.
    """
    response.success = result.success
    response.message = result.message
    for name in REPORTS:
        setattr(response, name, report_msg(getattr(result, name)))
    response.evaluations = result.evaluations
    response.feasible_evaluations = result.feasible_evaluations
    response.elapsed = result.elapsed
    if request.return_candidates and result.search is not None:
        search = result.search
        response.candidates = search.candidates_f.ravel().tolist()
        response.candidates_feasible = search.candidates_feasible.tolist()
        response.candidates_settling_time = search.candidates_settling_time.tolist()
        response.history_evaluations = [h.evaluations for h in search.history]
        response.history_best_settling_time = [h.best_settling_time for h in search.history]
    if result.f is not None:
        f1, f2, f3 = result.f
        response.f1, response.f2, response.f3 = f1, f2, f3
        response.p, response.i, response.d = f1, f3, f2
    response.tank_reference = result.tank_reference
    if result.shaping is not None:
        response.forward_shaping, response.backward_shaping = (
            shaping_values(shape) for shape in result.shaping)
