"""`slosh-model from-urdf` on stock URDFs (example-robot-data): a UR5 and a Panda with a tank.

Each robot gets a tank link on its flange (a fixed joint and a link with an <inertial>, added
to the URDF text here). The tool locks every joint outside the planar sub-chain; the reference
is Pinocchio's FULL model with those joints held at their lock angles: its mass matrix and
gravity restricted to the three joints, mapped by the written joint map, must be the
description's D and G (slosh_model.dynamics, the pendulum's mass set to zero as the URDF has
no liquid), and the grasp point and the tank's centre of mass must be where the model puts
them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib.metadata import files
from pathlib import Path

import numpy as np
import pinocchio as pin  # pinned (requirements/): an ImportError fails the suite, never skips
import pytest
import yaml

from slosh_model.cli import main
from slosh_model.description import load_description
from slosh_model.dynamics import gravity_vector, mass_matrix
from slosh_model.joint_space import generalized_arm_tank
from slosh_model.kinematics import grasp_point

TOLERANCE = 1e-9

TANK_TEMPLATE = {
    'table1': {'R': 0.08, 'h_t': 0.1, 'h_s': 0.03, 'l_t': 0.02, 'c': 0.5, 'g': 9.81,
               'tank_depth': 0.08, 'liquid_density': 1000.0},
}
"""A partial template: a small tank's interior and liquid only (m_p = 0.192 kg)."""

TANK_LINK = """
  <joint name="tank_mount" type="fixed">
    <parent link="{parent}"/>
    <child link="tank"/>
    <origin xyz="{xyz}" rpy="{rpy}"/>
  </joint>
  <link name="tank">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="4e-4" ixy="0" ixz="0" iyy="4e-4" iyz="0" izz="3e-4"/>
    </inertial>
  </link>
</robot>"""
"""A 0.3 kg tank, its frame z up when mounted upside of the flange frame, CM 0.05 m below."""


@dataclass(frozen=True)
class Robot:
    """A stock URDF, the tank's mount, the planar sub-chain and the locks."""

    urdf: str
    parent: str
    xyz: str
    rpy: str
    joints: tuple[str, str, str]
    locks: dict[str, float]
    efforts: tuple[float, float, float]
    grasp_path: tuple[float, float, float, float]
    links_on_axis: bool = True
    """False: the links' centres of mass lie off the link axes in the plane (table1.dc1, dc2
    are not 0)."""


UR5 = Robot(urdf='ur5_robot.urdf', parent='ee_link', xyz='0.02 0 0', rpy='3.141592653589793 0 0',
            joints=('shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint'),
            locks={'shoulder_pan_joint': 0.4, 'wrist_2_joint': 0.0, 'wrist_3_joint': 0.0},
            efforts=(150.0, 150.0, 28.0), grasp_path=(0.4, 0.2, 0.55, 0.3))
"""shoulder_pan at 0.4 rad turns the tilting plane off the base's x-z plane."""

PANDA = Robot(urdf='panda.urdf', parent='panda_hand', xyz='0 0 0.1', rpy='3.141592653589793 0 0',
              joints=('panda_joint2', 'panda_joint4', 'panda_joint6'),
              locks={'panda_joint1': 0.0, 'panda_joint3': 0.0, 'panda_joint5': 0.0,
                     'panda_joint7': math.pi / 4, 'panda_finger_joint1': 0.02,
                     'panda_finger_joint2': 0.02},
              efforts=(87.0, 87.0, 12.0), grasp_path=(0.3, 0.3, 0.45, 0.35),
              links_on_axis=False)
"""Joints 1, 3, 5 at zero keep 2, 4, 6 parallel and horizontal."""


def stock_urdf(name: str) -> Path:
    """Path of a URDF that the example-robot-data wheel installs."""
    return Path(next(file.locate() for file in files('example-robot-data')
                     if file.name == name))


