"""The pouring-system description: schema, derived values, validation, model_id."""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest
import yaml

from slosh_model.cli import show
from slosh_model.description import (
    DERIVATIONS,
    MAX_IMAG_MARGIN,
    DescriptionError,
    derived_max_imag,
    load_config,
    load_description,
    model_id,
    resolve_description,
)
from slosh_model.dynamics import chain_coefficients
from slosh_model.joint_space import motor_torques
from slosh_model.liquid import at_liquid_level
from slosh_model.parameters import (
    critical_angle,
    parameter_file_path,
    pendulum_length,
    shipped_systems,
    system_file_path,
)
from slosh_model.torque_limits import NominalTankLoop, torque_need

DERIVED_KEYS = ('table1.m_p', 'table1.l_p', 'design.critical_angle', 'design.torque_limits')


@pytest.fixture
def packaged_raw() -> dict:
    """The packaged description as parsed YAML, to be broken by each test."""
    return yaml.safe_load(parameter_file_path().read_text(encoding='utf-8'))


def _without(raw: dict, *keys: str) -> dict:
    raw = copy.deepcopy(raw)
    for key in keys:
        section, name = key.split('.')
        del raw[section][name]
    return raw


def test_table_one_left_out_values_are_derived_by_their_equations(packaged_raw):
    """Leaving out m_p, l_p, eta_c, u_p: eq. (2) gives 0.0447 and eq. (7) 0.4049 (Table I)."""
    description = resolve_description(_without(packaged_raw, *DERIVED_KEYS))
    config = description.config
    assert set(DERIVED_KEYS) <= set(description.derived)
    assert round(config.system.l_p, 4) == 0.0447
    assert config.system.l_p == pytest.approx(0.14 / (math.pi * math.tanh(math.pi)), rel=1e-13)
    assert round(config.design.critical_angle, 4) == 0.4049
    assert config.design.critical_angle == pytest.approx(math.atan(3.0 / 7.0), rel=1e-14)
    assert config.system.m_p == pytest.approx(1000.0 * 0.14 ** 3, rel=1e-14)  # 2.744 kg


def test_given_values_win(packaged_raw):
    """Table I's printed 0.0442 and 0.404 and the paper's u_p are kept, not recomputed."""
    description = load_description(parameter_file_path())
    assert description.config.system.l_p == 0.0442
    assert description.config.design.critical_angle == 0.404
    assert description.config.design.torque_limits == (572.79, 191.69, 12.96)
    assert not set(DERIVED_KEYS) & set(description.derived)
    packaged_raw['table1']['m_p'] = 2.5  # differs from rho R W h_s = 2.744: still wins
    assert resolve_description(packaged_raw).config.system.m_p == 2.5


def _need(config) -> np.ndarray:
    design = config.design
    return torque_need(config.system, NominalTankLoop(design.k1, design.k2, design.paper_gains),
                       design.critical_angle, config.grasp_path, config.initial_values)


def test_motion_rule_for_table_one_is_twice_the_need(packaged_raw):
    """Table I without u_p: u_p = 2 n, the motors what those u limits need.

    n = (275.6, 111.5, 1.837) N m: the tuning run's arm motion from (pi/4, -pi/5) loads
    joints 1 and 2 most, the tilted tank's gravity joint 3.
    """
    description = resolve_description(_without(packaged_raw, 'design.torque_limits'))
    design = description.config.design
    need = _need(load_config())
    np.testing.assert_allclose(need, [275.6357, 111.4992, 1.837039], rtol=1e-6)
    assert design.torque_limits == tuple(2.0 * need)
    np.testing.assert_allclose(design.motor_limits, motor_torques(2.0 * need), rtol=1e-15)
    assert {'design.torque_limits', 'design.motor_limits'} <= set(description.derived)


