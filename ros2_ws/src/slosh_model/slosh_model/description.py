"""The pouring-system description: one schema, one loader, the derived values.

A description is one YAML file (docs/INTERFACES.md, "The pouring-system description"):
``table1`` (Table I plus ``tank_depth``, ``liquid_density``, ``discharge_coefficient``, and the
links' centres of mass across their axes ``dc1``, ``dc2``),
``design``, ``initial_values``, ``grasp_path`` and, optionally, ``joint_map`` (the robot's own
joint names, signs and offsets; the identity over the model's joints without it). Some
quantities may be left out and are then derived, each by a named equation
(:data:`DERIVATIONS`); a value that is given wins.

Every problem is a :class:`DescriptionError` that names the key and the reason: a missing
or unknown key, a non-number, a non-finite or negative value, a liquid level not below the
tank height, a tank without inertia about its joint, a grasp path the arm cannot reach,
initial values that do not start on it, u limits or a derivation's need beyond the motors.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from slosh_model.joint_space import motor_torques
from slosh_model.liquid import liquid_mass
from slosh_model.parameters import (
    INITIAL_STATE_PRESETS,
    DescriptionError,
    DesignConstants,
    GraspPath,
    InitialValues,
    JointMap,
    ModelConfig,
    PouringSystem,
    critical_angle,
    parameter_file_path,
    pendulum_length,
    system_file_path,
)
from slosh_model.tank_reference import pendulum_mode
from slosh_model.torque_limits import (
    TORQUE_SAFETY_FACTOR,
    NominalTankLoop,
    limits_within_motors,
    motor_factors,
    torque_need,
)
from slosh_model.trajectories import SECTION_III_TUNING

DEFAULT_DISCHARGE_COEFFICIENT = 0.6
"""C_d of docs/OUTPOURING.md when ``table1.discharge_coefficient`` is left out."""

MAX_IMAG_MARGIN = 1.00686
"""i_m over the liquid's first mode sqrt(g / l_p) when ``design.max_imag`` is left out: Table
I's 15 rad/s over its sqrt(9.81 / 0.0442) = 14.898 rad/s."""

MOTOR_LIMIT_ROUNDING = 1e-12
"""Relative excess of ``u_p,i + u_p,3`` over a motor limit that is rounding, not a refusal (a
box that fills a motor exactly sums to it only up to rounding)."""

PATH_START_TOLERANCE = 1e-6
"""m: how far Section IV's initial arm pose may put the grasp point from the path's start."""

DERIVATIONS = {
    'table1.m_p': 'm_p = liquid_density * R * tank_depth * h_s',
    'table1.l_p': 'eq. (2): l_p = g / (4 pi^2 f_s^2) = R / (pi tanh(pi h_s / R))',
    'table1.discharge_coefficient': f'default C_d = {DEFAULT_DISCHARGE_COEFFICIENT}',
    'table1.dc1': "default 0: link 1's centre of mass on its axis",
    'table1.dc2': "default 0: link 2's centre of mass on its axis",
    'design.critical_angle': 'eq. (7): eta_c = atan(2 (h_t - h_s) / R)',
    'design.torque_limits': (f'motion rule: u_p = {TORQUE_SAFETY_FACTOR:g} x the peak |u| of '
                             "eq. (3) along the description's tilts and tuning run, within "
                             'the motors (docs/DYNAMICS.md)'),
    'design.max_imag': f'i_m = {MAX_IMAG_MARGIN} sqrt(g / l_p), just above the liquid\'s mode',
    'design.motor_limits': 'the motors the u limits need: (u_p,1 + u_p,3, u_p,2 + u_p,3, u_p,3)',
    'initial_values.tuning.arm_start': "default: Section III's (pi/4, -pi/5)",
    'initial_values.tuning.arm_end': "default: Section III's (pi/2, 0)",
}
"""The keys that may be left out, and the equation (or default) that fills each in."""

