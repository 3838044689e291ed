"""Offline study of the model-designed tank reference (issue 14): settling against spills.

Usage::

    python bench/bench_tank_reference.py                 # search, Monte Carlo, trade-off
    python bench/bench_tank_reference.py --runs 50 --quick
    python bench/bench_tank_reference.py --evaluate F1 F2 F3 FD FT FO BD BT BO  # one point

For the paper's gains and the robust tuned gains, the script

1. measures the step reference (the paper's procedure) on the nonlinear forward and backward
   tilts: eta settling by docs/CONVENTIONS.md from the goal's start;
2. searches the shaped reference's free parameters (delay, duration, offset) on a grid, on
   the nominal nonlinear closed loop with the arm moving, keeping (8), (9) and the torque
   limits with a required eta margin;
3. runs the Monte Carlo (``--runs`` per tilt, the nominal ranges of
   slosh_analysis.monte_carlo) for the best candidate at each required margin: the
   trade-off curve of settling time against spills.

Every reference of a batch is designed for the nominal start (Section IV's q_t(0) forward,
-eta_c backward): the Monte Carlo's q_t(0) offsets are initial tracking errors here, while a
node designs from the measured start (conservative).
"""

from __future__ import annotations

import argparse
import itertools
import math
import time

import numpy as np

from slosh_analysis.monte_carlo import draw_unit_samples, initial_states, sample_plants
from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
from slosh_controller.closed_loop.scenarios import TiltScenario
from slosh_controller.law import PhaseReference, PidGains
from slosh_model.description import load_config
from slosh_model.parameters import ModelConfig
from slosh_model.tank_reference import (
    ShapedTankReference,
    ShapingParameters,
    TankLoop,
    design_tilt_reference,
)

TUNED_GAINS = (1.0450, 0.7170, 0.7853)
"""Today's robust tuning, the paper's (f1, f2, f3) (docs/BENCHMARKS.md)."""


def shaped_reference(config: ModelConfig, gains: PidGains, start: float, target: float,
                     delay: float, duration: float, offset: float, shaper: str = 'zvd'
                     ) -> ShapedTankReference:
    """Design the shaped reference of one tilt for these gains (the law's tank row)."""
    loop = TankLoop(config.design.k1, config.design.k2, float(gains.p), float(gains.i),
                    float(gains.d))
    return design_tilt_reference(config.system, loop, start, target,
                                 ShapingParameters(delay, duration, offset, shaper))


def with_reference(scenario: TiltScenario, tank) -> TiltScenario:
    """Return the scenario with another tank reference (same arm, states, horizon)."""
    return TiltScenario(scenario.name, scenario.q0, scenario.q_dot0,
                        PhaseReference(scenario.reference.arm, tank), scenario.horizon)


def scenario_of(name: str, config: ModelConfig, horizon: float, q0=None, q_dot0=None
                ) -> TiltScenario:
    """Build the forward or backward tilt (step reference), optionally from given states."""
    build = forward_tilt if name == 'forward' else backward_tilt
    return build(config, q0=q0, q_dot0=q_dot0, horizon=horizon)


def search(config: ModelConfig, gains: PidGains, name: str, grid: dict[str, np.ndarray],
           horizon: float) -> list[dict]:
    """Nominal nonlinear runs over the grid of (delay, duration, offset)."""
    scenario = scenario_of(name, config, horizon)
    start, target = float(scenario.q0[2]), scenario.reference.tank.target
    rows = []
    for shaper, delay, duration, offset in itertools.product(
            grid['shaper'], grid['delay'], grid['duration'], grid['offset']):
        reference = shaped_reference(config, gains, start, target, delay, duration, offset,
                                     shaper)
        result = simulate_tilt(gains, with_reference(scenario, reference), config=config,
                               record_every=10)
        rows.append({'shaper': shaper, 'delay': delay, 'duration': duration, 'offset': offset,
                     'settling': float(result.settling_time),
                     'eta_margin': float(result.eta_margin),
                     'tank_margin': float(result.tank_margin),
                     'torque_margin': float(np.min(result.torque_margin))})
    return rows


