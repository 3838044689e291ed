"""The pytest plugin of slosh: fixtures for tests that run real ROS node processes.

It is registered through the ``pytest11`` entry point of ``slosh_testing``, so pytest loads
it wherever the package is installed: a package whose tests use these fixtures declares
``<test_depend>slosh_testing</test_depend>``.

ROS tests run real node processes, each in its own process group, in a ``ROS_DOMAIN_ID``
reserved for the session (unique on the machine, see
:func:`slosh_common.processes.allocate_domain_id`), with DDS on loopback only.

Fixtures
--------
ros_domain : int (session)
    The session's domain ID.
ros_env : dict (session)
    Environment for ROS processes: :func:`slosh_common.processes.ros_environment`.
launch : callable
    ``launch(executable, *args, name=None, env=None, ros_args=None) -> ManagedProcess``
    starts a console script (``slosh-plant-sim``...) or any command, logging to the test's
    tmp dir; every process is stopped by group in teardown.
module_domain : int (module)
    A domain ID of the module's own, for the processes its tests share.
module_launch : callable (module)
    ``launch`` for processes shared by the tests of a module, in ``module_domain``, stopped
    after its last test.
ros_node : callable
    ``ros_node(name='test_node', domain_id=None) -> rclpy.node.Node`` in a fresh
    ``rclpy.context.Context`` of the session's domain, shut down in teardown.
wait_for : callable
    ``wait_for(predicate, timeout, what)``: polls (:func:`slosh_common.polling.wait_until`),
    fails the test naming ``what``.

Before anything is collected, the plugin drops numba's cache of the kernels if their sources
changed since it was filled (:mod:`slosh_testing.kernel_cache`, as ``make setup`` does).
"""

from __future__ import annotations

import os
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

import pytest

from slosh_common.polling import wait_until
from slosh_common.processes import (
    DOMAIN_RANGE_ENV,
    ManagedProcess,
    ProcessGroup,
    allocate_domain_id,
    cleanup_fastdds_shm,
    find_processes_with_env,
    release_domain_id,
    ros_environment,
)
from slosh_testing import kernel_cache
from slosh_testing.processes import worker_domain_range

#: Marks every process a test session starts, to find orphans at the end.
RUN_TOKEN_ENV = 'SLOSH_TEST_RUN'
_RUN_TOKEN = uuid.uuid4().hex
_SESSION_START = time.time()
_state: dict[str, Any] = {'domains': set(), 'cleanup_ran': False}


def _wait_for(predicate: Callable[[], Any], timeout: float, what: str,
              interval: float = 0.02) -> Any:
    try:
        return wait_until(predicate, timeout, what, interval=interval)
    except TimeoutError as error:
        pytest.fail(str(error), pytrace=False)


@pytest.fixture
def wait_for() -> Callable[..., Any]:
    """``wait_for(predicate, timeout, what)``: poll until truthy, else fail naming ``what``."""
    return _wait_for


@contextmanager
def _reserved_domain() -> Iterator[int]:
    """Reserve a domain ID (unique on the machine), cleaned up at the session's end."""
    domain_id = allocate_domain_id()
    _state['domains'].add(domain_id)
    try:
        yield domain_id
    finally:
        release_domain_id(domain_id)


@pytest.fixture(scope='session')
def ros_domain() -> Iterator[int]:
    """Domain ID reserved for the whole session (unique on the machine)."""
    with _reserved_domain() as domain_id:
        yield domain_id


