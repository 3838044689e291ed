"""``slosh-model``: print a pouring-system description resolved, or write one from a URDF.

    slosh-model show [FILE]                  # FILE: a path or a shipped name (compact_arm)
    slosh-model from-urdf ROBOT.urdf --joints J1 J2 J3 [--lock JOINT=ANGLE ...]
        [--grasp-path X0 Y0 X1 Y1] [--duration T] [--elbow up|down] [--template FILE] [-o OUT]
    slosh-model list                         # the shipped descriptions

Also ``ros2 run slosh_model model ...``. Exit codes: 0 done (from-urdf: the description was
written and resolves); 2 refused (nothing written), with one line naming the key or option
and the reason.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import yaml

from slosh_model.description import (
    DERIVATIONS,
    Description,
    DescriptionError,
    derived_max_imag,
    load_description,
    motion_rule_limits,
)
from slosh_model.liquid import liquid_mass
from slosh_model.parameters import (
    critical_angle,
    parameter_file_path,
    pendulum_length,
    shipped_systems,
    system_file_path,
)
from slosh_model.urdf_description import (
    ELBOWS,
    URDF_KEYS,
    GraspRequest,
    description_from_urdf,
)

FROM_URDF_HELP = """\
The URDF gives the arm and the tank body at the robot's zero of J1 J2 J3: every other movable
joint is locked (--lock), and everything J3 then carries (wrist, flange, tool, tank) is the
tank body. The model's world is the tilting plane: origin at J1, y up, x the horizontal
direction in the plane nearest to the forward (x) axis of the link that carries J1. Upright
(q_t = 0) is the tank body's centre of mass straight below J3: mount the tank so that its
axis passes through J3 and that centre of mass, and upright is the tank standing upright.
joint_map: sign +1 where a joint's axis points along the plane normal (counter-clockwise
positive, x away from the base, y up), -1 otherwise; offset = the model angle at the robot's
zero. design.motor_limits: the joints' <limit effort>. --grasp-path (m, in the model's world)
gives grasp_path and Section IV's arm start. Every value it cannot derive is named on stderr.
Exit codes: 0 written (the description resolves); 2 refused, nothing written."""


def build_parser() -> argparse.ArgumentParser:
    """Build the command line of ``slosh-model``."""
    parser = argparse.ArgumentParser(prog='slosh-model', description=__doc__.split('\n')[0],
                                     epilog='exit codes: 0 done, 2 refused (the key and the '
                                     'reason on stderr)')
    commands = parser.add_subparsers(dest='command', required=True)
    show_parser = commands.add_parser('show', help='print a description resolved, with the '
                                      'derived values and their equations')
    show_parser.add_argument('file', nargs='?', default='',
                             help='YAML file or shipped name (default: the packaged Table I)')
    urdf = commands.add_parser('from-urdf', help="write a description whose arm and tank are "
                               "a URDF's (needs Pinocchio)", description=FROM_URDF_HELP,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    urdf.add_argument('urdf', type=Path, help='the robot (URDF)')
    urdf.add_argument('--joints', nargs=3, required=True, metavar=('J1', 'J2', 'J3'),
                      help='shoulder, elbow and tank joints: parallel, horizontal axes')
    urdf.add_argument('--lock', action='append', default=[], metavar='JOINT=ANGLE',
                      help='hold a movable joint at ANGLE (rad; m if prismatic); repeat for '
                      'every movable joint not in --joints')
    urdf.add_argument('--grasp-path', nargs=4, type=float, metavar=('X0', 'Y0', 'X1', 'Y1'),
                      help="the grasp point's straight path, m from J1 in the tilting plane")
    urdf.add_argument('--duration', type=float, metavar='T',
                      help="the path's duration, s (default: the template's)")
    urdf.add_argument('--elbow', choices=ELBOWS, default='up', help='elbow branch of the '
                      'inverse kinematics: up = q2 < 0 (default; down is not supported yet)')
    urdf.add_argument('--template', default='', metavar='FILE',
                      help='description whose tank, liquid and design keys are kept; may be '
                      'partial (the rest: the packaged one)')
    urdf.add_argument('-o', '--output', type=Path, metavar='OUT',
                      help='write here (default: stdout)')
    commands.add_parser('list', help='names of the shipped descriptions')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``slosh-model``; returns the exit code."""
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    try:
        if args.command == 'show':
            description = load_description(args.file or parameter_file_path())
            sys.stdout.write(show(description))
            return 0
        if args.command == 'list':
            for name in shipped_systems():
                print(f'{name}\t{system_file_path(name)}')
            return 0
        return _from_urdf(args, argv)
    except DescriptionError as error:
        print(f'slosh-model: error: {error}', file=sys.stderr)
        return 2