def test_derived_limits_fit_the_motors_given(packaged_raw):
    """motor_limits given: the u box is the need's within them, tau(u_p) <= the motors."""
    raw = _without(packaged_raw, 'design.torque_limits')
    raw['design']['motor_limits'] = [500.0, 400.0, 3.0]
    design = resolve_description(raw).config.design
    need = _need(load_config())
    factor = 3.0 / need[2]  # joint 3 binds: 3 / 1.837 < 2 and < 500 / (n1 + n3)
    np.testing.assert_allclose(design.torque_limits,
                               [500.0 - 3.0, 2.0 * need[1], factor * need[2]], rtol=1e-14)
    assert design.motor_limits == (500.0, 400.0, 3.0)
    assert np.all(motor_torques(np.array(design.torque_limits))
                  <= np.array(design.motor_limits) * (1.0 + 1e-12))


def test_a_need_beyond_the_motors_is_refused_naming_the_joint(packaged_raw):
    """n3 = 1.837 N m on the tank joint, a 1.5 N m motor: refused, joint 3 and numbers named."""
    raw = _without(packaged_raw, 'design.torque_limits')
    raw['design']['motor_limits'] = [500.0, 400.0, 1.5]
    raw['joint_map'] = [{'name': 'shoulder', 'sign': 1, 'offset': 0.0},
                        {'name': 'elbow', 'sign': 1, 'offset': 0.0},
                        {'name': 'wrist', 'sign': 1, 'offset': 0.0}]
    with pytest.raises(DescriptionError, match=re.escape(
            'design.motor_limits: joint 3 (wrist) needs 1.83704 N m (tau3 = u3 at the peaks '
            '|u| = [275.636, 111.499, 1.83704] N m')) as refusal:
        resolve_description(raw)
    assert 'design.motor_limits[2] = 1.5 N m' in str(refusal.value)
    raw['design']['motor_limits'] = [250.0, 400.0, 10.0]  # n1 + n3 = 277.5 > 250
    with pytest.raises(DescriptionError, match=r'joint 1 \(shoulder\) needs 277\.473 N m '
                                                r'\(tau1 = u1 \+ u3'):
        resolve_description(raw)


def test_unstable_paper_gains_are_refused_when_they_derive_the_limits(packaged_raw):
    """(k1 + k2 f2)(1 + f1) <= f3: the nominal tilt diverges; a given u_p needs no tilt."""
    raw = _set(packaged_raw, 'design.paper_gains', [0.0, 0.0, 20.0])
    assert resolve_description(raw).config.design.paper_gains == (0.0, 0.0, 20.0)
    with pytest.raises(DescriptionError, match=r'^design\.paper_gains: the tank loop .* '
                                                r'is unstable'):
        resolve_description(_without(raw, 'design.torque_limits'))


def test_max_imag_is_derived_just_above_the_liquids_mode(packaged_raw):
    """A 0.10 m tank filled to 0.06 m: sqrt(g / l_p) = 17.155 rad/s, i_m = 1.00686 x that.

    The margin is Table I's: 15 rad/s over sqrt(9.81 / 0.0442) = 14.898 rad/s, so the
    packaged Table I derives its own 15 (and keeps the 15 it gives).
    """
    assert MAX_IMAG_MARGIN == pytest.approx(15.0 / math.sqrt(9.81 / 0.0442), abs=5e-6)
    assert derived_max_imag(load_config().system) == pytest.approx(15.0, abs=1e-4)
    raw = _without(packaged_raw, 'table1.m_p', 'table1.l_p', 'design.max_imag')
    raw['table1'].update(R=0.10, h_t=0.12, h_s=0.06, tank_depth=0.10)
    description = resolve_description(raw)
    mode = math.sqrt(9.81 / pendulum_length(0.06, 0.10, 9.81))
    assert mode == pytest.approx(17.155, abs=1e-3)
    max_imag = description.config.design.max_imag
    assert max_imag == pytest.approx(MAX_IMAG_MARGIN * mode, rel=1e-14)
    assert mode < max_imag < 17.3
    assert 'design.max_imag' in description.derived
    assert f'max_imag: {max_imag!r}  # derived: i_m = 1.00686 sqrt(g / l_p)' in show(description)
    assert load_config().design.max_imag == 15.0


