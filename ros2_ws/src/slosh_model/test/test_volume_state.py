"""The compiled 9-state RK4 (the volume as a state) against a second method and against today's.

The second method is plain numpy: :func:`slosh_model.integrator.rk4_step` of the vector field
``[dq, forward_dynamics(q, dq, u, system_at_volume(V)), -outflow_rate(V, q_p - q_t)]``, whose
parameters at V come from ``PouringSystem`` arithmetic (``system_at_volume``) instead of the
kernel's dry part plus pendulum. Its extra state P integrates +Q: the poured volume.
"""

from __future__ import annotations

import numpy as np
import pytest

from slosh_model import dynamics, integrator, outpouring
from slosh_model.description import initial_state, load_config
from slosh_model.liquid import rest_volume, system_at_volume

DT = 1e-3


@pytest.fixture(scope='module')
def system():
    return load_config().system


def reference_field(t: float, x: np.ndarray, u: np.ndarray, system) -> np.ndarray:
    """d/dt [q, dq, V, P] with D, C, G at V and dV/dt = -Q, dP/dt = +Q (unbatched)."""
    q, q_dot, volume = x[:4], x[4:8], x[8]
    rate = outpouring.outflow_rate(volume, q[3] - q[2], system)
    return np.concatenate([q_dot, dynamics.forward_dynamics(
        q, q_dot, u, system_at_volume(system, volume)), [-rate, rate]])


def braked_reference_field(t: float, x: np.ndarray, u: np.ndarray, system) -> np.ndarray:
    """The same with the actuated joints braked: dynamics.braked_vector_field at V."""
    volume = x[8]
    rate = outpouring.outflow_rate(volume, x[3] - x[2], system)
    return np.concatenate([dynamics.braked_vector_field(
        t, x[:8], u, system_at_volume(system, volume)), [-rate, rate]])


def pouring_states(rng: np.random.Generator, count: int, volume: float,
                   system) -> np.ndarray:
    """States [q, dq, V] with |eta| 0.05..0.3 rad past the onset at V, so that they pour."""
    q0, _ = initial_state('rest')
    x = np.empty((count, 9))
    x[:, :2] = q0[:2] + rng.uniform(-0.3, 0.3, (count, 2))
    x[:, 3] = rng.uniform(-0.05, 0.05, count)
    x[:, 2] = x[:, 3] - outpouring.onset_angle(volume, system) - rng.uniform(0.05, 0.3, count)
    x[:, 4:8] = rng.uniform(-2.0, 2.0, (count, 4))
    x[:, 8] = volume
    return x


def test_without_outflow_the_volume_path_is_todays_plant_step(system, rng):
    """V at V0 and |eta| below the onset: the 9-state step equals plant_step to rounding."""
    count = 200
    x = np.empty((count, 9))
    x[:, :3] = rng.uniform(-0.3, 0.3, (count, 3))
    x[:, 3] = x[:, 2] + rng.uniform(-0.3, 0.3, count)  # |eta| < 0.3 < eq. (7)'s 0.405
    x[:, 4:8] = rng.uniform(-3.0, 3.0, (count, 4))
    x[:, 8] = rest_volume(system)
    u = rng.uniform(-50.0, 50.0, (count, 3))
    for substeps in (1, 3):
        stepped = dynamics.volume_plant_step(x, u, DT, system, substeps=substeps)
        today = dynamics.plant_step(x[:, :8], u, DT, system, substeps=substeps)
        np.testing.assert_allclose(stepped[:, :8], today, rtol=1e-13, atol=1e-14)
        np.testing.assert_array_equal(stepped[:, 8], x[:, 8])


@pytest.mark.parametrize('fraction', [1.0, 0.8, 0.45])
def test_compiled_rk4_matches_numpy_rk4_while_pouring(system, rng, fraction):
    """Pouring states at V0, 0.8 V0 and 0.45 V0 (bottom exposed at steep tilts): 5 steps."""
    volume = fraction * rest_volume(system)
    x = pouring_states(rng, 12, volume, system)
    u = rng.uniform(-50.0, 50.0, (12, 3))
    poured = 0
    for row, ui in zip(x, u):
        compiled, reference = row.copy(), np.append(row, 0.0)
        for _ in range(5):
            compiled = dynamics.volume_plant_step(compiled, ui, DT, system, substeps=2)
            reference = integrator.rk4_step(reference_field, 0.0, reference, ui, DT, system,
                                            substeps=2)
        np.testing.assert_allclose(compiled, reference[:9], rtol=1e-11, atol=1e-12)
        poured += compiled[8] < volume
    assert poured == 12, 'the states should pour: the test would not see dV/dt otherwise'


