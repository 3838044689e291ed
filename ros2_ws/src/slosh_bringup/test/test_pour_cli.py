"""Unit tests of the pour's ROS-free parts: the node commands and the command line."""

from __future__ import annotations

import pytest

from slosh_bringup.nodes import NODES, node_command
from slosh_bringup.pour import build_parser


def test_node_command_uses_overrides_and_ros_args() -> None:
    plant = NODES[0]
    assert node_command(plant, ['-p', 'a:=1'], override="python -c 'x'") == [
        'python', '-c', 'x', '--ros-args', '-p', 'a:=1']
    assert node_command(plant, [], use_ros2cli=True)[1:] == [
        'run', 'slosh_plant_sim', 'plant_sim', '--ros-args']
    assert node_command(plant, [], use_ros2cli=False)[0].endswith('slosh-plant-sim')


def test_parser_defaults_and_modes() -> None:
    args = build_parser().parse_args([])
    assert (args.clock_mode, args.seed, args.hold_time, args.gains) == ('lockstep', 1, 3.0,
                                                                        None)
    assert build_parser().parse_args(['--realtime']).clock_mode == 'realtime'
    with pytest.raises(SystemExit):
        build_parser().parse_args(['--realtime', '--lockstep'])