@pytest.fixture(scope='session')
def ros_log_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Directory for the ROS logs (``ROS_LOG_DIR``) of the session."""
    return tmp_path_factory.mktemp('ros_log')


@pytest.fixture(scope='session')
def ros_env(ros_domain: int, ros_log_dir: Path) -> dict[str, str]:
    """Environment for ROS processes of the session: its domain, loopback only."""
    env = ros_environment(ros_domain, log_dir=ros_log_dir)
    env[RUN_TOKEN_ENV] = _RUN_TOKEN
    return env


def _resolve(executable: str) -> str:
    found = shutil.which(executable)
    if found is None:
        pytest.fail(f'{executable!r} is not on PATH (did `make setup` run, is env.sh sourced?)')
    return found


def _launcher(group: ProcessGroup, ros_env: dict[str, str]) -> Callable[..., ManagedProcess]:
    """Return ``start(executable, *args, name=None, env=None, ros_args=None)`` for ``group``."""
    def start(
        executable: str,
        *args: str,
        name: str | None = None,
        env: dict[str, str] | None = None,
        ros_args: list[str] | None = None,
    ) -> ManagedProcess:
        program = sys.executable if executable == 'python' else _resolve(executable)
        argv = [program, *map(str, args)]
        if ros_args:
            argv += ['--ros-args', *map(str, ros_args)]
        process_env = dict(ros_env)
        if env:
            process_env.update(env)
        if 'ROS_DOMAIN_ID' in (env or {}):
            _state['domains'].add(int(process_env['ROS_DOMAIN_ID']))
        return group.start(argv, name=name or os.path.basename(executable), env=process_env)
    return start


def _stop(group: ProcessGroup) -> None:
    group.stop_all()
    alive = group.alive()
    assert not alive, f'processes still alive after stop: {alive}'


@pytest.fixture
def launch(
    ros_env: dict[str, str], tmp_path: Path
) -> Iterator[Callable[..., ManagedProcess]]:
    """Start real processes in their own process groups; stop them all in teardown.

    ``launch(executable, *args, name=None, env=None, ros_args=None)``:

    - ``executable``: a console script on PATH (``slosh-plant-sim``, ``slosh-controller``,
      ``slosh-tuner``...), an absolute path, or ``'python'`` (this interpreter);
    - ``args``: further arguments;
    - ``env``: extra variables, merged over the session's ROS environment (e.g.
      ``{'ROS_DOMAIN_ID': '7'}`` for another domain);
    - ``ros_args``: e.g. ``['-p', 'rate:=200.0']``, appended after ``--ros-args``.

    Output goes to ``<tmp_path>/logs/<name>.log`` (``process.log_text()``).
    """
    group = ProcessGroup(log_dir=tmp_path / 'logs', stop_timeout=5.0)
    yield _launcher(group, ros_env)
    _stop(group)


@pytest.fixture(scope='module')
def module_domain() -> Iterator[int]:
    """A domain ID of the module's own (unique on the machine), for its shared processes."""
    with _reserved_domain() as domain_id:
        yield domain_id


@pytest.fixture(scope='module')
def module_launch(
    ros_env: dict[str, str], module_domain: int, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Callable[..., ManagedProcess]]:
    """``launch`` for node processes that the tests of one module share, in ``module_domain``.

    Starting a node costs seconds (imports, discovery); a module whose tests need no fresh
    node starts it once, in a module-scoped fixture, and each test puts back what it changed
    (the plant's ``~/reset``, parameters). The processes run in the module's own domain, so
    the fresh nodes of the module's other tests never meet them (a test talks to them from
    ``ros_node(name, domain_id=module_domain)``), and stop after the module's last test.
    """
    group = ProcessGroup(log_dir=tmp_path_factory.mktemp('module_logs'), stop_timeout=5.0)
    yield _launcher(group, {**ros_env, 'ROS_DOMAIN_ID': str(module_domain)})
    _stop(group)


