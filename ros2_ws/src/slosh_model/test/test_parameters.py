"""Table I, eqs. (2) and (7), the YAML loader and the parameter checks (parameters.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from slosh_model.description import initial_state, load_config
from slosh_model.parameters import (
    SIGNED_FIELDS,
    PouringSystem,
    critical_angle,
    natural_frequency,
    parameter_file_path,
    pendulum_length,
)

# Table I of the paper, as printed (the source the YAML must reproduce).
TABLE_ONE = dict(m1=10.0, m2=10.0, l1=1.0, l2=1.0, I1=2.0, I2=2.0, lc1=0.5, lc2=0.5, m_t=1.68,
                 l_t=0.033, l_ct=0.113, I_t=7.193e-3, R=0.14, h_t=0.17, h_s=0.14, m_p=2.744,
                 l_p=0.0442, c=1.88, g=9.81,
                 # The description's additions (docs/INTERFACES.md): a 0.14 m cube of water.
                 tank_depth=0.14, liquid_density=1000.0, discharge_coefficient=0.6,
                 # The links' centres of mass on their axes (optional keys, default 0).
                 dc1=0.0, dc2=0.0)


def test_yaml_loads_table_one_into_frozen_dataclass(system):
    """The packaged YAML is Table I, field for field, in a frozen dataclass."""
    assert dataclasses.asdict(system) == TABLE_ONE
    with pytest.raises(dataclasses.FrozenInstanceError):
        system.m_p = 1.0  # type: ignore[misc]


def test_design_constants_and_initial_values():
    """Section III's constants and Section IV's initial state as the paper prints them."""
    config = load_config()
    # Section III: eta_c "set equal to 0.404", u_p = (572.79, 191.69, 12.96), i_m = 15,
    # k1 = 11, k2 = 30 and the found gains f = (1.8566, 2.4191, 0.5634).
    assert config.design.critical_angle == 0.404
    assert config.design.torque_limits == (572.79, 191.69, 12.96)
    assert config.design.max_imag == 15.0
    assert config.design.paper_gains == (1.8566, 2.4191, 0.5634)
    # Section IV: q(0-) = (pi/2, -pi/2, 0.01, 0.02), dq(0-) = (0, 0, 0.05, -0.02).
    q, q_dot = initial_state('section_iv')
    np.testing.assert_array_equal(q, [np.pi / 2, -np.pi / 2, 0.01, 0.02])
    np.testing.assert_array_equal(q_dot, [0.0, 0.0, 0.05, -0.02])
    q_rest, q_dot_rest = initial_state('rest')
    np.testing.assert_array_equal(q_rest, [np.pi / 2, -np.pi / 2, 0.0, 0.0])
    np.testing.assert_array_equal(q_dot_rest, np.zeros(4))
    with pytest.raises(ValueError, match='preset'):
        initial_state('nonsense')


def test_eq7_critical_angle_differs_from_paper_value(system):
    """Eq. (7), atan(2 (h_t - h_s) / R) = atan(3/7) = 0.40489, vs the paper's 0.404."""
    expected = math.atan(2.0 * (0.17 - 0.14) / 0.14)  # eq. (7) with Table I, by hand
    assert system.critical_angle_eq7 == pytest.approx(expected, rel=1e-14)
    assert round(system.critical_angle_eq7, 4) == 0.4049
    assert critical_angle(0.17, 0.14, 0.14) == pytest.approx(0.40489178628508343, rel=1e-14)
    # The paper's rounded value is 0.404 (Section III), 9e-4 rad below eq. (7).
    assert abs(system.critical_angle_eq7 - 0.404) > 5e-4


def test_eq2_pendulum_length_differs_from_table(system):
    """Eq. (2) gives l_p = R / (pi tanh(pi h_s / R)) = 0.04474 m; Table I prints 0.0442."""
    # l_p = g / (4 pi^2 f_s^2) with eq. (2) simplifies to R / (pi tanh(pi h_s / R)): g cancels.
    by_hand = 0.14 / (math.pi * math.tanh(math.pi * 0.14 / 0.14))
    assert system.pendulum_length_eq2 == pytest.approx(by_hand, rel=1e-13)
    assert round(system.pendulum_length_eq2, 4) == 0.0447
    assert system.l_p == 0.0442
    assert pendulum_length(0.14, 0.14, 1.0) == pytest.approx(by_hand, rel=1e-13)
    # f_s = sqrt(g pi / R tanh(pi h_s / R)) / (2 pi), eq. (2).
    f_s = math.sqrt(9.81 * math.pi / 0.14 * math.tanh(math.pi)) / (2.0 * math.pi)
    assert natural_frequency(0.14, 0.14, 9.81) == pytest.approx(f_s, rel=1e-14)


@pytest.mark.parametrize('field', [f.name for f in dataclasses.fields(PouringSystem)])
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf, -1e-3])
def test_invalid_field_raises_naming_it(system, field, bad):
    """Every non-finite field, and every negative one but the signed ones, is rejected by name."""
    if field in SIGNED_FIELDS and math.isfinite(bad):
        assert getattr(system.replace(**{field: bad}), field) == bad
        return
    with pytest.raises(ValueError, match=rf'PouringSystem\.{field}\b'):
        system.replace(**{field: bad})


def test_invalid_yaml_value_raises_naming_field(tmp_path):
    """A negative mass in a YAML file fails at load time, naming the field."""
    raw = yaml.safe_load(parameter_file_path().read_text(encoding='utf-8'))
    raw['table1']['m_t'] = -1.68
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(raw), encoding='utf-8')
    with pytest.raises(ValueError, match=r'table1\.m_t: must be > 0'):
        load_config(path)
    raw['table1']['m_t'] = 1.68
    path.write_text(yaml.safe_dump(raw), encoding='utf-8')
    assert load_config(path).system == load_config().system


def test_with_liquid_level_nominal_is_table_one(system):
    """At the nominal level h_s = 0.14 the copy is Table I exactly (m_p and l_p kept)."""
    assert system.with_liquid_level(system.h_s) == system


@pytest.mark.parametrize('level', [0.02, 0.07, 0.10, 0.16])
def test_with_liquid_level_scales_mass_linearly(system, level):
    """m_p is proportional to h_s; l_p follows eq. (2)'s ratio of lengths."""
    other = system.with_liquid_level(level)
    assert other.h_s == level
    assert other.m_p == pytest.approx(2.744 * level / 0.14, rel=1e-14)
    ratio = pendulum_length(level, 0.14, 9.81) / pendulum_length(0.14, 0.14, 9.81)
    assert other.l_p == pytest.approx(0.0442 * ratio, rel=1e-14)
    unchanged = {k: v for k, v in dataclasses.asdict(other).items()
                 if k not in ('h_s', 'm_p', 'l_p')}
    assert unchanged == {k: v for k, v in TABLE_ONE.items() if k not in ('h_s', 'm_p', 'l_p')}


@pytest.mark.parametrize('level', [0.0, -0.01, 0.17, 0.2, math.nan])
def test_with_liquid_level_rejects_bad_level(system, level):
    """A level outside (0, h_t) is rejected."""
    with pytest.raises(ValueError, match='liquid_level'):
        system.with_liquid_level(level)
