"""Fixtures of the slosh_tuner tests: one default tuning call, shared by the test modules."""

from __future__ import annotations

import pytest

from slosh_model.description import load_config
from slosh_tuner.design import TuneRequest, TuneResult, tune

SEED = 1


@pytest.fixture(scope='session')
def config():
    return load_config()


@pytest.fixture(scope='session')
def default_tune() -> TuneResult:
    """The default request with a fixed seed, run once (it is the costly part)."""
    return tune(TuneRequest(seed=SEED))
