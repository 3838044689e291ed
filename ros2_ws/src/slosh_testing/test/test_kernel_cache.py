"""numba's cache tied to a hash of the kernel sources (slosh_testing.kernel_cache, issue 26).

The end-to-end test compiles a real cached kernel in a throwaway workspace: it first shows
numba running stale code after an edit of a module the kernel calls (the reason for the
check), then that :func:`refresh` notices the edit and the kernel runs the new code.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from slosh_testing import kernel_cache

REAL_ROOT = Path(__file__).resolve().parents[4]
"""The slosh workspace this test file belongs to (ros2_ws/src/slosh_testing/test/...)."""

# A kernel in one module calling a compiled scalar of another, as slosh_model's kernels
# call outpouring.py's and liquid.py's; numba's cache checks only the kernel's own file.
WEIR = '''from numba import njit

FACTOR = {factor}


@njit(cache=True)
def factor():
    return FACTOR
'''
KERNEL = '''from numba import njit

from demo_pkg.weir import factor


@njit(cache=True)
def step(x):
    return factor() * x
'''
PLAIN = 'def helper():\n    return 1\n'
RUN_STEP = 'from demo_pkg.kernel import step; print(step(2.0))'


def make_workspace(root: Path, factor: float = 1.0) -> Path:
    """Write a workspace with one package, demo_pkg; return its package directory."""
    package = root / 'ros2_ws' / 'src' / 'demo_pkg' / 'demo_pkg'
    package.mkdir(parents=True)
    (package / '__init__.py').write_text('')
    (package / 'weir.py').write_text(WEIR.format(factor=factor))
    (package / 'kernel.py').write_text(KERNEL)
    (package / 'plain.py').write_text(PLAIN)
    tests = package.parent / 'test'
    tests.mkdir()
    (tests / 'test_kernel.py').write_text('from numba import njit\n')
    (package / 'test_helpers.py').write_text('from numba import njit\n')
    return package


def run_step(package: Path) -> float:
    """Run the demo kernel in a fresh interpreter (numba's cache is per process)."""
    env = {**os.environ, 'PYTHONPATH': str(package.parent)}
    env.pop('NUMBA_DISABLE_JIT', None)
    env.pop('NUMBA_CACHE_DIR', None)
    done = subprocess.run([sys.executable, '-c', RUN_STEP], env=env, check=True,
                          capture_output=True, text=True, timeout=300)
    return float(done.stdout.split()[-1])


def test_the_kernel_sources_are_the_package_modules_that_import_numba(tmp_path):
    package = make_workspace(tmp_path)
    src = kernel_cache.sources_dir(tmp_path)
    assert kernel_cache.kernel_sources(src) == [package / 'kernel.py', package / 'weir.py']


def test_every_cached_kernel_module_of_the_workspace_is_a_kernel_source():
    # Independent of the rule: every module with a cached compilation (a decorator line
    # with cache=True) is hashed.
    src = kernel_cache.sources_dir(REAL_ROOT)
    decorator = re.compile(r'^@[\w.]+\(.*\bcache\s*=\s*True', re.MULTILINE)
    cached = {path for path in src.rglob('*.py')
              if 'test' not in path.relative_to(src).parts[1:]
              and decorator.search(path.read_text())}
    sources = set(kernel_cache.kernel_sources(src))
    assert cached, 'no cached numba kernel found in the workspace'
    assert cached <= sources, sorted(map(str, cached - sources))
    names = {path.relative_to(src).as_posix() for path in sources}
    assert 'slosh_model/slosh_model/outpouring.py' in names  # the scalars kernels.py calls
    assert 'slosh_model/slosh_model/liquid.py' in names  # liquid_segment, which kernels.py calls


def test_a_changed_kernel_source_is_noticed_and_other_edits_are_not(tmp_path):
    package = make_workspace(tmp_path)
    pycache = package / '__pycache__'
    pycache.mkdir()
    cached = [pycache / 'kernel.step-7.py312.nbi', pycache / 'kernel.step-7.py312.1.nbc']
    for path in [*cached, pycache / 'kernel.cpython-312.pyc']:
        path.write_bytes(b'x')
    stamp = tmp_path / kernel_cache.STAMP

    first = kernel_cache.refresh(tmp_path, warm=False)  # no stamp yet: stale
    assert (first.stale, first.dropped, first.warmed) == (True, 2, False)
    assert not any(path.exists() for path in cached)
    assert (pycache / 'kernel.cpython-312.pyc').exists()
    assert stamp.read_text().strip() == kernel_cache.sources_hash(package.parents[1])

    for path in cached:
        path.write_bytes(b'x')
    (package / 'plain.py').write_text(PLAIN + '# edited\n')
    (package.parent / 'test' / 'test_kernel.py').write_text('from numba import njit  # x\n')
    assert kernel_cache.refresh(tmp_path, warm=False) == kernel_cache.Refresh(stale=False)
    assert all(path.exists() for path in cached)

    (package / 'weir.py').write_text(WEIR.format(factor=3.0))
    changed = kernel_cache.refresh(tmp_path, warm=False)
    assert (changed.stale, changed.dropped) == (True, 2)
    assert not any(path.exists() for path in cached)
    assert 'dropped 2 cached files' in kernel_cache.describe(changed)


def test_a_failed_warm_up_leaves_the_stamp_so_the_next_session_tries_again(tmp_path):
    make_workspace(tmp_path)
    (tmp_path / kernel_cache.WARM_SCRIPT).parent.mkdir()
    (tmp_path / kernel_cache.WARM_SCRIPT).write_text('raise SystemExit("kernel broke")\n')
    outcome = kernel_cache.refresh(tmp_path)
    assert outcome.stale and not outcome.warmed
    assert 'kernel broke' in outcome.problem and 'exit 1' in outcome.problem
    assert not (tmp_path / kernel_cache.STAMP).exists()
    assert kernel_cache.refresh(tmp_path, warm=False).stale


def test_a_stale_numba_cache_is_dropped_and_the_kernel_runs_the_new_code(tmp_path):
    package = make_workspace(tmp_path, factor=1.0)
    kernel_cache.refresh(tmp_path, warm=False)
    assert run_step(package) == 2.0  # compiled and cached with FACTOR = 1
    assert list((package / '__pycache__').glob('kernel.step*.nbc'))
    (package / 'weir.py').write_text(WEIR.format(factor=3.0))
    # numba alone: the kernel's own file is unchanged, so its stale cache is loaded.
    assert run_step(package) == 2.0
    outcome = kernel_cache.refresh(tmp_path, warm=False)
    assert outcome.stale and outcome.dropped >= 2
    assert run_step(package) == 6.0


def test_the_test_session_drops_a_stale_cache_before_it_collects(tmp_path):
    # pytest in the throwaway workspace: slosh_testing's plugin checks at start-up.
    package = make_workspace(tmp_path)
    (tmp_path / 'pytest.ini').write_text('[pytest]\n')
    warm = tmp_path / kernel_cache.WARM_SCRIPT
    warm.parent.mkdir()
    warm.write_text("from pathlib import Path\nPath('warmed').write_text('yes')\n")
    (package / '__pycache__').mkdir()
    cached = package / '__pycache__' / 'kernel.step-7.py312.nbi'
    cached.write_bytes(b'x')
    (package.parent / 'test' / 'test_kernel.py').write_text(
        'from pathlib import Path\n\n\ndef test_the_cache_is_gone_before_collection():\n'
        f'    assert not Path({str(cached)!r}).exists()\n')
    env = {k: v for k, v in os.environ.items() if not k.startswith('PYTEST_')}

    def session() -> str:
        done = subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider',
                               'ros2_ws/src/demo_pkg/test'], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stdout + done.stderr
        return done.stdout + done.stderr
    first = session()
    assert 'kernel sources changed: dropped 1 cached files, compiled the kernels again' in first
    assert (tmp_path / 'warmed').read_text() == 'yes'
    assert (tmp_path / kernel_cache.STAMP).is_file()
    (tmp_path / 'warmed').unlink()
    assert 'kernel sources changed' not in session()  # unchanged: nothing dropped, no warm-up
    assert not (tmp_path / 'warmed').exists()
