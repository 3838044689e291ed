"""The pour's model_id rule, without ROS (slosh_bringup.model_check)."""

from __future__ import annotations

import doctest

import slosh_bringup.model_check as model_check
from slosh_bringup.model_check import MODEL_NODES, mismatch_reason


def test_every_node_agreeing_passes():
    assert mismatch_reason('5fa6e1fd41cb', dict.fromkeys(MODEL_NODES, '5fa6e1fd41cb'),
                           'compact_arm.yaml') == ''


def test_each_node_that_differs_is_named():
    ids = {'/slosh_plant_sim': '0e717b4cc902', '/slosh_controller': '5fa6e1fd41cb',
           '/slosh_tuner': '<none>'}
    reason = mismatch_reason('5fa6e1fd41cb', ids, 'compact_arm.yaml')
    assert reason.startswith("model_id mismatch: /slosh_plant_sim runs '0e717b4cc902', "
                             "/slosh_tuner runs '<none>', but compact_arm.yaml resolves to "
                             "'5fa6e1fd41cb'")
    assert '/slosh_controller' not in reason


def test_doctests():
    assert doctest.testmod(model_check, optionflags=doctest.ELLIPSIS).failed == 0
