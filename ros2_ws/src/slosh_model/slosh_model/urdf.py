"""The arm and tank part of a description, read from a URDF with Pinocchio.

The model is the paper's planar chain (docs/CONVENTIONS.md): two links and a tank joint whose
axes are parallel and horizontal. A stock robot has more joints: every other movable joint is
locked at a given angle and ``pin.buildReducedModel`` turns it into a fixed one, so each of the
three joints carries one rigid body (Pinocchio merges the bodies that a locked joint fixes to
it). Proximal locked joints (a UR5's shoulder_pan) place the tilting plane; everything J3
carries after locking (wrist links, flange, tool, tank) is the tank body. At the robot's zero
of the three joints, in the tilting plane:

- the model's world (docs/CONVENTIONS.md): origin at J1, y up (against gravity), x the
  horizontal direction in the plane nearest to the x axis of the link that carries J1 (the
  robot's base, turned by the locked proximal joints: its forward); the plane normal is
  ``z = x × y``;
- ``l1``, ``l2``: the distances between consecutive joint origins;
- ``m1``, ``m2``, ``m_t``: the bodies' masses;
- ``lc1``, ``lc2``: the centre of mass along the link, ``dc1``, ``dc2`` across it
  (counter-clockwise positive, docs/DYNAMICS.md; an offset below ALIGNMENT_TOLERANCE is
  rounding and written 0); the tank body's centre of mass lies ``l_t + l_ct`` from J3;
- ``I1``, ``I2``, ``I_t``: the rotational inertia about the plane normal through the centre
  of mass;
- "upright" (``q_t = 0``) is the tank body's centre of mass straight below J3: the model's
  tank is one body whose centre of mass lies on the tank axis, so this is the definition
  under which its dynamics are the robot's;
- the joint map (:class:`~slosh_model.parameters.JointMap`): sign +1 where the joint axis
  points along the plane normal, -1 otherwise; offset = the model's joint angle
  ``(q1, q2, q_t - q1 - q2)`` at the robot's zero.

Pinocchio is imported here only: it is a runtime dependency of ``slosh-model from-urdf``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from slosh_model.joint_space import joint_coordinates
from slosh_model.parameters import DescriptionError, JointMap

PARALLEL_TOLERANCE = 1e-9
"""|sin| of the angle between two joint axes that still counts as parallel."""

ALIGNMENT_TOLERANCE = 1e-9
"""m or rad: offsets below this are rounding, above it they are reported."""


@dataclass(frozen=True)
class ArmFromUrdf:
    """The Table I keys that a URDF determines, and notes on what it leaves undetermined."""

    values: dict[str, float]
    """m1 m2 l1 l2 I1 I2 lc1 lc2 dc1 dc2 m_t I_t and ``tank_center_of_mass`` (= l_t + l_ct),
    SI."""
    joint_map: JointMap
    """The URDF joints' names, signs and offsets against the model's joint space."""
    motor_limits: tuple[float, float, float] | None
    """The three joints' ``<limit effort>``, N m; None when one has none."""
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class TiltingPlane:
    """The model's world in the robot's: origin at J1, unit x (horizontal), y (up), z."""

    origin: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray

    def coordinates(self, point: np.ndarray) -> np.ndarray:
        """(x, y) of a world point in the model's world, m."""
        offset = np.asarray(point, dtype=float) - self.origin
        return np.array([offset @ self.x, offset @ self.y])


