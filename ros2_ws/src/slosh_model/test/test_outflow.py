"""The outflow over a rim against cases computed by hand from docs/OUTPOURING.md (Table I).

R = W = 0.14 m, h_t = 0.17 m, C_d = 0.6, g = 9.81 m/s^2; the weir's unit rate is
C_d W (2/3) sqrt(2 g) = 0.6 * 0.14 * (2/3) * sqrt(19.62). Angles are picked with round
tangents so that every number below is arithmetic on the page.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from slosh_model import dynamics, kernels, outpouring
from slosh_model.description import load_config
from slosh_model.parameters import critical_angle

WEIR_UNIT = 0.6 * 0.14 * (2.0 / 3.0) * math.sqrt(2.0 * 9.81)
"""m^(3/2)/s: Q = WEIR_UNIT h^(3/2) for Table I's tank."""
FULL = 2.744e-3
"""V0 = R W h_s = 0.14 * 0.14 * 0.14 m^3."""
HALF = 1.372e-3
"""h_s = 0.07 m: below h_t / 2, so a steep tilt exposes the bottom."""


@pytest.fixture(scope='module')
def system():
    return load_config().system


def test_both_walls_wet(system):
    """tan|eta| = 1/2 at V0: A/R = 0.14 >= (R/2)/2 = 0.035; s_lip = 0.175, excess 5 mm."""
    eta = math.atan(0.5)
    head = 0.005 * 2.0 / math.sqrt(5.0)  # cos(atan(1/2)) = 2/sqrt(5)
    assert outpouring.rim_surface_height(FULL, eta, 0.14, 0.14) == pytest.approx(0.175,
                                                                                  rel=1e-12)
    assert outpouring.head(FULL, eta, system) == pytest.approx(head, rel=1e-9)
    assert outpouring.outflow_rate(FULL, eta, system) == pytest.approx(WEIR_UNIT * head ** 1.5,
                                                                       rel=1e-9)


def test_bottom_exposed(system):
    """tan|eta| = 2 at h_s = 0.07: A/R = 0.07 < (R/2) 2 = 0.14; s_lip = sqrt(2 A 2)."""
    eta = math.atan(2.0)
    area = HALF / 0.14  # 0.0098 m^2
    rim = math.sqrt(4.0 * area)  # 0.19799 m
    head = (rim - 0.17) / math.sqrt(5.0)  # cos(atan(2)) = 1/sqrt(5)
    assert outpouring.rim_surface_height(HALF, eta, 0.14, 0.14) == pytest.approx(rim,
                                                                                  rel=1e-12)
    # The both-walls-wet formula would give 0.07 + 0.14 = 0.21 m: the case matters.
    assert abs(rim - 0.21) > 0.01
    assert outpouring.outflow_rate(HALF, eta, system) == pytest.approx(WEIR_UNIT * head ** 1.5,
                                                                       rel=1e-9)


def test_below_the_rim_nothing_flows(system):
    """tan|eta| = 0.4 at V0: s_lip = 0.14 + 0.028 = 0.168 < h_t; a steep tilt of a low level."""
    assert outpouring.head(FULL, math.atan(0.4), system) == 0.0
    assert outpouring.outflow_rate(FULL, math.atan(0.4), system) == 0.0
    # h_s = 0.07, tan|eta| = 1: A/R = 0.07 >= 0.07 (walls wet), s_lip = 0.14 < h_t.
    assert outpouring.outflow_rate(HALF, math.pi / 4.0, system) == 0.0


@pytest.mark.parametrize('eta', [math.atan(0.5), math.atan(2.0), 0.7])
@pytest.mark.parametrize('volume', [FULL, HALF])
def test_either_rim(system, volume, eta):
    """The surface higher at either wall pours over that wall's rim at the same rate."""
    assert outpouring.outflow_rate(volume, -eta, system) == outpouring.outflow_rate(
        volume, eta, system)


def _volume_rate(system, q: np.ndarray, volume: float) -> float:
    """dV/dt of the compiled kernel's vector field at (q, dq = 0, V)."""
    k = dynamics.volume_coefficients(system)
    out = np.empty(9)
    kernels.volume_derivative_row(np.concatenate([q, np.zeros(4), [volume]]), np.zeros(3),
                                  *(a[0] for a in k.kernel_arguments), False,
                                  np.empty((4, 4)), np.empty(4), np.empty((4, 4)), out)
    return out[8]


def test_a_sloshing_surface_pours_while_the_tank_is_within_eta_c(system):
    """The head is set by eta = q_p - q_t, not by the tank: a wave pours over a rim.

    The tank at q_t = -0.2 rad is well inside eta_c; the surface at q_p = +atan(1/2) - 0.2
    makes eta = atan(1/2) against the bottom, the case of :func:`test_both_walls_wet`.
    """
    eta = math.atan(0.5)
    q = np.array([0.3, -0.4, -0.2, eta - 0.2])
    expected = WEIR_UNIT * (0.005 * 2.0 / math.sqrt(5.0)) ** 1.5
    assert _volume_rate(system, q, FULL) == pytest.approx(-expected, rel=1e-9)
    # The same tank with the surface level (q_p = 0, eta = 0.2): nothing leaves.
    assert _volume_rate(system, np.array([0.3, -0.4, -0.2, 0.0]), FULL) == 0.0
    # The wave toward the other wall (eta = -atan(1/2)) pours over the other rim.
    q_other = np.array([0.3, -0.4, 0.2, 0.2 - eta])
    assert _volume_rate(system, q_other, FULL) == pytest.approx(-expected, rel=1e-9)


def test_onset_at_rest_is_eq7(system):
    """At rest (q_p = 0, eta = -q_t) the flow starts at eq. (7)'s tan|q_t| = 2 (h_t - h_s)/R."""
    onset = math.atan(2.0 * (0.17 - 0.14) / 0.14)
    assert onset == pytest.approx(critical_angle(0.17, 0.14, 0.14), rel=1e-15)
    assert outpouring.onset_angle(FULL, system) == pytest.approx(onset, rel=1e-12)
    for q_t, flows in ((-(onset - 1e-7), False), (-(onset + 1e-7), True)):
        q = np.array([0.3, -0.4, q_t, 0.0])
        assert bool(_volume_rate(system, q, FULL) < 0.0) is flows
    # The head at the onset is zero.
    assert outpouring.head(FULL, onset, system) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize('eta', [0.5 * math.pi + 1e-9, 2.0, math.pi, 4.0, -2.5])
def test_past_a_right_angle_the_head_is_zero_not_nan(system, eta):
    """|eta| >= pi/2 (a tumbling tank) is outside the weir: no head, no flow, never NaN."""
    for volume in (FULL, HALF):
        assert outpouring.head(volume, eta, system) == 0.0
        assert outpouring.outflow_rate(volume, eta, system) == 0.0


def test_the_head_vanishes_toward_a_right_angle(system):
    """The normal head of the bottom-exposed case, ~ sqrt(2 A tan|eta|) cos(eta), -> 0."""
    heads = [outpouring.head(HALF, 0.5 * math.pi - d, system) for d in (1e-2, 1e-4, 1e-6)]
    assert heads[0] > heads[1] > heads[2] > 0.0
    assert heads[2] < 2e-3
