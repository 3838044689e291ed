"""The paper's gains on the offline closed loop, for comparison with a pour.

Runs ``slosh_controller.closed_loop.simulate_tilt`` with ``PidGains.from_paper(1.8566,
2.4191, 0.5634)`` on the forward and the backward scenarios (20 s each, several seconds of
CPU) and returns the same figures as ``summary.json``'s ``forward``/``backward``.
:func:`tuned_figures` tunes offline (``slosh_tuner.design.tune``, a seed) for a tank reference
and runs the result the same way (the columns of the summary table the pour did not run).
The pour computes each column once its nodes have stopped, in its post-processing pool, and
caches it by its inputs (:mod:`slosh_bringup.offline_columns`).
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ['PAPER_F', 'paper_gain_figures', 'tuned_figures']

PAPER_F = (1.8566, 2.4191, 0.5634)
"""The paper's (f1, f2, f3) = (p, d, i)."""


def _figures(result: Any) -> dict[str, Any]:
    settling = float(result.settling_time)
    return {
        'max_abs_eta': float(result.max_abs_eta),
        'min_tank_angle': float(result.min_tank_angle),
        'max_tank_angle': float(result.max_tank_angle),
        'max_abs_generalized_force': [float(v) for v in result.max_abs_generalized_force],
        'settling_time': settling if math.isfinite(settling) else None,
        'spilled': bool(result.spilled),
        'constraints_held': bool(result.constraints_held),
        'tracking_rms': {'arm': float(result.arm_tracking_rms)},
        'saturated_steps': int(result.saturated_steps),
        'horizon': float(result.t[-1]),
    }


def _tilts(config: Any, f: tuple[float, float, float], shaping: Any = None) -> dict[str, Any]:
    """Figures of gains ``f`` (the paper's f1, f2, f3) with the step or a shaped reference."""
    import dataclasses

    from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
    from slosh_controller.law import PidGains
    from slosh_model.tank_reference import TankLoop, design_tilt_reference

    gains = PidGains.from_paper(*f)
    figures = {}
    for index, scenario in enumerate((forward_tilt(config), backward_tilt(config))):
        if shaping is not None:
            loop = TankLoop(config.design.k1, config.design.k2, float(gains.p),
                            float(gains.i), float(gains.d))
            tank = design_tilt_reference(config.system, loop, float(scenario.q0[2]),
                                         scenario.reference.tank.target, shaping[index])
            scenario = dataclasses.replace(scenario, reference=dataclasses.replace(
                scenario.reference, tank=tank))
        figures[scenario.name] = _figures(simulate_tilt(gains, scenario, config=config))
    forward, backward = figures['forward'], figures['backward']
    return {
        'gains': {'p': float(gains.p), 'i': float(gains.i), 'd': float(gains.d)},
        'source': 'offline closed loop (slosh_controller.closed_loop.simulate_tilt), 1 kHz',
        'forward': forward,
        'backward': backward,
        'spilled': forward['spilled'] or backward['spilled'],
        'constraints_held': forward['constraints_held'] and backward['constraints_held'],
    }


def paper_gain_figures(model_file: str = '') -> dict[str, Any]:
    """Return the paper gains' forward and backward figures from the offline closed loop.

    ``model_file`` is the pour's description ('' = the packaged Table I).

    Returns
    -------
    dict
        ``gains`` {p, i, d}, ``source``, ``forward`` and ``backward`` (the keys of a pour's
        phases, plus ``constraints_held``, ``tracking_rms``, ``saturated_steps``,
        ``horizon``), ``spilled`` and ``constraints_held``.
    """
    from slosh_model.description import load_config

    config = load_config(model_file or None)
    return _tilts(config, config.design.paper_gains)


def tuned_figures(reference: str, seed: int, model_file: str = '') -> dict[str, Any]:
    """Tune offline for ``reference`` (TunePID's defaults, ``seed``) and run the result."""
    from slosh_model.description import load_config
    from slosh_tuner.design import TuneRequest, tune

    config = load_config(model_file or None)
    result = tune(TuneRequest(seed=seed, tank_reference=reference), config)
    if result.f is None:
        return {'tank_reference': reference, 'success': False, 'message': result.message}
    return {**_tilts(config, result.f, result.shaping), 'tank_reference': reference,
            'success': result.success, 'tuning_elapsed': result.elapsed}
