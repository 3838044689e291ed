"""Full ``ros2msg`` message definitions, as rosbag2 writes them into MCAP schemas.

The format (MCAP's ``ros2msg`` schema encoding): the type's own ``.msg`` text, then for each
type it depends on, transitively, a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's
``.msg`` text. The ``.msg`` files are found under ``<prefix>/share/<pkg>/msg/`` for each prefix
of ``AMENT_PREFIX_PATH``. This module does not import ROS.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

__all__ = ['PRIMITIVE_TYPES', 'find_msg_file', 'full_definition', 'ros2msg_dependencies']

PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring',
})
"""Built-in field types of the ROS 2 interface definition language."""

SEPARATOR = '=' * 80

_FIELD = re.compile(r'^\s*([A-Za-z][\w/]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+\w+')


def _split_type(type_name: str) -> tuple[str, str]:
    """Return (package, Type) of ``pkg/msg/Type`` or ``pkg/Type``."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"message type must be 'pkg/msg/Type' or 'pkg/Type', got {type_name!r}")


def find_msg_file(type_name: str, prefixes: Sequence[str] | None = None) -> Path:
    """Return the ``.msg`` file of a message type.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` or ``pkg/Type``.
    prefixes : sequence of str, optional
        Install prefixes to search; default: ``AMENT_PREFIX_PATH``.

    Returns
    -------
    pathlib.Path
        The first ``<prefix>/share/<pkg>/msg/<Type>.msg`` that exists.

    Raises
    ------
    FileNotFoundError
        If no prefix has it.
    """
    package, name = _split_type(type_name)
    if prefixes is None:
        prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in prefixes:
        path = Path(prefix) / 'share' / package / 'msg' / f'{name}.msg'
        if path.is_file():
            return path
    raise FileNotFoundError(f'{package}/msg/{name}.msg not found under AMENT_PREFIX_PATH '
                            f'({len(prefixes)} prefixes)')


def ros2msg_dependencies(text: str, package: str) -> list[str]:
    """Return the non-primitive field types of a ``.msg`` text as ``pkg/Type``, in order.

    Parameters
    ----------
    text : str
        The ``.msg`` text.
    package : str
        Its package, for types named without one.

    Returns
    -------
    list of str
        Each complex field type once, in field order. Constants are skipped.
    """
    found: list[str] = []
    for raw in text.splitlines():
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        if re.match(r'^\S+\s+\w+\s*=', line):
            continue  # a constant: TYPE NAME=VALUE
        match = _FIELD.match(line)
        if match is None:
            continue
        base = match.group(1)
        if base in PRIMITIVE_TYPES:
            continue
        if base == 'Header':
            base = 'std_msgs/Header'
        qualified = '/'.join(_split_type(base)) if '/' in base else f'{package}/{base}'
        if qualified not in found:
            found.append(qualified)
    return found


def full_definition(type_name: str, prefixes: Sequence[str] | None = None) -> str:
    """Return the full ``ros2msg`` definition of a message type.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type``, e.g. ``sensor_msgs/msg/JointState``.
    prefixes : sequence of str, optional
        Install prefixes to search; default: ``AMENT_PREFIX_PATH``.

    Returns
    -------
    str
        The type's ``.msg`` text followed by each dependency (depth first, each once) as
        ``SEPARATOR``, ``MSG: pkg/Type`` and its text.
    """
    package, name = _split_type(type_name)
    root = find_msg_file(type_name, prefixes).read_text()
    parts = [root.rstrip('\n')]
    seen = {f'{package}/{name}'}
    pending = list(reversed(ros2msg_dependencies(root, package)))
    while pending:
        dependency = pending.pop()
        if dependency in seen:
            continue
        seen.add(dependency)
        text = find_msg_file(dependency, prefixes).read_text()
        parts.append(f'{SEPARATOR}\nMSG: {dependency}\n{text.rstrip(chr(10))}')
        dep_package = dependency.split('/')[0]
        pending.extend(reversed(ros2msg_dependencies(text, dep_package)))
    return '\n'.join(parts) + '\n'