_TABLE1_POSITIVE = ('m1', 'm2', 'l1', 'l2', 'I1', 'I2', 'm_t', 'R', 'h_t', 'h_s', 'g',
                    'tank_depth', 'liquid_density', 'm_p', 'l_p', 'discharge_coefficient')
_TABLE1_NON_NEGATIVE = ('lc1', 'lc2', 'l_t', 'I_t', 'c')
_TABLE1_KEYS = ('m1', 'm2', 'l1', 'l2', 'I1', 'I2', 'lc1', 'lc2', 'm_t', 'l_t', 'l_ct', 'I_t',
                'R', 'h_t', 'h_s', 'm_p', 'l_p', 'c', 'g', 'tank_depth', 'liquid_density',
                'discharge_coefficient', 'dc1', 'dc2')
_TABLE1_OPTIONAL = ('m_p', 'l_p', 'discharge_coefficient', 'dc1', 'dc2')
_TABLE1_ACROSS = ('dc1', 'dc2')
"""Signed (m, counter-clockwise positive): a link's centre of mass across its axis; default 0."""
_DESIGN_KEYS = ('critical_angle', 'torque_limits', 'motor_limits', 'k1', 'k2', 'max_imag',
                'paper_gains')
_TUNING_KEYS = ('tank_offset_fraction', 'liquid_angle_fraction', 'tank_rate', 'liquid_rate',
                'arm_start', 'arm_end')
_SECTIONS = ('table1', 'design', 'initial_values', 'grasp_path')
_OPTIONAL_SECTIONS = ('joint_map',)
_JOINT_MAP_KEYS = ('name', 'sign', 'offset')


@dataclass(frozen=True)
class Description:
    """A resolved description: the model configuration, what was derived, and where from."""

    config: ModelConfig
    derived: tuple[str, ...]
    """Dotted keys that were left out and computed (see :data:`DERIVATIONS`)."""
    source: str
    """The file it was read from, or ``'<mapping>'``."""

    @property
    def model_id(self) -> str:
        """Short hash of the resolved values (see :func:`model_id`)."""
        return model_id(self.config)

    def as_dict(self) -> dict[str, Any]:
        """Return the resolved description in the file's schema (every key present)."""
        return description_dict(self.config)


def model_id(config: ModelConfig) -> str:
    """First 12 hex digits of SHA-256 over the resolved values, in canonical JSON.

    Two nodes that resolved the same numbers have the same id, whichever file and whichever
    left-out keys they came from.
    """
    canonical = json.dumps(description_dict(config), sort_keys=True,
                           separators=(',', ':'), allow_nan=False)
    return hashlib.sha256(canonical.encode('utf-8')).hexdigest()[:12]


def description_dict(config: ModelConfig) -> dict[str, Any]:
    """``config`` in the schema of the YAML file, every value a float or a list of floats."""
    values = config.initial_values
    return {
        'table1': asdict(config.system),
        'design': {key: _plain(value) for key, value in asdict(config.design).items()},
        'initial_values': {
            'section_iv': {'q': list(values.section_iv_q),
                           'q_dot': list(values.section_iv_q_dot)},
            'tuning': {'tank_offset_fraction': values.tuning_tank_offset_fraction,
                       'liquid_angle_fraction': values.tuning_liquid_angle_fraction,
                       'tank_rate': values.tuning_tank_rate,
                       'liquid_rate': values.tuning_liquid_rate,
                       'arm_start': list(values.tuning_arm_start),
                       'arm_end': list(values.tuning_arm_end)},
        },
        'grasp_path': {key: _plain(value) for key, value in asdict(config.grasp_path).items()},
        'joint_map': joint_map_entries(config.joint_map),
    }