def monte_carlo(config: ModelConfig, gains: PidGains, name: str, parameters: dict | None,
                runs: int, seed: int, horizon: float) -> dict:
    """Spills and violations of ``runs`` detuned, disturbed runs of one tilt.

    With ``parameters`` (a search row) every run gets the shaped reference designed from its
    own measured start q_t(0), as a node designs it; None runs the step in one batch.
    """
    unit = draw_unit_samples(runs, seed)
    plants = sample_plants(unit, None, config.system)
    q0, q_dot0 = initial_states(name, unit, 1.0, config=config)
    if parameters is None:
        results = [simulate_tilt(gains, scenario_of(name, config, horizon, q0, q_dot0),
                                 config=config, plant=plants, record_every=20)]
    else:
        results = []
        for k in range(runs):
            scenario = scenario_of(name, config, horizon, q0[k], q_dot0[k])
            reference = shaped_reference(config, gains, float(q0[k, 2]),
                                         scenario.reference.tank.target, parameters['delay'],
                                         parameters['duration'], parameters['offset'],
                                         parameters['shaper'])
            results.append(simulate_tilt(gains, with_reference(scenario, reference),
                                         config=config, plant=plants[k], record_every=20))
    eta = np.concatenate([np.ravel(r.eta_margin) for r in results])
    tank = np.concatenate([np.ravel(r.tank_margin) for r in results])
    torque = np.concatenate([np.min(r.torque_margin, axis=-1).ravel() for r in results])
    settling = np.concatenate([np.ravel(r.settling_time) for r in results])
    return {'spills': int(np.sum(eta < 0.0)), 'tank': int(np.sum(tank < 0.0)),
            'torque': int(np.sum(torque < 0.0)), 'margin_min': float(np.min(eta)),
            'settling_p50': float(np.median(settling)), 'settling_max': float(np.max(settling))}


