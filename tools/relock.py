"""Regenerate requirements/lock.txt and lock-pyX.Y.txt from requirements/requirements.txt.

For every supported Python (one per lock-pyX.Y.txt, found as tools/setup.sh finds them) this
builds a throw-away venv, installs requirements.txt into it and takes ``pip freeze``. The pins
that every version shares go to lock.txt, each version's others to its lock-pyX.Y.txt.
The current locks constrain the install, so pins only move where requirements.txt moved
them; ``--fresh`` drops that and resolves everything anew. Run from anywhere::

    python3 tools/relock.py [--fresh]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REQUIREMENTS = ROOT / 'requirements'
SHARED_HEADER = """\
# The pins every supported Python shares (the common part of `pip freeze` of a venv
# built from requirements.txt on each). Those that differ: lock-pyX.Y.txt.
# Regenerate all with tools/relock.py (requirements/README.md).
"""
VERSION_HEADER = """\
# The pins of Python {version} that differ from lock.txt (tools/relock.py writes both).
"""


def _name(line: str) -> str:
    """Return the normalized (PEP 503) distribution name of a requirement or pin line."""
    return re.sub(r'[-_.]+', '-', re.split(r'[=<>!~;\s\[]', line, maxsplit=1)[0]).lower()


def _lines(path: Path) -> list[str]:
    """Return the non-comment, non-empty lines of a requirements or lock file."""
    return [line.strip() for line in path.read_text().splitlines()
            if line.strip() and not line.lstrip().startswith('#')]


def _interpreter(version: str) -> str:
    """Return the interpreter of ``version`` as tools/setup.sh would choose it."""
    result = subprocess.run(
        ['bash', '-c', f'source "{ROOT}/tools/python.sh" && slosh_find_python {version}'],
        capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit(f'relock: no Python {version} found (PATH or pyenv)')
    return result.stdout.strip()


def _freeze(version: str, fresh: bool, scratch: Path) -> list[str]:
    """Install requirements.txt into a new venv of ``version``; return its ``pip freeze``."""
    venv = scratch / f'venv-{version}'
    subprocess.run([_interpreter(version), '-m', 'venv', str(venv)], check=True)
    python = str(venv / 'bin' / 'python')
    command = [python, '-m', 'pip', 'install', '--no-input', '-q',
               '-r', str(REQUIREMENTS / 'requirements.txt')]
    if not fresh:
        top_level = {_name(line) for line in _lines(REQUIREMENTS / 'requirements.txt')}
        old = [line for path in (REQUIREMENTS / 'lock.txt', REQUIREMENTS / f'lock-py{version}.txt')
               for line in _lines(path) if _name(line) not in top_level]
        constraints = scratch / f'constraints-{version}.txt'
        constraints.write_text('\n'.join(old) + '\n')
        command += ['-c', str(constraints)]
    print(f'relock: Python {version}: installing requirements.txt', flush=True)
    subprocess.run(command, check=True)
    frozen = subprocess.run([python, '-m', 'pip', 'freeze', '--all', '--exclude-editable'],
                            check=True, capture_output=True, text=True).stdout.splitlines()
    return [line for line in frozen if line and _name(line) != 'pip']


def main() -> None:
    """Rewrite the shared and per-version locks."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--fresh', action='store_true',
                        help='resolve everything anew instead of keeping the current pins')
    args = parser.parse_args()
    versions = sorted(p.name[len('lock-py'):-len('.txt')]
                      for p in REQUIREMENTS.glob('lock-py*.txt'))
    with tempfile.TemporaryDirectory(prefix='slosh-relock-') as scratch:
        frozen = {v: _freeze(v, args.fresh, Path(scratch)) for v in versions}
    shared = [line for line in frozen[versions[0]]
              if all(line in frozen[v] for v in versions)]
    (REQUIREMENTS / 'lock.txt').write_text(SHARED_HEADER + '\n'.join(shared) + '\n')
    for version in versions:
        own = [line for line in frozen[version] if line not in shared]
        (REQUIREMENTS / f'lock-py{version}.txt').write_text(
            VERSION_HEADER.format(version=version) + ''.join(f'{line}\n' for line in own))
        print(f'relock: lock-py{version}.txt: {len(own)} pins of its own')
    print(f'relock: lock.txt: {len(shared)} shared pins')


if __name__ == '__main__':
    main()
