"""Isolation of the slosh nodes: other ROS domains, and what SROS2 does with these wheels.

- A plant in domain A and a controller in domain B never meet: the plant gets no command,
  the controller no state, and a test node in A sees only A's nodes (the generic
  talker/listener case is ``tests/test_foundation.py``'s; this one is about our nodes).
- The README's "Security (SROS2)" section says that the PyPI wheels' Fast DDS is built
  without the security plugins: with ``ROS_SECURITY_ENABLE=true`` and the ``Enforce`` strategy
  node creation fails, with ``Permissive`` and no enclave a node starts unsecured. The last
  tests check that this stays true, so that the README does.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from slosh_common.processes import allocate_domain_id, release_domain_id
from slosh_msgs.msg import ControllerStatus
from slosh_testing.spin import spin_until

STARTUP = 60.0  # s (wall): start-up to discovery on a loaded 2-core machine
# s: how long both sides are watched once each has discovered its own domain. Discovery on
# loopback takes 0.3-0.7 s; a leak would show within a few announcement periods.
OBSERVE = 3.0


class Side:
    """A test node in one domain that records the slosh topics it can see."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.states: list[JointState] = []
        self.commands: list[list[float]] = []
        self.status: list[ControllerStatus] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        node.create_subscription(JointState, '/joint_states', self.states.append, reliable)
        node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                                 lambda m: self.commands.append(list(m.data)), best_effort)
        node.create_subscription(ControllerStatus, '/slosh_controller/status',
                                 self.status.append, reliable)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.diagnostics[status.hardware_id] = {kv.key: kv.value for kv in status.values}

    def nodes(self) -> set[str]:
        """Return the node names this side's graph lists."""
        return {name for name, _ in self.node.get_node_names_and_namespaces()}


def spin_sides(sides: list[Side], predicate: Callable[[], Any], timeout: float,
               what: str) -> Any:
    """Spin every side until ``predicate()`` is truthy; fail naming ``what``."""
    return spin_until([side.executor for side in sides], predicate, timeout, what)


@pytest.mark.ros
def test_plant_and_controller_in_other_domains_neither_see_nor_command(launch, ros_node):
    # Two fresh domains: nothing of an earlier test (a killed node lingers in the graph of
    # its domain until its lease expires) can show up in either.
    domain_a, domain_b = allocate_domain_id(), allocate_domain_id()
    try:
        plant = launch('slosh-plant-sim', name='plant', env={'ROS_DOMAIN_ID': str(domain_a)},
                       ros_args=['-p', 'clock_mode:=lockstep'])
        controller = launch('slosh-controller', name='controller',
                            env={'ROS_DOMAIN_ID': str(domain_b)},
                            ros_args=['-p', 'autostart:=true'])
        a = Side(ros_node('isolation_a', domain_id=domain_a))
        b = Side(ros_node('isolation_b', domain_id=domain_b))
        sides = [a, b]
        # Each side sees its own node first (the positive control).
        spin_sides(sides, lambda: a.states and 'slosh_plant_sim' in a.diagnostics
                   and b.status and 'slosh_controller' in b.diagnostics, STARTUP,
                   'the plant in domain A and the controller in domain B to be seen')
        deadline = time.monotonic() + OBSERVE
        spin_sides(sides, lambda: time.monotonic() > deadline, OBSERVE + 1.0, 'the watch')
        assert plant.running(), plant.log_text()
        assert controller.running(), controller.log_text()

        # The plant got no command: it waits at its first state (lockstep republishes it).
        plant_diagnostics = a.diagnostics['slosh_plant_sim']
        assert plant_diagnostics['accepted_commands'] == '0', plant_diagnostics
        assert plant_diagnostics['steps'] == '0', plant_diagnostics
        assert int(plant_diagnostics['lockstep_republishes']) > 0, plant_diagnostics
        assert {(s.header.stamp.sec, s.header.stamp.nanosec) for s in a.states} == {(0, 0)}
        assert not a.commands and not a.status, 'domain A saw the controller'
        # The controller got no state: stale all along, nothing computed, nothing skipped.
        controller_diagnostics = b.diagnostics['slosh_controller']
        assert controller_diagnostics['cycles'] == '0', controller_diagnostics
        assert controller_diagnostics['rejected_states'] == '0', controller_diagnostics
        assert all(s.state_stale for s in b.status)
        assert not b.states and not b.commands, 'domain B saw the plant'
        assert 'slosh_plant_sim' not in b.diagnostics
        assert 'slosh_controller' not in a.diagnostics
        # Each graph lists its own domain's nodes only.
        assert a.nodes() == {'slosh_plant_sim', 'isolation_a'}, a.nodes()
        assert b.nodes() == {'slosh_controller', 'isolation_b'}, b.nodes()
        print(f"\nisolation: plant in domain {domain_a} "
              f"({plant_diagnostics['lockstep_republishes']} republishes, 0 commands), "
              f'controller in domain {domain_b} (0 states, {len(b.status)} stale statuses), '
              f'watched {OBSERVE:g} s after discovery')
    finally:
        release_domain_id(domain_a)
        release_domain_id(domain_b)