def test_l_ct_may_be_negative_but_the_tank_needs_inertia_about_its_joint(packaged_raw):
    """The dynamics use l_t + l_ct only: a CM above the free surface, or above the joint."""
    for l_ct in (-0.02, -0.1):  # l_t = 0.033: the CM 0.013 m below, 0.067 m above the CR
        system = resolve_description(_set(packaged_raw, 'table1.l_ct', l_ct)).config.system
        assert system.l_ct == l_ct
        moments = chain_coefficients(system).gravity_torques
        assert moments[2] == pytest.approx(
            system.g * (system.m_t * (0.033 + l_ct) + system.m_p * 0.033), rel=1e-14)
    degenerate = _set(_set(packaged_raw, 'table1.I_t', 0.0), 'table1.l_ct', -0.033)
    with pytest.raises(DescriptionError, match=re.escape(
            'table1.l_ct: the tank has no moment of inertia about its centre of rotation, '
            'I_t + m_t (l_t + l_ct)^2 = 0')):
        resolve_description(degenerate)
    resolve_description(_set(packaged_raw, 'table1.I_t', 0.0))  # CM off the joint: inertia


def _set(raw: dict, path: str, value) -> dict:
    raw = copy.deepcopy(raw)
    *parents, name = path.split('.')
    node = raw
    for parent in parents:
        node = node[parent]
    if value is _DELETE:
        del node[name]
    else:
        node[name] = value
    return raw


_DELETE = object()

BAD_INPUTS = [
    ('table1.m1', _DELETE, r'^table1\.m1: missing'),
    ('table1.tank_depth', _DELETE, r'^table1\.tank_depth: missing'),
    ('design', _DELETE, r'^design: missing'),
    ('grasp_path.duration', _DELETE, r'^grasp_path\.duration: missing'),
    ('initial_values.section_iv.q_dot', _DELETE, r'^initial_values\.section_iv\.q_dot: missing'),
    ('table1.lp', 0.04, r'^table1\.lp: unknown key'),
    ('table1.R', math.nan, r'^table1\.R: must be finite'),
    ('table1.g', math.inf, r'^table1\.g: must be finite'),
    ('design.torque_limits', [1.0, math.inf, 1.0], r'^design\.torque_limits\[1\]: must be finite'),
    ('table1.m1', 'ten', r'^table1\.m1: must be a number'),
    ('table1.c', True, r'^table1\.c: must be a number'),
    ('table1.m_t', -1.68, r'^table1\.m_t: must be > 0'),
    ('table1.l_t', -0.1, r'^table1\.l_t: must be >= 0'),
    ('table1.l1', 0.0, r'^table1\.l1: must be > 0'),
    ('design.torque_limits', [572.79, -191.69, 12.96], r'^design\.torque_limits: must be > 0'),
    ('design.k2', -30.0, r'^design\.k2: must be > 0'),
    ('design.critical_angle', 2.0, r'^design\.critical_angle: must lie in \(0, pi/2\)'),
    ('table1.discharge_coefficient', 1.5, r'^table1\.discharge_coefficient: must lie in'),
    ('table1.h_s', 0.17, r'^table1\.h_s: .*below the tank height'),
    ('table1.h_s', 0.25, r'^table1\.h_s: .*below the tank height'),
    ('grasp_path.end', [2.0, 2.0], r'^grasp_path: unreachable'),
    ('grasp_path.start', [-1.0, -1.0], r'^grasp_path: unreachable'),  # through the base
    ('grasp_path.start', [1.0], r'^grasp_path\.start: must be a list of 2 numbers'),
    ('grasp_path.duration', 0.0, r'^grasp_path\.duration: must be > 0'),
    ('initial_values.section_iv.q', [1.5, -1.5, 0.01, 0.02],
     r'^initial_values\.section_iv\.q: .* not at grasp_path\.start'),
    ('initial_values.section_iv.q', [0.0, 1.5707963267948966, 0.01, 0.02],  # other elbow
     r'^initial_values\.section_iv\.q: .*q2 < 0'),
    ('initial_values.tuning.arm_end', [1.0, 'x'],
     r'^initial_values\.tuning\.arm_end\[1\]: must be a number'),
    ('table1.dc1', 'above', r'^table1\.dc1: must be a number'),
    ('table1.dc2', math.nan, r'^table1\.dc2: must be finite'),
]