def with_tank(robot: Robot, tmp_path: Path) -> Path:
    """The robot's URDF with the tank link added on its flange."""
    text = stock_urdf(robot.urdf).read_text(encoding='utf-8')
    assert text.rstrip().endswith('</robot>')
    text = text.rstrip()[:-len('</robot>')] + TANK_LINK.format(parent=robot.parent,
                                                               xyz=robot.xyz, rpy=robot.rpy)
    path = tmp_path / f'tank_{robot.urdf}'
    path.write_text(text, encoding='utf-8')
    return path


def from_urdf(robot: Robot, urdf: Path, tmp_path: Path, *extra: str) -> tuple[int, Path]:
    """Run the tool with the robot's joints and locks and the partial template."""
    template = tmp_path / 'tank.yaml'
    template.write_text(yaml.safe_dump(TANK_TEMPLATE), encoding='utf-8')
    out = tmp_path / 'robot.yaml'
    locks = [option for name, angle in robot.locks.items()
             for option in ('--lock', f'{name}={angle!r}')]
    code = main(['from-urdf', str(urdf), '--joints', *robot.joints, *locks,
                 '--template', str(template), *extra, '-o', str(out)])
    return code, out


class FullModel:
    """Pinocchio's model of the whole URDF, the locked joints at their angles."""

    def __init__(self, urdf: Path, robot: Robot) -> None:
        """Build the model and its configuration at the locks."""
        self.model = pin.buildModelFromUrdf(str(urdf))
        self.data = self.model.createData()
        self.q_locked = pin.neutral(self.model)
        for name, angle in robot.locks.items():
            self.q_locked[self._index_q(name)] = angle
        self.rows = [self.model.joints[self.model.getJointId(name)].idx_v
                     for name in robot.joints]
        self.q_rows = [self._index_q(name) for name in robot.joints]
        self.ids = [self.model.getJointId(name) for name in robot.joints]

    def _index_q(self, name: str) -> int:
        joint = self.model.joints[self.model.getJointId(name)]
        assert joint.nq == 1
        return joint.idx_q

    def configuration(self, robot_angles: np.ndarray) -> np.ndarray:
        """The full configuration with the three joints at ``robot_angles``."""
        q = self.q_locked.copy()
        q[self.q_rows] = robot_angles
        return q

    def mass_and_gravity(self, robot_angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return crba's mass matrix and the generalized gravity, the three joints' rows."""
        q = self.configuration(robot_angles)
        inertia = np.triu(pin.crba(self.model, self.data, q))
        inertia = inertia + np.triu(inertia, 1).T
        gravity = pin.computeGeneralizedGravity(self.model, self.data, q)
        return inertia[np.ix_(self.rows, self.rows)], gravity[self.rows].copy()

    def points(self, robot_angles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World positions of J1, J3 and the centre of mass of everything J3 carries."""
        pin.forwardKinematics(self.model, self.data, self.configuration(robot_angles))
        carried = self.model.subtrees[self.ids[2]]
        masses = [self.model.inertias[joint].mass for joint in carried]
        centres = [self.data.oMi[joint].act(self.model.inertias[joint].lever)
                   for joint in carried]
        return (self.data.oMi[self.ids[0]].translation.copy(),
                self.data.oMi[self.ids[2]].translation.copy(),
                np.average(centres, axis=0, weights=masses))


def generalized(description, robot_angles: np.ndarray) -> np.ndarray:
    """Return q = (q1, q2, q_t, 0) of the robot's joint angles, through the written joint map."""
    theta, _ = description.config.joint_map.to_model(robot_angles, np.zeros(3))
    return np.append(generalized_arm_tank(theta), 0.0)


@pytest.fixture(params=[UR5, PANDA], ids=['ur5', 'panda'])
def robot(request) -> Robot:
    """Each stock robot."""
    return request.param


@pytest.fixture
def written(robot, tmp_path):
    """The robot with its tank, the tool's description of it, and the full model."""
    urdf = with_tank(robot, tmp_path)
    code, out = from_urdf(robot, urdf, tmp_path, '--grasp-path',
                          *map(str, robot.grasp_path))
    assert code == 0
    return load_description(out), FullModel(urdf, robot)


def test_dynamics_match_the_full_model(written, robot, rng):
    """D and G of the description are Pinocchio's full model's, through the joint map.

    Kinetic energy and virtual work: with robot angles r = S (theta - offset), S = diag(sign),
    and theta = A3 q (the joint space), D = A3^T S M S A3 and G = A3^T S g, whole. The Panda's
    links carry their centres of mass ~3 cm off the link axes: the closed form holds them
    (table1.dc1, dc2; docs/DYNAMICS.md), the UR5's lie on the axes (dc = 0).
    """
    description, full = written
    system = description.config.system.replace(m_p=0.0)
    assert (system.dc1 == system.dc2 == 0.0) is robot.links_on_axis
    if not robot.links_on_axis:
        assert min(abs(system.dc1), abs(system.dc2)) > 0.01  # the test sees the offsets
    signs = np.diag(description.config.joint_map.signs)
    joint_space = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, -1.0, 1.0]])
    mapping = signs @ joint_space
    for robot_angles in rng.uniform(-math.pi, math.pi, (25, 3)):
        inertia, gravity = full.mass_and_gravity(robot_angles)
        q = generalized(description, robot_angles)
        np.testing.assert_allclose(mass_matrix(q, system)[:3, :3],
                                   mapping.T @ inertia @ mapping, rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(gravity_vector(q, system)[:3], mapping.T @ gravity,
                                   rtol=0, atol=TOLERANCE)


def test_what_was_not_derived_is_named(robot, tmp_path, capsys):
    """The template's values are named; the Panda's off-axis link CMs are not: they are held."""
    code, _ = from_urdf(robot, with_tank(robot, tmp_path), tmp_path, '--grasp-path',
                        *map(str, robot.grasp_path))
    assert code == 0
    error = capsys.readouterr().err
    assert ('slosh-model: warning: from the template or the packaged description, not the '
            'URDF: table1.l_t, table1.R, table1.h_t, table1.h_s') in error
    for key in ('lc1', 'lc2', 'dc1', 'dc2'):
        assert f'slosh-model: warning: table1.{key}' not in error


def test_joint_map_puts_the_grasp_point_and_the_tank_where_the_robot_has_them(written, rng):
    """Grasp point (J3) and the tank body's CM: the model's in the tilting plane = the robot's.

    The plane's x is the horizontal direction of the base's x axis after the locked proximal
    joint (UR5: turned by shoulder_pan; Panda: joint 1 at zero), y is up, origin at J1.
    """
    description, full = written
    config = description.config
    system = config.system
    turn = full.q_locked[full.model.joints[1].idx_q]  # the first joint turns about the vertical
    x = np.array([math.cos(turn), math.sin(turn), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    for robot_angles in rng.uniform(-math.pi, math.pi, (25, 3)):
        shoulder, wrist, centre = full.points(robot_angles)
        q = generalized(description, robot_angles)
        model_grasp = grasp_point(q[0], q[1], system)
        np.testing.assert_allclose(model_grasp, [(wrist - shoulder) @ x, (wrist - shoulder) @ up],
                                   rtol=0, atol=TOLERANCE)
        hanging = (system.l_t + system.l_ct) * np.array([math.sin(q[2]), -math.cos(q[2])])
        np.testing.assert_allclose(model_grasp + hanging,
                                   [(centre - shoulder) @ x, (centre - shoulder) @ up],
                                   rtol=0, atol=TOLERANCE)


def test_motor_limits_and_the_grasp_path_are_the_robots(written, robot):
    """design.motor_limits = the URDF efforts; Section IV starts on --grasp-path, elbow up."""
    description, _ = written
    config = description.config
    assert config.design.motor_limits == robot.efforts
    assert 'design.motor_limits' not in description.derived
    assert config.grasp_path.start == robot.grasp_path[:2]
    assert config.grasp_path.end == robot.grasp_path[2:]
    q1, q2 = config.initial_values.section_iv_q[:2]
    assert q2 < 0.0
    np.testing.assert_allclose(grasp_point(q1, q2, config.system), robot.grasp_path[:2],
                               rtol=0, atol=1e-12)
    assert config.joint_map.names == robot.joints
    # The partial template's derivable keys are derived for this tank and robot: the u limits
    # by the motion rule within the URDF's motors (tau = (u1 + u3, u2 + u3, u3)), the mode
    # bound from the liquid.
    assert {'table1.m_p', 'table1.l_p', 'design.critical_angle', 'design.torque_limits',
            'design.max_imag'} <= set(description.derived)
    assert config.system.m_p == pytest.approx(1000.0 * 0.08 * 0.08 * 0.03, rel=1e-12)
    assert config.design.motor_limits == robot.efforts
    u1, u2, u3 = config.design.torque_limits
    assert max(u1 + u3 - robot.efforts[0], u2 + u3 - robot.efforts[1],
               u3 - robot.efforts[2]) <= 1e-9 * max(robot.efforts)
    assert config.design.max_imag > math.sqrt(config.system.g / config.system.l_p)


def test_the_reduced_bodies_are_the_merged_subtrees(robot, tmp_path):
    """The tank body is everything J3 carries: its mass is the subtree's, wrist and tank."""
    urdf = with_tank(robot, tmp_path)
    code, out = from_urdf(robot, urdf, tmp_path, '--grasp-path', *map(str, robot.grasp_path))
    assert code == 0
    system = load_description(out).config.system
    full = FullModel(urdf, robot)
    subtree = full.model.subtrees[full.ids[2]]
    assert system.m_t == pytest.approx(sum(full.model.inertias[j].mass for j in subtree),
                                       abs=1e-12)
    assert system.m_t > 0.3  # the tank and the wrist links


def test_an_unlisted_unlocked_joint_is_refused_by_name(tmp_path, capsys):
    """Leaving wrist_3_joint out of --lock: exit 2, its name, nothing written."""
    robot = Robot(**{**UR5.__dict__, 'locks': {'shoulder_pan_joint': 0.0,
                                               'wrist_2_joint': 0.0}})
    code, out = from_urdf(robot, with_tank(robot, tmp_path), tmp_path)
    assert code == 2
    assert not out.exists()
    assert capsys.readouterr().err.startswith(
        'slosh-model: error: --lock: movable joint(s) wrist_3_joint neither in --joints nor '
        'locked')


def test_an_unreachable_grasp_path_is_refused_with_the_reach(tmp_path, capsys):
    """A path past l1 + l2: exit 2, the UR5's reach (|l1 - l2|, l1 + l2) in the message."""
    code, out = from_urdf(UR5, with_tank(UR5, tmp_path), tmp_path,
                          '--grasp-path', '0.5', '0.2', '0.9', '0.2')
    assert code == 2
    assert not out.exists()
    error = capsys.readouterr().err
    assert 'grasp_path: unreachable' in error
    assert f'reaches only ({0.425 - 0.39225:g}, {0.425 + 0.39225:g}) m' in error


@pytest.mark.parametrize(('extra', 'message'), [
    (('--elbow', 'down'), '--elbow down: the model follows the elbow branch q2 < 0 only'),
    (('--lock', 'elbow_joint=0.1'), '--lock elbow_joint: is one of --joints'),
    (('--lock', 'wrist_3_joint'), '--lock wrist_3_joint: must be JOINT=ANGLE'),
    (('--lock', 'wrist_3_joint=nan'), '--lock wrist_3_joint=nan: must be JOINT=ANGLE'),
    (('--lock', 'wrist_3_joint=0.2'), '--lock wrist_3_joint=0.2: wrist_3_joint is locked twice'),
    (('--lock', 'gripper=0'), '--lock gripper: no such joint'),
])
def test_bad_options_are_refused_by_name(tmp_path, capsys, extra, message):
    """Each bad option: exit 2, one line naming it, nothing written."""
    code, out = from_urdf(UR5, with_tank(UR5, tmp_path), tmp_path,
                          '--grasp-path', *map(str, UR5.grasp_path), *extra)
    assert code == 2
    assert not out.exists()
    assert capsys.readouterr().err.startswith(f'slosh-model: error: {message}')
