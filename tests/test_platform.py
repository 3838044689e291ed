"""Tests of the platform: the supported Pythons, their locks, the Docker image, the CI smoke set.

``make setup`` (tools/setup.sh) installs requirements/requirements.txt constrained by
requirements/lock.txt (the pins every supported Python shares) and lock-pyX.Y.txt (those of
version X.Y). The Docker image runs that same script on its Python 3.12; .ci/run runs the full
suite on 3.12 and the smoke set of .ci/smoke.txt on the other versions.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from importlib.metadata import distributions
from pathlib import Path

import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
REQUIREMENTS = ROOT / 'requirements'
DOCKERFILE = ROOT / 'docker' / 'Dockerfile'
SMOKE = ROOT / '.ci' / 'smoke.txt'
SUPPORTED = sorted(p.name[len('lock-py'):-len('.txt')] for p in REQUIREMENTS.glob('lock-py*.txt'))
THIS_PYTHON = '%d.%d' % sys.version_info[:2]


def _name(name: str) -> str:
    """Return the normalized (PEP 503) form of a distribution name."""
    return re.sub(r'[-_.]+', '-', name).lower()


def _pins(path: Path) -> dict[str, str]:
    """Return {normalized name: version} of a lock file (``name==version`` lines)."""
    pins: dict[str, str] = {}
    for line in path.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        match = re.fullmatch(r'([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;]+)', line)
        assert match, f'{path.name}: not a plain pin: {line!r}'
        name = _name(match.group(1))
        assert name not in pins, f'{path.name}: {name} pinned twice'
        pins[name] = match.group(2)
    return pins


def _lock(version: str) -> dict[str, str]:
    """Return the effective lock of Python ``version``: lock.txt plus lock-pyX.Y.txt."""
    shared = _pins(REQUIREMENTS / 'lock.txt')
    own = _pins(REQUIREMENTS / f'lock-py{version}.txt')
    assert not shared.keys() & own.keys(), f'in lock.txt and lock-py{version}.txt both'
    return {**shared, **own}


def _requirements(version: str) -> dict[str, str]:
    """Return {name: pinned version} of requirements.txt as it applies to Python ``version``."""
    environment = {'python_version': version, 'python_full_version': f'{version}.0'}
    pinned: dict[str, str] = {}
    for line in (REQUIREMENTS / 'requirements.txt').read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        requirement = Requirement(line)
        if requirement.marker and not requirement.marker.evaluate(environment):
            continue
        specifiers = list(requirement.specifier)
        assert len(specifiers) == 1 and specifiers[0].operator == '==', f'not pinned: {line}'
        pinned[_name(requirement.name)] = specifiers[0].version
    return pinned


# --------------------------------------------------------------------------------------------
# the locks
# --------------------------------------------------------------------------------------------
def test_supported_pythons_are_jazzys_and_debians():
    assert {'3.11', '3.12', '3.13'} <= set(SUPPORTED)
    assert THIS_PYTHON in SUPPORTED


@pytest.mark.parametrize('version', SUPPORTED)
def test_every_requirement_is_locked_at_its_own_pin(version):
    lock = _lock(version)
    for name, pin in _requirements(version).items():
        assert lock.get(name) == pin, f'Python {version}: {name}=={pin}, lock has {lock.get(name)}'


def test_per_version_locks_hold_only_what_differs():
    # A pin that is the same on every version belongs in lock.txt, once.
    own = {v: _pins(REQUIREMENTS / f'lock-py{v}.txt') for v in SUPPORTED}
    for name in set().union(*own.values()):
        pins = {v: own[v].get(name) for v in SUPPORTED}
        assert len(set(pins.values())) > 1, f'{name} is the same on every version: {pins}'


def test_this_venv_is_exactly_its_lock():
    # Everything installed (but pip and the workspace's own packages) is pinned at its
    # installed version: a package added to requirements.txt without its lock lines fails.
    lock = _lock(THIS_PYTHON)
    installed = {_name(d.metadata['Name']): d.version for d in distributions()
                 if d.metadata['Name']}
    unpinned = {name: v for name, v in installed.items()
                if name != 'pip' and not name.startswith('slosh-') and lock.get(name) != v}
    assert unpinned == {}, {n: (v, lock.get(n)) for n, v in unpinned.items()}


# --------------------------------------------------------------------------------------------
# choosing the interpreter (tools/python.sh, tools/setup.sh)
# --------------------------------------------------------------------------------------------
def _bash(script: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(['bash', '-c', script], cwd=ROOT, capture_output=True, text=True,
                          env=env, timeout=60)


def _fake_python(path: Path, version: str, works: bool = True) -> Path:
    """Write an executable that answers the version probe of tools/python.sh like Python."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'#!/bin/sh\necho {version}\n' if works else '#!/bin/sh\nexit 127\n')
    path.chmod(0o755)
    return path


