"""Benchmark of the offline closed loop (slosh_controller.closed_loop.simulate_tilt).

Usage::

    python bench/bench_closed_loop.py                 # batches 1 16 64 256, 30 s forward
    python bench/bench_closed_loop.py --batches 1 64 --no-reference

Measures, in one process:

- wall time of a 30 s forward run (Section IV, paper gains, 1 kHz) for batch sizes 1, 16,
  64, 256, amortized per run (goal <= 0.1 s per 30 s run);
- the same 30 s run through solve_ivp: the law at 1 kHz with a zero-order hold, each 1 ms
  interval integrated by ``slosh_model.integrator.reference_step`` (DOP853, rtol 1e-10,
  atol 1e-12) -- the same discrete controller, so the q difference is the integrator's;
  printed as a time ratio, with the max |q| difference over the run;
- the law's compute per cycle (one state, and per state in a batch of 256), in us.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from slosh_controller.closed_loop import forward_tilt, simulate_tilt
from slosh_controller.law import LawSettings, PidGains, TiltLaw
from slosh_model.description import load_config
from slosh_model.dynamics import plant_vector_field
from slosh_model.integrator import reference_step
from slosh_model.trajectories import TabulatedTrajectory

DT = 1e-3


def _gains(batch: int | None) -> PidGains:
    f1, f2, f3 = load_config().design.paper_gains
    if batch is None:
        return PidGains.from_paper(f1, f2, f3)
    return PidGains.from_paper(np.full(batch, f1), f2, f3)


def time_batches(batches: list[int], horizon: float, record_every: int,
                 repeat: int) -> tuple[dict[int, float], dict[int, float]]:
    """Best-of-``repeat`` wall and CPU time (s) of one simulate_tilt call per batch size.

    Repeats stop once a batch has used 20 s; the CPU time (this process) is less sensitive
    to other load on the machine than the wall time.
    """
    scenario = forward_tilt(horizon=horizon)
    simulate_tilt(_gains(2), forward_tilt(horizon=0.01))  # compile and warm caches
    wall, cpu = {}, {}
    for batch in batches:
        spent = 0.0
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            simulate_tilt(_gains(batch), scenario, record_every=record_every)
            elapsed = time.perf_counter() - t0
            wall[batch] = min(wall.get(batch, np.inf), elapsed)
            cpu[batch] = min(cpu.get(batch, np.inf), time.process_time() - c0)
            spent += elapsed
            if spent > 20.0:
                break
    return wall, cpu


def reference_run(horizon: float) -> tuple[np.ndarray, float]:
    """Run the law at 1 kHz, each ZOH interval by solve_ivp; return states and wall time."""
    config = load_config()
    scenario = forward_tilt(config, horizon=horizon)
    design = config.design
    law = TiltLaw(config.system, LawSettings(gains=_gains(None), k1=design.k1, k2=design.k2,
                                             torque_limits=design.torque_limits))
    reference = dataclasses.replace(scenario.reference, arm=TabulatedTrajectory(
        scenario.reference.arm, DT, horizon))
    steps = int(round(horizon / DT))
    x = np.concatenate([scenario.q0, scenario.q_dot0])
    states = np.empty((steps + 1, 8))
    t0 = time.perf_counter()
    for k in range(steps + 1):
        states[k] = x
        if k == steps:
            break
        out = law.update(k * DT, DT, x[:3], x[4:7], reference)
        x = reference_step(plant_vector_field, k * DT, x, out.generalized_force, DT,
                           config.system)
    return states, time.perf_counter() - t0


def law_cycle_us(batch: int | None, calls: int = 5000) -> float:
    """Mean wall time of TiltLaw.update, us per call."""
    config = load_config()
    scenario = forward_tilt(config, horizon=5.0)
    law = TiltLaw(config.system, LawSettings(gains=_gains(batch)),
                  () if batch is None else (batch,))
    reference = dataclasses.replace(scenario.reference, arm=TabulatedTrajectory(
        scenario.reference.arm, DT, 5.0))
    shape = (8,) if batch is None else (batch, 8)
    x = np.broadcast_to(np.concatenate([scenario.q0, scenario.q_dot0]), shape).copy()
    law.update(0.0, DT, x[..., :3], x[..., 4:7], reference)
    t0 = time.perf_counter()
    for k in range(calls):
        law.update((k % 5000) * DT, DT, x[..., :3], x[..., 4:7], reference)
    return (time.perf_counter() - t0) / calls * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--batches', type=int, nargs='+', default=[1, 16, 64, 256])
    parser.add_argument('--horizon', type=float, default=30.0)
    parser.add_argument('--record-every', type=int, default=10,
                        help='series decimation of the batch runs (memory)')
    parser.add_argument('--repeat', type=int, default=3, help='best of n (wall and CPU)')
    parser.add_argument('--no-reference', action='store_true', help='skip solve_ivp')
    args = parser.parse_args(argv)

    times, cpu = time_batches(args.batches, args.horizon, args.record_every, args.repeat)
    print(f'\nforward tilt, {args.horizon:g} s at 1 kHz, paper gains, record_every '
          f'{args.record_every}, best of {args.repeat}\n')
    print('| batch | wall (s) | per run, wall (s) | per run, CPU (s) | goal <= 0.1 s |')
    print('|---|---|---|---|---|')
    for batch, wall in times.items():
        print(f'| {batch} | {wall:.2f} | {wall / batch:.4f} | {cpu[batch] / batch:.4f} | '
              f"{'yes' if wall / batch <= 0.1 else 'no'} |")

    print(f'\nlaw per cycle: {law_cycle_us(None):.1f} us (one state); '
          f'{law_cycle_us(256, 1000) / 256:.2f} us per state in a batch of 256')

    if not args.no_reference:
        t0 = time.perf_counter()
        fast = simulate_tilt(_gains(None), forward_tilt(horizon=args.horizon))
        fast_time = time.perf_counter() - t0
        states, reference_time = reference_run(args.horizon)
        difference = np.max(np.abs(fast.q - states[:, :4]))
        best = min(times, key=lambda b: times[b] / b) if times else 1
        single = times.get(1, fast_time)
        amortized = times.get(best, fast_time) / best
        print(f'\nsolve_ivp reference (ZOH per 1 ms, reference_step DOP853 rtol 1e-10): '
              f'{reference_time:.1f} s; ratio {reference_time / single:.0f}x vs simulate_tilt '
              f'batch 1 ({single:.3f} s), {reference_time / amortized:.0f}x '
              f'vs the best amortized run (batch {best})')
        print(f'max |q - q_ref| over the run: {difference:.2e} rad')
    return 0


if __name__ == '__main__':
    sys.exit(main())
