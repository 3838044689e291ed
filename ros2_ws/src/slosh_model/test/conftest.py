"""Shared fixtures of slosh_model's tests: Table I, random states and a Pinocchio reference."""

from __future__ import annotations

import numpy as np
import pytest

from slosh_model.description import table_one
from slosh_model.parameters import PouringSystem

RELATIVE_MAP = np.array([[1.0, 0.0, 0.0, 0.0],
                         [0.0, 1.0, 0.0, 0.0],
                         [-1.0, -1.0, 1.0, 0.0],
                         [0.0, 0.0, -1.0, 1.0]])
"""A: Pinocchio's relative joint angles theta = A q (CONVENTIONS.md: q_t and q_p are absolute)."""


@pytest.fixture(scope='session')
def system() -> PouringSystem:
    """Table I as printed (the packaged YAML)."""
    return table_one()


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator, so that every failure is reproducible."""
    return np.random.default_rng(20240611)


@pytest.fixture
def random_states(rng: np.random.Generator):
    """Draw (q, dq) of shape (count, 4): angles on [-pi, pi], rates on [-rate, rate]."""
    def draw(count: int, rate: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
        return (rng.uniform(-np.pi, np.pi, (count, 4)), rng.uniform(-rate, rate, (count, 4)))
    return draw


def build_pinocchio_model(system: PouringSystem, *, pendulum: bool = True):
    """Pinocchio model of the planar chain of CONVENTIONS.md, built from Table I independently.

    Revolute joints about z, gravity (0, -g, 0). Joint 1 at the origin, joint 2 at (l1, 0, 0)
    in link 1's frame, joint 3 (tank) at (l2, 0, 0) in link 2's frame, joint 4 (pendulum) at
    (0, -l_t, 0) in the tank frame. Link CMs at (lc_i, 0, 0), the tank CM at
    (0, -(l_t + l_ct), 0), the bob (point mass) at (0, -l_p, 0) of the pendulum frame.
    With ``pendulum=False`` the chain ends at the tank, an ordinary rigid link.
    """
    import pinocchio as pin  # a pinned dependency: missing is a failure, not a skip
    s = system
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -s.g, 0.0])

    def inertia(mass, com, about_z):
        return pin.Inertia(mass, np.asarray(com, dtype=float), np.diag([0.0, 0.0, about_z]))

    def at(x, y):
        return pin.SE3(np.eye(3), np.array([x, y, 0.0]))

    joint = model.addJoint(0, pin.JointModelRZ(), at(0.0, 0.0), 'joint1')
    model.appendBodyToJoint(joint, inertia(s.m1, [s.lc1, 0, 0], s.I1), pin.SE3.Identity())
    joint = model.addJoint(joint, pin.JointModelRZ(), at(s.l1, 0.0), 'joint2')
    model.appendBodyToJoint(joint, inertia(s.m2, [s.lc2, 0, 0], s.I2), pin.SE3.Identity())
    joint = model.addJoint(joint, pin.JointModelRZ(), at(s.l2, 0.0), 'tank')
    model.appendBodyToJoint(joint, inertia(s.m_t, [0, -(s.l_t + s.l_ct), 0], s.I_t),
                            pin.SE3.Identity())
    if pendulum:
        joint = model.addJoint(joint, pin.JointModelRZ(), at(0.0, -s.l_t), 'pendulum')
        model.appendBodyToJoint(joint, inertia(s.m_p, [0, -s.l_p, 0], 0.0),
                                pin.SE3.Identity())
    return model


@pytest.fixture(scope='session')
def pinocchio_chain():
    """The builder of :func:`build_pinocchio_model` (Pinocchio is pinned: no skip)."""
    return build_pinocchio_model
