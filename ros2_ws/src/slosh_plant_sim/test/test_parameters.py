"""Unit tests of the parameter spec table (no ROS)."""

from __future__ import annotations

import math

import pytest

from slosh_common.parameter_spec import ParameterSpec, settings_field
from slosh_plant_sim.parameters import (
    PARAMETERS,
    SPECS,
    PlantSimSettings,
    markdown_table,
    validate,
)


def test_the_contract_parameters_are_declared_with_their_defaults():
    assert SPECS['clock_mode'].choices == ('realtime', 'lockstep')
    assert SPECS['clock_mode'].read_only and SPECS['rate'].read_only
    assert SPECS['rate'].default == 1000.0 and SPECS['rate'].type is float
    assert SPECS['substeps'].type is int and SPECS['substeps'].minimum == 1
    assert SPECS['command_timeout'].type is float
    assert SPECS['load_cell.enabled'].default is False and SPECS['load_cell.enabled'].read_only
    assert SPECS['load_cell.noise'].default == 0.005 and SPECS['load_cell.seed'].type is int
    assert PlantSimSettings().merged({'load_cell.noise': 0}).load_cell_noise == 0.0
    for spec in PARAMETERS:
        assert spec.check(spec.default) == ''
        assert spec.description


def test_settings_defaults_come_from_the_table():
    settings = PlantSimSettings()
    for spec in PARAMETERS:
        assert getattr(settings, settings_field(spec.name)) == spec.default
    assert settings.dt == pytest.approx(1e-3)


@pytest.mark.parametrize('changes, fragments', [
    ({'substeps': 0}, ["'substeps'", '>= 1', '0']),
    ({'substeps': 2.0}, ["'substeps'", 'int', '2.0']),
    ({'command_timeout': -1.0}, ["'command_timeout'", '>=', '-1.0']),
    ({'command_timeout': math.nan}, ["'command_timeout'", 'finite', 'nan']),
    ({'command_timeout': 'fast'}, ["'command_timeout'", 'float', 'fast']),
    ({'clock_mode': 'turbo'}, ["'clock_mode'", 'one of', 'turbo']),
    ({'initial_preset': 'upside_down'}, ["'initial_preset'", 'one of', 'upside_down']),
    ({'rate': 100.0, 'command_timeout': 0.001}, ["'command_timeout'", 'half a period']),
])
def test_validate_names_parameter_rule_and_value(changes, fragments):
    reason = validate(changes, PlantSimSettings())
    for fragment in fragments:
        assert fragment in reason


def test_validate_accepts_good_values_and_ignores_foreign_ones():
    assert validate({'command_timeout': 0.2, 'substeps': 4}, PlantSimSettings()) == ''
    assert validate({'command_timeout': 1}, PlantSimSettings()) == '', 'int for a float is ok'
    assert validate({'use_sim_time': 'whatever'}, PlantSimSettings()) == ''


def test_merged_promotes_ints_and_leaves_the_original_alone():
    settings = PlantSimSettings()
    merged = settings.merged({'command_timeout': 1, 'substeps': 3, 'use_sim_time': True})
    assert merged.command_timeout == 1.0 and isinstance(merged.command_timeout, float)
    assert merged.substeps == 3
    assert settings.substeps == 1


def test_a_spec_with_a_bad_default_is_refused():
    with pytest.raises(ValueError, match="'x' must be of type float"):
        ParameterSpec('x', float, 'zero', 'a default of the wrong type')
    with pytest.raises(ValueError, match="'x' must be >= 1"):
        ParameterSpec('x', float, 0.0, 'out of range', minimum=1.0, maximum=2.0)


def test_markdown_table_lists_every_parameter():
    table = markdown_table()
    for spec in PARAMETERS:
        assert f'`{spec.name}`' in table
    assert table.count('\n') == len(PARAMETERS) + 2