@pytest.mark.parametrize(('key', 'value', 'message'), BAD_INPUTS,
                         ids=[f'{key}={"<deleted>" if value is _DELETE else repr(value)}'
                              for key, value, _ in BAD_INPUTS])
def test_bad_input_is_refused_naming_key_and_reason(packaged_raw, key, value, message):
    """Each bad input gets a DescriptionError (a ValueError) whose text names the key."""
    with pytest.raises(DescriptionError, match=message):
        resolve_description(_set(packaged_raw, key, value))


@pytest.mark.parametrize(('text', 'message'), [
    ('table1: [1, 2\n', 'not valid YAML'),
    ('- 1\n- 2\n', r'\(document\): must be a mapping'),
    ('', r'\(document\): must be a mapping'),
])
def test_unreadable_files_are_refused_naming_the_file(tmp_path, text, message):
    """Broken YAML, a list or an empty file: the error names the file or the document."""
    path = tmp_path / 'broken.yaml'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(DescriptionError, match=message):
        load_description(path)
    with pytest.raises(DescriptionError, match='cannot read the file'):
        load_description(tmp_path / 'absent.yaml')


def test_liquid_level_override_recomputes_mass_length_and_critical_angle():
    """A new h_s: m_p ~ h_s, l_p by eq. (2)'s ratio, eta_c by eq. (7)'s difference."""
    config = load_config()
    assert at_liquid_level(config, 0.14) is config
    other = at_liquid_level(config, 0.10)
    assert other.system.h_s == 0.10
    assert other.system.m_p == pytest.approx(2.744 * 0.10 / 0.14, rel=1e-14)
    ratio = pendulum_length(0.10, 0.14, 9.81) / pendulum_length(0.14, 0.14, 9.81)
    assert other.system.l_p == pytest.approx(0.0442 * ratio, rel=1e-14)
    expected = 0.404 + critical_angle(0.17, 0.10, 0.14) - critical_angle(0.17, 0.14, 0.14)
    assert other.design.critical_angle == pytest.approx(expected, rel=1e-14)
    assert other.design.torque_limits == config.design.torque_limits
    assert model_id(other) != model_id(config)


def test_liquid_level_of_a_derived_description_is_the_equations():
    """For the compact arm (derived m_p, l_p, eta_c) the override is eqs. (2), (7), rho R W h."""
    config = load_config('compact_arm')
    other = at_liquid_level(config, 0.09)
    s = config.system
    assert other.system.m_p == pytest.approx(1000.0 * 0.12 * 0.12 * 0.09, rel=1e-13)
    assert other.system.l_p == pytest.approx(pendulum_length(0.09, s.R, s.g), rel=1e-13)
    assert other.design.critical_angle == pytest.approx(critical_angle(0.14, 0.09, 0.12),
                                                        rel=1e-13)


@pytest.mark.parametrize('level', [0.0, -0.01, 0.17, 0.2, math.nan, math.inf])
def test_bad_liquid_level_is_refused(level):
    """A level outside (0, h_t) is refused, naming liquid_level."""
    with pytest.raises(DescriptionError, match=r'^liquid_level: must lie in \(0, h_t'):
        at_liquid_level(load_config(), level)


