"""Monte Carlo study of disturbances and plant detuning (slosh_analysis.monte_carlo).

Usage::

    python bench/monte_carlo.py --runs 200 --seed 1
    python bench/monte_carlo.py --runs 200 --tuned 2.1 2.6 0.7 --out runs/monte_carlo

Prints a Markdown table (per scenario x gain set) and the spill boundary, and writes
``eta_margin.png`` (margin histograms and spills per disturbance factor) to ``--out``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from slosh_analysis.monte_carlo import (
    DEFAULT_FACTORS,
    SCENARIOS,
    StudyResult,
    run_study,
    sweep_parameter,
)
from slosh_controller.law import PidGains
from slosh_model.description import load_config


def _parse(argv: list[str] | None) -> argparse.Namespace:
    paper = load_config().design.paper_gains
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--runs', type=int, default=200, help='runs per scenario and factor')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--gains', type=float, nargs=3, default=list(paper),
                        metavar=('F1', 'F2', 'F3'), help="p i d as the paper's f1 f2 f3 "
                        '(default: the paper gains)')
    parser.add_argument('--tuned', type=float, nargs=3, default=None,
                        metavar=('F1', 'F2', 'F3'), help='a second gain set (f1 f2 f3)')
    parser.add_argument('--factors', type=float, nargs='+', default=list(DEFAULT_FACTORS))
    parser.add_argument('--horizon', type=float, default=20.0, help='s per run')
    parser.add_argument('--scenarios', nargs='+', default=list(SCENARIOS), choices=SCENARIOS)
    parser.add_argument('--sweep', default='tank_mass',
                        choices=('none', 'liquid_level', 'viscosity', 'tank_mass'),
                        help='1-D sweep of one plant parameter from the nominal start')
    parser.add_argument('--out', type=Path, default=Path('runs/monte_carlo'))
    return parser.parse_args(argv)


def _row(result: StudyResult) -> str:
    s = result.summary(0)
    v = s['violations']
    f1, f2, f3 = s['gains']
    boundary = s['first_spill_factor']
    return (f"| {s['scenario']} | {f1:.4f}, {f2:.4f}, {f3:.4f} | {s['runs']} | {s['spills']} "
            f"| {v['(8) eta']} / {v['(9) q_t']} / {v['u1']}, {v['u2']}, {v['u3']} "
            f"| {s['margin_p1']:.2e} | {s['margin_p50']:.2e} | {s['margin_p99']:.2e} "
            f"| {s['margin_min']:.2e} | {'none' if math.isinf(boundary) else boundary:} "
            f"| {s['level_spills']} |")


def _plot(results: list[StudyResult], out: Path) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, len(results), figsize=(4.2 * len(results), 6.5),
                                squeeze=False)
    for column, result in enumerate(results):
        margin = result.eta_margin[0]
        axes[0, column].hist(margin * 1e3, bins=30, color='tab:blue')
        axes[0, column].axvline(0.0, color='tab:red', lw=1)
        axes[0, column].set_title(f'{result.scenario}, f = {result.gains}', fontsize=8)
        axes[0, column].set_xlabel('eta margin eta_c - max|eta| (mrad), factor 1')
        fraction = result.spill_counts() / result.runs
        axes[1, column].plot(result.factors, 100 * fraction, 'o-')
        axes[1, column].set_xlabel('initial-state offset factor')
        axes[1, column].set_ylabel('runs that spill (%)')
        axes[1, column].grid(True, alpha=0.3)
    figure.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'eta_margin.png'
    figure.savefig(path, dpi=120)
    return path


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    gain_sets = [tuple(args.gains)] + ([tuple(args.tuned)] if args.tuned else [])
    results = []
    started = time.perf_counter()
    for paper in gain_sets:
        gains = PidGains.from_paper(*paper)
        for scenario in args.scenarios:
            t0 = time.perf_counter()
            result = run_study(gains, scenario, runs=args.runs, seed=args.seed,
                               factors=tuple(args.factors), horizon=args.horizon)
            print(f'{scenario} {paper}: {result.runs * len(result.factors)} runs in '
                  f'{time.perf_counter() - t0:.1f} s', file=sys.stderr)
            results.append(result)
    print(f'\nMonte Carlo: {args.runs} runs per scenario, seed {args.seed}, horizon '
          f'{args.horizon} s, factors {args.factors} (spill boundary).\n')
    print('| scenario | gains f1, f2, f3 | runs | spills | violations (8) / (9) / u1, u2, u3 '
          '| margin p1 | p50 | p99 | min margin | first spill factor | eq. (7) level '
          'spills |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    for result in results:
        print(_row(result))
    print('\nSpills per disturbance factor:\n')
    print('| scenario | gains | ' + ' | '.join(f'x{f:g}' for f in args.factors) + ' |')
    print('|---|---|' + '---|' * len(args.factors))
    for result in results:
        print(f'| {result.scenario} | {result.gains} | '
              + ' | '.join(str(c) for c in result.spill_counts()) + ' |')
    print('\nMost sensitive draw (slope of the eta margin per half-range, factor 1):\n')
    for result in results:
        slopes = result.sensitivity(0)
        name = max(slopes, key=lambda k: abs(slopes[k]))
        print(f'- {result.scenario} {result.gains}: {name} ({slopes[name]:+.2e} rad); '
              + ', '.join(f'{k} {v:+.1e}' for k, v in slopes.items()))
    if args.sweep != 'none':
        fractions = np.linspace(-0.5, 0.5, 21)
        print(f'\nSweep of {args.sweep} (nominal start, other parameters nominal):\n')
        for paper in gain_sets:
            for scenario in args.scenarios:
                sweep = sweep_parameter(PidGains.from_paper(*paper), scenario, args.sweep,
                                        fractions, horizon=args.horizon)
                low, high = sweep.spill_boundary()
                print(f'- {scenario} {paper}: spills below {low:+.3f} / above {high:+.3f} '
                      f'(relative; nan: none in +-50 %); margin at 0: '
                      f'{sweep.eta_margin[10]:.2e} rad')
    path = _plot(results, args.out)
    print(f'\nplot: {path}; total {time.perf_counter() - started:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
