"""The controller's own safety check (slosh_controller/direction_check.py), without ROS.

The rules on hand-made series, then on the node's cycle offline (``conftest.Loop``: the
StateInput, the supervisor and the compiled law against the plant of eq. (1)): it never
fires on the nominal and detuned tilts and pours, and fires for flipped joint signs.
"""

from __future__ import annotations

import math

import pytest

from slosh_controller.closed_loop.pour import simulate_pour
from slosh_controller.direction_check import (
    AGAINST_COMMAND,
    AGAINST_RATE,
    AGAINST_TIME,
    ERROR_GROWTH,
    RESIDUAL_LIMIT,
    RESIDUAL_TIME_CONSTANT,
    AgainstCommandCheck,
    TorqueEcho,
)
from slosh_controller.supervisor import ABORTED, SUCCEEDED
from slosh_controller.tilt_action import BACKWARD, FORWARD
from slosh_model.description import load_config
from slosh_model.detuning import detuned_plant
from slosh_model.liquid import rest_volume
from slosh_model.parameters import JointMap

CONFIG = load_config()
DT = 1e-3
UR5_NAMES = ('shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint')
UR5_SIGNS = (-1.0, -1.0, -1.0)


def feed(check: AgainstCommandCheck, errors, rates, accelerations) -> float | None:
    """Phase time (s) at which the check fires on the series, or None."""
    for k, (error, rate, acceleration) in enumerate(zip(errors, rates, accelerations)):
        if check.update(k * DT, error, rate, acceleration):
            return k * DT
    return None


def test_a_tank_running_away_from_its_command_fires_after_the_growth_and_the_time():
    rate = -0.5  # rad/s away from a command above the tank: the error grows 0.5 mm per step
    steps = 400
    errors = [0.1 - rate * k * DT for k in range(steps)]
    # The acceleration is the commanded one (zero residual): rule 1 alone.
    fired = feed(AgainstCommandCheck(), errors, [rate] * steps, [0.0] * steps)
    expected = max(ERROR_GROWTH / -rate, AGAINST_TIME)
    assert fired == pytest.approx(expected, abs=2 * DT)


def test_an_overshoot_slowing_down_past_its_target_never_fires():
    # A fast step response crosses its target at 1 rad/s and is braked at 5 rad/s^2: |e_t|
    # grows to 0.1 rad (twice ERROR_GROWTH) over 0.2 s (four times AGAINST_TIME).
    times = [k * DT for k in range(200)]
    rates = [1.0 - 5.0 * t for t in times]
    errors = [-(t - 2.5 * t * t) for t in times]
    check = AgainstCommandCheck()
    assert feed(check, errors, rates, [-5.0] * 200) is None
    assert check.largest_growth == 0.0  # every cycle after the first is slower


def test_a_run_broken_by_a_rate_towards_the_command_starts_again():
    rates = [-0.5 if k % 50 else 0.5 for k in range(301)]  # every 50 ms a cycle towards it
    # As commanded (no residual): the law's acceleration is the next rate change.
    accelerations = [(rates[k + 1] - rates[k]) / DT for k in range(300)]
    errors = [0.1 + 0.0005 * k for k in range(300)]
    check = AgainstCommandCheck()
    assert feed(check, errors, rates, accelerations) is None
    assert 0.02 < check.largest_growth < ERROR_GROWTH  # 49 cycles of 0.5 mm each


def test_a_tank_slower_than_the_rate_threshold_never_counts():
    errors = [0.1 + 0.05 * k * DT for k in range(4000)]  # 0.2 rad of growth at 0.05 rad/s
    assert feed(AgainstCommandCheck(), errors, [-0.05] * 4000, [0.0] * 4000) is None


def test_an_acceleration_against_the_law_fires_on_the_filtered_residual():
    # The moving tank accelerates at +2 R while the law commands 0: the first-order filter
    # reaches R (half of 2 R) after ln 2 time constants.
    accelerations = [0.0] * 300
    rates = [AGAINST_RATE + 2 * RESIDUAL_LIMIT * k * DT for k in range(300)]
    errors = [1e-3] * 300  # rate and error of one sign: rule 1 stays quiet
    fired = feed(AgainstCommandCheck(), errors, rates, accelerations)
    assert fired == pytest.approx(math.log(2) * RESIDUAL_TIME_CONSTANT, abs=3 * DT)


