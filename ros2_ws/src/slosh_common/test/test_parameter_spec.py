"""Unit tests of settings classes made from a spec table (no ROS)."""

from __future__ import annotations

import dataclasses

import pytest

from slosh_common.parameter_spec import ParameterSpec, settings_base

TABLE = (ParameterSpec('rate', float, 1000.0, 'Rate.', unit='Hz', minimum=1.0),
         ParameterSpec('substeps', int, 1, 'Substeps.', minimum=1),
         ParameterSpec('limits', float, (1.0, 2.0), 'Limits.', array=True, length=2))


class Settings(settings_base('SettingsFields', TABLE)):
    @property
    def dt(self) -> float:
        return 1.0 / self.rate


def test_one_field_per_row_with_its_default():
    settings = Settings()
    assert [f.name for f in dataclasses.fields(settings)] == ['rate', 'substeps', 'limits']
    assert (settings.rate, settings.substeps, settings.limits) == (1000.0, 1, (1.0, 2.0))
    assert settings.dt == pytest.approx(1e-3)


def test_merged_coerces_ignores_foreign_names_and_keeps_the_original():
    settings = Settings()
    merged = settings.merged({'rate': 500, 'limits': [3, 4], 'use_sim_time': True})
    assert isinstance(merged, Settings)
    assert merged.rate == 500.0 and type(merged.rate) is float
    assert merged.limits == (3.0, 4.0)
    assert settings.rate == 1000.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.rate = 1.0
