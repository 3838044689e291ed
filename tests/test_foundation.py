"""Tests of the foundation: domain isolation, process handling, the CMake fix, slosh_msgs."""

from __future__ import annotations

import glob
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from slosh_common.processes import (
    ManagedProcess,
    ProcessGroup,
    allocate_domain_id,
    cleanup_fastdds_shm,
    group_members,
    release_domain_id,
)
from slosh_testing.processes import worker_domain_range

PROBE_TOPIC = '/slosh_isolation_probe'

TALKER = textwrap.dedent(
    f"""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node('slosh_isolation_talker')
    pub = node.create_publisher(String, '{PROBE_TOPIC}', 10)
    node.create_timer(0.05, lambda: pub.publish(String(data='hello')))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print('ready', flush=True)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # a SIGINT: rclpy 7.1 reports it either way
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    """
)


# --------------------------------------------------------------------------------------------
# (a) isolation between domains
# --------------------------------------------------------------------------------------------
@pytest.mark.ros
def test_other_domain_does_not_see_talker(launch, ros_node, ros_domain, wait_for):
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    other_domain = allocate_domain_id()
    try:
        talker = launch('python', '-c', TALKER, name='talker')
        same = ros_node('listener_same_domain')
        other = ros_node('listener_other_domain', domain_id=other_domain)
        received: list[str] = []
        same.create_subscription(String, PROBE_TOPIC, lambda m: received.append(m.data), 10)
        other.create_subscription(String, PROBE_TOPIC, lambda m: received.append('LEAK'), 10)
        executors = []
        for node in (same, other):
            executor = SingleThreadedExecutor(context=node.context)
            executor.add_node(node)
            executors.append(executor)

        def spin() -> None:
            for executor in executors:
                executor.spin_once(timeout_sec=0.02)

        def seen_by(node) -> bool:
            # Both listeners subscribe themselves: look for the talker's publisher and node.
            return (node.count_publishers(PROBE_TOPIC) > 0
                    or 'slosh_isolation_talker' in node.get_node_names())

        def same_domain_sees_it() -> bool:
            spin()
            return seen_by(same) and 'hello' in received

        wait_for(same_domain_sees_it, 15.0, f'the talker in domain {ros_domain} to be seen')
        assert talker.running()
        # Discovery took place in the talker's domain; give the other domain as long again
        # (at least 1.5 s) and assert that it never saw anything.
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:
            spin()
            assert not seen_by(other), f'domain {other_domain} saw the talker of {ros_domain}'
        assert 'LEAK' not in received
        for executor in executors:
            executor.shutdown(timeout_sec=1.0)
    finally:
        release_domain_id(other_domain)


# --------------------------------------------------------------------------------------------
# (b) process groups
# --------------------------------------------------------------------------------------------
def test_stop_removes_whole_group_and_escalates(tmp_path):
    # A leader that ignores SIGINT and SIGTERM, with two children (one ignores SIGINT too):
    # stop() must escalate to SIGKILL and leave no process of the group.
    script = "trap '' INT TERM; (trap '' INT; sleep 60) & sleep 60 & wait; wait"
    process = ManagedProcess(['bash', '-c', script], log_path=tmp_path / 'sh.log').start()
    assert os.getpgid(process.pid) == process.pid
    # Wait until both children exist.
    deadline = time.monotonic() + 5
    while len(group_members(process.pgid)) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    members = group_members(process.pgid)
    assert len(members) >= 3, members
    # Killed, not waited for: the 60 s sleeps would end in exit status 0.
    code = process.stop(timeout=0.3)
    assert code == -signal.SIGKILL
    assert group_members(process.pgid) == []
    for pid in members:
        assert not Path(f'/proc/{pid}').exists() or _is_zombie(pid)


def _is_zombie(pid: int) -> bool:
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return True
    return text[text.rfind(')') + 2] in 'ZX'


def test_process_group_stops_on_exit_with_sigint(tmp_path):
    with ProcessGroup(log_dir=tmp_path) as group:
        first = group.start([sys.executable, '-c', 'import time; print("up", flush=True); '
                             'time.sleep(60)'], name='sleeper')
        second = group.start(['sleep', '60'], name='sleeper')
        assert second.name == 'sleeper-2'
        deadline = time.monotonic() + 10
        while 'up' not in first.log_text() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert 'up' in first.log_text()
    assert group.alive() == []
    # SIGINT was enough (an uncaught KeyboardInterrupt also ends python by SIGINT).
    assert first.returncode == -signal.SIGINT
    assert second.returncode == -signal.SIGINT