def test_braked_compiled_rk4_matches_numpy_rk4(system, rng):
    """Braked at a pouring tilt: only the liquid moves, and it still pours."""
    x = pouring_states(rng, 8, 0.9 * rest_volume(system), system)
    x[:, 4:7] = 0.0
    for row in x:
        compiled, reference = row.copy(), np.append(row, 0.0)
        for _ in range(5):
            compiled = dynamics.volume_plant_step(compiled, np.zeros(3), DT, system,
                                                  braked=True)
            reference = integrator.rk4_step(braked_reference_field, 0.0, reference,
                                            np.zeros(3), DT, system)
        np.testing.assert_array_equal(compiled[:3], row[:3])
        np.testing.assert_allclose(compiled, reference[:9], rtol=1e-11, atol=1e-12)


def test_an_empty_tank_is_outside_the_model(system):
    """A volume that is not > 0 gives a NaN state (the plant keeps its last one)."""
    q0, q_dot0 = initial_state('rest')
    for volume in (0.0, -1e-6, np.nan):
        x = np.concatenate([q0, q_dot0, [volume]])
        assert np.all(np.isnan(dynamics.volume_plant_step(x, np.zeros(3), DT, system)))


def tilt_reference(t: float, start: float, end: float) -> tuple[float, float, float]:
    """q_t, dq_t, d2q_t of a 2 s smoothstep from start to end and back (hold 2 s between)."""
    def smoothstep(s: float) -> tuple[float, float, float]:
        s = min(max(s, 0.0), 1.0)
        return (s * s * (3.0 - 2.0 * s), 6.0 * s * (1.0 - s) * 0.5, (6.0 - 12.0 * s) * 0.25)
    if t < 2.0:
        p, v, a = smoothstep(t / 2.0)
    elif t < 4.0:
        p, v, a = 1.0, 0.0, 0.0
    else:
        p, v, a = smoothstep((t - 4.0) / 2.0)
        p, v, a = 1.0 - p, -v, -a
    return start + (end - start) * p, (end - start) * v, (end - start) * a


def test_a_long_pour_conserves_the_volume(system):
    """A 7 s pour under computed torque: poured + left = V0 to 1e-9 at every step.

    Poured is the second method's integral of Q (its state P), left the compiled plant's V;
    more than a tenth of V0 leaves, and the flow has stopped at the end.
    """
    v0 = rest_volume(system)
    q0, q_dot0 = initial_state('rest')
    q0 = q0.copy()
    q0[2] = -0.35
    compiled = np.concatenate([q0, q_dot0, [v0]])
    reference = np.append(compiled, 0.0)
    coefficients = dynamics.volume_coefficients(system)
    gains = (400.0, 40.0)
    worst = 0.0
    for step in range(7000):
        q_t, dq_t, d2q_t = tilt_reference(step * DT, -0.35, -0.72)
        target = np.array([q0[0], q0[1], q_t])
        rates = np.array([0.0, 0.0, dq_t])
        acceleration = (np.array([0.0, 0.0, d2q_t]) + gains[0] * (target - compiled[:3])
                        + gains[1] * (rates - compiled[4:7]))
        u = dynamics.arm_tank_inverse_dynamics(compiled[:3], compiled[4:7], acceleration,
                                               coefficients.at_volume(compiled[8]))
        compiled = dynamics.volume_plant_step(compiled, u, DT, coefficients)
        reference = integrator.rk4_step(reference_field, 0.0, reference, u, DT, system)
        worst = max(worst, abs(reference[9] + compiled[8] - v0))
        assert reference[8] + reference[9] == pytest.approx(v0, abs=1e-15)
    assert worst <= 1e-9
    assert v0 - compiled[8] > 0.1 * v0, 'the pour should empty a tenth of the tank'
    assert outpouring.outflow_rate(compiled[8], compiled[3] - compiled[2], system) == 0.0


def test_a_batch_of_plants_steps_each_as_alone(system, rng):
    """A tuple of systems (e.g. a Monte Carlo with C_d +-10 %): row k is plant k's step."""
    plants = (system, system.replace(discharge_coefficient=0.66, m_t=2.0))
    x = pouring_states(rng, 2, rest_volume(system), system)
    u = rng.uniform(-20.0, 20.0, (2, 3))
    batch = dynamics.volume_plant_step(x, u, DT, plants, substeps=2)
    for row, plant in enumerate(plants):
        alone = dynamics.volume_plant_step(x[row], u[row], DT, plant, substeps=2)
        np.testing.assert_array_equal(batch[row], alone)
    assert batch[0, 8] != batch[1, 8], 'the two discharge coefficients pour differently'
