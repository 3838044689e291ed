"""``figures/pour.gif``: the recorded pour as an animation, 25 frames per second of plant time.

Left, the whole arm in the vertical plane to scale (links, grasp point, tank); right, a
close-up of the tank to scale, in metres from the grasp point: its walls and rim, the liquid
up to its free surface at angle ``q_p`` (blue, amber near the limit, red once
``|eta| >= eta_c``) at the volume the tank holds (it falls as phase II pours), the stream
over the rim while liquid flows out, and under it a bar of ``|eta| / eta_c``. The title line
gives the plant time, the phase, and POURING while phase II's stream runs or SPILLING while
liquid leaves (or ``|eta| >= eta_c``) at any other time. Matplotlib draws the still part
once (again when the phase changes) and, per frame, only what moves (blitting on the Agg
canvas); its animation writers encode the frames: Pillow for the GIF, and ffmpeg for an MP4
beside it when ffmpeg is installed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')

import matplotlib.pyplot as plt  # noqa: E402 - after the backend choice
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from PIL import Image  # noqa: E402

from slosh_analysis.pour_geometry import margin_color, pose, stream  # noqa: E402
from slosh_analysis.track import Track  # noqa: E402
from slosh_model.parameters import PouringSystem  # noqa: E402

__all__ = ['DPI', 'FIGURE_SIZE', 'FRAME_RATE', 'PourFigure', 'write_animation']

FRAME_RATE = 25.0
"""Frames per second of plant time (and of the GIF's playback: it plays in plant time)."""
FIGURE_SIZE = (6.4, 3.2)
"""Inches; with :data:`DPI` a 512 x 256 px frame."""
DPI = 80
CLOSE_UP = ((-0.16, 0.10), (-0.21, 0.05))
"""m from the grasp point: the close-up's x and y limits."""
BAR_END = 1.25
"""Right end of the |eta| / eta_c bar's axis."""
PHASE_NAMES = {0: 'idle / hold', 1: 'forward tilting (phase I)', 2: 'backward tilting (phase III)',
               3: 'pouring (phase II)'}
"""ControllerStatus phase to text."""


class _Clock:
    """The plant-time readout, pasted from character sprites rendered once (monospace).

    Laying out a new string with FreeType costs as much as the rest of a frame, and the clock
    changes every frame: so each character is drawn once, and a frame copies its pixels.
    """

    CHARACTERS = '0123456789.- s'
    FONT = dict(family='monospace', size=9)

    def __init__(self, dpi: float) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.font_manager import FontProperties
        probe = FigureCanvasAgg(Figure(dpi=dpi)).get_renderer()
        width, height, descent = probe.get_text_width_height_descent(
            '0' * 10, FontProperties(**self.FONT), ismath=False)
        self.width = max(1, int(round(width / 10)))
        self.height = int(np.ceil(height)) + 2
        self.sprites = {}
        for character in self.CHARACTERS:
            figure = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
            canvas = FigureCanvasAgg(figure)
            figure.text(0.0, (descent + 1) / self.height, character, ha='left',
                        va='baseline', fontproperties=FontProperties(**self.FONT))
            canvas.draw()
            self.sprites[character] = np.asarray(canvas.buffer_rgba()).copy()

    def paste(self, canvas_rgba: np.ndarray, text: str, right: int, middle: int) -> None:
        """Write ``text`` into the canvas, right-aligned at column ``right``, centred on a row."""
        top = middle - self.height // 2
        for k, character in enumerate(reversed(text)):
            if character == ' ':
                continue  # the background is blank there already
            column = right - (k + 1) * self.width
            canvas_rgba[top:top + self.height, column:column + self.width] = (
                self.sprites[character])


class PourFigure:
    """The figure of one frame, whose moving artists :meth:`show` puts at a new instant.

    Parameters
    ----------
    system : PouringSystem
        Geometry of the description (l1, l2, R, h_t, h_s, l_t).
    critical_angle : float
        eta_c, rad.
    """

    def __init__(self, system: PouringSystem, critical_angle: float) -> None:
        self.system = system
        self.critical_angle = float(critical_angle)
        self.figure = plt.figure(figsize=FIGURE_SIZE, dpi=DPI)
        grid = self.figure.add_gridspec(2, 2, height_ratios=(12, 1), width_ratios=(1, 1),
                                        left=0.07, right=0.98, bottom=0.1, top=0.86,
                                        hspace=0.45, wspace=0.18)
        arm = self.figure.add_subplot(grid[:, 0])
        tank = self.figure.add_subplot(grid[0, 1])
        bar = self.figure.add_subplot(grid[1, 1])
        self.tank_axes = tank
        reach = system.l1 + system.l2
        arm.set_xlim(-0.2, reach + 0.1)
        arm.set_ylim(-0.3, reach)
        arm.set_aspect('equal')
        arm.set_title('arm in the vertical plane [m]', fontsize=8)
        tank.set_xlim(*CLOSE_UP[0])
        tank.set_ylim(*CLOSE_UP[1])
        tank.set_aspect('equal')
        tank.set_title('tank, from the grasp point (to scale) [m]', fontsize=8)
        for axes in (arm, tank):
            axes.tick_params(labelsize=7)
            axes.grid(True, alpha=0.3)
        bar.set_xlim(0.0, BAR_END)
        bar.set_ylim(0.0, 1.0)
        bar.set_yticks([])
        bar.tick_params(labelsize=7)
        bar.axvline(1.0, color='red', linewidth=1.5)
        bar.set_xlabel('|eta| / eta_c', fontsize=7, labelpad=1)
        calm = margin_color(0.0)
        (self.links,) = arm.plot([], [], '-o', color='0.25', linewidth=3, markersize=4,
                                 markerfacecolor='black')
        (self.arm_tank,) = arm.plot([], [], '-', color='0.1', linewidth=1.2)
        self.liquid = tank.fill([0, 0, 0], [0, 0, 0], color=calm)[0]
        (self.surface,) = tank.plot([], [], '-', color='navy', linewidth=1.0)
        (self.walls,) = tank.plot([], [], '-s', color='black', linewidth=2.5, markersize=3,
                                  markevery=[0, 3])
        (self.stream,) = tank.plot([], [], '-', color=calm, linewidth=2.5,
                                   solid_capstyle='round')
        tank.plot([0.0], [0.0], '+', color='black', markersize=8)
        (left, bottom), (right, top) = bar.transData.transform([(0.0, 0.1), (BAR_END, 0.9)])
        height = self.figure.canvas.get_width_height()[1]
        self._bar_rows = slice(int(round(height - top)), int(round(height - bottom)))
        self._bar_left = int(round(left))
        self._bar_pixels_per_unit = (right - left) / BAR_END
        self.figure.text(0.03, 0.95, 'plant time', ha='left', va='center', fontsize=9)
        self.state = self.figure.text(0.27, 0.95, '', ha='left', va='center', fontsize=9)
        width, height = self.figure.canvas.get_width_height()
        self.clock = _Clock(DPI)
        self._clock_at = (int(0.25 * width), int(round(0.05 * height)))
        self.moving = [self.links, self.arm_tank, self.liquid, self.surface, self.walls,
                       self.stream]
        for artist in self.moving:
            artist.set_animated(True)
        self._background = None
        self._grasp_point = np.zeros(2)

    def _set_state(self, text: str) -> None:
        """Redraw the still part of the frame when the phase or spill text changes (rare)."""
        if self._background is not None and text == self.state.get_text():
            return
        self.state.set_text(text)
        self.state.set_color('red' if 'SPILLING' in text else 'black')
        self.figure.canvas.draw()
        self._background = self.figure.canvas.copy_from_bbox(self.figure.bbox)

    def show(self, t: float, q: Sequence[float], eta: float, phase: int,
             volume: float = float('nan'), head: float = float('nan'),
             pouring: bool = False) -> None:
        """Draw plant time ``t``, joints ``q = (q1, q2, q_t)`` and ``eta`` on the canvas.

        ``volume`` (m^3, NaN: the description's) sets the level, ``head`` (m) the stream;
        ``pouring`` says that outflow now is phase II's stream, not a spill.
        """
        at = pose(q[0], q[1], q[2], eta, self.system, volume)
        self._grasp_point = at.grasp
        self.links.set_data([at.base[0], at.elbow[0], at.grasp[0]],
                            [at.base[1], at.elbow[1], at.grasp[1]])
        self.arm_tank.set_data(at.tank[:, 0], at.tank[:, 1])
        ratio = abs(eta) / self.critical_angle
        color = margin_color(ratio)
        tank, liquid = at.tank - at.grasp, at.liquid - at.grasp
        self.liquid.set_xy(liquid)
        self.liquid.set_color(color)
        self.surface.set_data(liquid[2:, 0], liquid[2:, 1])
        self.walls.set_data(tank[:, 0], tank[:, 1])
        jet = stream(at, head, self.system.g) - at.grasp
        self.stream.set_data(jet[:, 0], jet[:, 1])
        self.stream.set_color(color)
        flowing = len(jet) > 0
        alarm = ('   POURING' if pouring and flowing else
                 '   SPILLING' if flowing or (ratio >= 1.0 and not pouring) else '')
        self._set_state(f'{PHASE_NAMES.get(int(phase), "?")}{alarm}')
        canvas = self.figure.canvas
        canvas.restore_region(self._background)
        for artist in self.moving:
            self.figure.draw_artist(artist)
        pixels = np.asarray(canvas.buffer_rgba())
        self.clock.paste(pixels, f'{t:.2f} s', *self._clock_at)
        # The |eta|/eta_c bar: a filled box, cheaper than drawing a patch every frame.
        length = int(round(min(ratio, BAR_END) * self._bar_pixels_per_unit))
        pixels[self._bar_rows, self._bar_left:self._bar_left + length, :3] = (
            np.asarray(color) * 255).round().astype(np.uint8)

    def pixel(self, point: Sequence[float]) -> tuple[int, int]:
        """Return the (row, column) in :meth:`rgb` of a world point drawn in the close-up."""
        x, y = self.tank_axes.transData.transform(np.asarray(point) - self._grasp_point)
        height = self.figure.canvas.get_width_height()[1]
        return int(round(height - y)), int(round(x))

    def rgb(self) -> np.ndarray:
        """Return the frame last shown as an (h, w, 3) uint8 array."""
        return np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        """Release the figure."""
        plt.close(self.figure)


class _CanvasFrames:
    """Grab the canvas as drawn by :meth:`PourFigure.show` instead of redrawing the figure.

    (The writers' own ``grab_frame`` saves the whole figure again, which skips the animated
    artists and costs a full draw per frame.)
    """

    def _canvas_rgba(self) -> memoryview:
        return self.fig.canvas.buffer_rgba()


class _GifWriter(_CanvasFrames, animation.PillowWriter):
    """PillowWriter fed from the canvas, every frame mapped onto one shared palette.

    One palette for all frames keeps them a third of the RGB size in memory and lets Pillow
    compare frames without converting them back (the GIF stores only what changed).
    """

    palette: Image.Image | None = None
    """Set before the first frame (:func:`_palette`)."""

    def grab_frame(self, **savefig_kwargs) -> None:
        frame = Image.frombuffer('RGBA', self.fig.canvas.get_width_height(),
                                 self._canvas_rgba(), 'raw', 'RGBA', 0, 1).convert('RGB')
        self._frames.append(frame.quantize(palette=self.palette, dither=Image.Dither.NONE))


def _palette(frame: PourFigure, t: float, q: Sequence[float]) -> Image.Image:
    """Return a 255-colour palette covering the liquid from calm to spilling (five frames)."""
    width, height = frame.figure.canvas.get_width_height()
    ratios = (0.0, 0.5, 0.8, 0.95, 1.2)
    strip = Image.new('RGB', (width, height * len(ratios)))
    for k, ratio in enumerate(ratios):
        frame.show(t, q, ratio * frame.critical_angle, 1)
        strip.paste(Image.fromarray(frame.rgb()), (0, k * height))
    return strip.quantize(colors=255, method=Image.Quantize.FASTOCTREE)


class _Mp4Writer(_CanvasFrames, animation.FFMpegWriter):
    """FFMpegWriter fed from the canvas (RGBA frames down its pipe)."""

    def grab_frame(self, **savefig_kwargs) -> None:
        self._proc.stdin.write(bytes(self._canvas_rgba()))


def write_animation(track: Track, system: PouringSystem, critical_angle: float,
                    path: str | Path, pour_window: tuple[float, float] | None = None
                    ) -> list[Path]:
    """Write the animation of ``track`` to ``path`` (a GIF), and an MP4 beside it with ffmpeg.

    Parameters
    ----------
    track : Track
        The pour sampled at :data:`FRAME_RATE` (one frame per sample).
    system : PouringSystem
        The description the pour ran.
    critical_angle : float
        eta_c, rad.
    path : path-like
        The GIF's file name.
    pour_window : (float, float), optional
        Plant times of phase II's stream (start of the pour, end of its flow): outflow
        inside is POURING, outside SPILLING.

    Returns
    -------
    list of pathlib.Path
        The files written, the GIF first.

    Raises
    ------
    ValueError
        If the track is empty or not sampled at :data:`FRAME_RATE`.
    """
    if len(track) == 0:
        raise ValueError('the track has no sample: nothing to animate')
    if abs(track.rate - FRAME_RATE) > 1e-9:
        raise ValueError(f'the track must be sampled at {FRAME_RATE:g} Hz, got {track.rate:g}')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    writers: list[tuple[animation.AbstractMovieWriter, Path]] = [
        (_GifWriter(fps=FRAME_RATE), path)]
    if animation.writers.is_available('ffmpeg'):
        writers.append((_Mp4Writer(fps=FRAME_RATE), path.with_suffix('.mp4')))
    frame = PourFigure(system, critical_angle)
    try:
        writers[0][0].palette = _palette(frame, track.t[0], track.q[0])
        for writer, target in writers:
            writer.setup(frame.figure, str(target), dpi=DPI)
        start, end = pour_window or (np.inf, -np.inf)
        for k in range(len(track)):
            frame.show(track.t[k], track.q[k], track.eta[k], track.phase[k],
                       track.volume[k], track.head[k], bool(start <= track.t[k] <= end))
            for writer, _ in writers:
                writer.grab_frame()
        for writer, _ in writers:
            writer.finish()
    finally:
        frame.close()
    return [target for _, target in writers]