def test_model_id_is_a_short_hash_of_the_resolved_values(packaged_raw, tmp_path):
    """Same numbers, same id (whichever file, given or derived); another number, another id."""
    packaged = load_description(parameter_file_path())
    assert re.fullmatch(r'[0-9a-f]{12}', packaged.model_id)
    copy_path = tmp_path / 'copy.yaml'
    copy_path.write_text(yaml.safe_dump(packaged_raw), encoding='utf-8')
    assert load_description(copy_path).model_id == packaged.model_id
    assert resolve_description(_set(packaged_raw, 'table1.c', 1.9)).model_id != packaged.model_id
    compact = load_description('compact_arm')
    explicit = yaml.safe_load(system_file_path('compact_arm').read_text(encoding='utf-8'))
    explicit['table1']['m_p'] = compact.config.system.m_p
    explicit['design']['critical_angle'] = compact.config.design.critical_angle
    assert resolve_description(explicit).model_id == compact.model_id


@pytest.mark.parametrize('name', ['', 'compact_arm'])
def test_show_prints_derived_values_with_equations_and_reads_back(name):
    """`show` is YAML the loader reads back to the same model_id; derived keys are annotated."""
    description = load_description(name or parameter_file_path())
    text = show(description)
    assert f'# model_id: {description.model_id}' in text
    assert resolve_description(yaml.safe_load(text)).model_id == description.model_id
    for key in description.derived:
        assert DERIVATIONS[key] in text
    if name:
        assert 'l_p: 0.0384' in text and 'eq. (2)' in text and 'eq. (7)' in text
    else:
        assert 'l_p: 0.0442  # given (eq. (2) gives 0.04473' in text
        assert 'critical_angle: 0.404  # given (eq. (7) gives 0.404892)' in text
        assert ('torque_limits: [572.79, 191.69, 12.96]  # given (the motion rule gives '
                '[551.271, 222.998, 3.67408])') in text
        assert 'max_imag: 15.0  # given (sqrt(g / l_p) x the margin gives 15)' in text


def test_compact_arm_is_shipped_and_derives_its_tank_quantities():
    """The second system: links 0.9/0.8 m, a 0.12 m tank at 0.11 m, derived m_p, l_p, eta_c."""
    assert 'compact_arm' in shipped_systems()
    description = load_description('compact_arm')
    s, design = description.config.system, description.config.design
    assert (s.l1, s.l2, s.R, s.h_s) == (0.9, 0.8, 0.12, 0.11)
    assert set(DERIVED_KEYS) <= set(description.derived)
    assert design.critical_angle == pytest.approx(math.atan(0.5), rel=1e-14)  # 2 * 0.03 / 0.12
    assert design.torque_limits == tuple(2.0 * _need(description.config))
    assert description.model_id != load_description(parameter_file_path()).model_id


def test_joint_map_defaults_to_the_identity_and_reads_a_robot_convention(packaged_raw):
    assert load_config().joint_map.is_identity
    raw = copy.deepcopy(packaged_raw)
    raw['joint_map'] = [{'name': 'shoulder', 'sign': -1, 'offset': 0.5},
                        {'name': 'elbow', 'sign': 1, 'offset': 0.0},
                        {'name': 'wrist', 'sign': -1, 'offset': -1.5}]
    description = resolve_description(raw)
    joint_map = description.config.joint_map
    assert joint_map.names == ('shoulder', 'elbow', 'wrist')
    robot = np.array([0.1, 0.2, 0.3])
    model, rate = joint_map.to_model(robot, robot)
    np.testing.assert_allclose(model, [-0.1 + 0.5, 0.2, -0.3 - 1.5])
    np.testing.assert_allclose(rate, [-0.1, 0.2, -0.3])
    back, back_rate = joint_map.to_robot(model, rate)
    np.testing.assert_allclose(back, robot)
    np.testing.assert_allclose(back_rate, robot)
    np.testing.assert_allclose(joint_map.torque_to_robot(np.array([1.0, 2.0, 3.0])),
                               [-1.0, 2.0, -3.0])
    shown = resolve_description(yaml.safe_load(show(description)))
    assert shown.config.joint_map == joint_map
    assert shown.model_id == description.model_id != model_id(load_config())