def test_a_tank_held_by_brakes_while_the_law_accelerates_it_never_fires():
    # A late controller: the driver's brakes stop the tank (rate 0 from one cycle to the
    # next) while the law still commands 3 R; then the brakes release and it follows again.
    rates = [0.3] * 100 + [0.0] * 400 + [0.3] * 100
    accelerations = [0.0] * 100 + [3 * RESIDUAL_LIMIT] * 400 + [0.0] * 100
    check = AgainstCommandCheck()
    assert feed(check, [0.05] * 600, rates, accelerations) is None
    assert check.largest_residual == 0.0


def test_a_tank_braked_while_states_went_unanswered_never_fires():
    # A realtime loop on a loaded machine: the tank turns at -1.2 rad/s as commanded, then
    # 51 ms of states go unanswered and the driver's brakes slow it to -0.2 rad/s (~20 rad/s^2
    # against the law's 0). The next state comes after the gap: its interval is not the law's.
    times = [k * DT for k in range(100)] + [0.15 + k * DT for k in range(100)]
    rates = [-1.2] * 100 + [-0.2] * 100
    after_gap = [k == 100 for k in range(200)]

    def fires(gated: bool) -> bool:
        check = AgainstCommandCheck()
        return any(check.update(t, 0.05, rate, 0.0, not (gated and gap))
                   for t, rate, gap in zip(times, rates, after_gap))

    assert not fires(gated=True)
    assert fires(gated=False)  # judged as the law's interval it looks like a wrong sign


def test_a_run_away_on_a_late_command_is_not_the_law_s():
    # The driver holds a late command: the tank speeds away from its command (rule 1's
    # series of a wrong sign), but every cycle reports another torque than the one sent.
    errors = [0.1 + 0.0005 * k for k in range(400)]
    rates = [-0.5 - 0.001 * k for k in range(400)]
    assert feed(AgainstCommandCheck(), errors, rates, [0.0] * 400) is not None
    check = AgainstCommandCheck()
    assert not any(check.update(k * DT, e, r, (rates[min(k + 1, 399)] - r) / DT, False)
                   for k, (e, r) in enumerate(zip(errors, rates)))


def test_the_echo_says_when_the_law_s_torque_was_not_in_force():
    echo = TorqueEcho()
    # The plant's states echo the torque sent before them; one arrives late (the state after
    # it still reports 2.0), then the brakes hold 7.5 for two states.
    sent = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    reported = [0.0, 1.0, 2.0, 2.0, 4.0, 7.5, 7.5, 7.0]
    in_force = [echo.in_force(reported[0])]
    for torque, effort in zip(sent, reported[1:]):
        echo.sent(torque)
        in_force.append(echo.in_force(effort))
    assert echo.echoes
    # A state that differs, and the one after it (its interval ran on the older torque).
    assert in_force == [True, True, True, False, False, False, False, False]


@pytest.mark.parametrize('reported', [math.nan, 'measured'])
def test_a_driver_that_never_echoes_leaves_every_interval_to_the_check(reported):
    echo = TorqueEcho()
    for k in range(100):  # no effort (nan), or a measured one: never the command exactly
        effort = reported if reported is math.nan else k + 0.01
        assert echo.in_force(effort)
        echo.sent(float(k))
    assert not echo.echoes


def test_an_acceleration_as_commanded_is_no_residual():
    check = AgainstCommandCheck()
    for k in range(1000):  # ddq_t = 40 rad/s^2, exactly as commanded
        assert not check.update(k * DT, 1.0, 40.0 * k * DT, 40.0)
    assert check.largest_residual < 1e-6


def run_goal(make_loop, direction: int, reference: str = 'step', **loop):
    """Run a goal on the node's cycle (a forward tilt first for a backward one)."""
    runner = make_loop(tank_reference=reference, **loop)

    def goal(towards: int, label: str) -> tuple[str, object]:
        shaping = None if reference == 'step' else runner.settings.shaping[towards - 1]
        runner.supervisor.submit(runner.job(towards, label=label, tank_reference=reference,
                                            shaping=shaping))
        return runner.run_until(label)

    if direction == BACKWARD:
        status, outcome = goal(FORWARD, 'forward')
        assert status == SUCCEEDED, outcome.message
    return runner, goal(direction, 'goal')


