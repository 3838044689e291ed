"""Link centres of mass across the link axes (dc1, dc2): the closed form against Pinocchio.

The reference is a planar URDF of the whole chain written here: links 1 and 2 with their
centres of mass at (lc_i, dc_i) in the link frame, the tank, and the liquid's pendulum as a
fourth revolute joint carrying the bob. Its tilting plane is the URDF's x-z (z up, gravity
-z) and every axis is -y, so that a positive angle turns counter-clockwise in the model's x-y
view (docs/CONVENTIONS.md) and ``+z`` of a link lying along x is the model's ``e_perp``.
Pinocchio works in relative joint angles ``theta = A q``: ``D = A^T M A``, ``G = A^T g``,
``C dq = A^T (nle - g)`` and, the Christoffel symbols being a tensor under a constant linear
map, ``C = A^T C_theta A``. Entries are O(10..500) in SI units, so 1e-12 leaves ~10 eps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin  # pinned (requirements/): an ImportError fails the suite, never skips
import pytest

from slosh_model import dynamics
from slosh_model.description import load_config
from slosh_model.dynamics import (
    arm_tank_inverse_dynamics,
    chain_coefficients,
    coriolis_matrix,
    forward_dynamics,
    gravity_vector,
    holding_forces,
    mass_matrix,
    viscous_torque,
)
from slosh_model.liquid import rest_volume
from slosh_model.parameters import PouringSystem, system_file_path
from slosh_model.urdf_description import description_from_urdf

TOLERANCE = 1e-12

OFFSETS = {'dc1': 0.07, 'dc2': -0.045}
"""m: link 1's centre of mass above its axis, link 2's below (counter-clockwise positive)."""

RELATIVE_MAP = np.array([[1.0, 0.0, 0.0, 0.0],
                         [0.0, 1.0, 0.0, 0.0],
                         [-1.0, -1.0, 1.0, 0.0],
                         [0.0, 0.0, -1.0, 1.0]])
"""A of theta = A q (Pinocchio's relative joint angles)."""

JOINTS = ('arm_joint_1', 'arm_joint_2', 'tank_joint')

_JOINT = """
  <joint name="{name}" type="revolute">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{x!r} 0 {z!r}" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.2" upper="3.2" effort="1000" velocity="10"/>
  </joint>
  <link name="{child}">
    <inertial>
      <origin xyz="{cx!r} 0 {cz!r}" rpy="0 0 0"/>
      <mass value="{mass!r}"/>
      <inertia ixx="{small!r}" ixy="0" ixz="0" iyy="{inertia!r}" iyz="0" izz="{small!r}"/>
    </inertial>
  </link>"""


def planar_urdf(s: PouringSystem, *, pendulum: bool = True) -> str:
    """The URDF of the chain of docs/DYNAMICS.md, the liquid's pendulum included or not."""
    bodies = [
        ('arm_joint_1', 'base_link', 'link_1', 0.0, 0.0, s.lc1, s.dc1, s.m1, s.I1),
        ('arm_joint_2', 'link_1', 'link_2', s.l1, 0.0, s.lc2, s.dc2, s.m2, s.I2),
        ('tank_joint', 'link_2', 'tank', s.l2, 0.0, 0.0, -(s.l_t + s.l_ct), s.m_t, s.I_t),
    ]
    if pendulum:  # the bob: a point mass l_p below the pivot, l_t below the tank joint
        bodies.append(('pendulum_joint', 'tank', 'bob', 0.0, -s.l_t, 0.0, -s.l_p, s.m_p, 0.0))
    text = ''.join(_JOINT.format(name=name, parent=parent, child=child, x=x, z=z, cx=cx,
                                 cz=cz, mass=mass, inertia=inertia, small=0.5 * inertia)
                   for name, parent, child, x, z, cx, cz, mass, inertia in bodies)
    return ('<?xml version="1.0"?>\n<robot name="off_axis">\n  <link name="base_link"/>'
            f'{text}\n</robot>\n')


@pytest.fixture(params=['table_one', 'compact_arm'])
def off_axis(request) -> PouringSystem:
    """Table I and the shipped second system with their link centres of mass off the axes."""
    name = '' if request.param == 'table_one' else request.param
    return load_config(name).system.replace(**OFFSETS)


@pytest.fixture
def reference(off_axis, tmp_path):
    """Pinocchio's model of the planar URDF, and its data."""
    path = tmp_path / 'off_axis.urdf'
    path.write_text(planar_urdf(off_axis), encoding='utf-8')
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = np.array([0.0, 0.0, -off_axis.g])
    assert model.nq == 4
    return model, model.createData()


def _states(rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-np.pi, np.pi, (count, 4)), rng.uniform(-4.0, 4.0, (count, 4))


def test_coefficients_of_the_offsets_by_hand(off_axis):
    """P gains m1 dc1^2 and m2 dc2^2; Q's only entry is Q_12 = -Q_21 = m2 l1 dc2; v = m dc."""
    s = off_axis
    on_axis = chain_coefficients(s.replace(dc1=0.0, dc2=0.0))
    k = chain_coefficients(s)
    added = np.zeros((4, 4))
    added[0, 0], added[1, 1] = s.m1 * s.dc1 ** 2, s.m2 * s.dc2 ** 2
    np.testing.assert_allclose(k.inertia_products - on_axis.inertia_products, added,
                               rtol=0, atol=1e-14)
    cross = np.zeros((4, 4))
    cross[0, 1], cross[1, 0] = s.m2 * s.l1 * s.dc2, -s.m2 * s.l1 * s.dc2
    np.testing.assert_allclose(k.inertia_cross_products, cross, rtol=1e-15, atol=0)
    np.testing.assert_allclose(k.gravity_cross_torques,
                               [s.g * s.m1 * s.dc1, s.g * s.m2 * s.dc2, 0.0, 0.0],
                               rtol=1e-15, atol=0)
    np.testing.assert_array_equal(k.gravity_torques, on_axis.gravity_torques)
    np.testing.assert_array_equal(on_axis.inertia_cross_products, 0.0)
    np.testing.assert_array_equal(on_axis.gravity_cross_torques, 0.0)


def test_mass_coriolis_gravity_match_pinocchio(off_axis, reference, rng):
    """D = A^T crba A, G = A^T g, C dq = A^T (nle - g), C = A^T C_theta A, to 1e-12."""
    model, data = reference
    a = RELATIVE_MAP
    for qi, dqi in zip(*_states(rng, 25)):
        theta, theta_dot = a @ qi, a @ dqi
        inertia = np.triu(pin.crba(model, data, theta))  # crba fills the upper triangle
        inertia = inertia + np.triu(inertia, 1).T
        gravity = pin.computeGeneralizedGravity(model, data, theta).copy()
        nonlinear = pin.nonLinearEffects(model, data, theta, theta_dot).copy()
        coriolis = pin.computeCoriolisMatrix(model, data, theta, theta_dot).copy()
        np.testing.assert_allclose(mass_matrix(qi, off_axis), a.T @ inertia @ a,
                                   rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(gravity_vector(qi, off_axis), a.T @ gravity,
                                   rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(coriolis_matrix(qi, dqi, off_axis) @ dqi,
                                   a.T @ (nonlinear - gravity), rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(coriolis_matrix(qi, dqi, off_axis), a.T @ coriolis @ a,
                                   rtol=0, atol=TOLERANCE)


def test_coriolis_matrix_is_the_christoffel_matrix_of_d(off_axis, rng):
    """C_jk = sum_i 1/2 (dD_jk/dq_i + dD_ji/dq_k - dD_ik/dq_j) dq_i, dD by complex step.

    ``Im D(q + i h e_i) / h`` is dD/dq_i without cancellation (h = 1e-30), so the second
    method is exact to rounding.
    """
    h = 1e-30
    for qi, dqi in zip(*_states(rng, 25)):
        gradient = np.array([mass_matrix(qi + 1j * h * e, off_axis).imag / h
                             for e in np.eye(4)])  # gradient[i, j, k] = dD_jk / dq_i
        # [i, j, k]: dD_jk/dq_i + dD_ji/dq_k - dD_ik/dq_j.
        christoffel = 0.5 * (gradient + gradient.transpose(2, 1, 0)
                             - gradient.transpose(1, 0, 2))
        expected = np.einsum('ijk,i->jk', christoffel, dqi)
        np.testing.assert_allclose(coriolis_matrix(qi, dqi, off_axis), expected,
                                   rtol=0, atol=TOLERANCE)


def test_forward_dynamics_matches_aba(off_axis, reference, rng):
    """The compiled accelerations = A^{-1} aba(theta, dtheta, A^{-T} [u, tau_c])."""
    model, data = reference
    a = RELATIVE_MAP
    q, q_dot = _states(rng, 25)
    u = rng.uniform(-100.0, 100.0, (25, 3))
    for qi, dqi, ui in zip(q, q_dot, u):
        forces = np.append(ui, viscous_torque(qi, dqi, off_axis))
        theta_ddot = pin.aba(model, data, a @ qi, a @ dqi, np.linalg.solve(a.T, forces))
        # Accelerations reach ~1e4 rad/s^2 (the light pendulum): relative tolerance.
        np.testing.assert_allclose(forward_dynamics(qi, dqi, ui, off_axis),
                                   np.linalg.solve(a, theta_ddot), rtol=1e-9, atol=1e-9)


def test_compiled_inverse_dynamics_is_the_blocks(off_axis, rng):
    """Eq. (3)'s compiled rows 1-3 = D-bar a + C-bar dq_bar + G-bar of the numpy closed form."""
    q, q_dot = _states(rng, 50)
    q[:, 3] = q_dot[:, 3] = 0.0
    acceleration = rng.uniform(-5.0, 5.0, (50, 3))
    expected = (np.einsum('nij,nj->ni', mass_matrix(q, off_axis)[:, :3, :3], acceleration)
                + np.einsum('nij,nj->ni', coriolis_matrix(q, q_dot, off_axis)[:, :3, :3],
                            q_dot[:, :3])
                + gravity_vector(q, off_axis)[:, :3])
    np.testing.assert_allclose(arm_tank_inverse_dynamics(q[:, :3], q_dot[:, :3], acceleration,
                                                         off_axis),
                               expected, rtol=0, atol=TOLERANCE * np.abs(expected).max())


def test_the_volume_plant_threads_the_offsets(off_axis, rng):
    """At V0 with no outflow the 9-state step is plant_step, with and without the offsets."""
    count = 50
    x = np.empty((count, 9))
    x[:, :3] = rng.uniform(-0.3, 0.3, (count, 3))
    x[:, 3] = x[:, 2] + rng.uniform(-0.2, 0.2, count)  # |eta| below the onset: no outflow
    x[:, 4:8] = rng.uniform(-3.0, 3.0, (count, 4))
    x[:, 8] = rest_volume(off_axis)
    u = rng.uniform(-50.0, 50.0, (count, 3))
    stepped = dynamics.volume_plant_step(x, u, 1e-3, off_axis, substeps=2)
    np.testing.assert_allclose(stepped[:, :8], dynamics.plant_step(x[:, :8], u, 1e-3, off_axis,
                                                                   substeps=2),
                               rtol=1e-13, atol=1e-14)
    on_axis = off_axis.replace(dc1=0.0, dc2=0.0)
    moved = np.abs(stepped[:, 4:8] - dynamics.volume_plant_step(x, u, 1e-3, on_axis,
                                                                substeps=2)[:, 4:8])
    assert moved.max() > 1e-4  # the offsets change the step: the test sees them


def test_holding_forces_stop_the_actuated_joints(off_axis, rng):
    """forward_dynamics under holding_forces: zero actuated accelerations, offsets included."""
    q, q_dot = _states(rng, 50)
    held = forward_dynamics(q, q_dot, holding_forces(q, q_dot, off_axis), off_axis)
    np.testing.assert_allclose(held[:, :3], 0.0, atol=1e-9)


def test_from_urdf_reads_the_offsets_and_the_inertia_about_the_centre_of_mass(off_axis,
                                                                             request,
                                                                             tmp_path):
    """The planar URDF (no pendulum) gives back lc, dc and I about the CM; nothing is noted.

    The system's own description is the template (its grasp path is within its arm's reach).
    """
    path = tmp_path / 'arm_tank.urdf'
    path.write_text(planar_urdf(off_axis, pendulum=False), encoding='utf-8')
    name = request.node.callspec.params['off_axis']
    template = '' if name == 'table_one' else system_file_path(name)
    raw, notes = description_from_urdf(Path(path), JOINTS, template)
    for key in ('lc1', 'lc2', 'dc1', 'dc2', 'I1', 'I2', 'm1', 'm2', 'l1', 'l2'):
        assert raw['table1'][key] == pytest.approx(getattr(off_axis, key), rel=0,
                                                   abs=1e-12), key
    assert not [note for note in notes if 'off the link axis' in note]
