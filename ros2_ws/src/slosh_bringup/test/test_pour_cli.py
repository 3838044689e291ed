"""Unit tests of the pour's ROS-free parts: the node commands and the command line."""

from __future__ import annotations

import copy
import pickle
import signal

import pytest

from slosh_bringup.nodes import NODES, node_command
from slosh_bringup.pour import Interrupted, Pour, build_parser
from slosh_controller.parameters import REALTIME_PRIORITY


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


def test_lockstep_gives_the_controller_the_stall_timeout_realtime_fifo() -> None:
    def controller_args(*argv: str) -> list[str]:
        return Pour(build_parser().parse_args(list(argv)))._controller_args()
    assert controller_args() == ['-p', 'state_timeout:=20.0']
    assert controller_args('--stall-timeout', '300') == ['-p', 'state_timeout:=60.0']
    fifo = ['-p', f'realtime_priority:={REALTIME_PRIORITY}']
    assert controller_args('--realtime') == fifo
    assert controller_args('--realtime', '--load-cell') == [*fifo, '-p',
                                                            'volume_feedback:=load_cell']


def test_the_commanded_volume_of_phase_two() -> None:
    from slosh_bringup.pour import commanded_volume
    from slosh_model.description import load_config
    system = load_config().system
    contents = system.R * system.tank_depth * system.h_s

    def volume(*argv: str):
        return commanded_volume(build_parser().parse_args(list(argv)), system)
    assert volume() == pytest.approx(0.2 * contents)  # the default pours 20 %
    assert volume('--fraction', '0.4') == pytest.approx(0.4 * contents)
    assert volume('--volume', '5e-4') == 5e-4
    assert volume('--no-outpour') is None
    for bad in ('--fraction=0', '--fraction=1', '--fraction=nan', '--volume=0',
                '--volume=-1e-4', f'--volume={contents}', '--volume=inf'):
        with pytest.raises(ValueError, match=bad.partition('=')[0]):
            volume(bad)
    with pytest.raises(SystemExit):
        build_parser().parse_args(['--volume', '1e-4', '--fraction', '0.1'])
    with pytest.raises(SystemExit):
        build_parser().parse_args(['--no-outpour', '--fraction', '0.1'])


def test_a_bad_volume_is_refused_before_anything_starts(capsys) -> None:
    from slosh_bringup.pour import main
    with pytest.raises(SystemExit) as exit_info:
        main(['--volume', '1.0'])
    assert exit_info.value.code == 2
    assert '--volume must lie in (0, 0.002744) m^3' in capsys.readouterr().err


@pytest.mark.parametrize('number', [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_survives_a_copy_and_a_pickle_with_its_signal(number):
    # Rebuilt from its arguments it used to take the signal's name for its number and raise
    # ValueError ("'SIGTERM' is not a valid Signals"): the message with which a pour stopped
    # early by SIGTERM once ended with exit 2 instead of 128 + 15.
    interrupt = Interrupted(number)
    for rebuilt in (copy.copy(interrupt), pickle.loads(pickle.dumps(interrupt)),
                    type(interrupt)(*interrupt.args)):
        assert isinstance(rebuilt, Interrupted) and rebuilt.signum == number
        assert str(rebuilt) == signal.Signals(number).name
