"""The arm and tank part of a description, read from a URDF with Pinocchio.

The model is the paper's planar chain (docs/CONVENTIONS.md): two links and a tank joint whose
axes are parallel and horizontal. For each of the three joints Pinocchio gives the body that
moves with it (fixed joints merged), so, in the tilting plane at the zero configuration:

- ``l1``, ``l2``: the distances between consecutive joint origins;
- ``m1``, ``m2``, ``m_t``: the bodies' masses;
- ``lc1``, ``lc2``: the centre of mass along the link; the tank's centre of mass hangs
  ``l_t + l_ct`` below the tank joint;
- ``I1``, ``I2``, ``I_t``: the rotational inertia about the plane normal through the centre of
  mass. A centre of mass off the link axis is folded in by the parallel-axis theorem, so the
  inertia about the joint is kept, and reported.

Pinocchio is imported here only: it is a runtime dependency of ``slosh-model from-urdf``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from slosh_model.description import DescriptionError

PARALLEL_TOLERANCE = 1e-9
"""|sin| of the angle between two joint axes that still counts as parallel."""

ALIGNMENT_TOLERANCE = 1e-9
"""m or rad: offsets below this are rounding, above it they are reported."""


@dataclass(frozen=True)
class ArmFromUrdf:
    """The Table I keys that a URDF determines, and what the planar model had to round off."""

    values: dict[str, float]
    """m1 m2 l1 l2 I1 I2 lc1 lc2 m_t I_t and ``tank_center_of_mass`` (= l_t + l_ct), SI."""
    notes: list[str] = field(default_factory=list)


def read_arm(urdf: str | Path, joints: tuple[str, str, str]) -> ArmFromUrdf:
    """Read the planar arm and tank of ``urdf`` along the joints (J1, J2, J3).

    Raises
    ------
    DescriptionError
        Pinocchio missing, an unreadable URDF, a joint that is not there or not revolute,
        joints that are not a chain, or axes that are not parallel and horizontal.
    """
    try:
        import pinocchio as pin
    except ImportError:
        raise DescriptionError('from-urdf', "needs Pinocchio: pip install pin (it is in "
                               "requirements/requirements.txt)") from None
    try:
        model = pin.buildModelFromUrdf(str(urdf))
    except (RuntimeError, ValueError, OSError) as error:
        raise DescriptionError(str(urdf), f'not a readable URDF ({error})') from None
    ids = [_joint_id(model, name) for name in joints]
    for parent, child, name in zip(ids, ids[1:], joints[1:]):
        if model.parents[child] != parent:
            raise DescriptionError(f'--joints {name}', f'is not the child joint of '
                                   f'{model.names[parent]} (the chain must be J1 -> J2 -> J3)')
    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    pin.computeJointJacobians(model, data, q)
    axes = [_axis(pin, model, data, joint, name) for joint, name in zip(ids, joints)]
    normal = axes[0]
    for axis, name in zip(axes[1:], joints[1:]):
        if np.linalg.norm(np.cross(normal, axis)) > PARALLEL_TOLERANCE:
            raise DescriptionError(f'--joints {name}', f'axis {np.round(axis, 6).tolist()} is '
                                   f'not parallel to {joints[0]} axis '
                                   f'{np.round(normal, 6).tolist()}: the model is planar')
    gravity = np.asarray(model.gravity.linear, dtype=float)
    down = gravity / np.linalg.norm(gravity)
    if abs(down @ normal) > PARALLEL_TOLERANCE:
        raise DescriptionError(f'--joints {joints[0]}', 'the joint axes must be horizontal '
                               '(the tilting plane contains gravity)')

    def in_plane(vector: np.ndarray) -> np.ndarray:
        return vector - (vector @ normal) * normal

    origins = [np.asarray(data.oMi[joint].translation, dtype=float) for joint in ids]
    notes: list[str] = []
    values: dict[str, float] = {}
    for index in range(2):
        link = in_plane(origins[index + 1] - origins[index])
        length = float(np.linalg.norm(link))
        if length <= ALIGNMENT_TOLERANCE:
            raise DescriptionError(f'--joints {joints[index + 1]}',
                                   f'has its origin on {joints[index]} axis: l{index + 1} = 0')
        mass, along, across, inertia = _body(model, data, ids[index], link / length,
                                             normal)
        values.update({f'l{index + 1}': length, f'm{index + 1}': mass,
                       f'lc{index + 1}': along, f'I{index + 1}': inertia + mass * across ** 2})
        if across > ALIGNMENT_TOLERANCE:
            notes.append(f'lc{index + 1}: the centre of mass is {across:.6g} m off the link '
                         f'axis; its m d^2 is added to I{index + 1}')
    mass, along, across, inertia = _body(model, data, ids[2], down, normal)
    values.update({'m_t': mass, 'tank_center_of_mass': float(np.hypot(along, across)),
                   'I_t': inertia})
    if across > ALIGNMENT_TOLERANCE or along < 0.0:
        notes.append(f'{joints[2]}: at zero the tank centre of mass is '
                     f'{np.degrees(np.arctan2(across, along)):.3g} deg from straight below the '
                     'joint; the model takes q_t = 0 upright (offset the driver\'s zero)')
    first = in_plane(origins[1] - origins[0])
    horizontal = np.cross(down, normal)
    tilt = float(np.arctan2(first @ -down, first @ horizontal))
    if abs(tilt) > ALIGNMENT_TOLERANCE and abs(abs(tilt) - np.pi) > ALIGNMENT_TOLERANCE:
        notes.append(f'{joints[0]}: at zero link 1 is {np.degrees(tilt):.3g} deg from the '
                     'horizontal; the model measures q1 from the horizontal')
    return ArmFromUrdf(values=values, notes=notes)


def _joint_id(model, name: str) -> int:
    if not model.existJointName(name):
        known = ', '.join(model.names[1:])
        raise DescriptionError(f'--joints {name}', f'no such joint (movable joints: {known})')
    return int(model.getJointId(name))


def _axis(pin, model, data, joint: int, name: str) -> np.ndarray:
    if model.joints[joint].nv != 1:
        raise DescriptionError(f'--joints {name}', 'is not a revolute joint')
    column = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    twist = column[:, model.joints[joint].idx_v]
    if np.linalg.norm(twist[3:]) < 0.5:
        raise DescriptionError(f'--joints {name}', 'is not a revolute joint (prismatic?)')
    return twist[3:] / np.linalg.norm(twist[3:])


def _body(model, data, joint: int, direction: np.ndarray, normal: np.ndarray
          ) -> tuple[float, float, float, float]:
    """Mass, centre of mass along and across ``direction``, and I about ``normal`` at the CM."""
    body = model.inertias[joint]
    rotation = np.asarray(data.oMi[joint].rotation, dtype=float)
    offset = rotation @ np.asarray(body.lever, dtype=float)
    offset = offset - (offset @ normal) * normal
    along = float(offset @ direction)
    across = float(np.linalg.norm(offset - along * direction))
    normal_in_body = rotation.T @ normal
    inertia = float(normal_in_body @ np.asarray(body.inertia, dtype=float) @ normal_in_body)
    return float(body.mass), along, across, inertia
