"""The Foxglove layout shipped as ``docs/foxglove/slosh-layout.json``, built with foxglove-sdk.

A 3D panel on ``/slosh/scene`` (the arm, the tank, the liquid) beside plots of
``/slosh/signals``: eta against +-eta_c, q_t against its reference, and u_i against +-u_p,i.
The same layout opens a recording (``recording.mcap``) and a live pour (``slosh-pour --live``),
which carry the same two topics. ``python -m slosh_analysis.foxglove_layout FILE`` writes it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import foxglove.layouts as fl

from slosh_analysis.scene import FRAME_ID, SCENE_TOPIC, SIGNALS_TOPIC

__all__ = ['layout', 'layout_json']

LIMIT = dict(color='#d62728', line_style='dashed')
"""Style of a bound's series."""


def _series(field: str, label: str, **style) -> fl.PlotSeries:
    return fl.PlotSeries(value=f'{SIGNALS_TOPIC}.{field}', label=label, enabled=True,
                         timestamp_method='receiveTime', **style)


def _plot(title: str, ylabel: str, series: list[fl.PlotSeries]) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=series, show_legend=True, legend_display='floating', y_axis_label=ylabel,
        is_synced=True))


def layout() -> fl.Layout:
    """Return the slosh layout."""
    scene = fl.ThreeDeePanel(title='pour (3D scene)', config=fl.ThreeDeeConfig(
        follow_tf=FRAME_ID,
        topics={SCENE_TOPIC: fl.BaseRendererSceneUpdateTopicSettings(visible=True)},
        camera_state=fl.ThreeDeeCameraState(target=(1.0, 0.0, 0.9), distance=3.5, phi=80.0,
                                            theta_offset=0.0, perspective=True)))
    eta = _plot('eta against +-eta_c (constraint (8))', 'rad', [
        _series('eta', 'eta'), _series('eta_c', '+eta_c', **LIMIT),
        _series('minus_eta_c', '-eta_c', **LIMIT)])
    tank = _plot('q_t against its reference', 'rad', [
        _series('q_t', 'q_t'), _series('q_t_reference', 'q_t reference', line_style='dashed'),
        _series('minus_eta_c', '-eta_c (constraint (9))', **LIMIT)])
    forces = [_plot(f'u{i + 1} against +-u_p,{i + 1}', 'N m', [
        _series(f'u[{i}]', f'u{i + 1}'), _series(f'u_limit[{i}]', f'+u_p,{i + 1}', **LIMIT),
        _series(f'minus_u_limit[{i}]', f'-u_p,{i + 1}', **LIMIT)]) for i in range(3)]
    plots = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(content=eta), fl.SplitItem(content=tank),
        fl.SplitItem(content=fl.SplitContainer(direction='row', items=[
            fl.SplitItem(content=panel) for panel in forces]))])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=1.2, content=scene), fl.SplitItem(content=plots)]))


def layout_json() -> str:
    """Return the layout as the JSON text of the shipped file (indented, newline at the end)."""
    import json
    return json.dumps(json.loads(layout().to_json()), indent=2) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Write the layout to the file named by the only argument."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print('usage: python -m slosh_analysis.foxglove_layout FILE', file=sys.stderr)
        return 2
    Path(args[0]).write_text(layout_json())
    return 0


if __name__ == '__main__':
    sys.exit(main())
