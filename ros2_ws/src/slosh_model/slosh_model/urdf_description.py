"""A whole pouring-system description from a robot's URDF (``slosh-model from-urdf``).

The URDF gives the arm and the tank body (:func:`slosh_model.urdf.read_arm`: Table I's arm
and tank keys, the joint map, the motors' limits); a grasp path, when given, gives
``grasp_path`` and Section IV's arm start by inverse kinematics on the elbow branch of the
model; a template gives the tank interior and the liquid, over the packaged description for
everything it leaves out. A key that the loader derives (:data:`DERIVATIONS`) and that the
template does not give is left out, so it is derived for this robot. The result must
resolve, or nothing is written.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from slosh_model.description import (
    DERIVATIONS,
    DescriptionError,
    check_reach,
    joint_map_entries,
    load_config,
    resolve_description,
)
from slosh_model.kinematics import inverse_kinematics
from slosh_model.parameters import parameter_file_path, system_file_path
from slosh_model.urdf import read_arm

URDF_KEYS = ('m1', 'm2', 'l1', 'l2', 'I1', 'I2', 'lc1', 'lc2', 'dc1', 'dc2', 'm_t', 'I_t')
"""Table I keys that ``from-urdf`` writes; ``l_ct`` follows from the tank's centre of mass."""

ROBOT_DESIGN_KEYS = ('torque_limits', 'max_imag')
"""Design keys of the packaged description's robot, both derived by the loader
(:data:`DERIVATIONS`): left out unless the template gives them (then for this robot)."""

ELBOWS = ('up', 'down')
"""Elbow branches: ``up`` is q2 < 0 (the model's, through (pi/2, -pi/2)), ``down`` q2 > 0."""


@dataclass(frozen=True)
class GraspRequest:
    """``--grasp-path X0 Y0 X1 Y1 [--duration T] [--elbow up|down]`` in the model's world."""

    start: tuple[float, float] | None = None
    """m, (x, y) from J1: x horizontal away from the base, y up; None: the template's path."""
    end: tuple[float, float] | None = None
    duration: float | None = None
    """s; None: the template's."""
    elbow: str = 'up'


def description_from_urdf(urdf: str | Path, joints: Sequence[str], template: str | Path = '',
                          locks: Mapping[str, float] | None = None,
                          grasp: GraspRequest = GraspRequest()
                          ) -> tuple[dict[str, Any], list[str]]:
    """Return a description of the robot of ``urdf`` that resolves, and the warnings.

    ``l_ct`` is the tank body's centre-of-mass distance from J3 minus the template's ``l_t``
    (negative when the centre of mass lies above the free surface).

    Raises
    ------
    DescriptionError
        Naming the key or option and the reason: the URDF's (:func:`slosh_model.urdf.read_arm`),
        an unreachable grasp path (with the arm's reach), ``--elbow down``, or a result that
        does not resolve.
    """
    if grasp.elbow not in ELBOWS:
        raise DescriptionError('--elbow', f'must be one of {", ".join(ELBOWS)}, '
                               f'got {grasp.elbow!r}')
    if grasp.elbow == 'down':
        raise DescriptionError('--elbow down', 'the model follows the elbow branch q2 < 0 only '
                               '(its inverse kinematics, trajectories and description check); '
                               'the branch q2 > 0 is not supported yet')
    arm = read_arm(urdf, joints, locks)
    raw, given = _template(template)
    notes = list(arm.notes)
    table = raw['table1']
    for key in URDF_KEYS:
        table[key] = arm.values[key]
    table['l_ct'] = arm.values['tank_center_of_mass'] - float(table['l_t'])
    raw['joint_map'] = joint_map_entries(arm.joint_map)
    design = raw['design']
    design.pop('motor_limits', None)
    if arm.motor_limits is not None:
        design['motor_limits'] = list(arm.motor_limits)
    for key in ROBOT_DESIGN_KEYS:
        if f'design.{key}' not in given:
            design.pop(key, None)
    written = {f'table1.{name}' for name in (*URDF_KEYS, 'l_ct')} | {'joint_map'}
    written.add('design.motor_limits')
    if _set_grasp_path(raw, grasp, arm.values['l1'], arm.values['l2'], notes):
        written |= {'grasp_path.start', 'grasp_path.end', 'initial_values.section_iv.q'}
    if grasp.duration is not None:
        written.add('grasp_path.duration')
    taken = [key for key in _dotted(raw) if key not in written]
    notes.append('from the template or the packaged description, not the URDF: '
                 f'{", ".join(taken)}')
    resolve_description(raw, source=str(urdf))
    return raw, notes


def _template(template: str | Path) -> tuple[dict[str, Any], list[str]]:
    """Return the packaged description under the template's keys, and the template's keys.

    A derivable key (:data:`DERIVATIONS`) that the template leaves out is dropped, so the
    loader derives it; without a template the packaged description is the template (and no
    key is the template's own).
    """
    packaged = _read(parameter_file_path())
    if not template:
        return packaged, []
    raw = _read(system_file_path(template))
    given = _dotted(raw)
    merged = _merged(packaged, raw)
    for key in DERIVATIONS:
        if key not in given:
            section, *path = key.split('.')
            node = merged.get(section, {})
            for name in path[:-1]:
                node = node.get(name, {})
            node.pop(path[-1], None)
    return merged, given


def _read(path: Path) -> dict[str, Any]:
    try:
        raw = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as error:
        raise DescriptionError(str(path), f'cannot read the template ({error})') from None
    if not isinstance(raw, Mapping):
        raise DescriptionError(str(path), 'the template must be a mapping of sections')
    return dict(raw)


def _merged(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = _merged(merged[key], value)
        else:
            merged[key] = value
    return merged


def _dotted(raw: Mapping[str, Any], prefix: str = '') -> list[str]:
    keys = []
    for name, value in raw.items():
        key = f'{prefix}{name}'
        keys += _dotted(value, f'{key}.') if isinstance(value, Mapping) else [key]
    return keys


def _set_grasp_path(raw: dict[str, Any], grasp: GraspRequest, l1: float, l2: float,
                    notes: list[str]) -> bool:
    """Write ``grasp_path`` and Section IV's (q1, q2) for the request, on the elbow branch.

    Returns False (and notes it) when the request has no path: the template's stays.
    """
    path = dict(raw['grasp_path'])
    if grasp.duration is not None:
        path['duration'] = grasp.duration
    if grasp.start is None or grasp.end is None:
        notes.append('grasp_path, initial_values.section_iv.q: the template\'s (give '
                     '--grasp-path to solve them for this arm)')
        raw['grasp_path'] = path
        return False
    check_reach(l1, l2, grasp.start, grasp.end)
    arm = dataclasses.replace(load_config().system, l1=l1, l2=l2)  # IK reads l1, l2 only
    q1, q2 = inverse_kinematics(np.asarray(grasp.start, dtype=float), arm)
    path.update(start=[float(value) for value in grasp.start],
                end=[float(value) for value in grasp.end])
    raw['grasp_path'] = path
    section_iv = raw['initial_values']['section_iv']
    section_iv['q'] = [float(q1), float(q2), *section_iv['q'][2:]]
    return True