def test_versions_are_preferred_jazzys_first(tmp_path):
    (tmp_path / 'requirements').mkdir()
    for version in ('3.11', '3.12', '3.13'):
        (tmp_path / 'requirements' / f'lock-py{version}.txt').write_text('')
    result = _bash(f'source tools/python.sh && slosh_python_versions {shlex.quote(str(tmp_path))}')
    assert result.stdout.split() == ['3.12', '3.13', '3.11']
    result = _bash('source tools/python.sh && slosh_python_versions .')
    assert result.stdout.split()[0] == '3.12'
    assert sorted(result.stdout.split()) == SUPPORTED


def test_a_version_is_found_on_path_or_else_among_pyenvs(tmp_path):
    bin_dir, pyenv = tmp_path / 'bin', tmp_path / 'pyenv'
    _fake_python(bin_dir / 'python3.13', '3.13')
    _fake_python(bin_dir / 'python3.12', '3.12', works=False)  # a shim of an unselected version
    older = _fake_python(pyenv / 'versions' / '3.12.1' / 'bin' / 'python3.12', '3.12')
    newer = _fake_python(pyenv / 'versions' / '3.12.10' / 'bin' / 'python3.12', '3.12')
    env = {'PATH': f'{bin_dir}:/usr/bin:/bin', 'PYENV_ROOT': str(pyenv), 'HOME': str(tmp_path)}

    def find(spec: str) -> str:
        return _bash(f'source tools/python.sh && slosh_find_python {spec}', env).stdout.strip()

    assert find('3.13') == find('python3.13') == str(bin_dir / 'python3.13')
    assert find('3.12') == str(newer) != str(older)
    assert find(str(older)) == str(older)
    assert find('3.98') == '' and find('python3.99') == ''


@pytest.mark.parametrize(('spec', 'message'), [
    ('python3.99', 'no such interpreter'),
    ('FAKE-3.9', 'is Python 3.9; supported: 3.12'),
])
def test_setup_refuses_a_missing_or_unsupported_python_and_changes_nothing(tmp_path, spec,
                                                                           message):
    if spec.startswith('FAKE'):
        spec = str(_fake_python(tmp_path / 'python3.9', '3.9'))
    venv_python = ROOT / '.venv' / 'bin' / 'python'
    before = os.path.realpath(venv_python) if venv_python.exists() else None
    result = subprocess.run(['bash', 'tools/setup.sh'], cwd=ROOT, capture_output=True,
                            text=True, env={**os.environ, 'SLOSH_PYTHON': spec}, timeout=60,
                            stdin=subprocess.DEVNULL)
    assert result.returncode != 0
    assert message in result.stderr and f'SLOSH_PYTHON={spec}' in result.stderr
    assert (os.path.realpath(venv_python) if venv_python.exists() else None) == before


# --------------------------------------------------------------------------------------------
# the Docker image runs the tested path
# --------------------------------------------------------------------------------------------
def _instructions() -> list[tuple[str, str]]:
    """Return the Dockerfile's (INSTRUCTION, arguments), continuation lines joined."""
    text = re.sub(r'\\\n', ' ', DOCKERFILE.read_text())
    result = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith('#'):
            keyword, _, rest = line.partition(' ')
            result.append((keyword.upper(), rest.strip()))
    return result


