"""Process handling for the slosh nodes: the pour orchestrator's, and the tests' through it.

Standard library and ``domain_coordinator`` only, no ROS import. It provides

- :func:`allocate_domain_id`: a ``ROS_DOMAIN_ID`` unique on the machine for the caller's
  lifetime (``domain_coordinator``'s port reservation), skipping domains that live Fast DDS
  processes use;
- :func:`ros_environment`: the environment every ROS process of the project runs with
  (DDS on loopback only);
- :class:`ManagedProcess` and :class:`ProcessGroup`: start commands in their own process
  groups with a log file, and stop them by group (SIGINT, then SIGTERM, then SIGKILL);
- :func:`cleanup_fastdds_shm`: remove the ``/dev/shm`` files that our own, now dead, Fast DDS
  participants left behind, never a file that a living process uses;
- :func:`find_processes_with_env`: every living process started with an environment entry.

Waiting is :mod:`slosh_common.polling`'s (no fixed sleeps).
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import time
from collections.abc import Iterable, Mapping, Sequence
from contextlib import AbstractContextManager
from pathlib import Path
from types import TracebackType
from typing import IO

import domain_coordinator

from slosh_common.polling import poll_until

__all__ = [
    'DEFAULT_DOMAIN_RANGE',
    'DOMAIN_RANGE_ENV',
    'ManagedProcess',
    'ProcessGroup',
    'allocate_domain_id',
    'cleanup_fastdds_shm',
    'domain_candidates',
    'domain_of_port',
    'find_processes_with_env',
    'group_members',
    'release_domain_id',
    'ros_environment',
    'shm_files_in_use',
]

#: Domain IDs tried by :func:`allocate_domain_id`: on Linux, 0..101 are safe with the default
#: Fast DDS port parameters; 0 is left to interactive use.
DEFAULT_DOMAIN_RANGE = range(1, 102)

#: Environment variable that narrows the range, as ``"LOW-HIGH"`` (inclusive), e.g. ``40-49``.
DOMAIN_RANGE_ENV = 'SLOSH_DOMAIN_RANGE'

# Fast DDS (RTPS) well-known port parameters: port = PB + DG * domain + offset.
_PORT_BASE = 7400
_DOMAIN_GAIN = 250

_reservations: dict[int, AbstractContextManager[int]] = {}


# --------------------------------------------------------------------------------------------
# Domain IDs and environment
# --------------------------------------------------------------------------------------------
def _range_from_env() -> range | None:
    text = os.environ.get(DOMAIN_RANGE_ENV, '').strip()
    if not text:
        return None
    low, _, high = text.partition('-')
    return range(int(low), int(high or low) + 1)


def domain_candidates() -> range:
    """Return the domain IDs :func:`allocate_domain_id` tries by default.

    Returns
    -------
    range
        ``SLOSH_DOMAIN_RANGE`` (``"LOW-HIGH"``, inclusive) if set, else
        :data:`DEFAULT_DOMAIN_RANGE`.
    """
    return _range_from_env() or DEFAULT_DOMAIN_RANGE


def domain_of_port(port: int) -> int:
    """Return the ROS domain that a Fast DDS port number belongs to.

    Parameters
    ----------
    port : int
        A UDP port or shared-memory port number (``fastrtps_port<N>``).

    Returns
    -------
    int
        ``(port - 7400) // 250``; negative for ports below the RTPS base.
    """
    return (port - _PORT_BASE) // _DOMAIN_GAIN


def allocate_domain_id(candidates: Iterable[int] | None = None) -> int:
    """Reserve a ROS domain ID unique on this machine for the caller's lifetime.

    The reservation is :func:`domain_coordinator.domain_id`'s (the ROS 2 test tools'): a TCP
    socket bound to port ``32768 + id`` and held by this process (sockets are not inherited
    by children), so concurrent test runs and pours get different IDs, and a crashed
    process frees its ID. Domains whose Fast DDS port files a living process uses are
    skipped too, which protects against processes that reserve nothing (a node started by
    hand).

    Parameters
    ----------
    candidates : iterable of int, optional
        IDs to try, in order. Default: the ``SLOSH_DOMAIN_RANGE`` environment variable
        (``"LOW-HIGH"``) if set, else :data:`DEFAULT_DOMAIN_RANGE`.

    Returns
    -------
    int
        The reserved domain ID. Release it early with :func:`release_domain_id`.

    Raises
    ------
    RuntimeError
        If every candidate is taken.
    """
    if candidates is None:
        candidates = domain_candidates()
    ids = [int(c) for c in candidates]
    busy = _domains_in_use()
    free = [d for d in ids if d not in _reservations and d not in busy]
    if free:
        reservation = domain_coordinator.domain_id(selector=itertools.cycle(free).__next__)
        try:
            domain_id = reservation.__enter__()
        except RuntimeError:
            pass  # every free candidate's port is bound by another process
        else:
            _reservations[domain_id] = reservation
            return domain_id
    raise RuntimeError(f'no free ROS domain ID among {ids[:1]}..{ids[-1:]}')


def release_domain_id(domain_id: int) -> None:
    """Release a domain ID reserved by :func:`allocate_domain_id` (no-op if not held).

    Parameters
    ----------
    domain_id : int
        The ID to release.
    """
    reservation = _reservations.pop(domain_id, None)
    if reservation is not None:
        reservation.__exit__(None, None, None)


def ros_environment(
    domain_id: int,
    log_dir: str | os.PathLike[str] | None = None,
    base: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """Return the environment for a ROS process of the project.

    Parameters
    ----------
    domain_id : int
        The ``ROS_DOMAIN_ID``.
    log_dir : path-like, optional
        ``ROS_LOG_DIR``; default: keep the base environment's, if any.
    base : mapping, optional
        The environment to copy; default ``os.environ``.

    Returns
    -------
    dict of str to str
        A copy of ``base`` with ``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
        (DDS on loopback only), ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp``, ``ROS_LOG_DIR``,
        ``PYTHONUNBUFFERED=1`` and ``PYTHONFAULTHANDLER=1`` (a crash writes every thread's
        Python stack to the process's log); ``ROS_STATIC_PEERS`` and ``ROS_LOCALHOST_ONLY``
        are removed, so that no traffic goes to another address.
    """
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(int(domain_id))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env['PYTHONUNBUFFERED'] = '1'
    env['PYTHONFAULTHANDLER'] = '1'
    env.pop('ROS_STATIC_PEERS', None)
    env.pop('ROS_LOCALHOST_ONLY', None)
    if log_dir is not None:
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        env['ROS_LOG_DIR'] = str(log_dir)
    return env


# --------------------------------------------------------------------------------------------
# /proc helpers
# --------------------------------------------------------------------------------------------
def _proc_pids() -> list[int]:
    return [int(name) for name in os.listdir('/proc') if name.isdigit()]


def _proc_stat(pid: int) -> tuple[str, int, int] | None:
    """Return (state, ppid, pgrp) of a process, or None if it is gone."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = text[text.rfind(')') + 2:].split()
    return fields[0], int(fields[1]), int(fields[2])


def group_members(pgid: int) -> list[int]:
    """Return the living (non-zombie) processes of a process group.

    Parameters
    ----------
    pgid : int
        The process group ID.

    Returns
    -------
    list of int
        PIDs whose process group is ``pgid`` and whose state is not zombie or dead.
    """
    members = []
    for pid in _proc_pids():
        stat = _proc_stat(pid)
        if stat is not None and stat[2] == pgid and stat[0] not in ('Z', 'X'):
            members.append(pid)
    return members


def find_processes_with_env(key: str, value: str) -> list[int]:
    """Return the living processes whose initial environment has ``key=value``.

    Used to find every process a test run started, including orphans that left their
    process group.

    Parameters
    ----------
    key, value : str
        The environment entry to look for.

    Returns
    -------
    list of int
        Matching PIDs, excluding zombies and the calling process.
    """
    needle = f'{key}={value}'.encode()
    found = []
    for pid in _proc_pids():
        if pid == os.getpid():
            continue
        try:
            entries = Path(f'/proc/{pid}/environ').read_bytes().split(b'\0')
        except OSError:
            continue
        if needle in entries:
            stat = _proc_stat(pid)
            if stat is not None and stat[0] not in ('Z', 'X'):
                found.append(pid)
    return found


def shm_files_in_use(shm_dir: str | os.PathLike[str] = '/dev/shm') -> set[str]:
    """Return the files under ``shm_dir`` that a living process maps or has open.

    Parameters
    ----------
    shm_dir : path-like, optional
        The shared-memory directory.

    Returns
    -------
    set of str
        Absolute paths, from ``/proc/*/maps`` and ``/proc/*/fd``.
    """
    prefix = str(Path(shm_dir)) + '/'
    used: set[str] = set()
    for pid in _proc_pids():
        try:
            with open(f'/proc/{pid}/maps') as maps:
                for line in maps:
                    at = line.find(prefix)
                    if at >= 0:
                        used.add(line[at:].rstrip('\n').removesuffix(' (deleted)'))
        except OSError:
            pass
        try:
            fds = os.listdir(f'/proc/{pid}/fd')
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(f'/proc/{pid}/fd/{fd}')
            except OSError:
                continue
            if target.startswith(prefix):
                used.add(target.removesuffix(' (deleted)'))
    return used


_PORT_FILE = re.compile(r'^(?:sem\.)?fastrtps_port(\d+)(?:_el|_mutex)?$')
_SEGMENT_FILE = re.compile(r'^(?:sem\.)?fastrtps_(?!port)[0-9A-Za-z]+(?:_el|_mutex)?$')


def _domains_in_use(shm_dir: str = '/dev/shm') -> set[int]:
    domains = set()
    for path in shm_files_in_use(shm_dir):
        match = _PORT_FILE.match(os.path.basename(path))
        if match:
            domains.add(domain_of_port(int(match.group(1))))
    return domains


def cleanup_fastdds_shm(
    domain_ids: Iterable[int] = (),
    since: float | None = None,
    shm_dir: str | os.PathLike[str] = '/dev/shm',
    min_age: float = 1.0,
) -> list[Path]:
    """Remove Fast DDS shared-memory files that the project's own dead processes left.

    Killed Fast DDS participants leave ``fastrtps_*`` files in ``/dev/shm``. Two kinds are
    removed, and only when no living process maps or holds them open:

    - the port files of our domains: ``fastrtps_port<N>``, ``fastrtps_port<N>_el`` (and the
      ``sem.fastrtps_port<N>_mutex`` semaphore) with ``N`` in ``7400 + 250 * domain`` plus
      0..249;
    - segment files (``fastrtps_<id>``, ``fastrtps_<id>_el``) last changed after ``since``
      and at least ``min_age`` seconds ago.

    Parameters
    ----------
    domain_ids : iterable of int, optional
        The domains whose port files are ours.
    since : float, optional
        Epoch seconds: the start of our processes. ``None``: no segment file is removed.
    shm_dir : path-like, optional
        The shared-memory directory.
    min_age : float, optional
        Seconds: younger segment files are kept (a process may be about to map them).

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    domains = set(domain_ids)
    directory = Path(shm_dir)
    try:
        names = os.listdir(directory)
    except OSError:
        return []
    if not any('fastrtps_' in name for name in names):
        return []
    in_use = shm_files_in_use(directory)
    now = time.time()
    removed = []
    for name in names:
        path = directory / name
        if str(path) in in_use:
            continue
        port = _PORT_FILE.match(name)
        if port:
            if domain_of_port(int(port.group(1))) not in domains:
                continue
        elif _SEGMENT_FILE.match(name):
            if since is None:
                continue
            try:
                changed = path.stat().st_ctime
            except OSError:
                continue
            if changed < since or now - changed < min_age:
                continue
        else:
            continue
        try:
            path.unlink()
        except FileNotFoundError:
            continue
        removed.append(path)
    return removed


# --------------------------------------------------------------------------------------------
# Processes
# --------------------------------------------------------------------------------------------
def _default_stop_signals() -> None:
    """In the child before exec: the default SIGINT and SIGTERM dispositions.

    A shell starts background jobs without job control with SIGINT ignored, and children
    inherit that; a process stopped by SIGINT must not depend on how its parent was started.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class ManagedProcess:
    """A command running in its own process group, with its output in a log file.

    Parameters
    ----------
    argv : sequence of str
        The command.
    env : mapping, optional
        Its environment (e.g. from :func:`ros_environment`); default: inherit.
    log_path : path-like, optional
        File for stdout and stderr; default: discard.
    cwd : path-like, optional
        Working directory.
    name : str, optional
        Name for messages; default: ``argv[0]``.
    """

    def __init__(
        self,
        argv: Sequence[str],
        *,
        env: Mapping[str, str] | None = None,
        log_path: str | os.PathLike[str] | None = None,
        cwd: str | os.PathLike[str] | None = None,
        name: str | None = None,
    ) -> None:
        self.argv = [str(a) for a in argv]
        self.env = dict(env) if env is not None else None
        self.log_path = Path(log_path) if log_path is not None else None
        self.cwd = cwd
        self.name = name or os.path.basename(self.argv[0])
        self.popen: subprocess.Popen[bytes] | None = None
        self._log: IO[bytes] | None = None

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> ManagedProcess:
        """Start the command in a new session (its own process group).

        Returns
        -------
        ManagedProcess
            ``self``.
        """
        if self.popen is not None:
            raise RuntimeError(f'{self.name} already started')
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            self._log = open(self.log_path, 'ab')  # noqa: SIM115 - closed in stop()
            output: int | IO[bytes] = self._log
        else:
            output = subprocess.DEVNULL
        self.popen = subprocess.Popen(
            self.argv,
            env=self.env,
            cwd=self.cwd,
            stdin=subprocess.DEVNULL,
            stdout=output,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_default_stop_signals,
        )
        return self

    @property
    def pid(self) -> int:
        """PID of the process, which is also its process group ID."""
        if self.popen is None:
            raise RuntimeError(f'{self.name} not started')
        return self.popen.pid

    @property
    def pgid(self) -> int:
        """Process group ID (equal to :attr:`pid`: the process leads its group)."""
        return self.pid

    @property
    def returncode(self) -> int | None:
        """Exit status of the leader (negative: killed by that signal), None while running."""
        return None if self.popen is None else self.popen.poll()

    def running(self) -> bool:
        """Return True while the leader process has not exited."""
        return self.popen is not None and self.popen.poll() is None

    def group_alive(self) -> bool:
        """Return True while any process of the group is alive (zombies excluded)."""
        return self.popen is not None and bool(group_members(self.pgid))

    def send_signal(self, sig: int) -> None:
        """Send a signal to the whole process group.

        Parameters
        ----------
        sig : int
            The signal number.
        """
        if self.popen is None:
            return
        try:
            os.killpg(self.pgid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def wait(self, timeout: float | None = None) -> int | None:
        """Wait for the leader to exit.

        Parameters
        ----------
        timeout : float, optional
            Seconds; None waits forever.

        Returns
        -------
        int or None
            The exit status, or None on timeout.
        """
        if self.popen is None:
            return None
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def _wait_group(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for every process of the group to exit; True if they did."""
        def gone() -> bool:
            self.popen.poll()  # type: ignore[union-attr] - reaps the leader
            return not group_members(self.pgid)
        return poll_until(gone, timeout, interval=0.01)

    def stop(self, timeout: float = 5.0) -> int | None:
        """Stop the whole process group and reap the leader.

        Sends SIGINT to the group, then SIGTERM, then SIGKILL, each time waiting up to
        ``timeout`` seconds for every process of the group to exit.

        Parameters
        ----------
        timeout : float, optional
            Seconds to wait after each signal.

        Returns
        -------
        int or None
            The leader's exit status (None if never started).
        """
        if self.popen is None:
            return None
        try:
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
                if not group_members(self.pgid):
                    break
                self.send_signal(sig)
                if self._wait_group(timeout):
                    break
            return self.popen.wait(timeout)
        finally:
            if self._log is not None:
                self._log.close()
                self._log = None

    def log_text(self) -> str:
        """Return what the process wrote so far (empty without a log file)."""
        if self.log_path is None or not self.log_path.exists():
            return ''
        return self.log_path.read_text(errors='replace')

    def __enter__(self) -> ManagedProcess:
        """Start the process if needed, and return it."""
        if self.popen is None:
            self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Stop the process group."""
        self.stop()

    def __repr__(self) -> str:
        """Return a short description."""
        pid = self.popen.pid if self.popen is not None else None
        return f'ManagedProcess({self.name!r}, pid={pid}, returncode={self.returncode})'


class ProcessGroup:
    """A set of :class:`ManagedProcess` stopped together, in reverse start order, on exit.

    Parameters
    ----------
    env : mapping, optional
        Default environment of the processes.
    log_dir : path-like, optional
        Default directory of the log files, ``<log_dir>/<name>.log``.
    stop_timeout : float, optional
        Seconds to wait after each signal in :meth:`ManagedProcess.stop`.
    """

    def __init__(
        self,
        env: Mapping[str, str] | None = None,
        log_dir: str | os.PathLike[str] | None = None,
        stop_timeout: float = 5.0,
    ) -> None:
        self.env = dict(env) if env is not None else None
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.stop_timeout = stop_timeout
        self.processes: list[ManagedProcess] = []

    def start(
        self,
        argv: Sequence[str],
        *,
        name: str | None = None,
        env: Mapping[str, str] | None = None,
        log_path: str | os.PathLike[str] | None = None,
        cwd: str | os.PathLike[str] | None = None,
    ) -> ManagedProcess:
        """Start a command in its own process group and track it.

        Parameters
        ----------
        argv : sequence of str
            The command.
        name : str, optional
            Name of the process and of its log file; default ``basename(argv[0])``, made
            unique with a numeric suffix.
        env : mapping, optional
            Environment; default: the group's.
        log_path : path-like, optional
            Log file; default ``<log_dir>/<name>.log`` if the group has a ``log_dir``.
        cwd : path-like, optional
            Working directory.

        Returns
        -------
        ManagedProcess
            The started process.
        """
        base = name or os.path.basename(str(argv[0]))
        taken = {p.name for p in self.processes}
        name, n = base, 1
        while name in taken:
            n += 1
            name = f'{base}-{n}'
        if log_path is None and self.log_dir is not None:
            log_path = self.log_dir / f'{name}.log'
        process = ManagedProcess(
            argv,
            env=env if env is not None else self.env,
            log_path=log_path,
            cwd=cwd,
            name=name,
        )
        self.processes.append(process)
        return process.start()

    def stop_all(self, timeout: float | None = None) -> None:
        """Stop every process, the last started first.

        Parameters
        ----------
        timeout : float, optional
            Seconds per signal; default: the group's ``stop_timeout``.
        """
        for process in reversed(self.processes):
            process.stop(self.stop_timeout if timeout is None else timeout)

    def alive(self) -> list[ManagedProcess]:
        """Return the processes whose group still has a living member."""
        return [p for p in self.processes if p.group_alive()]

    def __enter__(self) -> ProcessGroup:
        """Return the group."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Stop every process."""
        self.stop_all()