def read_arm(urdf: str | Path, joints: Sequence[str],
             locks: Mapping[str, float] | None = None) -> ArmFromUrdf:
    """Read the planar arm and tank of ``urdf`` along the joints (J1, J2, J3).

    Parameters
    ----------
    urdf : the robot.
    joints : the names of J1 (shoulder), J2 (elbow) and J3 (tank joint).
    locks : angle (rad; m for a prismatic joint) of every other movable joint.

    Raises
    ------
    DescriptionError
        Pinocchio missing, an unreadable URDF, a joint that is not there or not revolute, a
        movable joint neither listed nor locked, joints that are not a chain, or axes that
        are not parallel and horizontal.
    """
    try:
        import pinocchio as pin  # lazy: heavy and optional, only from-urdf needs it
    except ImportError:
        raise DescriptionError('from-urdf', "needs Pinocchio: pip install pin (it is in "
                               "requirements/requirements.txt)") from None
    try:
        full = pin.buildModelFromUrdf(str(urdf))
    except (RuntimeError, ValueError, OSError) as error:
        raise DescriptionError(str(urdf), f'not a readable URDF ({error})') from None
    full_ids = [_joint_id(full, name) for name in joints]
    for joint, name in zip(full_ids, joints):
        if full.joints[joint].nv != 1:
            raise DescriptionError(f'--joints {name}', 'is not a revolute joint')
    q_reference = _locked_configuration(pin, full, joints, dict(locks or {}))
    locked = [joint for joint in range(1, full.njoints) if full.names[joint] not in joints]
    model = pin.buildReducedModel(full, locked, q_reference)
    ids = [int(model.getJointId(name)) for name in joints]
    for parent, child, name in zip(ids, ids[1:], joints[1:]):
        if model.parents[child] != parent:
            raise DescriptionError(f'--joints {name}', f'is not the child joint of '
                                   f'{model.names[parent]} (the chain must be J1 -> J2 -> J3)')
    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    pin.computeJointJacobians(model, data, q)
    axes = [_axis(pin, model, data, joint, name) for joint, name in zip(ids, joints)]
    for axis, name in zip(axes[1:], joints[1:]):
        if np.linalg.norm(np.cross(axes[0], axis)) > PARALLEL_TOLERANCE:
            raise DescriptionError(f'--joints {name}', f'axis {np.round(axis, 6).tolist()} is '
                                   f'not parallel to {joints[0]} axis '
                                   f'{np.round(axes[0], 6).tolist()}: the model is planar')
    gravity = np.asarray(model.gravity.linear, dtype=float)
    up = -gravity / np.linalg.norm(gravity)
    if abs(up @ axes[0]) > PARALLEL_TOLERANCE:
        raise DescriptionError(f'--joints {joints[0]}', 'the joint axes must be horizontal '
                               '(the tilting plane contains gravity)')
    origins = [np.asarray(data.oMi[joint].translation, dtype=float) for joint in ids]
    notes: list[str] = []
    forward = _forward(pin, full, full_ids[0], q_reference)
    plane = _tilting_plane(origins[0], up, axes[0], forward, joints[0], notes)
    signs = tuple(1.0 if axis @ plane.z > 0.0 else -1.0 for axis in axes)

    values: dict[str, float] = {}
    angles = []
    for index in range(2):
        link = plane.coordinates(origins[index + 1]) - plane.coordinates(origins[index])
        length = float(np.linalg.norm(link))
        if length <= ALIGNMENT_TOLERANCE:
            raise DescriptionError(f'--joints {joints[index + 1]}',
                                   f'has its origin on {joints[index]} axis: l{index + 1} = 0')
        angles.append(math.atan2(link[1], link[0]))
        mass, centre, inertia = _body(model, data, ids[index], plane)
        offset = centre - plane.coordinates(origins[index])
        along = float(offset @ link) / length
        across = float(link[0] * offset[1] - link[1] * offset[0]) / length
        if abs(across) <= ALIGNMENT_TOLERANCE:
            across = 0.0
        values.update({f'l{index + 1}': length, f'm{index + 1}': mass,
                       f'lc{index + 1}': along, f'dc{index + 1}': across,
                       f'I{index + 1}': inertia})
    mass, centre, inertia = _body(model, data, ids[2], plane)
    hanging = centre - plane.coordinates(origins[2])
    depth = float(np.hypot(*hanging))
    if depth <= ALIGNMENT_TOLERANCE:
        raise DescriptionError(f'--joints {joints[2]}', 'the centre of mass of what it carries '
                               'lies on its axis: upright (q_t = 0: the centre of mass below '
                               'the joint) is undefined')
    values.update({'m_t': mass, 'tank_center_of_mass': depth, 'I_t': inertia})
    q1_zero, q2_zero = angles[0], angles[1] - angles[0]
    tank_zero = math.atan2(hanging[0], -hanging[1])  # hanging = depth (sin q_t, -cos q_t)
    offsets = tuple(math.remainder(angle, 2.0 * math.pi)
                    for angle in joint_coordinates(q1_zero, q2_zero, tank_zero))
    joint_map = JointMap(names=tuple(joints), signs=signs, offsets=offsets)
    return ArmFromUrdf(values=values, joint_map=joint_map,
                       motor_limits=_motor_limits(full, full_ids, joints, notes), notes=notes)


