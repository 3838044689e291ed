"""The paper's gains on the offline closed loop, for comparison with a pour.

Runs ``slosh_controller.closed_loop.simulate_tilt`` with ``PidGains.from_paper(1.8566,
2.4191, 0.5634)`` on the forward and the backward scenarios (20 s each, several seconds of
CPU) and writes the same figures as ``summary.json``'s ``forward``/``backward``. The pour runs
it as a child process (``python -m slosh_bringup.paper_gains OUT.json``) while the pour goes
on, so it costs no wall time and is stopped with the other children.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

__all__ = ['PAPER_F', 'main', 'paper_gain_figures']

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
    from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
    from slosh_controller.law import PidGains
    from slosh_model.parameters import load_config

    config = load_config(model_file or None)
    gains = PidGains.from_paper(*config.design.paper_gains)
    forward = _figures(simulate_tilt(gains, forward_tilt(config), config=config))
    backward = _figures(simulate_tilt(gains, backward_tilt(config), config=config))
    return {
        'gains': {'p': float(gains.p), 'i': float(gains.i), 'd': float(gains.d)},
        'source': 'offline closed loop (slosh_controller.closed_loop.simulate_tilt), 1 kHz',
        'forward': forward,
        'backward': backward,
        'spilled': forward['spilled'] or backward['spilled'],
        'constraints_held': forward['constraints_held'] and backward['constraints_held'],
    }


def main(argv: list[str] | None = None) -> int:
    """Write :func:`paper_gain_figures` as JSON to the file given on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('output', help='JSON file to write')
    parser.add_argument('--model-file', default='', help="description ('' = Table I)")
    args = parser.parse_args(argv)
    with open(args.output, 'w') as stream:
        json.dump(paper_gain_figures(args.model_file), stream, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
