"""``slosh-model``: print a pouring-system description resolved, or write one from a URDF.

    slosh-model show [FILE]                  # FILE: a path or a shipped name (compact_arm)
    slosh-model from-urdf ROBOT.urdf --joints J1 J2 J3 [--template FILE] [-o OUT]
    slosh-model list                         # the shipped descriptions

Also ``ros2 run slosh_model model ...``. Errors name the key and the reason, exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml

from slosh_model.description import DescriptionError, load_description, resolve_description, show
from slosh_model.parameters import parameter_file_path, shipped_systems, system_file_path

URDF_KEYS = ('m1', 'm2', 'l1', 'l2', 'I1', 'I2', 'lc1', 'lc2', 'm_t', 'I_t')
"""Table I keys that ``from-urdf`` writes; ``l_ct`` follows from the tank's centre of mass."""


def build_parser() -> argparse.ArgumentParser:
    """Build the command line of ``slosh-model``."""
    parser = argparse.ArgumentParser(prog='slosh-model', description=__doc__.split('\n')[0])
    commands = parser.add_subparsers(dest='command', required=True)
    show_parser = commands.add_parser('show', help='print a description resolved, with the '
                                      'derived values and their equations')
    show_parser.add_argument('file', nargs='?', default='',
                             help='YAML file or shipped name (default: the packaged Table I)')
    urdf = commands.add_parser('from-urdf', help="write a description whose arm and tank are "
                               "a URDF's (needs Pinocchio)")
    urdf.add_argument('urdf', type=Path, help='the robot (URDF)')
    urdf.add_argument('--joints', nargs=3, required=True, metavar=('J1', 'J2', 'J3'),
                      help='shoulder, elbow and tank joints: parallel, horizontal axes')
    urdf.add_argument('--template', default='', help='description whose other keys (tank '
                      'interior, liquid, design, paths) are kept (default: the packaged one)')
    urdf.add_argument('-o', '--output', type=Path, help='write here (default: stdout)')
    commands.add_parser('list', help='names of the shipped descriptions')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``slosh-model``; returns the exit code."""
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
        return _from_urdf(args)
    except DescriptionError as error:
        print(f'slosh-model: error: {error}', file=sys.stderr)
        return 2


def description_from_urdf(urdf: Path, joints: tuple[str, str, str],
                          template: str | Path = '') -> tuple[dict[str, Any], list[str]]:
    """Return the template's raw description with the URDF's arm and tank, and the notes.

    ``design.torque_limits`` is dropped (it belonged to the template's arm), so the
    gravity-load rule derives it for this one; ``l_ct`` is the tank's centre-of-mass depth
    below the joint minus the template's ``l_t``.
    """
    from slosh_model.urdf import read_arm
    arm = read_arm(urdf, joints)
    path = system_file_path(template or parameter_file_path())
    try:
        raw = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as error:
        raise DescriptionError(str(path), f'cannot read the template ({error})') from None
    resolve_description(raw, source=str(path))  # the template itself must be valid
    table = raw['table1']
    for key in URDF_KEYS:
        table[key] = arm.values[key]
    l_ct = arm.values['tank_center_of_mass'] - float(table['l_t'])
    if l_ct < 0.0:
        raise DescriptionError('table1.l_ct', f"the tank's centre of mass lies "
                               f"{arm.values['tank_center_of_mass']:.6g} m below the joint, "
                               f"above the free surface (l_t = {table['l_t']}): edit l_t")
    table['l_ct'] = l_ct
    notes = list(arm.notes)
    if raw['design'].pop('torque_limits', None) is not None:
        notes.append("design.torque_limits: dropped (the template's arm); derived by the "
                     'gravity-load rule')
    return raw, notes


class _DescriptionDumper(yaml.SafeDumper):
    """Block mappings, inline lists: the layout of the packaged description."""


_DescriptionDumper.add_representer(
    list, lambda dumper, data: dumper.represent_sequence('tag:yaml.org,2002:seq', data,
                                                         flow_style=True))


def _from_urdf(args: argparse.Namespace) -> int:
    raw, notes = description_from_urdf(args.urdf, tuple(args.joints), args.template)
    header = [f'# Written by slosh-model from-urdf {args.urdf} --joints {" ".join(args.joints)}',
              f'# table1.{", ".join(URDF_KEYS)} and l_ct come from the URDF; the rest from '
              f'the template {args.template or "(packaged)"}.']
    header += [f'# note: {note}' for note in notes]
    text = '\n'.join(header) + '\n' + yaml.dump(raw, Dumper=_DescriptionDumper,
                                                sort_keys=False)
    if args.output:
        args.output.write_text(text, encoding='utf-8')
    else:
        sys.stdout.write(text)
    for note in notes:
        print(f'slosh-model: note: {note}', file=sys.stderr)
    try:
        resolve_description(yaml.safe_load(text), source=str(args.output or '<stdout>'))
    except DescriptionError as error:
        print(f'slosh-model: the written description needs an edit: {error}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
