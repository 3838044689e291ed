"""Parameter spec tables: one frozen dataclass per parameter, the single source of truth.

Each node package keeps a tuple of :class:`ParameterSpec`. The node declares every parameter
from it in one loop (:func:`slosh_common.ros_parameters.declare_parameters`), checks proposed
values with :meth:`ParameterSpec.check` in its on-set callback, holds the values in force in
a frozen settings class made from the same table (:func:`settings_base`), and the docs render
it with :func:`markdown_table`. Adding a parameter is one new row. This module does not
import ROS.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, make_dataclass
from typing import Any

SCALAR_TYPES = (bool, int, float, str)


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: declaration, documentation and cheap checks.

    ``minimum``/``maximum`` are inclusive (the rclpy range semantics) and apply to every
    element of an array; ``choices`` lists the allowed strings; ``length`` fixes an array's
    length; ``constraints`` describes in words rules the range cannot express.
    """

    name: str
    type: type
    default: Any
    description: str
    unit: str = ''
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False
    array: bool = False
    length: int | None = None
    constraints: str = ''

    def __post_init__(self) -> None:
        """Check that the default obeys the spec's own rules."""
        if self.type not in SCALAR_TYPES:
            raise TypeError(f'{self.name}: type must be one of {SCALAR_TYPES}')
        reason = self.check(self.default)
        if reason:
            raise ValueError(f'bad default: {reason}')

    def coerce(self, value: Any) -> Any:
        """Promote ints to floats for float parameters (as YAML and the CLI give them)."""
        if self.type is not float:
            return tuple(value) if self.array and isinstance(value, Sequence) else value
        if self.array and isinstance(value, Sequence) and not isinstance(value, str):
            return tuple(_promote_int(v) for v in value)
        return _promote_int(value)

    def check(self, value: Any) -> str:
        """Return '' if ``value`` obeys this spec, else a reason naming parameter, rule, value."""
        value = self.coerce(value)
        if self.array:
            if isinstance(value, str) or not isinstance(value, Sequence):
                return f"parameter '{self.name}' must be an array of {self.type.__name__}"
            if self.length is not None and len(value) != self.length:
                return (f"parameter '{self.name}' must have {self.length} elements, "
                        f'got {len(value)}')
            for element in value:
                reason = self._check_scalar(element)
                if reason:
                    return reason
            return ''
        return self._check_scalar(value)

    def _check_scalar(self, value: Any) -> str:
        if type(value) is not self.type:
            return (f"parameter '{self.name}' must be of type {self.type.__name__}, "
                    f'got {value!r}')
        if self.type is float and not math.isfinite(value):
            return f"parameter '{self.name}' must be finite, got {value!r}"
        if self.minimum is not None and value < self.minimum:
            return f"parameter '{self.name}' must be >= {self.minimum:g}, got {value!r}"
        if self.maximum is not None and value > self.maximum:
            return f"parameter '{self.name}' must be <= {self.maximum:g}, got {value!r}"
        if self.choices and value not in self.choices:
            return (f"parameter '{self.name}' must be one of {list(self.choices)}, "
                    f'got {value!r}')
        return ''


def _promote_int(value: Any) -> Any:
    return float(value) if isinstance(value, int) and not isinstance(value, bool) else value


def check_all(specs: Sequence[ParameterSpec], changes: dict[str, Any]) -> str:
    """Return the first reason any of ``changes`` breaks its spec ('' if none).

    Names the table does not hold are not ours and pass.
    """
    by_name = {spec.name: spec for spec in specs}
    for name, value in changes.items():
        if name in by_name:
            reason = by_name[name].check(value)
            if reason:
                return reason
    return ''


def markdown_table(specs: Sequence[ParameterSpec]) -> str:
    """Render a spec table as Markdown: name, type, default, unit, allowed, description."""
    lines = ['| name | type | default | unit | allowed | read-only | description |',
             '|---|---|---|---|---|---|---|']
    for spec in specs:
        if spec.choices:
            allowed = ' \\| '.join(f'`{c}`' for c in spec.choices)
        elif spec.minimum is not None or spec.maximum is not None:
            low = '' if spec.minimum is None else f'{spec.minimum:g}'
            high = '' if spec.maximum is None else f'{spec.maximum:g}'
            allowed = f'[{low}, {high}]'
        else:
            allowed = 'any'
        kind = f'{spec.type.__name__}[{spec.length or ""}]' if spec.array else spec.type.__name__
        lines.append(f'| `{spec.name}` | {kind} | `{spec.default!r}` | {spec.unit} | '
                     f'{allowed} | {"yes" if spec.read_only else "no"} | {spec.description} |')
    return '\n'.join(lines) + '\n'


class _Settings:
    """Methods of every :func:`settings_base` class."""

    SPECS: dict[str, ParameterSpec] = {}

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> Any:
        """Build from parameter name -> value; missing names take the spec default.

        Values are coerced by their specs; names the table does not hold are ignored.
        """
        return cls().merged(values)

    def values(self) -> dict[str, Any]:
        """Parameter name -> value, in table order (the inverse of :meth:`from_values`)."""
        return {name: getattr(self, settings_field(name)) for name in self.SPECS}

    def merged(self, changes: Mapping[str, Any]) -> Any:
        """Return a copy with ``changes`` applied (coerced by their specs; foreign names pass)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for name, value in changes.items():
            if name in self.SPECS:
                values[settings_field(name)] = self.SPECS[name].coerce(value)
        return type(self)(**values)


def settings_field(parameter: str) -> str:
    """Name the settings field of a parameter: dots become underscores (``a.b`` -> ``a_b``)."""
    return parameter.replace('.', '_')


def settings_base(name: str, specs: Sequence[ParameterSpec]) -> type:
    """Make a frozen dataclass with one field per spec (its coerced default).

    It has ``merged(changes)``, ``from_values(values)`` and ``values()`` (parameter names
    both ways). Subclass it to add derived properties; the field list is the table itself,
    so a new :class:`ParameterSpec` row is a new settings field (:func:`settings_field`
    names it).
    """
    by_name = {spec.name: spec for spec in specs}
    return make_dataclass(
        name, [(settings_field(spec.name), spec.type,
                field(default=spec.coerce(spec.default))) for spec in specs],
        bases=(_Settings,), namespace={'SPECS': by_name}, frozen=True)