@pytest.mark.ros
def test_ros_process_stops_on_sigint(launch, wait_for):
    talker = launch('python', '-c', TALKER, name='talker')
    wait_for(lambda: 'ready' in talker.log_text(), 15.0, 'the talker to print ready')
    # Status 0 is SIGINT's own doing: stop() sends SIGTERM only after the timeout.
    code = talker.stop(timeout=30.0)
    assert code == 0, talker.log_text()
    assert not talker.group_alive()


def test_parallel_workers_get_disjoint_domain_ranges(monkeypatch):
    monkeypatch.setenv('SLOSH_DOMAIN_RANGE', '40-49')
    shares = [worker_domain_range(worker, 3) for worker in range(3)]
    assert [list(share) for share in shares] == [[40, 41, 42], [43, 44, 45], [46, 47, 48]]
    with pytest.raises(ValueError, match='cannot be shared'):
        worker_domain_range(0, 11)


def test_allocate_domain_id_is_unique_across_processes():
    mine = allocate_domain_id()
    try:
        code = (
            'from slosh_common.processes import allocate_domain_id; '
            'print(allocate_domain_id())'
        )
        theirs = int(subprocess.run([sys.executable, '-c', code], check=True,
                                    capture_output=True, text=True).stdout.split()[-1])
        assert theirs != mine
        # Released when that process exited: it is available again to us.
        again = allocate_domain_id([theirs])
        assert again == theirs
        release_domain_id(again)
    finally:
        release_domain_id(mine)


def test_cleanup_fastdds_shm_only_removes_our_unused_files(tmp_path):
    ours, foreign = 45, 46
    port = 7400 + 250 * ours + 10
    start = time.time() - 1
    files = {
        'port': tmp_path / f'fastrtps_port{port}',
        'port_el': tmp_path / f'fastrtps_port{port}_el',
        'foreign': tmp_path / f'fastrtps_port{7400 + 250 * foreign + 10}',
        'held': tmp_path / f'fastrtps_port{port + 2}',
        'segment': tmp_path / 'fastrtps_5f3a9c0e11223344',
        'unrelated': tmp_path / 'something_else',
    }
    for path in files.values():
        path.write_bytes(b'x')
    with open(files['held'], 'rb'):
        removed = cleanup_fastdds_shm([ours], since=start, shm_dir=tmp_path, min_age=0.0)
    assert set(removed) >= {files['port'], files['port_el'], files['segment']}
    assert files['foreign'].exists()
    assert files['held'].exists()
    assert files['unrelated'].exists()
    # Without `since`, segment files are never touched.
    files['segment'].write_bytes(b'x')
    # (The formerly held port file, closed now, goes this time.)
    assert cleanup_fastdds_shm([ours], since=None, shm_dir=tmp_path) == [files['held']]
    assert files['segment'].exists()


def test_wait_for_fails_naming_what(wait_for):
    # It polls until its timeout has passed (a lower bound holds on any load), then fails.
    polls = []
    started = time.monotonic()
    with pytest.raises(pytest.fail.Exception, match='the impossible to happen'):
        wait_for(lambda: polls.append(time.monotonic()), 0.2, 'the impossible to happen')
    assert time.monotonic() - started >= 0.2 and len(polls) > 1
    assert wait_for(lambda: 42, 1.0, 'a value') == 42


# --------------------------------------------------------------------------------------------
# (c) the CMake exports of the wheels
# --------------------------------------------------------------------------------------------
def test_cmake_exports_have_no_opt_python():
    prefix = os.environ.get('VIRTUAL_ENV') or sys.prefix
    exports = glob.glob(os.path.join(prefix, 'share', '*', 'cmake', '*Export.cmake'))
    assert exports, f'no CMake exports under {prefix}/share'
    stale = [p for p in exports if '/opt/python' in Path(p).read_text()]
    assert stale == []
    import sysconfig

    import numpy

    py_export = [p for p in exports if 'rosidl_generator_py' in p]
    assert py_export
    text = Path(py_export[0]).read_text()
    assert sysconfig.get_paths()['include'] in text
    assert numpy.get_include() in text


