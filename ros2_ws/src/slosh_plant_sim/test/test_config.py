"""The packaged config/plant_sim.yaml lists every parameter with the spec table's default."""

from __future__ import annotations

from pathlib import Path

import yaml

from slosh_plant_sim.parameters import PARAMETERS

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'plant_sim.yaml'


def test_config_file_matches_the_spec_table():
    values = yaml.safe_load(CONFIG.read_text())['slosh_plant_sim']['ros__parameters']
    assert list(values) == [spec.name for spec in PARAMETERS]
    for spec in PARAMETERS:
        assert values[spec.name] == spec.default, spec.name
        assert type(values[spec.name]) is spec.type, spec.name