# --------------------------------------------------------------------------------------------
# SROS2 with the PyPI wheels (see README, "Security (SROS2)")
# --------------------------------------------------------------------------------------------
NO_SECURITY = ("This Fast DDS version doesn't have the security libraries\n"
               'Please compile Fast DDS using the -DSECURITY=ON CMake option')
ENCLAVE_FILES = ('identity_ca.cert.pem', 'cert.pem', 'key.pem', 'permissions_ca.cert.pem',
                 'governance.p7s', 'permissions.p7s')
MAKE_NODE = textwrap.dedent(
    """
    import rclpy
    rclpy.init(args=['sros2_probe', '--ros-args', '--enclave', '/x'])
    try:
        node = rclpy.create_node('sros2_probe')
    except Exception as error:
        print('NODE FAILED:', error, flush=True)
        raise SystemExit(3)
    print('NODE CREATED', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    """
)


def make_node_with_security(ros_env: dict[str, str], keystore: Path,
                            strategy: str) -> subprocess.CompletedProcess[str]:
    """Create a node in a subprocess with SROS2 enabled; return the finished process."""
    env = dict(ros_env, ROS_SECURITY_ENABLE='true', ROS_SECURITY_STRATEGY=strategy,
               ROS_SECURITY_KEYSTORE=str(keystore))
    return subprocess.run([sys.executable, '-c', MAKE_NODE], env=env, capture_output=True,
                          text=True, timeout=60, stdin=subprocess.DEVNULL)


@pytest.mark.ros
def test_wheels_have_no_dds_security_enforce_fails(ros_env, tmp_path):
    enclave = tmp_path / 'keystore' / 'enclaves' / 'x'
    enclave.mkdir(parents=True)
    for name in ENCLAVE_FILES:  # placeholders: rcl only checks that the files exist
        (enclave / name).write_text('placeholder\n')
    done = make_node_with_security(ros_env, tmp_path / 'keystore', 'Enforce')
    output = done.stdout + done.stderr
    assert done.returncode == 3, output
    assert 'NODE FAILED' in output and NO_SECURITY in output, output
    # No enclave directory at all: rcl refuses already at init.
    done = make_node_with_security(ros_env, tmp_path / 'no_keystore', 'Enforce')
    output = done.stdout + done.stderr
    assert done.returncode != 0 and 'NODE CREATED' not in output, output
    assert "SECURITY ERROR: directory '" in output and "' does not exist" in output, output


@pytest.mark.ros
def test_wheels_permissive_without_enclave_start_unsecured(ros_env, tmp_path):
    done = make_node_with_security(ros_env, tmp_path / 'no_keystore', 'Permissive')
    output = done.stdout + done.stderr
    assert done.returncode == 0 and 'NODE CREATED' in output, output
