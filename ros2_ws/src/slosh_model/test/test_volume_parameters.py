"""The liquid's parameters follow the volume (docs/OUTPOURING.md), and so do D, C, G.

By hand for Table I at V = 0.8 V0 (h_s = 0.112 m, rho = 1000 kg/m^3), and the kernel's
coefficients at V (dry part plus the pendulum) against those of ``system_at_volume``, which
test_pinocchio_reference.py checks against Pinocchio at 0.8 V0 and 0.15 V0.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from slosh_model import dynamics
from slosh_model.description import load_config
from slosh_model.liquid import critical_angle_at_volume, rest_volume, system_at_volume
from slosh_model.parameters import critical_angle


@pytest.fixture(scope='module')
def config():
    return load_config()


@pytest.mark.parametrize('fraction', [0.8, 0.3])
def test_parameters_follow_the_volume(config, fraction):
    """m_p = rho V, l_t = l_t0 + h_s0 - h_s, l_p = l_p0 f(h_s)/f(h_s0), tank CM fixed."""
    s = config.system
    volume = fraction * 2.744e-3
    level = fraction * 0.14
    at = system_at_volume(s, volume)
    assert at.h_s == pytest.approx(level, rel=1e-12)
    assert at.m_p == pytest.approx(1000.0 * volume, rel=1e-12)
    assert at.l_t == pytest.approx(0.033 + 0.14 - level, rel=1e-12)
    assert at.l_t + at.l_ct == pytest.approx(0.033 + 0.113, rel=1e-12)

    def eq2_length(h: float) -> float:
        return 0.14 / (math.pi * math.tanh(math.pi * h / 0.14))

    assert at.l_p == pytest.approx(0.0442 * eq2_length(level) / eq2_length(0.14), rel=1e-12)
    assert at.l_p > s.l_p, 'a shallower liquid is a longer pendulum'


def test_the_critical_angle_follows_the_volume(config):
    """eta_c(V) = eq. (7) at h_s(V) + (0.404 - eq. (7) at 0.14): the design value at V0."""
    s, design = config.system, config.design.critical_angle
    assert design == 0.404
    assert critical_angle_at_volume(s, design, 2.744e-3) == pytest.approx(
        0.404, abs=1e-15)
    offset = 0.404 - math.atan(2.0 * (0.17 - 0.14) / 0.14)
    expected = math.atan(2.0 * (0.17 - 0.112) / 0.14) + offset
    assert critical_angle_at_volume(s, design, 0.8 * 2.744e-3) == pytest.approx(
        expected, rel=1e-12)
    assert expected == pytest.approx(critical_angle(0.17, 0.112, 0.14) + offset, rel=1e-14)


@pytest.mark.parametrize('fraction', [1.0, 0.8, 0.3])
def test_dry_part_plus_pendulum_is_the_chain_at_the_volume(config, fraction):
    """The kernel's P, g w, J, c l_p^2 at V equal chain_coefficients(system_at_volume(V))."""
    s = config.system
    volume = fraction * rest_volume(s)
    split = dynamics.volume_coefficients(s).at_volume(volume)
    whole = dynamics.chain_coefficients(system_at_volume(s, volume))
    np.testing.assert_allclose(split.inertia_products, whole.inertia_products, rtol=1e-14,
                               atol=1e-14)
    np.testing.assert_allclose(split.gravity_torques, whole.gravity_torques, rtol=1e-14,
                               atol=1e-13)
    np.testing.assert_array_equal(split.rotational_inertia, whole.rotational_inertia)
    assert float(split.viscous_coefficient) == pytest.approx(float(whole.viscous_coefficient),
                                                             rel=1e-14)
