"""numba's cache of the kernels, tied to a hash of the kernel sources (issue 26).

numba's ``cache=True`` checks only the file that defines a kernel, not the functions and
constants the kernel calls from other modules: with ``outpouring.WEIR_FACTOR`` edited, a warm
cache still runs the plant step compiled with the old value. So the whole cache is dropped
whenever a kernel source changes. The kernel sources are the package modules of the
workspace that import numba (not tests, not the build's copies); their hash is kept in the
stamp ``.venv/.slosh-stamps/kernels``.

Both users call :func:`refresh`: ``tools/setup.sh`` (``python -m slosh_testing.kernel_cache
ROOT``) and slosh_testing's pytest plugin, before the session imports any kernel. Neither has
a copy of the hash.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

KERNEL_IMPORT = re.compile(r'^(?:from numba import|import numba)\b', re.MULTILINE)
"""A line that makes a module a kernel source."""
PRUNED_DIRS = frozenset({'build', 'install', 'log', 'test', '__pycache__'})
"""Directories of ``ros2_ws/src`` that hold no package module."""
CACHE_SUFFIXES = ('.nbi', '.nbc')
"""numba's cache files: an index and its compiled code, beside the source in __pycache__."""
STAMP = Path('.venv', '.slosh-stamps', 'kernels')
"""The stamp, relative to the workspace root: the hash the cache was filled for."""
WARM_SCRIPT = Path('tools', 'warm_numba_cache.py')
"""Compiles every kernel once (relative to the workspace root)."""


def sources_dir(root: Path) -> Path:
    """Return the directory of the workspace's packages, ``<root>/ros2_ws/src``."""
    return Path(root) / 'ros2_ws' / 'src'


def kernel_sources(src: Path) -> list[Path]:
    """Return the package modules under ``src`` that import numba, sorted.

    Tests (``test/`` directories, ``test_*.py``) and anything under a build, install or log
    directory are left out.
    """
    found = []
    for directory, subdirectories, files in os.walk(src):
        subdirectories[:] = sorted(d for d in subdirectories
                                   if d not in PRUNED_DIRS and not d.startswith('.'))
        for name in files:
            path = Path(directory, name)
            if (name.endswith('.py') and not name.startswith('test_')
                    and KERNEL_IMPORT.search(path.read_text(encoding='utf-8'))):
                found.append(path)
    return sorted(found)


def sources_hash(src: Path) -> str:
    """Return the sha256 over the kernel sources' paths (relative to ``src``) and contents."""
    digest = hashlib.sha256()
    for path in kernel_sources(src):
        digest.update(path.relative_to(src).as_posix().encode() + b'\0')
        digest.update(path.read_bytes() + b'\0')
    return digest.hexdigest()


def cache_files(src: Path) -> list[Path]:
    """Return numba's cache files (``*.nbi``, ``*.nbc``) in the ``__pycache__`` dirs of ``src``."""
    return sorted(path for suffix in CACHE_SUFFIXES
                  for path in Path(src).rglob(f'__pycache__/*{suffix}'))


@dataclass(frozen=True)
class Refresh:
    """What :func:`refresh` did.

    Attributes
    ----------
    stale : bool — the kernel sources differed from the stamp (or there was none).
    dropped : int — cache files removed.
    warmed : bool — the kernels were compiled again (``warm`` was asked and succeeded).
    problem : str — why the warm-up failed ('' if it did not, or did not run); the stamp is
        then left as it was, so the next call tries again.
    """

    stale: bool
    dropped: int = 0
    warmed: bool = False
    problem: str = ''


def refresh(root: Path, warm: bool = True,
            progress: Callable[[str], None] | None = None) -> Refresh:
    """Drop numba's cache if the kernel sources changed since the stamp; then rewrite it.

    Parameters
    ----------
    root : the workspace root (it holds ``ros2_ws/src``, ``tools/`` and ``.venv``).
    warm : compile every kernel again after the drop (``tools/warm_numba_cache.py``, in a
        child process of this interpreter, so this one imports no kernel); the stamp is
        written only if that succeeds.
    progress : called with a line before the warm-up, which takes a while.
    """
    root = Path(root)
    src = sources_dir(root)
    stamp = root / STAMP
    current = sources_hash(src)
    if stamp.is_file() and stamp.read_text().strip() == current:
        return Refresh(stale=False)
    dropped = cache_files(src)
    for path in dropped:
        path.unlink(missing_ok=True)
    problem = ''
    if warm:
        if progress is not None:
            progress(f'numba kernel sources changed: dropped {len(dropped)} cached files; '
                     f'compiling the kernels ({WARM_SCRIPT})')
        run = subprocess.run([sys.executable, str(root / WARM_SCRIPT)], cwd=root,
                             capture_output=True, text=True)
        if run.returncode != 0:
            tail = '\n'.join((run.stderr or run.stdout).strip().splitlines()[-5:])
            problem = f'{WARM_SCRIPT} failed (exit {run.returncode}):\n{tail}'
    if not problem:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        partial = stamp.with_name(f'{stamp.name}.{os.getpid()}')
        partial.write_text(current + '\n')
        partial.replace(stamp)  # atomic: a concurrent reader sees the old stamp or the new
    return Refresh(stale=True, dropped=len(dropped), warmed=warm and not problem,
                   problem=problem)


def describe(outcome: Refresh) -> str:
    """Return one line on what :func:`refresh` did ('' if the cache was current)."""
    if not outcome.stale:
        return ''
    line = (f'numba kernel sources changed: dropped {outcome.dropped} cached files'
            + (', compiled the kernels again' if outcome.warmed else ''))
    return f'{line}; {outcome.problem}' if outcome.problem else line


def main(argv: list[str] | None = None) -> int:
    """Refresh the kernel cache of the workspace at ROOT (``tools/setup.sh``'s step 6)."""
    parser = argparse.ArgumentParser(prog='python -m slosh_testing.kernel_cache',
                                     description=main.__doc__)
    parser.add_argument('root', type=Path, help='the workspace root')
    args = parser.parse_args(argv)
    outcome = refresh(args.root, progress=print)
    if outcome.problem:
        print(describe(outcome), file=sys.stderr)
    return 1 if outcome.problem else 0


if __name__ == '__main__':
    sys.exit(main())
