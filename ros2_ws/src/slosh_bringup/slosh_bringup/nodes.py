"""The three node processes of a pour: their commands, and starting them.

Each node runs as ``ros2 run <pkg> <exe>`` when ros2cli is installed and works, and as its
console script (``slosh-plant-sim``...) otherwise. An executable can be replaced for testing
(``--plant-executable`` or ``SLOSH_PLANT_EXECUTABLE``, and likewise for the controller and
the tuner): the replacement is a shell-like command line that receives the same
``--ros-args`` arguments.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from slosh_common.processes import ManagedProcess, ProcessGroup

__all__ = ['NODES', 'NodeProcess', 'find_params_file', 'node_command', 'ros2cli_works',
           'start_nodes']


@dataclass(frozen=True)
class NodeProcess:
    """One node of the pour: its ROS name and how to run it."""

    node: str
    """Node name (without the leading slash), also the name of its log file."""
    package: str
    executable: str
    """The ``ros2 run`` executable."""
    console_script: str
    override_env: str
    """Environment variable that replaces the command (tests)."""


NODES: tuple[NodeProcess, ...] = (
    NodeProcess('slosh_plant_sim', 'slosh_plant_sim', 'plant_sim', 'slosh-plant-sim',
                'SLOSH_PLANT_EXECUTABLE'),
    NodeProcess('slosh_controller', 'slosh_controller', 'controller', 'slosh-controller',
                'SLOSH_CONTROLLER_EXECUTABLE'),
    NodeProcess('slosh_tuner', 'slosh_tuner', 'tuner', 'slosh-tuner',
                'SLOSH_TUNER_EXECUTABLE'),
)
"""In start order: the plant first (the others react to its state)."""


@lru_cache(maxsize=1)
def ros2cli_works() -> bool:
    """Return True if ``ros2`` is on PATH and ``ros2 pkg prefix slosh_bringup`` succeeds."""
    ros2 = shutil.which('ros2')
    if ros2 is None:
        return False
    try:
        done = subprocess.run([ros2, 'pkg', 'prefix', 'slosh_bringup'], capture_output=True,
                              timeout=20, check=False, stdin=subprocess.DEVNULL)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def find_params_file() -> Path:
    """Return the default parameter YAML: the installed one, else the source tree's.

    Returns
    -------
    pathlib.Path
        ``share/slosh_bringup/config/slosh.yaml`` of the install, or ``config/slosh.yaml``
        next to this package's sources.
    """
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory('slosh_bringup')) / 'config' / 'slosh.yaml'
        if installed.is_file():
            return installed
    except (ImportError, LookupError, ValueError):
        pass
    return Path(__file__).resolve().parent.parent / 'config' / 'slosh.yaml'


def node_command(spec: NodeProcess, ros_args: Sequence[str],
                 override: str | None = None, use_ros2cli: bool | None = None) -> list[str]:
    """Return the command line of one node.

    Parameters
    ----------
    spec : NodeProcess
        The node.
    ros_args : sequence of str
        Arguments after ``--ros-args`` (``--params-file FILE``, ``-p name:=value``...).
    override : str, optional
        A command line that replaces the executable (split like a shell would).
    use_ros2cli : bool, optional
        Force ``ros2 run`` on or off; default: :func:`ros2cli_works`.

    Returns
    -------
    list of str
        The argv.
    """
    if override:
        head = shlex.split(override)
    elif use_ros2cli if use_ros2cli is not None else ros2cli_works():
        head = [shutil.which('ros2') or 'ros2', 'run', spec.package, spec.executable]
    else:
        head = [shutil.which(spec.console_script) or spec.console_script]
    return [*head, '--ros-args', *ros_args]


def start_nodes(group: ProcessGroup, env: Mapping[str, str], params_file: Path,
                extra_args: Mapping[str, Sequence[str]],
                overrides: Mapping[str, str | None]) -> dict[str, ManagedProcess]:
    """Start every node of :data:`NODES` in its own process group.

    Parameters
    ----------
    group : ProcessGroup
        Owns the processes (and stops them); its ``log_dir`` receives ``<node>.log``.
    env : mapping
        Their environment (:func:`slosh_common.processes.ros_environment`).
    params_file : pathlib.Path
        The one parameter YAML.
    extra_args : mapping of node name to sequence of str
        Further ``--ros-args`` per node (``-p clock_mode:=lockstep``).
    overrides : mapping of node name to str or None
        Replacement commands; a missing entry falls back to the node's environment variable.

    Returns
    -------
    dict of str to ManagedProcess
        By node name.

    Raises
    ------
    RuntimeError
        If a command cannot be started at all (not found), naming the node.
    """
    started = {}
    for spec in NODES:
        override = overrides.get(spec.node) or env.get(spec.override_env) or os.environ.get(
            spec.override_env)
        argv = node_command(spec, ['--params-file', str(params_file),
                                   *extra_args.get(spec.node, ())], override)
        try:
            started[spec.node] = group.start(argv, name=spec.node, env=env)
        except OSError as error:
            raise RuntimeError(f'{spec.node}: cannot start {argv[0]!r}: {error}') from error
    return started
