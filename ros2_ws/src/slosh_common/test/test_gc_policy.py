"""Unit tests of the garbage-collection policy (no ROS)."""

from __future__ import annotations

import gc

import pytest

from slosh_common.gc_policy import GcPolicy


@pytest.fixture(autouse=True)
def _restore_gc():
    enabled = gc.isenabled()
    yield
    gc.unfreeze()
    if enabled:
        gc.enable()


def test_manual_policy_freezes_disables_and_collects_once_per_period():
    policy = GcPolicy.manual(period=3600.0)
    assert policy.is_manual
    assert not policy.after_cycle(), 'nothing happens before start()'
    with policy:
        assert not gc.isenabled()
        assert gc.get_freeze_count() > 0
        policy._next_ns = 0  # the period has passed
        assert policy.after_cycle()
        assert policy.collections == 1 and policy.max_ns > 0
        assert not policy.after_cycle(), 'at most one collection per period'
        assert policy.collections == 1
    assert gc.isenabled(), 'stop() gives collection back to Python'


def test_manual_policy_collects_young_cycles():
    policy = GcPolicy.manual(period=1e-9)
    with policy:
        cycle = []
        cycle.append(cycle)
        del cycle
        before = gc.get_count()[0]
        assert policy.after_cycle()
        assert gc.get_count()[0] <= before


def test_automatic_policy_freezes_and_leaves_collection_on():
    gc.enable()
    policy = GcPolicy.automatic()
    assert not policy.is_manual
    with policy:
        assert gc.isenabled()
        assert gc.get_freeze_count() > 0
        assert not policy.after_cycle()
    assert gc.isenabled()


@pytest.mark.parametrize('period', [0.0, -1.0, float('nan')])
def test_a_bad_period_is_refused(period):
    with pytest.raises(ValueError, match='period'):
        GcPolicy(period)