def joint_map_entries(joint_map: JointMap) -> list[dict[str, Any]]:
    """Return the description's ``joint_map`` section: ``{name, sign, offset}`` per joint."""
    return [{'name': name, 'sign': sign, 'offset': offset}
            for name, sign, offset in zip(joint_map.names, joint_map.signs, joint_map.offsets)]


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def load_description(path: str | Path) -> Description:
    """Read, validate and resolve the description at ``path`` (or a shipped system's name).

    Raises
    ------
    DescriptionError
        Naming the key and the reason (or the file, when it cannot be read as YAML).
    """
    file = system_file_path(path)
    try:
        text = file.read_text(encoding='utf-8')
    except OSError as error:
        raise DescriptionError(str(file), f'cannot read the file ({error.strerror})') from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise DescriptionError(str(file), f'not valid YAML ({error})') from None
    return resolve_description(raw, source=str(file))


def load_config(path: str | Path | None = None) -> ModelConfig:
    """Load and validate a pouring-system description (default: the packaged Table I).

    ``path`` is a YAML file or the name of a shipped system (:func:`system_file_path`).

    Raises
    ------
    DescriptionError
        (a ValueError) naming the offending key and the reason.
    """
    if path is None or str(path) == '':
        return _packaged_config()
    return load_description(path).config


@lru_cache(maxsize=1)
def _packaged_config() -> ModelConfig:
    return load_description(parameter_file_path()).config


def table_one() -> PouringSystem:
    """Table I as printed in the paper."""
    return load_config().system


def paper_design() -> DesignConstants:
    """Return the paper's Section III constants."""
    return load_config().design


def resolve_description(raw: Any, source: str = '<mapping>') -> Description:
    """Validate a parsed description and derive what it leaves out (:data:`DERIVATIONS`)."""
    document = _mapping(raw, '(document)', required=_SECTIONS,
                        allowed=_SECTIONS + _OPTIONAL_SECTIONS)
    derived: list[str] = []
    system = _resolve_system(_mapping(document['table1'], 'table1',
                                      allowed=_TABLE1_KEYS), derived)
    design_table = _mapping(document['design'], 'design', allowed=_DESIGN_KEYS,
                            required=('k1', 'k2', 'paper_gains'))
    controller = _resolve_controller_design(design_table, system, derived)
    initial_values = _resolve_initial_values(document['initial_values'], derived)
    grasp_path = _resolve_grasp_path(document['grasp_path'])
    joint_map = (_resolve_joint_map(document['joint_map']) if 'joint_map' in document
                 else JointMap())
    check_grasp_path(system, grasp_path, initial_values)
    limits, motors = _resolve_limits(design_table, system, controller, grasp_path,
                                     initial_values, joint_map, derived)
    config = ModelConfig(system=system,
                         design=DesignConstants(torque_limits=limits, motor_limits=motors,
                                                **controller),
                         initial_values=initial_values, grasp_path=grasp_path,
                         joint_map=joint_map)
    return Description(config=config, derived=tuple(derived), source=source)


def _resolve_system(table: Mapping[str, Any], derived: list[str]) -> PouringSystem:
    required = [key for key in _TABLE1_KEYS if key not in _TABLE1_OPTIONAL]
    values = {key: _number(table, key, 'table1') for key in required}
    for key in _TABLE1_OPTIONAL:
        if key in table:
            values[key] = _number(table, key, 'table1')
    for key in _TABLE1_POSITIVE:
        if key in values and values[key] <= 0.0:
            raise DescriptionError(f'table1.{key}', f'must be > 0, got {values[key]!r}')
    for key in _TABLE1_NON_NEGATIVE:
        if values[key] < 0.0:
            raise DescriptionError(f'table1.{key}', f'must be >= 0, got {values[key]!r}')
    tank_inertia = values['I_t'] + values['m_t'] * (values['l_t'] + values['l_ct']) ** 2
    if tank_inertia <= 0.0:
        raise DescriptionError(
            'table1.l_ct', 'the tank has no moment of inertia about its centre of rotation, '
            'I_t + m_t (l_t + l_ct)^2 = 0 (I_t = 0 and l_t + l_ct = 0): D of eq. (1) would be '
            'singular. l_ct itself may be negative (the dynamics use only l_t + l_ct, the '
            "tank's centre of mass below the joint, of either sign)")
    if values['h_s'] >= values['h_t']:
        raise DescriptionError('table1.h_s', f"the liquid level {values['h_s']!r} m must lie "
                               f"below the tank height h_t = {values['h_t']!r} m")
    if values.get('discharge_coefficient', DEFAULT_DISCHARGE_COEFFICIENT) > 1.0:
        raise DescriptionError('table1.discharge_coefficient',
                               f"must lie in (0, 1], got {values['discharge_coefficient']!r}")
    if 'm_p' not in values:
        values['m_p'] = liquid_mass(values['liquid_density'], values['R'],
                                    values['tank_depth'], values['h_s'])
        derived.append('table1.m_p')
    if 'l_p' not in values:
        values['l_p'] = pendulum_length(values['h_s'], values['R'], values['g'])
        derived.append('table1.l_p')
    if 'discharge_coefficient' not in values:
        values['discharge_coefficient'] = DEFAULT_DISCHARGE_COEFFICIENT
        derived.append('table1.discharge_coefficient')
    for key in _TABLE1_ACROSS:
        if key not in values:
            values[key] = 0.0
            derived.append(f'table1.{key}')
    return PouringSystem(**values)


