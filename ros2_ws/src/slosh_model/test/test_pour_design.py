"""The pour's tank reference against the flow model and an independent integration (issue 15)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from slosh_model.description import load_config
from slosh_model.liquid import rest_volume
from slosh_model.outpouring import onset_angle, outflow_rate
from slosh_model.pour_design import TAIL_STEP, PourPlan, PourProfile, flow_profile
from slosh_model.tank_reference import TankLoop

CONFIG = load_config()
SYSTEM = CONFIG.system
V0 = rest_volume(SYSTEM)
LOOP = TankLoop(k1=11.0, k2=30.0, p=8.0, i=10.0, d=2.4191)
START = -0.398
PROFILE = PourProfile(flow_rate=1.4e-4)


@pytest.fixture(scope='module')
def plan() -> PourPlan:
    return PourPlan(SYSTEM, V0, 0.2 * V0, START, PROFILE, horizon=15.0, loop=LOOP)


def test_the_hold_motion_gives_the_flow_profile_by_the_model(plan):
    # Q(V(t), |u(t)|) along the unshaped hold, V integrated independently (solve_ivp).
    def rhs(t, v):
        return [-outflow_rate(v[0], -float(plan.hold_motion(np.array([t]))[0][0]), SYSTEM)]

    times = np.array([1.5, 3.0, 5.0])
    solution = solve_ivp(rhs, (0.0, times[-1]), [V0], t_eval=times, rtol=1e-10, atol=1e-14,
                         max_step=5e-3)
    rates = [outflow_rate(v, -float(plan.hold_motion(np.array([t]))[0][0]), SYSTEM)
             for t, v in zip(times, solution.y[0])]
    np.testing.assert_allclose(rates, flow_profile(times, PROFILE), rtol=0.015)
    # The angle starts at the measured lip and tilts further negative.
    motion, rate, _ = plan.hold_motion(np.array([0.0, 2.0, 4.0]))
    assert motion[0] == pytest.approx(START, abs=1e-9)
    assert rate[0] == pytest.approx(0.0, abs=1e-9)
    assert motion[2] < motion[1] < -onset_angle(V0, SYSTEM)


def test_the_cutoff_is_smooth_and_ends_below_the_onset_of_what_is_left(plan):
    cutoff = 4.0
    eps = 1e-4
    before = plan.unshaped_motion(np.array([cutoff - eps]), cutoff)
    after = plan.unshaped_motion(np.array([cutoff + eps]), cutoff)
    hold = plan.unshaped_motion(np.array([cutoff + eps]))
    # The blend leaves the hold with no jump in the motion, its rate or its acceleration.
    for part, tolerance in enumerate((1e-4, 1e-3, 1e-2)):
        assert abs(after[part][0] - before[part][0]) < tolerance
        assert abs(after[part][0] - hold[part][0]) < 1e-5
    end_time = cutoff + plan.cutoff_length + 0.05
    motion, rate, acceleration = plan.motion(np.array([end_time]), cutoff)
    left = V0 - 0.2 * V0
    assert motion[0] == pytest.approx(-(onset_angle(left, SYSTEM) - PROFILE.margin), abs=1e-9)
    assert rate[0] == pytest.approx(0.0, abs=1e-9)
    assert acceleration[0] == pytest.approx(0.0, abs=1e-9)
    assert outflow_rate(left, -motion[0], SYSTEM) == 0.0


def test_the_shaped_cutoff_stops_the_flow_once(plan):
    # Quasi-static flow along the shaped motion with the nominal cut-off: one stop, no restart.
    cutoff = plan.planned_cutoff()
    t = np.arange(0.0, cutoff + plan.cutoff_length + 1.0, 1e-3)
    motion = plan.motion(t, cutoff)[0]
    volume, flowing, starts = V0, False, 0
    for angle in motion:
        rate = outflow_rate(volume, -angle, SYSTEM)
        volume -= rate * 1e-3
        if rate > 0.0 and not flowing:
            starts += 1
        flowing = rate > 0.0
    assert starts == 1
    assert not flowing


def test_the_planned_cutoff_anticipates_the_tail(plan):
    cutoff = plan.planned_cutoff()
    grid = np.arange(0.0, cutoff + 0.5 * TAIL_STEP, TAIL_STEP)
    poured = plan.planned_poured(grid)[-1]
    tail = plan.tail(cutoff, V0 - poured)
    assert tail > 0.0
    assert poured + tail == pytest.approx(0.2 * V0, abs=1.5 * TAIL_STEP * PROFILE.flow_rate)
    # A slower discharge leaves less in the tail.
    assert plan.tail(cutoff, V0 - poured, discharge_scale=0.9) < tail


def test_the_command_makes_the_tank_row_track_the_motion_from_a_settled_pid(plan):
    """Eqs. (3)-(4)'s tank row with an exact model, integrated by solve_ivp: q_t = q_d,t.

    ``d2q = -k1 dq - k2 q + k2 w3``, ``w3 = p e + i z + d de``, ``e = q_c - q_t``, from rest at
    the start with the PID settled there (``i z = q_0``, as after the forward tilt).
    """
    cutoff = 4.0
    t, command, command_rate = plan.command(cutoff)

    def rhs(time, x):
        q, dq, z = x
        error = np.interp(time, t, command) - q
        error_rate = np.interp(time, t, command_rate) - dq
        w3 = LOOP.p * error + LOOP.i * z + LOOP.d * error_rate
        return [dq, -LOOP.k1 * dq - LOOP.k2 * q + LOOP.k2 * w3, error]

    check = np.array([2.0, cutoff + 0.3, cutoff + plan.cutoff_length + 0.2])
    solution = solve_ivp(rhs, (0.0, check[-1]), [START, 0.0, START / LOOP.i], t_eval=check,
                         rtol=1e-9, atol=1e-12, max_step=2e-3)
    np.testing.assert_allclose(solution.y[0], plan.motion(check, cutoff)[0], atol=2e-4)


@pytest.mark.parametrize('volume, pour, error', [
    (V0, 0.0, 'pour volume'), (V0, -1e-4, 'pour volume'), (V0, V0, 'pour volume'),
    (V0, math.nan, 'pour volume'), (math.inf, 1e-4, 'volume'),
])
def test_a_bad_pour_is_refused(volume, pour, error):
    with pytest.raises(ValueError, match=error):
        PourPlan(SYSTEM, volume, pour, START, PROFILE, horizon=15.0)


def test_a_pour_beyond_the_horizon_is_refused():
    with pytest.raises(ValueError, match='does not complete'):
        PourPlan(SYSTEM, V0, 0.4 * V0, START, PROFILE, horizon=3.0)


@pytest.mark.parametrize('field, value', [('flow_rate', 0.0), ('rise_time', math.nan),
                                          ('cutoff_duration', -1.0), ('margin', -0.01)])
def test_a_bad_profile_is_refused(field, value):
    with pytest.raises(ValueError, match=field):
        PourProfile(**{field: value})
