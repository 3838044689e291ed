"""The parameters of ``/slosh_plant_sim``: one spec table, the single source of truth.

Each :class:`slosh_common.parameter_spec.ParameterSpec` gives a parameter's name, type,
default, description (with its unit), inclusive bounds or allowed values, and whether it is
read-only. The node declares every parameter from :data:`PARAMETERS` in one loop
(``slosh_common.ros_parameters.declare_parameters``: descriptors with ranges), validates
proposed values with :func:`validate` in its on-set callback, and applies them as one new
:class:`PlantSimSettings` in its post-set callback. :func:`markdown_table` renders the table for
the docs. This module does not import ROS.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from slosh_common.parameter_spec import ParameterSpec, check_all, settings_base
from slosh_common.parameter_spec import markdown_table as _markdown_table
from slosh_model.parameters import INITIAL_STATE_PRESETS

CLOCK_MODES = ('realtime', 'lockstep')
"""``realtime``: a wall-clock loop at ``rate``; ``lockstep``: step when the controller answers."""


PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        'clock_mode', str, 'realtime',
        "'realtime': a wall-clock loop at `rate` with fixed dt = 1/rate that catches up when "
        "late; 'lockstep': publish /clock and advance one step only when a valid command "
        'answers the last published state (or after `lockstep_timeout`).',
        choices=CLOCK_MODES, read_only=True),
    ParameterSpec(
        'rate', float, 1000.0,
        'Step and /joint_states publication rate; dt = 1/rate.',
        unit='Hz', minimum=1.0, maximum=10000.0, read_only=True),
    ParameterSpec(
        'command_timeout', float, 0.05,
        'Plant time without a valid command after which the brakes engage (rounded to whole '
        'periods, at least one).',
        unit='s', minimum=1e-6, maximum=3600.0,
        constraints='rounded to a whole number of periods, at least one'),
    ParameterSpec(
        'substeps', int, 1,
        'RK4 substeps per period (each dt/substeps long).',
        minimum=1, maximum=100),
    ParameterSpec(
        'lockstep_timeout', float, 0.5,
        'Lockstep: wall time to wait for the command that answers the last published state '
        'before stepping anyway with the held command. Before the first command after '
        'start-up or a reset, the state is republished instead (every 0.5 s at most).',
        unit='s', minimum=1e-4, maximum=3600.0),
    ParameterSpec(
        'liquid_state_decimation', int, 10,
        'Publish ~/liquid_state every this many steps (default 10: 100 Hz at 1 kHz, for '
        'monitoring; 1 = every step, for a recording). The spill statistics are kept at '
        'every step regardless.',
        minimum=1, maximum=100000),
    ParameterSpec(
        'max_catch_up', float, 0.1,
        'Realtime: the longest backlog the loop works off by stepping without waiting; a '
        'longer stall re-anchors the schedule and counts the skipped periods as missed.',
        unit='s', minimum=0.0, maximum=60.0),
    ParameterSpec(
        'realtime_priority', int, 10,
        'Realtime: SCHED_FIFO priority of the loop thread (0 = normal scheduling). The loop '
        'sleeps between deadlines, so FIFO only makes it wake on time; measured on a loaded '
        '2-core machine it loses fewer periods and the controller answers more states than '
        'with 0 (docs/BENCHMARKS.md). Without the privilege (CAP_SYS_NICE / rtprio limit) '
        'the loop logs it and runs normally.',
        minimum=0, maximum=98, read_only=True),
    ParameterSpec(
        'busy_wait', float, 0.0,
        'Realtime: the last part of the sleep to each deadline spent spinning on the clock '
        'instead (0 = sleep all the way; the core stays free for the controller).',
        unit='s', minimum=0.0, maximum=0.001, read_only=True),
    ParameterSpec(
        'initial_preset', str, 'section_iv',
        'Named initial state of slosh_model used at start-up and by a reset with empty '
        "arrays: 'section_iv' (Section IV's values) or 'rest'.",
        choices=tuple(INITIAL_STATE_PRESETS), read_only=True),
    ParameterSpec(
        'model_file', str, '',
        "Pouring-system description (YAML of slosh_model's schema, or a shipped name such as "
        "'compact_arm'); '' = the packaged Table I. See also liquid_level and model_id.",
        read_only=True),
    ParameterSpec(
        'load_cell.enabled', bool, False,
        'Publish ~/load_cell (geometry_msgs/WrenchStamped) with every /joint_states: force.z is '
        'the static weight of tank plus liquid along gravity, (m_t + rho V) g, plus noise '
        '(the dynamic forces are neglected).',
        read_only=True),
    ParameterSpec(
        'load_cell.noise', float, 0.005,
        'Standard deviation of the load cell\'s Gaussian noise, as a fraction of the '
        'full-tank weight (m_t + rho R W h_t) g.',
        minimum=0.0, maximum=1.0),
    ParameterSpec(
        'load_cell.seed', int, 0,
        'Seed of the load cell\'s noise generator (a run is reproducible).',
        minimum=0, read_only=True),
)
"""Every parameter of ``/slosh_plant_sim``, in declaration order."""

SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}


class PlantSimSettings(settings_base('PlantSimSettingsFields', PARAMETERS)):
    """One consistent set of parameter values, one field per row of :data:`PARAMETERS`.

    Swapped in atomically by the post-set callback; ``merged(changes)`` gives a new one.
    """

    @property
    def dt(self) -> float:
        """The fixed period 1 / rate, s."""
        return 1.0 / self.rate


def validate(changes: Mapping[str, Any], current: PlantSimSettings) -> str:
    """Check proposed parameter values against the spec table and the cross-field rules.

    Parameters
    ----------
    changes : mapping of name to value — only the names in :data:`SPECS` are checked; others
        are not ours and pass.
    current : PlantSimSettings — the values in force.

    Returns
    -------
    str — '' if the merged set is valid, else the reason naming parameter, rule and value.
    """
    reason = check_all(PARAMETERS, dict(changes))
    if reason:
        return reason
    candidate = current.merged(changes)
    if candidate.command_timeout < candidate.dt * 0.5:
        return (f"parameter 'command_timeout' must be at least half a period "
                f'(1/rate = {candidate.dt:g} s), got {candidate.command_timeout!r}')
    return ''


def markdown_table(specs: tuple[ParameterSpec, ...] = PARAMETERS) -> str:
    """Render the spec table as Markdown (name, type, default, unit, allowed, description)."""
    return _markdown_table(specs)