def evaluate_point(config: ModelConfig, args: argparse.Namespace) -> int:
    """Print the nominal settling and the Monte Carlo of one (gains, shaping) point."""
    x = args.evaluate
    gains = PidGains.from_paper(*x[:3])
    print(f'gains (f1, f2, f3) = {tuple(x[:3])}; {args.runs} runs per tilt, seed {args.seed}')
    print('| tilt | delay (s) | duration (s) | offset (mrad) | nominal settling (s) '
          '| nominal margin (mrad) | MC spills | (9) / torque | MC min margin (mrad) '
          '| MC settling p50 / max (s) | wall (s) |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    for name, (delay, duration, offset) in (('forward', x[3:6]), ('backward', x[6:9])):
        started = time.perf_counter()
        scenario = scenario_of(name, config, args.horizon)
        reference = shaped_reference(config, gains, float(scenario.q0[2]),
                                     scenario.reference.tank.target, delay, duration, offset)
        nominal = simulate_tilt(gains, with_reference(scenario, reference), config=config)
        mc = monte_carlo(config, gains, name, {'delay': delay, 'duration': duration,
                                               'offset': offset, 'shaper': 'zvd'},
                         args.runs, args.seed, args.horizon)
        print(f'| {name} | {delay:.3f} | {duration:.3f} | {offset * 1e3:.2f} '
              f'| {float(nominal.settling_time):.3f} | {float(nominal.eta_margin) * 1e3:.2f} '
              f"| {mc['spills']}/{args.runs} | {mc['tank']} / {mc['torque']} "
              f"| {mc['margin_min'] * 1e3:.2f} | {mc['settling_p50']:.2f} / "
              f"{mc['settling_max']:.2f} | {time.perf_counter() - started:.1f} |")
    return 0


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--runs', type=int, default=200, help='Monte Carlo runs per tilt')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--horizon', type=float, default=20.0, help='s per run')
    parser.add_argument('--margins', type=float, nargs='+',
                        default=[0.0, 0.5e-3, 1e-3, 2e-3, 3e-3, 4e-3, 6e-3],
                        help='required nominal eta margins (rad) of the trade-off curve')
    parser.add_argument('--quick', action='store_true', help='a coarse grid')
    parser.add_argument('--gains', type=float, nargs=3, default=[8.0, 2.4191, 10.0],
                        metavar=('F1', 'F2', 'F3'), help='a third gain set for the shaped '
                        'reference (the paper\'s f1 f2 f3): the load-disturbance rejection '
                        'the feed-forward leaves to the PID')
    parser.add_argument('--delays', type=float, nargs='+', help='grid of delays (s)')
    parser.add_argument('--durations', type=float, nargs='+', help='grid of durations (s)')
    parser.add_argument('--offsets', type=float, nargs='+', help='grid of offsets (rad)')
    parser.add_argument('--skip', nargs='*', default=[], help='gain sets to leave out')
    parser.add_argument('--evaluate', type=float, nargs=9, metavar='X',
                        help='only the nominal tilts and the Monte Carlo of gains f1 f2 f3 '
                             'with forward and backward (delay, duration, offset), e.g. a '
                             "TunePID 'zvd' result")
    parser.add_argument('--shapers', nargs='+', default=['zvd', 'none'],
                        choices=['zvd', 'zv', 'none'])
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Print the step figures, the search's best candidates and the trade-off table."""
    args = _parse(argv)
    config = load_config()
    if args.evaluate:
        return evaluate_point(config, args)
    step = 0.2 if args.quick else 0.1
    grid = {'delay': np.round(np.arange(0.0, 1.41, step), 3),
            'duration': np.round(np.arange(0.8, 2.41, 2 * step), 3),
            'offset': np.round(np.arange(0.0, 8.1e-3, 2e-3 if args.quick else 1e-3), 4),
            'shaper': args.shapers}
    for key, values in (('delay', args.delays), ('duration', args.durations),
                        ('offset', args.offsets)):
        if values:
            grid[key] = np.asarray(values, dtype=float)
    gain_sets = {'paper': PidGains.from_paper(*config.design.paper_gains),
                 'tuned': PidGains.from_paper(*TUNED_GAINS),
                 'stiff integral': PidGains.from_paper(*args.gains)}
    print('| gains | reference | forward settling (s) | backward settling (s) |')
    print('|---|---|---|---|')
    for label, gains in list(gain_sets.items())[:2]:
        settling = [float(simulate_tilt(gains, scenario_of(name, config, args.horizon),
                                        config=config).settling_time)
                    for name in ('forward', 'backward')]
        print(f'| {label} | step | {settling[0]:.3f} | {settling[1]:.3f} |')
    for label, gains in gain_sets.items():
        if label in args.skip:
            continue
        print(f'\n## {label} gains, shaped reference (ZVD septic + feed-forward through the PID)')
        started = time.perf_counter()
        backward_grid = {'delay': np.array([0.0]), 'duration': np.array([0.4, 0.6, 0.8, 1.0]),
                         'offset': np.array([0.0]), 'shaper': ['zvd']}
        rows = {'forward': search(config, gains, 'forward', grid, min(args.horizon, 10.0)),
                'backward': search(config, gains, 'backward', backward_grid,
                                   min(args.horizon, 10.0))}
        print(f'search: {sum(len(r) for r in rows.values())} nominal runs in '
              f'{time.perf_counter() - started:.1f} s')
        print('| tilt | required margin (mrad) | shaper | delay | duration | offset (mrad) '
              '| settling (s) | nominal margin (mrad) | MC spills | (9) / torque '
              '| MC min margin (mrad) | MC settling p50 / max (s) |')
        print('|---|---|---|---|---|---|---|---|---|---|---|---|')
        for name in ('forward', 'backward'):
            margins = args.margins if name == 'forward' else [0.0]
            for margin in margins:
                feasible = [r for r in rows[name]
                            if r['eta_margin'] >= margin and r['tank_margin'] >= 0.0
                            and r['torque_margin'] >= 0.0 and math.isfinite(r['settling'])]
                if not feasible:
                    print(f'| {name} | {margin * 1e3:.1f} | no feasible candidate |')
                    continue
                best = min(feasible, key=lambda r: r['settling'])
                mc = monte_carlo(config, gains, name, best, args.runs, args.seed,
                                 args.horizon)
                print(f"| {name} | {margin * 1e3:.1f} | {best['shaper']} | {best['delay']:.2f} "
                      f"| {best['duration']:.2f} | {best['offset'] * 1e3:.1f} "
                      f"| {best['settling']:.3f} | {best['eta_margin'] * 1e3:.2f} "
                      f"| {mc['spills']}/{args.runs} | {mc['tank']} / {mc['torque']} "
                      f"| {mc['margin_min'] * 1e3:.2f} "
                      f"| {mc['settling_p50']:.2f} / {mc['settling_max']:.2f} |")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
