"""Benchmark of what the pour's pictures add to a pour: figures/pour.gif and /slosh/scene.

Builds a pour-like record (a forward tilt to -eta_c, a hold and a tilt back, eta swinging)
of ``--plant-time`` s at 1 kHz, then times, in this one process: the GIF at 25 frames per
second of plant time (``slosh_analysis.animation``), the 50 Hz scene and signals
(``slosh_analysis.scene``), and as the baseline a plain matplotlib figure saved as PNG (the
cost of one of the pour's 21 PNG figures). It prints seconds, ratios to the baseline and the
GIF's size. Goals (issue 11): the GIF at most 8 MB and at most 15 s added to a pour here.
This prints figures; it is not a test.

Usage::

    source env.sh
    python bench/bench_animation.py                  # 23 s of plant time (a default pour)
    python bench/bench_animation.py --plant-time 10
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use('Agg')

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from slosh_analysis.animation import FRAME_RATE, write_animation  # noqa: E402
from slosh_analysis.scene import SCENE_RATE, encoded_track  # noqa: E402
from slosh_analysis.track import resample  # noqa: E402
from slosh_model.description import load_config  # noqa: E402


def pour_like(duration: float, critical_angle: float) -> dict:
    t = np.arange(0.0, duration, 1e-3)
    tilt = np.clip(t / 2.0, 0.0, 1.0) - np.clip((t - 0.6 * duration) / 2.0, 0.0, 1.0)
    q = np.stack([np.full_like(t, math.pi / 2), np.full_like(t, -math.pi / 2),
                  -critical_angle * tilt], axis=1)
    eta = 0.9 * critical_angle * np.sin(2 * math.pi * t / 1.4) * np.exp(-t / duration)
    return dict(t=t, q=q, liquid_t=t, liquid_angle=q[:, 2] + eta, eta=eta, status_t=t,
                phase=np.where(t < 0.6 * duration, 1, 2), tank_reference=q[:, 2],
                generalized_force=np.zeros((len(t), 3)))


def baseline_png(directory: Path, repeats: int = 5) -> float:
    """Mean s to draw and save one 7 x 4 in line plot of 5000 points as PNG (dpi 100)."""
    x = np.linspace(0.0, 10.0, 5000)
    began = time.perf_counter()
    for k in range(repeats):
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(x, np.sin(x + k))
        ax.grid(True)
        fig.tight_layout()
        fig.savefig(directory / f'baseline{k}.png', dpi=100)
        plt.close(fig)
    return (time.perf_counter() - began) / repeats


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--plant-time', type=float, default=23.0,
                        help='s of plant time of the record (default: a default pour)')
    args = parser.parse_args()
    config = load_config()
    eta_c = float(config.design.critical_angle)
    arrays = pour_like(args.plant_time, eta_c)
    with tempfile.TemporaryDirectory() as folder:
        directory = Path(folder)
        before = baseline_png(directory)
        began = time.perf_counter()
        track = resample(FRAME_RATE, **arrays)
        gif = write_animation(track, config.system, eta_c, directory / 'pour.gif')[0]
        gif_time = time.perf_counter() - began
        size = gif.stat().st_size
        began = time.perf_counter()
        samples = list(encoded_track(resample(SCENE_RATE, **arrays), config.system, eta_c,
                                     config.design.torque_limits))
        scene_time = time.perf_counter() - began
        after = baseline_png(directory)
    baseline = (before + after) / 2
    print(f'plant time {args.plant_time:g} s: {len(track)} frames, {len(samples)} scene samples')
    print(f'baseline PNG figure: {baseline * 1e3:.0f} ms (before {before * 1e3:.0f}, after '
          f'{after * 1e3:.0f})')
    print(f'pour.gif: {gif_time:.2f} s = {gif_time / baseline:.0f} baseline figures '
          f'({gif_time / len(track) * 1e3:.1f} ms per frame), {size / 1e6:.2f} MB '
          f'(goal <= 8 MB)')
    print(f'/slosh/scene + /slosh/signals: {scene_time:.2f} s = '
          f'{scene_time / baseline:.1f} baseline figures')
    print(f'added to a pour: {gif_time + scene_time:.2f} s (goal <= 15 s here)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