def _joint_id(model, name: str) -> int:
    if not model.existJointName(name):
        known = ', '.join(model.names[1:])
        raise DescriptionError(f'--joints {name}', f'no such joint (movable joints: {known})')
    return int(model.getJointId(name))


def _locked_configuration(pin, model, joints: Sequence[str], locks: dict[str, float]
                          ) -> np.ndarray:
    """Return the full model's configuration: J1 J2 J3 at zero, the others at their locks."""
    for name in locks:
        if name in joints:
            raise DescriptionError(f'--lock {name}', 'is one of --joints: a joint is either '
                                   'moved or locked')
        if not model.existJointName(name):
            raise DescriptionError(f'--lock {name}', 'no such joint (movable joints: '
                                   f"{', '.join(model.names[1:])})")
    movable = [model.names[joint] for joint in range(1, model.njoints)]
    free = [name for name in movable if name not in joints and name not in locks]
    if free:
        raise DescriptionError('--lock', f"movable joint(s) {', '.join(free)} neither in "
                               '--joints nor locked: add --lock NAME=ANGLE for each')
    velocity = np.zeros(model.nv)
    for name, angle in locks.items():
        joint = model.joints[int(model.getJointId(name))]
        if joint.nv != 1:
            raise DescriptionError(f'--lock {name}', f'has {joint.nv} degrees of freedom: '
                                   'only one-degree-of-freedom joints can be locked')
        velocity[joint.idx_v] = angle
    return pin.integrate(model, pin.neutral(model), velocity)


def _axis(pin, model, data, joint: int, name: str) -> np.ndarray:
    column = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    twist = column[:, model.joints[joint].idx_v]
    if np.linalg.norm(twist[3:]) < 0.5:
        raise DescriptionError(f'--joints {name}', 'is not a revolute joint (prismatic?)')
    return twist[3:] / np.linalg.norm(twist[3:])


def _forward(pin, full, first_joint: int, q_reference: np.ndarray) -> np.ndarray:
    """World x axis of the joint frame that carries J1 (the base, or after locked joints)."""
    data = full.createData()
    pin.forwardKinematics(full, data, q_reference)
    return np.asarray(data.oMi[full.parents[first_joint]].rotation, dtype=float)[:, 0]


def _tilting_plane(origin: np.ndarray, up: np.ndarray, first_axis: np.ndarray,
                   forward: np.ndarray, first_joint: str, notes: list[str]) -> TiltingPlane:
    """Return the model's world: y up, x the in-plane horizontal nearest ``forward``."""
    horizontal = np.cross(up, first_axis)
    horizontal = horizontal / np.linalg.norm(horizontal)
    facing = float(horizontal @ forward)
    if abs(facing) <= ALIGNMENT_TOLERANCE:
        notes.append(f'{first_joint}: the x axis of the link that carries it is perpendicular '
                     f'to the tilting plane; the model\'s z is {first_joint}\'s axis')
        facing = 1.0
    x = horizontal if facing > 0.0 else -horizontal
    return TiltingPlane(origin=origin, x=x, y=up, z=np.cross(x, up))


def _body(model, data, joint: int, plane: TiltingPlane) -> tuple[float, np.ndarray, float]:
    """Mass, centre of mass in the plane (model x, y) and I about the plane normal at the CM."""
    body = model.inertias[joint]
    placement = data.oMi[joint]
    centre = plane.coordinates(placement.act(np.asarray(body.lever, dtype=float)))
    normal_in_body = np.asarray(placement.rotation, dtype=float).T @ plane.z
    inertia = float(normal_in_body @ np.asarray(body.inertia, dtype=float) @ normal_in_body)
    return float(body.mass), centre, inertia


def _motor_limits(full, ids: Sequence[int], joints: Sequence[str], notes: list[str]
                  ) -> tuple[float, float, float] | None:
    """Return the joints' ``<limit effort>`` (N m), or None, noted, when one has none."""
    efforts = [float(full.effortLimit[full.joints[joint].idx_v]) for joint in ids]
    missing = [name for name, effort in zip(joints, efforts)
               if not (math.isfinite(effort) and effort > 0.0)]
    if missing:
        notes.append(f"design.motor_limits: {', '.join(missing)} has no <limit effort>; left "
                     'to the loader (the motors the u limits need)')
        return None
    return tuple(efforts)