@pytest.mark.parametrize('joint_map, message', [
    ('arm', 'must be a list of three'),
    ([{'name': 'a', 'sign': 1, 'offset': 0}] * 2, 'must be a list of three'),
    ([{'name': 'a', 'sign': 1, 'offset': 0}, {'name': 'a', 'sign': 1, 'offset': 0},
      {'name': 'b', 'sign': 1, 'offset': 0}], "joint_map[1].name: 'a' is named twice"),
    ([{'name': 'a', 'sign': 2, 'offset': 0}, {'name': 'b', 'sign': 1, 'offset': 0},
      {'name': 'c', 'sign': 1, 'offset': 0}], 'joint_map[0].sign: must be 1 or -1'),
    ([{'name': '', 'sign': 1, 'offset': 0}, {'name': 'b', 'sign': 1, 'offset': 0},
      {'name': 'c', 'sign': 1, 'offset': 0}], 'joint_map[0].name: must be a non-empty'),
    ([{'name': 'a', 'sign': 1}, {'name': 'b', 'sign': 1, 'offset': 0},
      {'name': 'c', 'sign': 1, 'offset': 0}], 'joint_map[0].offset: missing'),
    ([{'name': 'a', 'sign': 1, 'offset': float('nan')}, {'name': 'b', 'sign': 1, 'offset': 0},
      {'name': 'c', 'sign': 1, 'offset': 0}], 'joint_map[0].offset: must be finite'),
])
def test_bad_joint_map_is_refused_naming_the_entry(packaged_raw, joint_map, message):
    raw = copy.deepcopy(packaged_raw)
    raw['joint_map'] = joint_map
    with pytest.raises(DescriptionError, match=re.escape(message)):
        resolve_description(raw)


def test_motor_limits_are_what_the_u_limits_need_unless_given(packaged_raw):
    design = load_config().design
    u1, u2, u3 = design.torque_limits
    assert design.motor_limits == (u1 + u3, u2 + u3, u3)
    raw = copy.deepcopy(packaged_raw)
    raw['design']['motor_limits'] = [600.0, 250.0, 20.0]
    assert resolve_description(raw).config.design.motor_limits == (600.0, 250.0, 20.0)
    raw['design']['motor_limits'] = [600.0, 200.0, 20.0]  # u2 + u3 = 204.65 > 200
    with pytest.raises(DescriptionError, match=re.escape(
            'design.torque_limits: joint 2 would need 204.65 N m')):
        resolve_description(raw)


def test_link_offsets_default_to_the_axis_and_round_trip_through_show(packaged_raw):
    """dc1, dc2 left out are 0 (derived); given, signed, they survive show -> load, and count.

    model_id hashes the resolved values, dc1 and dc2 among them (0.0 when left out): the
    same numbers keep their id, an offset changes it.
    """
    packaged = resolve_description(packaged_raw)
    assert (packaged.config.system.dc1, packaged.config.system.dc2) == (0.0, 0.0)
    assert {'table1.dc1', 'table1.dc2'} <= set(packaged.derived)
    explicit = resolve_description(_set(_set(packaged_raw, 'table1.dc1', 0.0), 'table1.dc2', 0.0))
    assert explicit.model_id == packaged.model_id
    assert not {'table1.dc1', 'table1.dc2'} & set(explicit.derived)
    off_axis = resolve_description(_set(_set(packaged_raw, 'table1.dc1', 0.03),
                                        'table1.dc2', -0.025))
    assert (off_axis.config.system.dc1, off_axis.config.system.dc2) == (0.03, -0.025)
    assert off_axis.model_id != packaged.model_id
    text = show(off_axis)
    assert 'dc1: 0.03\n' in text and 'dc2: -0.025\n' in text
    again = resolve_description(yaml.safe_load(text))
    assert again.config == off_axis.config
    assert again.model_id == off_axis.model_id
    assert f"{DERIVATIONS['table1.dc1']}" in show(packaged)