def show(description: Description) -> str:
    """Render the description resolved, as YAML a loader reads back, derived values annotated.

    Each derived value carries ``# derived: <equation>``; a given l_p or eta_c carries what
    its equation would give, so a reader sees both.
    """
    config = description.config
    system = config.system
    notes = {key: f'derived: {DERIVATIONS[key]}' for key in description.derived}
    checks = {
        'table1.l_p': ('eq. (2)', pendulum_length(system.h_s, system.R, system.g)),
        'table1.m_p': ('rho R W h_s', liquid_mass(system.liquid_density, system.R,
                                                  system.tank_depth, system.h_s)),
        'design.critical_angle': ('eq. (7)', critical_angle(system.h_t, system.h_s, system.R)),
        'design.max_imag': ('sqrt(g / l_p) x the margin', derived_max_imag(system)),
    }
    design = config.design
    if 'design.torque_limits' not in description.derived:
        try:
            checks['design.torque_limits'] = ('the motion rule', list(motion_rule_limits(
                system, asdict(design), config.grasp_path, config.initial_values,
                config.joint_map, None if 'design.motor_limits' in description.derived
                else design.motor_limits)))
        except DescriptionError as error:
            notes['design.torque_limits'] = f'given (the motion rule refuses: {error})'
    for key, (name, value) in checks.items():
        shown = ('[' + ', '.join(f'{v:.6g}' for v in value) + ']' if isinstance(value, list)
                 else f'{value:.6g}')
        notes.setdefault(key, f'given ({name} gives {shown})')
    lines = [f'# pouring-system description resolved from {description.source}',
             f'# model_id: {description.model_id}']
    document = description.as_dict()
    joint_map = document.pop('joint_map')
    _emit(document, '', 0, notes, lines)
    lines.append('joint_map:  # model angle = sign * robot angle + offset; '
                 'robot torque = sign * tau')
    lines += [f"  - {{name: {json.dumps(joint['name'])}, sign: {_format(joint['sign'])}, "
              f"offset: {_format(joint['offset'])}}}" for joint in joint_map]
    return '\n'.join(lines) + '\n'


def _emit(node: Mapping[str, Any], prefix: str, depth: int, notes: Mapping[str, str],
          lines: list[str]) -> None:
    for name, value in node.items():
        key = f'{prefix}{name}'
        indent = '  ' * depth
        if isinstance(value, Mapping):
            lines.append(f'{indent}{name}:')
            _emit(value, f'{key}.', depth + 1, notes, lines)
            continue
        note = f'  # {notes[key]}' if key in notes else ''
        lines.append(f'{indent}{name}: {_format(value)}{note}')


def _format(value: Any) -> str:
    if isinstance(value, list):
        return '[' + ', '.join(_format(item) for item in value) + ']'
    return repr(float(value))


def parse_locks(entries: list[str]) -> dict[str, float]:
    """``JOINT=ANGLE`` options as {joint: angle}.

    Raises
    ------
    DescriptionError
        ``--lock <entry>``: not JOINT=ANGLE, a non-finite angle, or a joint locked twice.
    """
    locks: dict[str, float] = {}
    for entry in entries:
        name, separator, text = entry.partition('=')
        try:
            angle = float(text)
        except ValueError:
            angle = math.nan
        if not separator or not name or not math.isfinite(angle):
            raise DescriptionError(f'--lock {entry}', 'must be JOINT=ANGLE with a finite '
                                   'angle (rad)')
        if name in locks:
            raise DescriptionError(f'--lock {entry}', f'{name} is locked twice')
        locks[name] = angle
    return locks


class _DescriptionDumper(yaml.SafeDumper):
    """Block mappings, inline lists of numbers: the layout of the packaged description."""


_DescriptionDumper.add_representer(
    list, lambda dumper, data: dumper.represent_sequence(
        'tag:yaml.org,2002:seq', data,
        flow_style=not any(isinstance(item, dict) for item in data)))


def _from_urdf(args: argparse.Namespace, argv: list[str]) -> int:
    path = args.grasp_path
    grasp = GraspRequest(start=tuple(path[:2]) if path else None,
                         end=tuple(path[2:]) if path else None,
                         duration=args.duration, elbow=args.elbow)
    raw, notes = description_from_urdf(args.urdf, args.joints, args.template,
                                       parse_locks(args.lock), grasp)
    header = [f'# Written by slosh-model {shlex.join(argv)}',
              f'# table1.{", ".join(URDF_KEYS)}, l_ct, joint_map and design.motor_limits come '
              f'from the URDF; the rest from the template {args.template or "(packaged)"} '
              'over the packaged description.']
    header += [f'# note: {note}' for note in notes]
    text = '\n'.join(header) + '\n' + yaml.dump(raw, Dumper=_DescriptionDumper,
                                                 sort_keys=False)
    if args.output:
        args.output.write_text(text, encoding='utf-8')
    else:
        sys.stdout.write(text)
    for note in notes:
        print(f'slosh-model: warning: {note}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
