r"""Euler-Lagrange dynamics of eq. (1) for the arm, tank and pendulum (closed form).

.. math:: D(q)\ddot q + C(q, \dot q)\dot q + G(q) = u + [0, 0, 0, \tau_c]^T

with ``q = [q1, q2, q_t, q_p]`` (docs/CONVENTIONS.md) and the viscous torque
``tau_c = -c l_p^2 cos^2(q_t) (dq_p - dq_t)`` on the pendulum row.

Closed form (derivation in docs/DYNAMICS.md). Every body point is a sum of segment vectors
``a_bj e(phi_j) + b_bj e_perp(phi_j)`` along and across four absolute segment angles
``phi = S q + phi_0``: ``phi = (q1, q1 + q2, q_t - pi/2, q_p - pi/2)``, ``e = (cos, sin)``,
``e_perp = (-sin, cos)``; only the links' centers of mass lie across (``b_11 = dc1``,
``b_22 = dc2``). With the constant matrices ``P_jk = sum_b m_b (a_bj a_bk + b_bj b_bk)`` and
``Q_jk = sum_b m_b (a_bj b_bk - b_bj a_bk)`` (antisymmetric), the moments
``w_j = sum_b m_b a_bj``, ``v_j = sum_b m_b b_bj`` and the rotational inertias
``J = (I1, I2, I_t, 0)``, in absolute angles, with ``d_jk = phi_j - phi_k``,

- ``M(phi)_jk = P_jk cos d_jk + Q_jk sin d_jk + J_j delta_jk``,
- ``C(phi, dphi)_jk = (P_jk sin d_jk - Q_jk cos d_jk) dphi_k``,
- ``g(phi)_j = g (w_j cos phi_j - v_j sin phi_j)``,

and in ``q``: ``D = S^T M S``, ``C = S^T C_phi S``, ``G = S^T g``. The 1 kHz functions trust
their inputs; they accept any leading batch shape ``(..., 4)``.

Phase II (docs/OUTPOURING.md): only the pendulum depends on the liquid volume V, so P and w
split into a dry part (links, tank) plus ``m_p a a^T`` with ``a = (l1, l2, l_t(V), l_p(V))``
(:class:`VolumeCoefficients`); :func:`volume_plant_step` integrates ``x = [q, dq, V]``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from slosh_model import kernels
from slosh_model.kernels import (
    arm_tank_inverse_dynamics_kernel,
    forward_dynamics_kernel,
    liquid_chain_row,
    plant_rk4_kernel,
    volume_plant_rk4_kernel,
)
from slosh_model.liquid import rest_volume
from slosh_model.parameters import PouringSystem

SEGMENT_MAP = np.array([[1.0, 0.0, 0.0, 0.0],
                        [1.0, 1.0, 0.0, 0.0],
                        [0.0, 0.0, 1.0, 0.0],
                        [0.0, 0.0, 0.0, 1.0]])
"""S: absolute segment angles phi = S q + phi_0."""

SEGMENT_OFFSET = np.array([0.0, 0.0, -0.5 * np.pi, -0.5 * np.pi])
"""phi_0: the tank axis and the pendulum hang along -y when q_t = q_p = 0."""


@dataclass(frozen=True)
class ChainCoefficients:
    """Constant coefficients of the closed-form dynamics, for one plant or a batch of plants.

    A batch adds a leading axis to every field.
    """

    inertia_products: np.ndarray
    """P, (..., 4, 4) kg m^2."""
    inertia_cross_products: np.ndarray
    """Q, (..., 4, 4) kg m^2: antisymmetric, from the centers of mass across the links."""
    gravity_torques: np.ndarray
    """g w, (..., 4) N m: gravity moment of each segment (the masses along it)."""
    gravity_cross_torques: np.ndarray
    """g v, (..., 4) N m: the gravity moment of the masses across each segment."""
    rotational_inertia: np.ndarray
    """diag(I1, I2, I_t, 0), (..., 4, 4) kg m^2."""
    viscous_coefficient: np.ndarray
    """c l_p^2, (...) N m s."""

    kernel_arguments: tuple[np.ndarray, ...] = dataclasses.field(init=False, repr=False)
    """The same arrays with an explicit plant axis, as the compiled kernels take them."""

    def __post_init__(self) -> None:
        """Freeze the arrays and lay them out for the kernels once."""
        arrays = (self.inertia_products.reshape(-1, 4, 4),
                  self.inertia_cross_products.reshape(-1, 4, 4),
                  self.gravity_torques.reshape(-1, 4), self.gravity_cross_torques.reshape(-1, 4),
                  self.rotational_inertia.reshape(-1, 4, 4),
                  self.viscous_coefficient.reshape(-1))
        for array in arrays:
            array.setflags(write=False)
        object.__setattr__(self, 'kernel_arguments', arrays)


SystemLike = PouringSystem | tuple[PouringSystem, ...] | ChainCoefficients
"""One parameter set, a tuple of them for a batch of plants (leading axis), or their
precomputed coefficients (the fast path for loops)."""


def _lever_arms(s: PouringSystem) -> np.ndarray:
    # a_bj: rows bodies (link 1 CM, link 2 CM, tank CM, pendulum bob); columns segments.
    return np.array([
        [s.lc1, 0.0, 0.0, 0.0],
        [s.l1, s.lc2, 0.0, 0.0],
        [s.l1, s.l2, s.l_t + s.l_ct, 0.0],
        [s.l1, s.l2, s.l_t, s.l_p],
    ])


def _cross_lever_arms(s: PouringSystem) -> np.ndarray:
    # b_bj: the same rows and columns, across the segments (e_perp); only the links' CMs.
    return np.array([
        [s.dc1, 0.0, 0.0, 0.0],
        [0.0, s.dc2, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
    ])


def chain_coefficients(system: SystemLike) -> ChainCoefficients:
    """P, Q, g w, g v, J and c l_p^2 of the closed form for Table I, a tuple, or as given."""
    if isinstance(system, ChainCoefficients):
        return system
    return _build_coefficients(system)


@lru_cache(maxsize=64)
def _build_coefficients(system: PouringSystem | tuple[PouringSystem, ...]) -> ChainCoefficients:
    systems = system if isinstance(system, tuple) else (system,)
    along = np.array([_lever_arms(s) for s in systems])
    across = np.array([_cross_lever_arms(s) for s in systems])
    masses = np.array([[s.m1, s.m2, s.m_t, s.m_p] for s in systems])
    gravity = np.array([s.g for s in systems])
    squeeze = (lambda a: a) if isinstance(system, tuple) else (lambda a: a[0])

    def products(first: np.ndarray, second: np.ndarray) -> np.ndarray:
        return np.einsum('nb,nbj,nbk->njk', masses, first, second)

    def moments(arms: np.ndarray) -> np.ndarray:
        return gravity[:, None] * np.einsum('nb,nbj->nj', masses, arms)

    coefficients = ChainCoefficients(
        inertia_products=squeeze(products(along, along) + products(across, across)),
        inertia_cross_products=squeeze(products(along, across) - products(across, along)),
        gravity_torques=squeeze(moments(along)),
        gravity_cross_torques=squeeze(moments(across)),
        rotational_inertia=squeeze(np.array([np.diag([s.I1, s.I2, s.I_t, 0.0])
                                             for s in systems])),
        viscous_coefficient=squeeze(np.array([s.c * s.l_p ** 2 for s in systems])),
    )
    return coefficients


@dataclass(frozen=True)
class VolumeCoefficients:
    """The closed form with the liquid volume V as a state (docs/OUTPOURING.md).

    Only the pendulum depends on V: ``dry`` holds P, Q, g w, g v and J of the links and the
    tank (the pendulum's mass and damping set to 0), and ``liquid`` the constants from which
    the kernels add the pendulum at V (columns of :mod:`slosh_model.kernels`, ``LINK_1`` ...).
    The pendulum lies on its segments (no b), so Q and g v do not depend on V.
    A batch adds a leading axis to every field.
    """

    dry: ChainCoefficients
    """P, Q, g w, g v, J of links 1, 2 and the tank; viscous coefficient 0."""
    liquid: np.ndarray
    """(..., LIQUID_SIZE): l1, l2, V0, m_p, l_p, l_t at V0, R, W, h_t, C_d, g, c."""

    kernel_arguments: tuple[np.ndarray, ...] = dataclasses.field(init=False, repr=False)
    """dry P, Q, dry g w, g v, J and ``liquid``, with an explicit plant axis, for the kernels."""

    def __post_init__(self) -> None:
        """Freeze ``liquid`` and lay the arrays out for the kernels once."""
        liquid = self.liquid.reshape(-1, kernels.LIQUID_SIZE)
        liquid.setflags(write=False)
        object.__setattr__(self, 'kernel_arguments', self.dry.kernel_arguments[:5] + (liquid,))

    def at_volume(self, volume: float) -> ChainCoefficients:
        """Return the coefficients of one plant with its liquid at volume V (m^3)."""
        (dry_products, cross_products, dry_gravity_torques, gravity_cross_torques,
         rotational_inertia, liquid) = (argument[0] for argument in self.kernel_arguments)
        products, gravity_torques = np.empty((4, 4)), np.empty(4)
        viscous = liquid_chain_row(float(volume), dry_products, dry_gravity_torques, liquid,
                                   products, gravity_torques)
        return ChainCoefficients(inertia_products=products,
                                 inertia_cross_products=cross_products.copy(),
                                 gravity_torques=gravity_torques,
                                 gravity_cross_torques=gravity_cross_torques.copy(),
                                 rotational_inertia=rotational_inertia.copy(),
                                 viscous_coefficient=np.array(viscous))


VolumeSystemLike = PouringSystem | tuple[PouringSystem, ...] | VolumeCoefficients
"""One parameter set (its liquid at the description's volume V0), a tuple for a batch, or
their precomputed :class:`VolumeCoefficients`."""


def _liquid_constants(s: PouringSystem) -> list[float]:
    # The order of the LINK_1 ... DAMPING columns of slosh_model.kernels.
    return [s.l1, s.l2, rest_volume(s), s.m_p, s.l_p, s.l_t, s.R, s.tank_depth, s.h_t,
            s.discharge_coefficient, s.g, s.c]


def volume_coefficients(system: VolumeSystemLike) -> VolumeCoefficients:
    """Return the dry part and the liquid's constants of one plant, a tuple, or as given."""
    if isinstance(system, VolumeCoefficients):
        return system
    return _build_volume_coefficients(system)


@lru_cache(maxsize=64)
def _build_volume_coefficients(
        system: PouringSystem | tuple[PouringSystem, ...]) -> VolumeCoefficients:
    systems = system if isinstance(system, tuple) else (system,)
    dry = tuple(s.replace(m_p=0.0, c=0.0) for s in systems)
    liquid = np.array([_liquid_constants(s) for s in systems])
    batch = isinstance(system, tuple)
    return VolumeCoefficients(dry=chain_coefficients(dry if batch else dry[0]),
                              liquid=liquid if batch else liquid[0])


def segment_angles(q: np.ndarray) -> np.ndarray:
    """Absolute segment angles phi = S q + phi_0, shape (..., 4)."""
    return q @ SEGMENT_MAP.T + SEGMENT_OFFSET


def _angle_differences(phi: np.ndarray) -> np.ndarray:
    return phi[..., :, None] - phi[..., None, :]


def _congruence(matrix: np.ndarray) -> np.ndarray:
    """S^T X S for a batch of (4, 4) matrices."""
    return SEGMENT_MAP.T @ matrix @ SEGMENT_MAP


def _mass_entries(products: np.ndarray, cross_products: np.ndarray,
                  differences: np.ndarray) -> np.ndarray:
    """``P_jk cos d_jk + Q_jk sin d_jk``: M(phi) without J, for any entries of P, Q, d."""
    return products * np.cos(differences) + cross_products * np.sin(differences)


def _velocity_entries(products: np.ndarray, cross_products: np.ndarray,
                      differences: np.ndarray) -> np.ndarray:
    """``P_jk sin d_jk - Q_jk cos d_jk``: C(phi, dphi)_jk / dphi_k, the Christoffel sum."""
    return products * np.sin(differences) - cross_products * np.cos(differences)


def _gravity_entries(gravity_torques: np.ndarray, gravity_cross_torques: np.ndarray,
                     phi: np.ndarray) -> np.ndarray:
    """``g (w_j cos phi_j - v_j sin phi_j)``: g(phi), dV/dphi_j, for any segments j."""
    return gravity_torques * np.cos(phi) - gravity_cross_torques * np.sin(phi)


def mass_matrix(q: np.ndarray, system: SystemLike) -> np.ndarray:
    """Inertia matrix D(q) of eq. (1), shape (..., 4, 4), kg m^2."""
    k = chain_coefficients(system)
    differences = _angle_differences(segment_angles(q))
    absolute = (_mass_entries(k.inertia_products, k.inertia_cross_products, differences)
                + k.rotational_inertia)
    return _congruence(absolute)


def coriolis_matrix(q: np.ndarray, q_dot: np.ndarray, system: SystemLike) -> np.ndarray:
    """Coriolis/centrifugal matrix C(q, dq) of eq. (1), shape (..., 4, 4).

    This factorization (the Christoffel symbols of D) makes ``dD/dt - 2 C`` skew-symmetric.
    """
    k = chain_coefficients(system)
    phi_dot = q_dot @ SEGMENT_MAP.T
    differences = _angle_differences(segment_angles(q))
    absolute = (_velocity_entries(k.inertia_products, k.inertia_cross_products, differences)
                * phi_dot[..., None, :])
    return _congruence(absolute)


def gravity_vector(q: np.ndarray, system: SystemLike) -> np.ndarray:
    """Gravity vector G(q) of eq. (1), shape (..., 4), N m."""
    k = chain_coefficients(system)
    absolute = _gravity_entries(k.gravity_torques, k.gravity_cross_torques, segment_angles(q))
    return absolute @ SEGMENT_MAP


def viscous_torque(q: np.ndarray, q_dot: np.ndarray, system: SystemLike) -> np.ndarray:
    """Viscous torque on the pendulum, -c l_p^2 cos^2(q_t) (dq_p - dq_t), shape (...)."""
    k = chain_coefficients(system)
    return -k.viscous_coefficient * np.cos(q[..., 2]) ** 2 * (q_dot[..., 3] - q_dot[..., 2])


def kinetic_energy(q: np.ndarray, q_dot: np.ndarray, system: SystemLike) -> np.ndarray:
    """Kinetic energy 1/2 dq^T D(q) dq, J."""
    return 0.5 * np.einsum('...i,...ij,...j->...', q_dot, mass_matrix(q, system), q_dot)


def potential_energy(q: np.ndarray, system: SystemLike) -> np.ndarray:
    """Potential energy sum_j g (w_j sin phi_j + v_j cos phi_j), J (zero at the base height)."""
    k = chain_coefficients(system)
    phi = segment_angles(q)
    return np.sum(k.gravity_torques * np.sin(phi) + k.gravity_cross_torques * np.cos(phi),
                  axis=-1)


def forward_dynamics(q: np.ndarray, q_dot: np.ndarray, u: np.ndarray,
                     system: SystemLike) -> np.ndarray:
    """Accelerations d2q/dt2 of eq. (1) under the generalized forces u = (u1, u2, u3).

    Solved in the absolute angles, where the forces are ``S^{-T} u``:
    ``M(phi) d2phi = S^{-T}[u, tau_c] - h(phi, dphi) - g(phi)`` with
    ``h_j = sum_k (P_jk sin d_jk - Q_jk cos d_jk) dphi_k^2``, then ``d2q = S^{-1} d2phi``; compiled
    (:mod:`slosh_model.kernels`).

    Parameters
    ----------
    q, q_dot : (..., 4) arrays — rad and rad/s.
    u : (..., 3) array — generalized forces, N m.
    system : SystemLike — one plant, or one plant per state along the leading axis.

    Returns
    -------
    (..., 4) array, rad/s^2.
    """
    k = chain_coefficients(system)
    batch = q.shape[:-1]
    if q_dot.shape[:-1] != batch or u.shape[:-1] != batch:
        batch = np.broadcast_shapes(batch, q_dot.shape[:-1], u.shape[:-1])
        q, q_dot, u = (np.broadcast_to(a, batch + a.shape[-1:]) for a in (q, q_dot, u))
    count = q.size // 4
    out = np.empty((count, 4))
    forward_dynamics_kernel(q.reshape(count, 4), q_dot.reshape(count, 4), u.reshape(count, 3),
                            *k.kernel_arguments, out)
    return out.reshape(batch + (4,))


def arm_tank_inverse_dynamics(q_bar: np.ndarray, q_bar_dot: np.ndarray,
                              q_bar_ddot: np.ndarray, system: SystemLike) -> np.ndarray:
    """Rows 1-3 of eq. (1) with the pendulum at rest: ``D-bar a + C-bar dq_bar + G-bar``.

    D-bar, C-bar, G-bar are the 3x3 blocks of D, C, G at ``q_p = dq_p = 0`` (eq. (3)). They do
    not depend on q_p, and in absolute angles the product is
    ``S3^T [M3(phi) d2phi + (P3 sin d - Q3 cos d) dphi^2 + g3(phi)]`` (compiled).

    Parameters
    ----------
    q_bar, q_bar_dot, q_bar_ddot : (..., 3) arrays — [q1, q2, q_t] and its rates.

    Returns
    -------
    (..., 3) array, N m.
    """
    k = chain_coefficients(system)
    batch = q_bar.shape[:-1]
    if q_bar_dot.shape[:-1] != batch or q_bar_ddot.shape[:-1] != batch:
        batch = np.broadcast_shapes(q_bar.shape, q_bar_dot.shape, q_bar_ddot.shape)[:-1]
        q_bar, q_bar_dot, q_bar_ddot = (np.broadcast_to(a, batch + (3,))
                                        for a in (q_bar, q_bar_dot, q_bar_ddot))
    count = q_bar.size // 3
    out = np.empty((count, 3))
    arm_tank_inverse_dynamics_kernel(q_bar.reshape(count, 3), q_bar_dot.reshape(count, 3),
                                     q_bar_ddot.reshape(count, 3), *k.kernel_arguments[:5], out)
    return out.reshape(batch + (3,))


def plant_vector_field(t: float, x: np.ndarray, u: np.ndarray,
                       system: SystemLike) -> np.ndarray:
    """State derivative of eq. (1), ``x = [q, dq]`` of shape (..., 8), u of shape (..., 3).

    The ``(t, x, u, params)`` signature of python-control; the plant is time invariant.
    """
    q = x[..., :4]
    q_dot = x[..., 4:]
    return np.concatenate([q_dot, forward_dynamics(q, q_dot, u, system)], axis=-1)


def liquid_acceleration(q: np.ndarray, q_dot: np.ndarray, actuated_acceleration: np.ndarray,
                        system: SystemLike) -> np.ndarray:
    """Pendulum acceleration d2q_p when (q1, q2, q_t) follow prescribed accelerations.

    The 4th row of eq. (1) with ``d2q_1..3`` given:
    ``P_44 d2phi_4 = tau_c - sum_{k<=3} M_4k d2phi_k - h_4 - g_4`` (M, h, g as in
    :func:`forward_dynamics`). With zero actuated acceleration and rates this is the liquid
    under locked (braked) joints.

    Parameters
    ----------
    q, q_dot : (..., 4) arrays.
    actuated_acceleration : (..., 3) array — d2(q1, q2, q_t)/dt2, rad/s^2.

    Returns
    -------
    (...) array, rad/s^2.
    """
    k = chain_coefficients(system)
    phi = segment_angles(q)
    phi_dot = q_dot @ SEGMENT_MAP.T
    to_liquid = phi[..., 3:4] - phi
    actuated_phi_ddot = actuated_acceleration @ SEGMENT_MAP[:3, :3].T
    liquid_row = k.inertia_products[..., 3, :]
    cross_row = k.inertia_cross_products[..., 3, :]
    coupling = np.sum(_mass_entries(liquid_row[..., :3], cross_row[..., :3], to_liquid[..., :3])
                      * actuated_phi_ddot, axis=-1)
    velocity_term = np.sum(_velocity_entries(liquid_row, cross_row, to_liquid) * phi_dot ** 2,
                           axis=-1)
    rhs = (viscous_torque(q, q_dot, system) - coupling - velocity_term
           - _gravity_entries(k.gravity_torques[..., 3], k.gravity_cross_torques[..., 3],
                              phi[..., 3]))
    return rhs / liquid_row[..., 3]


def braked_vector_field(t: float, x: np.ndarray, u: np.ndarray,
                        system: SystemLike) -> np.ndarray:
    """State derivative with the actuated joints braked: only the liquid moves.

    ``u`` is ignored (the brakes hold whatever the motors do). The actuated rates in ``x``
    must be zero, as an ideal brake makes them when it engages; then the 4th row of eq. (1)
    is a damped pendulum, ``P_44 d2q_p = tau_c - g w_4 sin(q_p)`` (the bob lies on its
    segment: ``v_4 = 0`` and Q's 4th row is 0).
    """
    k = chain_coefficients(system)
    derivative = np.zeros_like(x)
    derivative[..., 3] = x[..., 7]
    derivative[..., 7] = (viscous_torque(x[..., :4], x[..., 4:], k)
                          - k.gravity_torques[..., 3] * np.sin(x[..., 3])
                          ) / k.inertia_products[..., 3, 3]
    return derivative


def holding_forces(q: np.ndarray, q_dot: np.ndarray, system: SystemLike) -> np.ndarray:
    """Generalized forces (u1, u2, u3) that stop the actuated joints' acceleration (brake).

    Rows 1-3 of eq. (1) with ``d2q_1..3 = 0`` and the liquid's acceleration of
    :func:`liquid_acceleration`; in absolute angles (``d_jk = phi_j - phi_k``)
    ``f_j = (P_j4 cos d_j4 + Q_j4 sin d_j4) d2phi_4
    + sum_k (P_jk sin d_jk - Q_jk cos d_jk) dphi_k^2 + g (w_j cos phi_j - v_j sin phi_j)``
    and ``u = S3^T f``.
    """
    k = chain_coefficients(system)
    zeros = np.zeros(q.shape[:-1] + (3,))
    liquid = liquid_acceleration(q, q_dot, zeros, k)
    phi = segment_angles(q)
    phi_dot = q_dot @ SEGMENT_MAP.T
    differences = _angle_differences(phi)[..., :3, :]
    products = k.inertia_products[..., :3, :]
    cross_products = k.inertia_cross_products[..., :3, :]
    absolute = (_mass_entries(products[..., 3], cross_products[..., 3], differences[..., 3])
                * liquid[..., None]
                + np.sum(_velocity_entries(products, cross_products, differences)
                         * (phi_dot ** 2)[..., None, :], axis=-1)
                + _gravity_entries(k.gravity_torques[..., :3], k.gravity_cross_torques[..., :3],
                                   phi[..., :3]))
    return absolute @ SEGMENT_MAP[:3, :3]


def plant_step(x: np.ndarray, u: np.ndarray, dt: float, system: SystemLike, *,
               substeps: int = 1) -> np.ndarray:
    """Advance eq. (1) by ``dt`` with u held (zero-order hold): compiled classical RK4.

    Equal to ``integrator.rk4_step(plant_vector_field, t, x, u, dt, system)`` up to rounding,
    at a fraction of its cost; the 1 kHz plant and the offline closed loop use it.

    Parameters
    ----------
    x : (..., 8) array — [q, dq].
    u : (..., 3) array — generalized forces, N m.
    dt : float, s.
    system : SystemLike.
    substeps : int, keyword-only — RK4 substeps of dt / substeps.

    Returns
    -------
    (..., 8) array.
    """
    k = chain_coefficients(system)
    batch, x, u = _state_rows(x, u)
    out = np.empty(x.shape)
    plant_rk4_kernel(x, u, float(dt), int(substeps), *k.kernel_arguments, out)
    return out.reshape(batch + x.shape[-1:])


def _state_rows(x: np.ndarray, u: np.ndarray) -> tuple[tuple[int, ...], np.ndarray, np.ndarray]:
    """Broadcast states (..., n) and inputs (..., 3); return (batch, x (N, n), u (N, 3))."""
    width = x.shape[-1]
    batch = x.shape[:-1]
    if u.shape[:-1] != batch:
        batch = np.broadcast_shapes(batch, u.shape[:-1])
        x, u = np.broadcast_to(x, batch + (width,)), np.broadcast_to(u, batch + (3,))
    count = x.size // width
    return batch, x.reshape(count, width), u.reshape(count, 3)


def volume_plant_step(x: np.ndarray, u: np.ndarray, dt: float, system: VolumeSystemLike, *,
                      substeps: int = 1, braked: bool = False) -> np.ndarray:
    """Advance x = [q, dq, V] by ``dt`` with u held: compiled RK4 with the volume as a state.

    D, C, G of eq. (1) are evaluated at every RK4 stage at (m_p, l_t, l_p)(V) and
    ``dV/dt = -Q(V, q_p - q_t)`` (docs/OUTPOURING.md). With V at V0 and no outflow it is
    :func:`plant_step` up to rounding. A state whose volume would leave (0, inf) comes back
    NaN (an empty tank is outside the model).

    Parameters
    ----------
    x : (..., 9) array — [q, dq, V], V in m^3.
    u : (..., 3) array — generalized forces, N m.
    dt : float, s.
    system : VolumeSystemLike — V0 and the parameters at V0 (the description).
    substeps : int, keyword-only — RK4 substeps of dt / substeps.
    braked : bool, keyword-only — the actuated joints held (their rates in x must be 0):
        :func:`braked_vector_field` at V, u ignored.

    Returns
    -------
    (..., 9) array.
    """
    k = volume_coefficients(system)
    batch, x, u = _state_rows(x, u)
    out = np.empty(x.shape)
    volume_plant_rk4_kernel(x, u, float(dt), int(substeps), *k.kernel_arguments, bool(braked),
                            out)
    return out.reshape(batch + x.shape[-1:])