# --------------------------------------------------------------------------------------------
# (d) slosh_msgs follows the interface contract
# --------------------------------------------------------------------------------------------
# Field lists of docs/INTERFACES.md, verbatim; `+` marks the fields this project adds.
CONTRACT = {
    'msg/LiquidState': """
        std_msgs/Header header
        float64 liquid_angle
        float64 liquid_rate
        float64 eta
        float64 eta_margin
        float64 tank_margin
        bool spilling
        uint32 spill_episodes
        float64 spill_duration
        float64 volume
        float64 head
        float64 outflow_rate
        float64 poured_volume
    """,
    'msg/ControllerStatus': """
        uint8 IDLE=0
        uint8 FORWARD=1
        uint8 BACKWARD=2
        + uint8 POUR=3
        std_msgs/Header header
        uint8 phase
        float64 phase_time
        float64 tank_reference
        float64[3] tracking_error
        float64 p_term
        float64 i_term
        float64 d_term
        float64[3] generalized_force
        float64[3] effort
        bool[3] saturated
        bool state_stale
        + uint32 rejected_states
    """,
    'msg/ConstraintReport': """
        bool feasible
        float64 settling_time
        float64 max_abs_eta
        float64 max_abs_tank_angle
        float64[3] max_abs_generalized_force
        float64 max_abs_imag
        float64 slowest_real_part
        + float64 eta_margin
        + float64 tank_margin
        + float64[3] torque_margin
        + string violations
    """,
    'msg/TuneProgress': """
        uint32 evaluations
        uint32 feasible_evaluations
        float64 best_settling_time
        float64[3] best_f
        float64[3] box_lower
        float64[3] box_upper
        float64 elapsed
    """,
    'srv/ResetPlant.Request': """
        float64[] q
        float64[] q_dot
        + float64[] volume
    """,
    'srv/ResetPlant.Response': """
        bool success
        string message
    """,
    'srv/TunePID.Request': """
        uint32 seed
        uint32 max_evaluations
        float64 time_budget
        float64[] lower_bounds
        float64[] upper_bounds
        float64[] operating_point
        float64[] max_imag
        float64[] torque_limits
        string linear_model
        bool skip_nonlinear_verification
        bool strict
        string apply_to
        + float64[] volume
        + float64[] backward_start_angle
    """,
    'srv/TunePID.Response': """
        bool success
        string message
        float64 p
        float64 i
        float64 d
        ConstraintReport linear
        ConstraintReport nonlinear_forward
        ConstraintReport nonlinear_backward
        ConstraintReport paper_linear
        ConstraintReport paper_nonlinear_forward
        ConstraintReport paper_nonlinear_backward
        uint32 evaluations
        uint32 feasible_evaluations
        float64 elapsed
        bool applied
        string apply_message
        + float64 f1
        + float64 f2
        + float64 f3
    """,
    'action/Tilt.Goal': """
        uint8 FORWARD=1
        uint8 BACKWARD=2
        uint8 direction
        float64[] target_angle
        float64[] grasp_start
        float64[] grasp_end
        float64 duration
        float64 timeout
    """,
    'action/Tilt.Result': """
        bool success
        string message
        float64 max_abs_tank_angle
        float64[3] max_abs_generalized_force
        bool torque_limits_held
        float64 final_tank_error
        float64 settle_time
    """,
    'action/Tilt.Feedback': """
        float64 phase_time
        float64 tank_angle
        float64 tank_error
        float64[3] max_abs_generalized_force
    """,
    'action/Pour.Goal': """
        float64 volume
        float64 flow_rate
        float64 timeout
    """,
    'action/Pour.Result': """
        bool success
        string message
        float64 estimated_poured_volume
        float64 duration
    """,
    'action/Pour.Feedback': """
        float64 estimated_poured_volume
        float64 estimated_flow_rate
        float64 tank_angle
    """,
}

_PRIMITIVES = {'float64': 'double', 'bool': 'boolean'}


def _idl_type(msg_type: str) -> str:
    """Return the rosidl Python type string of a .msg field type."""
    match = re.fullmatch(r'([\w/]+?)(\[(\d*)\])?', msg_type)
    assert match, msg_type
    base, array, size = match.groups()
    base = _PRIMITIVES.get(base, base)
    if base[0].isupper():
        base = f'slosh_msgs/{base}'
    if array is None:
        return base
    return f'{base}[{size}]' if size else f'sequence<{base}>'


@pytest.mark.parametrize(('key', 'text'), list(CONTRACT.items()), ids=list(CONTRACT))
def test_interface_matches_contract(key, text):
    import importlib

    kind, _, rest = key.partition('/')
    name, _, part = rest.partition('.')
    cls = getattr(importlib.import_module(f'slosh_msgs.{kind}'), name)
    if part:
        cls = getattr(cls, part)
    fields, constants = [], {}
    for line in textwrap.dedent(text).split('\n'):
        line = line.strip().removeprefix('+ ')
        if not line:
            continue
        field_type, field_name = line.split()
        if '=' in field_name:
            const, value = field_name.split('=')
            constants[const] = int(value)
        else:
            fields.append((field_name, _idl_type(field_type)))
    actual = cls.get_fields_and_field_types()
    # Every contract (and added) field exists with its type, in this order; more may follow.
    assert [n for n in actual if n in dict(fields)] == [n for n, _ in fields]
    for field_name, field_type in fields:
        assert actual[field_name] == field_type, (key, field_name)
    for const, value in constants.items():
        assert getattr(cls, const) == value
    cls()  # default-constructible
