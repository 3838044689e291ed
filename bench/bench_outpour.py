"""Phase II's goals (issue 15) on the offline pour cycle: forward tilt -> Pour -> backward tilt.

Usage::

    python bench/bench_outpour.py              # the goals table, 50 Monte Carlo pours
    python bench/bench_outpour.py --runs 10    # a quicker Monte Carlo

Every row runs :func:`slosh_controller.closed_loop.pour.simulate_pour`: the controller's
supervisor, law, pour design and volume estimator as the node runs them, on eq. (1) with the
volume of docs/OUTPOURING.md as a state (simulated time; the figures are not wall-clock
timings). Gains (f1, f2, f3) = (8, 2.4191, 10) with the 'zvd' tank reference, the default
flow rate (``pour.flow_rate``) and ``load_cell.noise`` = 0.5 % of the full tank's weight.

Monte Carlo: 50 pours of 20 % over the nominal ranges of slosh_analysis.monte_carlo (the
forward tilt's initial-state offsets, the liquid level +-10 %, the viscosity +-50 %, the
tank mass +-10 %) plus the discharge coefficient C_d +-10 %. The level is the *fill*: the
controller is told the volume it pours from (a user fills a known volume), while the plant's
C_d, c and m_t stay unknown to it. The same draws run with the model alone and with the load
cell.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from slosh_analysis.monte_carlo import DetuningRanges, draw_unit_samples, initial_states
from slosh_controller.closed_loop.pour import PourRun, simulate_pour
from slosh_controller.law import ControlCycle
from slosh_controller.parameters import ControllerSettings
from slosh_controller.pour_action import prepare_pour, resolve_pour_request, warm_up_design
from slosh_controller.tilt_action import fast_hold_reference
from slosh_model.description import load_config
from slosh_model.liquid import rest_volume
from slosh_model.pour_design import PourProfile, flow_profile

GAINS = {'gains.p': 8.0, 'gains.d': 2.4191, 'gains.i': 10.0}
FRACTIONS = (0.10, 0.20, 0.40)
DISCHARGE_RANGE = 0.10
"""C_d (1 +- 10 %)."""


def settings(feedback: str) -> ControllerSettings:
    """Return the bench's controller parameters (volume_feedback ``feedback``)."""
    return ControllerSettings.from_values({**GAINS, 'tank_reference': 'zvd',
                                           'volume_feedback': feedback})


def monte_carlo(runs: int, seed: int, feedback: str) -> list[PourRun]:
    """Run ``runs`` pours of 20 % with the sampled plants, fills and starts."""
    config = load_config()
    system = config.system
    unit = draw_unit_samples(runs, seed)
    q0, q_dot0 = initial_states('forward', unit, config=config)
    detuning = DetuningRanges()
    discharge = np.random.default_rng(seed + 1).uniform(-1.0, 1.0, runs)
    results = []
    for k in range(runs):
        level, viscosity, mass = unit[k, 4:7] * np.array(
            [detuning.liquid_level, detuning.viscosity, detuning.tank_mass])
        plant = system.replace(c=system.c * (1.0 + viscosity),
                               m_t=system.m_t * (1.0 + mass),
                               discharge_coefficient=system.discharge_coefficient
                               * (1.0 + DISCHARGE_RANGE * discharge[k]))
        fill = rest_volume(system) * (1.0 + level)
        results.append(simulate_pour(0.2 * fill, settings=settings(feedback), plant=plant,
                                     fill=fill, q0=q0[k], q_dot0=q_dot0[k], seed=seed + k))
    return results


def cycle_costs(blocks: int = 7, cycles: int = 500) -> tuple[float, float, float, float]:
    """Wall costs of the law's compiled cycle and of a pour's cycle, and of a design.

    The law: ``ControlCycle`` at the lip. The pour's cycle: ``PourPhase.update`` (the
    estimator, the cut-off check every 10 ms) along the designed motion. The two run in
    alternating blocks (a busy machine slows both alike); returns the median block cost of
    each (s), the median of the block ratios, and the cost of ``prepare_pour`` of a 20 % goal
    (what the node does once when a goal arrives).
    """
    config = load_config()
    volume = rest_volume(config.system)
    base = settings('model')
    law = ControlCycle(config.system, base.law_settings())
    arm = (0.5 * np.pi, -0.5 * np.pi)
    lip = (*arm, -config.design.critical_angle)
    law.start(fast_hold_reference(np.array(lip)), 1e-3, 0.0)
    request = resolve_pour_request(0.2 * volume, 0.0, 0.0, contents=volume,
                                   default_flow_rate=base.pour_flow_rate,
                                   default_timeout=base.pour_timeout)
    warm_up_design(config)  # as the node does when it starts
    begin = time.perf_counter()
    phase = prepare_pour(request, lip, (0.0, 0.0, 0.0), config, base, 1e-3)
    design_cost = time.perf_counter() - begin
    t = np.arange(blocks * cycles) * 1e-3
    motion, rate, _ = phase.plan.motion(t)
    for k in range(100):  # warm-up
        law(lip, (0.0, 0.0, 0.0), k * 1e-3, 1e-3)
    costs = np.zeros((blocks, 2))
    for block in range(blocks):
        begin = time.perf_counter()
        for k in range(cycles):
            law(lip, (0.0, 0.0, 0.0), k * 1e-3, 1e-3)
        costs[block, 0] = (time.perf_counter() - begin) / cycles
        begin = time.perf_counter()
        for k in range(block * cycles, (block + 1) * cycles):
            phase.update(t[k], (*arm, motion[k]), (0.0, 0.0, rate[k]), 1e-3)
        costs[block, 1] = (time.perf_counter() - begin) / cycles
    law_cost, pour_cost = np.median(costs, axis=0)
    return law_cost, pour_cost, float(np.median(costs[:, 1] / costs[:, 0])), design_cost