DETUNED = {f'c{c:+.0%} masses{d:+.0%}': detuned_plant(CONFIG.system, viscosity=c,
                                                       tank_mass=d, liquid_level=d)
           for c in (-0.5, 0.5) for d in (-0.1, 0.1)}
"""The corners of c +-50 % and masses +-10 % (m_t, and the liquid's through h_s)."""
PLANTS = {'nominal': None, **DETUNED}


@pytest.mark.parametrize('reference', ['step', 'zvd'])
@pytest.mark.parametrize('direction', [FORWARD, BACKWARD], ids=['forward', 'backward'])
@pytest.mark.parametrize('plant', list(PLANTS), ids=list(PLANTS))
def test_it_never_fires_on_a_correct_controller(make_loop, plant, direction, reference):
    """Nominal and detuned plants, both tilts, the step and the 'zvd' reference.

    The margins: the largest growth of a run against the command and the largest filtered
    residual stay far below the thresholds.
    """
    runner, (status, outcome) = run_goal(make_loop, direction, reference,
                                         plant=PLANTS[plant])
    assert status == SUCCEEDED, outcome.message
    check = runner.supervisor._direction
    assert check.largest_growth < 0.2 * ERROR_GROWTH
    assert check.largest_residual < 0.2 * RESIDUAL_LIMIT
    assert not runner.errors


@pytest.mark.parametrize('detuning', [(0.0, 0.0), (-0.5, 0.1), (0.5, -0.1)],
                         ids=['nominal', 'c-50% m_t+10%', 'c+50% m_t-10%'])
def test_it_never_fires_through_a_whole_pour(detuning):
    """Forward tilt, the pour's rise, hold and cut-off, backward tilt: the offline pour.

    (Its plant is at the description's liquid level: c and m_t are detuned.)
    """
    viscosity, tank_mass = detuning
    plant = detuned_plant(CONFIG.system, viscosity=viscosity, tank_mass=tank_mass)
    run = simulate_pour(0.3 * rest_volume(CONFIG.system), plant=plant)
    assert run.succeeded, run.message


@pytest.mark.parametrize('offsets', [(0.0, 0.0, -math.pi / 2), (0.3, -0.2, 0.3)],
                         ids=['wrist offset -pi/2', 'other offsets'])
@pytest.mark.parametrize('flipped', [0, 1, 2], ids=['arm joint 1', 'arm joint 2', 'tank'])
def test_a_flipped_sign_aborts_the_forward_tilt_within_0_2_s(make_loop, flipped, offsets):
    """The plant is a UR5-like robot; the controller's map flips one of its signs."""
    robot = JointMap(UR5_NAMES, UR5_SIGNS, offsets)
    signs = list(UR5_SIGNS)
    signs[flipped] = -signs[flipped]
    runner = make_loop(robot=robot, joint_map=JointMap(UR5_NAMES, tuple(signs), offsets))
    runner.supervisor.submit(runner.job(FORWARD, label='goal'))
    start = runner.step_count
    status, outcome = runner.run_until('goal', limit=1000)
    assert (status, outcome.message) == (ABORTED, AGAINST_COMMAND)
    assert (runner.step_count - start) * DT <= 0.2
    assert len(runner.errors) == 1 and AGAINST_COMMAND in runner.errors[0]


def test_the_same_maps_in_both_tilt_the_ur5_like_robot_as_the_model(make_loop):
    """The check's counterpart: the right map on both sides changes nothing."""
    robot = JointMap(UR5_NAMES, UR5_SIGNS, (0.3, -0.2, 0.3))
    mapped = make_loop(robot=robot, joint_map=robot)
    plain = make_loop()
    for runner in (mapped, plain):
        runner.supervisor.submit(runner.job(FORWARD, label='goal'))
        runner.run(3000)
    assert abs(mapped.x - plain.x).max() <= 1e-9
