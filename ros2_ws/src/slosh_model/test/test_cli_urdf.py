"""`slosh-model show` and `from-urdf`: the shipped Table I URDF round-trips (cli.py, urdf.py)."""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path

import pytest
import yaml

from slosh_model.cli import main
from slosh_model.description import (
    DERIVATIONS,
    DescriptionError,
    load_config,
    load_description,
    resolve_description,
)
from slosh_model.parameters import JointMap
from slosh_model.urdf_description import description_from_urdf

JOINTS = ('arm_joint_1', 'arm_joint_2', 'tank_joint')


@pytest.fixture
def table1_urdf() -> Path:
    """The shipped URDF of Table I's arm and tank."""
    return Path(str(resources.files('slosh_model').joinpath('config', 'urdf',
                                                             'table1_arm_tank.urdf')))


def test_table1_urdf_round_trips_to_table_one(table1_urdf):
    """from-urdf on the shipped URDF with the packaged template gives Table I to 1e-12.

    The joint map is the identity (the URDF follows the model's convention), the motor limits
    are the URDF's efforts, the paper's u limits (the packaged arm's) are left to the
    loader, and nothing was rounded off: every note is about what the template gave.
    """
    raw, notes = description_from_urdf(table1_urdf, JOINTS)
    config = resolve_description(raw).config
    table = dataclasses.asdict(load_config().system)
    for key, value in dataclasses.asdict(config.system).items():
        assert value == pytest.approx(table[key], abs=1e-12, rel=0), key
    assert config.joint_map == dataclasses.replace(JointMap(), names=JOINTS)
    assert config.design.motor_limits == (585.75, 204.65, 12.96)
    assert 'torque_limits' not in raw['design']
    assert all(note.startswith(('design.max_imag', 'grasp_path', 'from the template'))
               for note in notes), notes
    assert 'table1.l_t' in notes[-1] and 'table1.m1' not in notes[-1]


def _edited(urdf: Path, tmp_path: Path, old: str, new: str, count: int = -1) -> Path:
    """The URDF with ``old`` replaced by ``new`` (its first ``count`` occurrences; all: -1)."""
    text = urdf.read_text(encoding='utf-8')
    assert old in text
    path = tmp_path / 'edited.urdf'
    path.write_text(text.replace(old, new, count), encoding='utf-8')
    return path


def test_non_parallel_axes_are_refused(table1_urdf, tmp_path):
    """A tank joint about x while the arm turns about y: a clear error naming the joint."""
    tank_axis = ('<origin xyz="1.0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 -1 0"/>\n'
                 '    <limit lower="-1.5708"')
    tilted = _edited(table1_urdf, tmp_path, tank_axis, tank_axis.replace('0 -1 0', '1 0 0'))
    with pytest.raises(DescriptionError, match=r'^--joints tank_joint: axis .* not parallel'):
        description_from_urdf(tilted, JOINTS)


def test_vertical_axes_are_refused(table1_urdf, tmp_path):
    """Parallel but vertical axes: the arm would not tilt against gravity."""
    vertical = table1_urdf.read_text(encoding='utf-8').replace('<axis xyz="0 -1 0"/>',
                                                               '<axis xyz="0 0 1"/>')
    path = tmp_path / 'vertical.urdf'
    path.write_text(vertical, encoding='utf-8')
    with pytest.raises(DescriptionError, match='must be horizontal'):
        description_from_urdf(path, JOINTS)


@pytest.mark.parametrize(('joints', 'message'), [
    (('arm_joint_1', 'arm_joint_2', 'wrist'), r'--joints wrist: no such joint'),
    (('arm_joint_1', 'tank_joint', 'arm_joint_2'), r'--joints tank_joint: is not the child'),
])
def test_bad_joint_lists_are_refused(table1_urdf, joints, message):
    """Unknown joints and joints out of chain order are named."""
    with pytest.raises(DescriptionError, match=message):
        description_from_urdf(table1_urdf, joints)


def test_off_axis_centre_of_mass_is_written_across_the_axis(table1_urdf, tmp_path):
    """A link CM 0.1 m above its axis (URDF z is the model's y): lc = 0.5, dc1 = +0.1, I1 kept.

    The closed form holds the offset exactly (docs/DYNAMICS.md), so I1 stays about the centre
    of mass and nothing is noted about it.
    """
    path = _edited(table1_urdf, tmp_path, '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n      <mass',
                   '<origin xyz="0.5 0 0.1" rpy="0 0 0"/>\n      <mass', count=1)
    raw, notes = description_from_urdf(path, JOINTS)
    assert raw['table1']['lc1'] == pytest.approx(0.5, abs=1e-12)
    assert raw['table1']['dc1'] == pytest.approx(0.1, abs=1e-12)
    assert raw['table1']['dc2'] == 0.0
    assert raw['table1']['I1'] == pytest.approx(2.0, abs=1e-12)
    assert not [note for note in notes if 'table1.lc1' in note or 'table1.dc1' in note]


def test_cli_writes_a_loadable_description(table1_urdf, tmp_path, capsys):
    """`slosh-model from-urdf ... -o FILE` writes YAML that `show` then resolves."""
    out = tmp_path / 'robot.yaml'
    assert main(['from-urdf', str(table1_urdf), '--joints', *JOINTS, '-o', str(out)]) == 0
    description = load_description(out)
    assert 'design.torque_limits' in description.derived
    assert main(['show', str(out)]) == 0
    printed = capsys.readouterr().out
    assert f'# model_id: {description.model_id}' in printed
    assert f"derived: {DERIVATIONS['design.torque_limits']}" in printed
    yaml.safe_load(printed)


def test_cli_errors_name_the_key_without_a_traceback(tmp_path, capsys):
    """A bad file: exit code 2 and one line naming the key; no traceback."""
    path = tmp_path / 'bad.yaml'
    raw = yaml.safe_load(Path(load_description('compact_arm').source).read_text())
    raw['table1']['h_s'] = 0.15
    path.write_text(yaml.safe_dump(raw), encoding='utf-8')
    assert main(['show', str(path)]) == 2
    error = capsys.readouterr().err
    assert error.startswith('slosh-model: error: table1.h_s: the liquid level 0.15 m')
    assert 'Traceback' not in error
    assert main(['list']) == 0
    assert 'compact_arm' in capsys.readouterr().out


def test_a_joint_without_an_effort_limit_is_named_and_left_to_the_loader(table1_urdf, tmp_path):
    """A continuous tank joint without <limit>: a warning names it; motor_limits are derived."""
    limit = '<limit lower="-1.5708" upper="1.5708" effort="12.96" velocity="3.0"/>'
    path = _edited(table1_urdf, tmp_path, limit, '')
    revolute = '<joint name="tank_joint" type="revolute">'
    path.write_text(path.read_text(encoding='utf-8').replace(
        revolute, revolute.replace('revolute', 'continuous')), encoding='utf-8')
    raw, notes = description_from_urdf(path, JOINTS)
    assert 'motor_limits' not in raw['design']
    assert 'design.motor_limits: tank_joint has no <limit effort>; left to the loader' in ' '.join(
        notes)
    assert 'design.motor_limits' in resolve_description(raw).derived