def _resolve_controller_design(design: Mapping[str, Any], system: PouringSystem,
                               derived: list[str]) -> dict[str, Any]:
    """eta_c, k1, k2, i_m and the paper's gains: every design value but the limits."""
    gains = {key: _number(design, key, 'design') for key in ('k1', 'k2')}
    if 'max_imag' in design:
        gains['max_imag'] = _number(design, 'max_imag', 'design')
    else:
        gains['max_imag'] = derived_max_imag(system)
        derived.append('design.max_imag')
    for key, value in gains.items():
        if value <= 0.0:
            raise DescriptionError(f'design.{key}', f'must be > 0, got {value!r}')
    paper_gains = _vector(design, 'paper_gains', 'design', 3)
    if min(paper_gains) < 0.0:
        raise DescriptionError('design.paper_gains', f'must be >= 0, got {list(paper_gains)}')
    if 'critical_angle' in design:
        eta_c = _number(design, 'critical_angle', 'design')
        if not 0.0 < eta_c < 0.5 * math.pi:
            raise DescriptionError('design.critical_angle',
                                   f'must lie in (0, pi/2) rad, got {eta_c!r}')
    else:
        eta_c = critical_angle(system.h_t, system.h_s, system.R)
        derived.append('design.critical_angle')
    return {'critical_angle': eta_c, 'paper_gains': paper_gains, **gains}


def derived_max_imag(system: PouringSystem) -> float:
    """i_m = MAX_IMAG_MARGIN * omega, omega = sqrt(g / l_p) the liquid's first mode, rad/s.

    The mode is the linear pendulum's (:func:`slosh_model.tank_reference.pendulum_mode`);
    the margin is Table I's, 15 rad/s over its 14.90 rad/s.
    """
    frequency, _ = pendulum_mode(system, 0.0)
    return MAX_IMAG_MARGIN * frequency