@pytest.fixture
def ros_node(ros_domain: int) -> Iterator[Callable[..., Any]]:
    """Create rclpy nodes in fresh contexts; shut them down in teardown.

    ``ros_node(name='test_node', domain_id=None)`` returns a node of a new
    ``rclpy.context.Context`` initialised with the session's domain (or ``domain_id``).
    Spin it with a ``rclpy.executors.SingleThreadedExecutor(context=node.context)`` and
    always pass ``timeout_sec``.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    made: list[tuple[Any, Any]] = []

    def make(name: str = 'test_node', domain_id: int | None = None) -> Any:
        context = Context()
        domain = ros_domain if domain_id is None else domain_id
        _state['domains'].add(domain)
        # No rclpy signal handler: Ctrl-C stays pytest's (slosh_common.spin says why).
        rclpy.init(context=context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node(name, context=context)
        made.append((context, node))
        return node

    yield make
    for context, node in reversed(made):
        node.destroy_node()
        context.try_shutdown()


@pytest.hookimpl(tryfirst=True)
def pytest_load_initial_conftests(early_config: pytest.Config) -> None:
    """Drop numba's cache if a kernel source changed, before any conftest imports a kernel.

    The check of ``tools/setup.sh`` (:func:`slosh_testing.kernel_cache.refresh`), for a
    developer who edits a kernel source and runs pytest directly: the stale cache is dropped
    and the kernels compiled again, so no test runs the old code. Only the controlling
    process checks (pytest-xdist starts its workers after this hook), and only in the slosh
    workspace (the root with ``ros2_ws/src``). Should the compilation fail, the session goes
    on without a cache (each process compiles what it runs) and the next one tries again.
    """
    root = early_config.rootpath
    if os.environ.get('PYTEST_XDIST_WORKER') or not kernel_cache.sources_dir(root).is_dir():
        return
    capture = early_config.pluginmanager.getplugin('capturemanager')

    def say(line: str) -> None:
        with capture.global_and_fixture_disabled() if capture else nullcontext():
            print(f'slosh: {line}', file=sys.stderr, flush=True)
    outcome = kernel_cache.refresh(root, progress=say)
    if outcome.stale:
        _state['kernel_cache'] = kernel_cache.describe(outcome)
        if outcome.problem:
            say(_state['kernel_cache'])


def pytest_report_header(config: pytest.Config) -> list[str]:
    """Say when the session dropped numba's cache of the kernels (their sources changed)."""
    return [f'slosh: {_state["kernel_cache"]}'] if 'kernel_cache' in _state else []


def pytest_configure(config: pytest.Config) -> None:
    """Keep this process's own DDS traffic on loopback, like the processes it starts.

    A pytest-xdist worker narrows ``SLOSH_DOMAIN_RANGE`` to its own share
    (:func:`slosh_testing.processes.worker_domain_range`), for itself and the processes
    its tests start.
    """
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    os.environ.pop('ROS_STATIC_PEERS', None)
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    if worker.startswith('gw'):
        share = worker_domain_range(int(worker[2:]),
                                    int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1')))
        os.environ[DOMAIN_RANGE_ENV] = f'{share.start}-{share.stop - 1}'


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Check that no process of the run outlives it, and clean its Fast DDS files."""
    leftovers = wait_until_gone()
    removed = cleanup_fastdds_shm(_state['domains'], since=_SESSION_START, min_age=0.0)
    _state['cleanup_ran'] = True
    reporter = session.config.pluginmanager.get_plugin('terminalreporter')
    if reporter is not None and removed:
        reporter.write_line(f'slosh: removed {len(removed)} stale /dev/shm/fastrtps_* files')
    if leftovers:
        if reporter is not None:
            reporter.write_line(f'slosh: processes outlived the test run: {leftovers}', red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def wait_until_gone(timeout: float = 3.0) -> list[int]:
    """Return the processes of this run still alive after ``timeout`` s (killed, then)."""
    try:
        wait_until(lambda: not find_processes_with_env(RUN_TOKEN_ENV, _RUN_TOKEN), timeout,
                   'the processes of the test run to exit')
        return []
    except TimeoutError:
        leftovers = find_processes_with_env(RUN_TOKEN_ENV, _RUN_TOKEN)
        for pid in leftovers:
            try:
                os.kill(pid, 9)
            except OSError:
                pass
        return leftovers
