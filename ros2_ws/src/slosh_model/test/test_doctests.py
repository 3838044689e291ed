"""Run the doctests of every slosh_model module."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import slosh_model

MODULES = sorted(info.name for info in pkgutil.iter_modules(slosh_model.__path__,
                                                            'slosh_model.'))


def test_every_module_is_listed():
    """The package's modules are all collected (guards against a silent empty list)."""
    assert {'slosh_model.parameters', 'slosh_model.dynamics'} <= set(MODULES)


@pytest.mark.parametrize('name', MODULES)
def test_module_doctests(name):
    """doctest.testmod on one module: no failures."""
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f'{result.failed} of {result.attempted} doctests failed'


def test_parameters_has_doctests():
    """parameters.py documents eqs. (2) and (7) by example: those doctests exist."""
    import slosh_model.parameters as parameters
    assert doctest.testmod(parameters).attempted >= 3