def _resolve_limits(design: Mapping[str, Any], system: PouringSystem,
                    controller: Mapping[str, Any], grasp_path: GraspPath,
                    initial_values: InitialValues, joint_map: JointMap,
                    derived: list[str]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Return the u limits and the motor limits: given, or by the motion rule (DYNAMICS.md)."""
    motors = None
    if 'motor_limits' in design:
        motors = _vector(design, 'motor_limits', 'design', 3)
        if min(motors) <= 0.0:
            raise DescriptionError('design.motor_limits', f'must be > 0, got {list(motors)}')
    if 'torque_limits' in design:
        limits = _vector(design, 'torque_limits', 'design', 3)
        if min(limits) <= 0.0:
            raise DescriptionError('design.torque_limits', f'must be > 0, got {list(limits)}')
    else:
        limits = motion_rule_limits(system, controller, grasp_path, initial_values, joint_map,
                                    motors)
        derived.append('design.torque_limits')
    if motors is None:
        derived.append('design.motor_limits')
        return limits, _tuple(motor_torques(np.asarray(limits)))
    check_motor_limits(limits, motors)
    return limits, motors


def motion_rule_limits(system: PouringSystem, controller: Mapping[str, Any],
                       grasp_path: GraspPath, initial_values: InitialValues,
                       joint_map: JointMap, motors: Sequence[float] | None
                       ) -> tuple[float, float, float]:
    """u_p of the motion rule (docs/DYNAMICS.md): ``s n``, or the box of n within the motors.

    ``controller`` holds ``k1``, ``k2``, ``paper_gains`` and ``critical_angle``.

    Raises
    ------
    DescriptionError
        Paper gains whose tank loop is unstable, or a need beyond the motors (naming the
        joint).
    """
    need = _torque_need(system, controller, grasp_path, initial_values)
    return _tuple(TORQUE_SAFETY_FACTOR * need if motors is None
                  else _limits_within(need, motors, joint_map))


def _torque_need(system: PouringSystem, controller: Mapping[str, Any], grasp_path: GraspPath,
                 initial_values: InitialValues) -> np.ndarray:
    """Return the need of the motion rule; refuse paper gains whose tank loop is unstable."""
    loop = NominalTankLoop(controller['k1'], controller['k2'], controller['paper_gains'])
    if not loop.stable:
        raise DescriptionError(
            'design.paper_gains', f'the tank loop of eqs. (3)-(4) with k1 = {loop.k1:g}, '
            f'k2 = {loop.k2:g} and (f1, f2, f3) = {list(loop.gains)} is unstable '
            '((k1 + k2 f2)(1 + f1) <= f3), so the nominal tilts that derive '
            'design.torque_limits diverge: give design.torque_limits or stable gains')
    return torque_need(system, loop, controller['critical_angle'], grasp_path, initial_values)


def _limits_within(need: np.ndarray, motors: Sequence[float],
                   joint_map: JointMap) -> np.ndarray:
    """limits_within_motors, refusing a need that no u box within the motors covers."""
    factors = motor_factors(need, np.asarray(motors))
    joint = int(np.argmin(factors))
    if factors[joint] < 1.0:
        needed = motor_torques(need)[joint]
        sum_text = 'u3' if joint == 2 else f'u{joint + 1} + u3'
        raise DescriptionError(
            'design.motor_limits', f'joint {joint + 1} ({joint_map.names[joint]}) needs '
            f'{needed:.6g} N m (tau{joint + 1} = {sum_text} at the peaks |u| = '
            f"[{', '.join(f'{value:.6g}' for value in need)}] N m of eq. (3) along the "
            f"description's motions), more than its motor limit "
            f'design.motor_limits[{joint}] = {motors[joint]:.6g} N m')
    return limits_within_motors(need, np.asarray(motors))


def _tuple(values: np.ndarray) -> tuple[float, ...]:
    return tuple(float(value) for value in values)


def check_motor_limits(torque_limits: Sequence[float], motor_limits: Sequence[float]) -> None:
    """Refuse u limits that need more torque than a motor has, naming the joint.

    With ``|u_i| <= u_p,i`` the motor torques tau = (u1 + u3, u2 + u3, u3) reach
    ``(u_p,1 + u_p,3, u_p,2 + u_p,3, u_p,3)`` (docs/CONVENTIONS.md, "Joint space").
    """
    needed = motor_torques(np.asarray(torque_limits, dtype=float))
    for joint, (need, motor) in enumerate(zip(needed, motor_limits), start=1):
        if need > motor * (1.0 + MOTOR_LIMIT_ROUNDING):
            raise DescriptionError(
                'design.torque_limits', f'joint {joint} would need {need:.6g} N m '
                f'(tau = (u1 + u3, u2 + u3, u3) at the u limits {list(torque_limits)}), more '
                f'than its motor limit design.motor_limits[{joint - 1}] = {motor:.6g} N m')


def _resolve_joint_map(raw: Any) -> JointMap:
    if not isinstance(raw, Sequence) or isinstance(raw, str) or len(raw) != 3:
        raise DescriptionError('joint_map', 'must be a list of three {name, sign, offset} '
                               f'(arm joint 1, arm joint 2, tank joint), got {raw!r}')
    names, signs, offsets = [], [], []
    for index, entry in enumerate(raw):
        key = f'joint_map[{index}]'
        joint = _mapping(entry, key, required=_JOINT_MAP_KEYS, allowed=_JOINT_MAP_KEYS)
        name = joint['name']
        if not isinstance(name, str) or not name:
            raise DescriptionError(f'{key}.name', f'must be a non-empty string, got {name!r}')
        if name in names:
            raise DescriptionError(f'{key}.name', f'{name!r} is named twice')
        sign = _number(joint, 'sign', key)
        if sign not in (1.0, -1.0):
            raise DescriptionError(f'{key}.sign', f'must be 1 or -1, got {joint["sign"]!r}')
        names.append(name)
        signs.append(sign)
        offsets.append(_number(joint, 'offset', key))
    return JointMap(names=tuple(names), signs=tuple(signs), offsets=tuple(offsets))


def _resolve_initial_values(raw: Any, derived: list[str]) -> InitialValues:
    initial = _mapping(raw, 'initial_values', required=('section_iv', 'tuning'),
                       allowed=('section_iv', 'tuning'))
    section_iv = _mapping(initial['section_iv'], 'initial_values.section_iv',
                          required=('q', 'q_dot'), allowed=('q', 'q_dot'))
    tuning = _mapping(initial['tuning'], 'initial_values.tuning', allowed=_TUNING_KEYS,
                      required=_TUNING_KEYS[:4])
    where = 'initial_values.tuning'
    arm = {}
    for key, default in zip(('arm_start', 'arm_end'),
                            (SECTION_III_TUNING.start, SECTION_III_TUNING.end)):
        if key in tuning:
            arm[key] = _vector(tuning, key, where, 2)
        else:
            arm[key] = default
            derived.append(f'{where}.{key}')
    return InitialValues(
        section_iv_q=_vector(section_iv, 'q', 'initial_values.section_iv', 4),
        section_iv_q_dot=_vector(section_iv, 'q_dot', 'initial_values.section_iv', 4),
        tuning_tank_offset_fraction=_number(tuning, 'tank_offset_fraction', where),
        tuning_liquid_angle_fraction=_number(tuning, 'liquid_angle_fraction', where),
        tuning_tank_rate=_number(tuning, 'tank_rate', where),
        tuning_liquid_rate=_number(tuning, 'liquid_rate', where),
        tuning_arm_start=arm['arm_start'], tuning_arm_end=arm['arm_end'])


def _resolve_grasp_path(raw: Any) -> GraspPath:
    path = _mapping(raw, 'grasp_path', required=('start', 'end', 'duration'),
                    allowed=('start', 'end', 'duration'))
    duration = _number(path, 'duration', 'grasp_path')
    if duration <= 0.0:
        raise DescriptionError('grasp_path.duration', f'must be > 0, got {duration!r}')
    return GraspPath(start=_vector(path, 'start', 'grasp_path', 2),
                     end=_vector(path, 'end', 'grasp_path', 2), duration=duration)


def check_grasp_path(system: PouringSystem, path: GraspPath,
                     initial_values: InitialValues) -> None:
    """Check that the arm reaches the whole grasp path and that Section IV starts on it.

    The straight segment must stay strictly inside the annulus ``|l1 - l2| < r < l1 + l2``
    (away from the stretched and folded singularities), and Section IV's ``(q1, q2)`` must
    put the grasp point on the path's start, on the elbow branch ``q2 < 0`` that
    :func:`slosh_model.kinematics.inverse_kinematics` follows.
    """
    check_reach(system.l1, system.l2, path.start, path.end)
    start = np.asarray(path.start)
    q1, q2 = initial_values.section_iv_q[:2]
    point = np.array([system.l1 * math.cos(q1) + system.l2 * math.cos(q1 + q2),
                      system.l1 * math.sin(q1) + system.l2 * math.sin(q1 + q2)])
    gap = float(np.hypot(*(point - start)))
    if gap > PATH_START_TOLERANCE or q2 >= 0.0:
        raise DescriptionError(
            'initial_values.section_iv.q', f'(q1, q2) = ({q1:.6g}, {q2:.6g}) puts the grasp '
            f'point at ({point[0]:.6g}, {point[1]:.6g}), not at grasp_path.start '
            f'{list(path.start)} on the elbow branch q2 < 0')


def check_reach(l1: float, l2: float, start: Sequence[float], end: Sequence[float]) -> None:
    """Refuse a straight grasp path that leaves the annulus ``|l1 - l2| < r < l1 + l2``.

    Raises
    ------
    DescriptionError
        ``grasp_path``, with how near and far the line passes and the arm's reach.
    """
    begin, finish = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    inner, outer = abs(l1 - l2), l1 + l2
    farthest = max(np.hypot(*begin), np.hypot(*finish))
    nearest = _distance_to_segment(np.zeros(2), begin, finish)
    if farthest >= outer or nearest <= inner:
        raise DescriptionError(
            'grasp_path', f'unreachable: the line {list(start)} -> {list(end)} '
            f'passes {nearest:.4g} to {farthest:.4g} m from the base, but the arm '
            f'(l1 = {l1:g}, l2 = {l2:g}) reaches only ({inner:g}, {outer:g}) m')


def _distance_to_segment(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    direction = end - start
    length_squared = float(direction @ direction)
    fraction = 0.0 if length_squared == 0.0 else float(
        np.clip((point - start) @ direction / length_squared, 0.0, 1.0))
    return float(np.hypot(*(start + fraction * direction - point)))


def _mapping(raw: Any, key: str, *, allowed: Sequence[str],
             required: Sequence[str] = ()) -> Mapping[str, Any]:
    if not isinstance(raw, Mapping):
        raise DescriptionError(key, f'must be a mapping of keys, got {type(raw).__name__}')
    for name in required:
        if name not in raw:
            raise DescriptionError(_join(key, name), 'missing')
    for name in raw:
        if name not in allowed:
            raise DescriptionError(_join(key, str(name)),
                                   f"unknown key (known: {', '.join(allowed)})")
    return raw


def _join(section: str, name: str) -> str:
    return name if section == '(document)' else f'{section}.{name}'


def _number(table: Mapping[str, Any], name: str, section: str) -> float:
    if name not in table:
        raise DescriptionError(f'{section}.{name}', 'missing')
    return _finite(table[name], f'{section}.{name}')


def _finite(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DescriptionError(key, f'must be a number, got {value!r}')
    number = float(value)
    if not math.isfinite(number):
        raise DescriptionError(key, f'must be finite, got {number!r}')
    return number


def _vector(table: Mapping[str, Any], name: str, section: str, size: int) -> tuple[float, ...]:
    key = f'{section}.{name}'
    if name not in table:
        raise DescriptionError(key, 'missing')
    value = table[name]
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != size:
        raise DescriptionError(key, f'must be a list of {size} numbers, got {value!r}')
    return tuple(_finite(item, f'{key}[{index}]') for index, item in enumerate(value))


def initial_state(preset: str = 'section_iv', config: ModelConfig | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Return (q, dq) of a named preset, each (4,): ``'section_iv'`` or ``'rest'``.

    ``config`` defaults to the packaged YAML.
    """
    values = (config or load_config()).initial_values
    q = np.array(values.section_iv_q)
    if preset == 'section_iv':
        return q, np.array(values.section_iv_q_dot)
    if preset == 'rest':
        q[2:] = 0.0
        return q, np.zeros(4)
    raise ValueError(f'preset must be one of {INITIAL_STATE_PRESETS}, got {preset!r}')
