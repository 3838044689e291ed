"""dt comes from the state stamps: a 500 Hz driver and a jittered one (issue 13).

The node integrates the PID over the interval of the last two stamps (control_toolbox's
``compute_command(error, error_dot, dt)`` with dt the time since the last call), and looks
the references up at the phase time of the stamp. So

- at 500 Hz the node's loop is the offline closed loop run with dt = 2 ms, to rounding;
- with jittered stamps the integral term is ``i * sum_k e_k (t_k - t_{k-1})`` over the
  true intervals, and the arm reference is the trajectory's own value at the stamp.
"""

from __future__ import annotations

import numpy as np
import pytest

from slosh_controller.closed_loop import forward_tilt, simulate_tilt
from slosh_controller.law import PidGains
from slosh_model.description import load_config
from slosh_model.kinematics import grasp_point
from slosh_model.trajectories import GraspLine

CONFIG = load_config()
PAPER = PidGains.from_paper(*CONFIG.design.paper_gains)


@pytest.mark.parametrize('period', [2e-3, 5e-4], ids=['500Hz', '2kHz'])
def test_the_node_at_another_rate_is_the_offline_loop_at_that_rate(make_loop, period):
    loop = make_loop(period=period)
    loop.run(3)
    loop.supervisor.submit(loop.job())
    x0 = loop.x.copy()
    states = []
    for _ in range(int(round(3.0 / period))):
        states.append(loop.x[:4].copy())
        loop.cycle()
    offline = simulate_tilt(PAPER, forward_tilt(CONFIG, q0=x0[:4], q_dot0=x0[4:],
                                                horizon=(len(states) - 1) * period),
                            dt=period)
    error = np.abs(np.array(states) - offline.q)
    assert error.max() <= 1e-9, f'max |q_node - q_offline| = {error.max():.3g} rad'


def test_jittered_stamps_integrate_over_the_true_intervals(make_loop):
    loop = make_loop(jitter=0.4, seed=7)
    loop.run(3)
    loop.supervisor.submit(loop.job())
    i_term, stamps, arm_errors = 0.0, [], []
    for _ in range(3000):
        before = loop.input.stamp_ns
        phase_time = loop.cycle()
        stamps.append((loop.input.stamp_ns - before) * 1e-9)
        assert loop.law.output['i_term'] == pytest.approx(i_term, rel=1e-12, abs=1e-15)
        i_term += PAPER.i * float(loop.law.tracking_error[2]) * stamps[-1]
        state = loop.law._state[0]
        line = loop.supervisor.job.request
        path = GraspLine(start=_grasp_start(loop), end=line.grasp_end, duration=line.duration,
                         system=CONFIG.system)
        if phase_time < line.duration:
            arm_errors.append(np.abs(state['arm_position'] - path(phase_time).position).max())
    intervals = np.array(stamps)
    assert intervals.min() < 0.7e-3 and intervals.max() > 1.3e-3  # the stamps do jitter
    assert max(arm_errors) < 1e-6  # rad: linear interpolation between 1 ms rows


def _grasp_start(loop) -> tuple[float, float]:
    """The grasp point of the phase's first reference row (where the path starts)."""
    table = loop.law._table[0]
    point = grasp_point(table['arm_position'][0], table['arm_position'][1], CONFIG.system)
    return float(point[0]), float(point[1])