def percent(value: float) -> str:
    """Format a fraction as a signed percentage."""
    return f'{100.0 * value:+.2f} %'


def main() -> None:
    """Print the goals table of issue 15."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=50, help='Monte Carlo pours (default 50)')
    parser.add_argument('--seed', type=int, default=15)
    args = parser.parse_args()
    begin = time.perf_counter()
    volume = rest_volume(load_config().system)
    rows: list[tuple[str, str, str]] = []
    nominal: dict[str, list[PourRun]] = {}
    for feedback, label, goal in (('model', 'model only', '<= +-2 %'),
                                  ('load_cell', 'load cell (0.5 % FS noise)', '<= +-1 %')):
        nominal[feedback] = [simulate_pour(f * volume, settings=settings(feedback))
                             for f in FRACTIONS]
        errors = ', '.join(f'{int(100 * f)} %: {percent(r.pour_error)}'
                           for f, r in zip(FRACTIONS, nominal[feedback]))
        dribbles = sum(r.dribbles for r in nominal[feedback])
        rows.append((f'pour error, {label}, nominal', f'{errors}; dribbles {dribbles}', goal))
    spread: dict[str, list[PourRun]] = {}
    for feedback in ('load_cell', 'model'):
        spread[feedback] = monte_carlo(args.runs, args.seed, feedback)
    cell = np.array([r.pour_error for r in spread['load_cell']])
    rows.append((f'Monte Carlo {args.runs} x 20 %, load cell',
                 f'p95 |error| {100 * np.percentile(np.abs(cell), 95):.2f} %, max |error| '
                 f'{100 * np.max(np.abs(cell)):.2f} %, dribbles '
                 f'{sum(r.dribbles for r in spread["load_cell"])}, failed '
                 f'{sum(not r.succeeded for r in spread["load_cell"])}',
                 'p95 <= 1 %, 0 dribbles'))
    alone = np.array([r.pour_error for r in spread['model']])
    p5, p50, p95 = np.percentile(alone, [5, 50, 95])
    rows.append((f'Monte Carlo {args.runs} x 20 %, model only',
                 f'error p5 {percent(p5)}, median {percent(p50)}, p95 {percent(p95)}, '
                 f'p95 |error| {100 * np.percentile(np.abs(alone), 95):.2f} %, dribbles '
                 f'{sum(r.dribbles for r in spread["model"])}',
                 'report (C_d +-10 % unobserved)'))
    every = [r for runs in (*nominal.values(), *spread.values()) for r in runs]
    lost = max(r.spilled_tilting for r in every)
    rows.append(('liquid lost in the tilting phases', f'max {lost:.3g} m^3 over '
                 f'{len(every)} cycles', '0 m^3'))
    cycle = nominal['model'][1]
    spread_cycles = np.array([r.cycle_time for runs in spread.values() for r in runs])
    rows.append(('whole cycle, 20 %, default flow rate',
                 f'{cycle.cycle_time:.2f} s (forward {cycle.forward_time:.2f} s, pour '
                 f'{cycle.pour_time:.2f} s, backward to settling '
                 f'{cycle.cycle_time - cycle.forward_time - cycle.pour_time:.2f} s); Monte '
                 f'Carlo max {np.max(spread_cycles):.2f} s', '<= 15 s'))
    width = max(len(row[0]) for row in rows)
    print(f'{"figure":<{width}} | measured | goal')
    for name, value, goal in rows:
        print(f'{name:<{width}} | {value} | {goal}')
    profile = PourProfile()
    print(f'\nflow-rate profile (20 %, model only): septic rise to Q_hold = '
          f'{profile.flow_rate:.3g} m^3/s in {profile.rise_time:g} s, hold, anticipated '
          f'cut-off ({profile.cutoff_duration:g} s blend, ZVD-shaped); peak plant flow '
          f'{cycle.peak_flow_rate:.3g} m^3/s')
    start = cycle.forward_time
    print('t from the pour start (s) | designed Q (m^3/s) | plant Q (m^3/s) | q_t (rad)')
    for t in np.arange(0.0, cycle.pour_time + 1.01, 0.5):
        at = np.searchsorted(cycle.t, start + t)
        if at >= cycle.t.size:
            break
        designed = (f'{float(flow_profile(np.array([t]), profile)[0]):18.3g}'
                    if t < cycle.cutoff_time else f'{"cut-off":>18}')
        print(f'{t:25.1f} | {designed} | {cycle.flow_rate[at]:15.3g} | '
              f'{cycle.tank_angle[at]:+.4f}')
    law_cost, pour_cost, ratio, design_cost = cycle_costs()
    print(f'\ncompute, measured here (median of alternating blocks): a pour cycle (estimate + '
          f'cut-off check) costs {ratio:.0f}x the law\'s compiled cycle ({law_cost * 1e6:.1f} '
          f'us; the pour cycle {pour_cost * 1e6:.0f} us); designing a 20 % goal costs '
          f'{design_cost / law_cost:.0f}x it ({design_cost * 1e3:.0f} ms, once, when the goal '
          'arrives)')
    print(f'({len(every)} simulated cycles in {time.perf_counter() - begin:.0f} s wall; '
          f'the estimate triggered the cut-off at {cycle.cutoff_time:.2f} s)')


if __name__ == '__main__':
    main()