def test_image_is_the_official_jazzy_on_python_312():
    [base] = [args for keyword, args in _instructions() if keyword == 'FROM']
    assert re.fullmatch(r'ros:jazzy(-[a-z-]+)?-noble|ros:jazzy', base), base
    # Ubuntu 24.04 (noble) has Python 3.12: the image's setup uses its lock.
    assert (REQUIREMENTS / 'lock-py3.12.txt').is_file()


def test_image_builds_with_the_setup_script_and_locks_only():
    instructions = _instructions()
    runs = [args for keyword, args in instructions if keyword == 'RUN']
    setup = [run for run in runs if 'tools/setup.sh' in run]
    assert setup == ['SLOSH_PYTHON=python3.12 bash tools/setup.sh'], setup
    # No dependency list of its own: no pip, and apt only for what setup needs of the system.
    for run in runs:
        assert not re.search(r'\bpip3?\b|\bpython3? -m pip\b', run), run
        apt = re.search(r'apt-get install (.*?)(&&|$)', run)
        if apt:
            packages = [w for w in apt.group(1).split() if not w.startswith('-')]
            assert packages == ['python3-venv', 'cmake', 'g++'], packages
    # Everything setup.sh reads is copied in before it runs.
    setup_at = next(i for i, (k, a) in enumerate(instructions) if a == setup[0])
    copied = {a.split()[0] for k, a in instructions[:setup_at] if k == 'COPY'}
    copied |= {s for k, a in instructions[:setup_at] if k == 'COPY' for s in a.split()[:-1]}
    assert {'requirements', 'tools', 'env.sh', 'ros2_ws/src'} <= copied, copied
    for source in copied:
        assert (ROOT / source).exists(), source


def test_image_runs_the_pour_in_the_project_environment():
    instructions = dict(_instructions())
    assert instructions['CMD'] == '["slosh-pour"]'
    assert instructions['ENTRYPOINT'] == '["/slosh/entrypoint.sh"]'
    entrypoint = next(a for k, a in _instructions() if k == 'RUN' and 'entrypoint.sh' in a)
    assert 'source /slosh/env.sh' in entrypoint
    # apt ROS's rclpy and numpy 1.26 must not shadow the venv's.
    assert '/opt/ros' not in entrypoint
    assert 'slosh-pour = ' in (ROOT / 'ros2_ws/src/slosh_bringup/setup.py').read_text()


# --------------------------------------------------------------------------------------------
# the CI smoke set
# --------------------------------------------------------------------------------------------
def _smoke_ids() -> list[str]:
    return [line.strip() for line in SMOKE.read_text().splitlines()
            if line.strip() and not line.startswith('#')]


def test_smoke_set_names_existing_tests():
    ids = _smoke_ids()
    assert ids
    for node_id in ids:
        path, _, name = node_id.partition('::')
        name = name.partition('[')[0]  # a parametrized test: its function's name
        assert (ROOT / path).is_file(), node_id
        assert re.search(rf'^def {re.escape(name)}\(', (ROOT / path).read_text(), re.M), node_id


def test_smoke_set_covers_every_package_with_a_node_and_a_pour():
    ids = _smoke_ids()
    with_nodes = {p.parent.name for p in (ROOT / 'ros2_ws' / 'src').glob('*/setup.py')
                  if 'console_scripts' in p.read_text()}
    covered = {Path(i).parts[2] for i in ids if i.startswith('ros2_ws/src/')}
    assert with_nodes <= covered, f'add a node test of {sorted(with_nodes - covered)} to {SMOKE}'
    assert any('pour' in i for i in ids)
    # Phase II, the model-designed tank reference and the URDF import (issue 26).
    for what in ('test_pour_action.py::', 'zvd', 'urdf'):
        assert any(what in i for i in ids), f'add a test of {what!r} to {SMOKE}'

