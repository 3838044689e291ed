"""The pour's pictures without ROS: geometry, resampling, animation, 3D scene, live server."""

from __future__ import annotations

import json
import math
import socket

import numpy as np
import pytest
from PIL import Image

from slosh_analysis.animation import FRAME_RATE, PourFigure, write_animation
from slosh_analysis.live import LiveView
from slosh_analysis.pour_geometry import SPILL_RGB, STREAM_DROP, margin_color, pose, stream
from slosh_analysis.scene import (
    SCENE_RATE,
    SCENE_TOPIC,
    SIGNALS_TOPIC,
    encoded_track,
    scene_decoder,
    scene_update,
)
from slosh_analysis.track import Sample, grid, resample
from slosh_model.description import load_config
from slosh_testing.foxglove_client import SUBPROTOCOLS, receive

CONFIG = load_config()
SYSTEM = CONFIG.system
ETA_C = float(CONFIG.design.critical_angle)
LIMITS = tuple(CONFIG.design.torque_limits)
START = (math.pi / 2, -math.pi / 2)
"""Section IV's arm: the grasp point at (1, 1)."""


def recorded_like(duration: float, spill: bool = False, rate: float = 1000.0):
    """Arrays like a recording: a tilt to -eta_c, eta swinging (beyond eta_c if spill)."""
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    q_t = -ETA_C * np.clip(t / max(duration, 1e-9), 0.0, 1.0)
    swing = (1.3 if spill else 0.6) * ETA_C * np.sin(2 * math.pi * t / 1.5)
    q = np.stack([np.full_like(t, START[0]), np.full_like(t, START[1]), q_t], axis=1)
    eta = swing
    return dict(t=t, q=q, liquid_t=t, liquid_angle=q_t + eta, eta=eta, status_t=t,
                phase=np.ones_like(t, dtype=int), tank_reference=q_t,
                generalized_force=np.tile([1.0, 2.0, 3.0], (len(t), 1)))


# -- geometry ----------------------------------------------------------------------------------
def test_geometry_grasp_point_and_tank_to_scale():
    at = pose(START[0], START[1], 0.0, 0.0, SYSTEM)
    np.testing.assert_allclose(at.grasp, [1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(at.elbow, [0.0, 1.0], atol=1e-12)
    width = np.linalg.norm(at.tank[3] - at.tank[0])
    height = np.linalg.norm(at.tank[0] - at.tank[1])
    assert width == pytest.approx(SYSTEM.R)
    assert height == pytest.approx(SYSTEM.h_t)
    # At rest the liquid is h_s deep and its surface l_t below the grasp point.
    assert at.liquid[2, 1] == pytest.approx(1.0 - SYSTEM.l_t)
    assert at.liquid[2, 1] - at.liquid[1, 1] == pytest.approx(SYSTEM.h_s)


def test_geometry_surface_reaches_the_rim_at_eta_c():
    tilted = -ETA_C / 2
    for eta, reaches in ((0.98 * ETA_C, False), (ETA_C, True), (-ETA_C, True)):
        at = pose(START[0], START[1], tilted, eta, SYSTEM)
        rim_height = [np.dot(at.tank[k] - at.tank[1], at.up) for k in (0, 3)]
        surface_height = [np.dot(at.liquid[k] - at.liquid[0], at.up) for k in (-1, 2)]
        touches = any(abs(s - r) < 1e-4 for s, r in zip(surface_height, rim_height))
        assert touches == reaches, eta
        # The surface is at eta to the bottom and q_p = q_t + eta to the horizontal.
        direction = at.liquid[2] - at.liquid[-1]
        if not reaches:
            assert math.atan2(direction[1], direction[0]) == pytest.approx(tilted + eta)


def _area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@pytest.mark.parametrize(('fraction', 'eta'), [(1.0, 0.2), (0.6, -0.5), (0.3, 0.9),
                                               (0.1, -1.2)])
def test_geometry_liquid_holds_the_volume(fraction, eta):
    """Below the rim, the drawn section times the depth W is the volume.

    Both cases of docs/OUTPOURING.md: walls wet, and the bottom exposed (a small volume at a
    steep eta).
    """
    from slosh_model.liquid import rest_volume
    from slosh_model.outpouring import head
    volume = fraction * rest_volume(SYSTEM)
    assert head(volume, eta, SYSTEM) == 0.0
    at = pose(START[0], START[1], -0.3, eta, SYSTEM, volume)
    assert _area(at.liquid) * SYSTEM.tank_depth == pytest.approx(volume, rel=1e-9)
    # Inside the walls and above the bottom.
    local = (at.liquid - at.tank[1]) @ np.stack([at.across, at.up], axis=1)
    assert np.all(local[:, 0] >= -1e-12) and np.all(local[:, 0] <= SYSTEM.R + 1e-12)
    assert np.all(local[:, 1] >= -1e-12) and np.all(local[:, 1] <= SYSTEM.h_t + 1e-12)


def test_geometry_level_falls_with_the_volume():
    from slosh_model.liquid import rest_volume
    full = pose(START[0], START[1], 0.0, 0.0, SYSTEM)
    half = pose(START[0], START[1], 0.0, 0.0, SYSTEM, 0.5 * rest_volume(SYSTEM))
    assert full.liquid[2, 1] - half.liquid[2, 1] == pytest.approx(SYSTEM.h_s / 2)
    np.testing.assert_allclose(full.tank, half.tank)  # the tank stays where it is


def test_stream_leaves_over_the_lip_while_there_is_head():
    for eta in (0.6, -0.6):  # the tank tilted toward the wall it pours over
        at = pose(START[0], START[1], -np.sign(eta) * 0.5, eta, SYSTEM, 2.0e-3)
        assert len(stream(at, 0.0, SYSTEM.g)) == 0
        assert len(stream(at, math.nan, SYSTEM.g)) == 0
        jet = stream(at, 0.005, SYSTEM.g)
        np.testing.assert_allclose(jet[0], at.lip)
        # The lip is the rim of the wall the surface rises to (tank[3] right, tank[0] left).
        np.testing.assert_allclose(at.lip, at.tank[3] if eta > 0 else at.tank[0])
        assert jet[-1, 1] == pytest.approx(at.lip[1] - STREAM_DROP)
        assert np.all(np.diff(jet[:, 1]) < 0.0)  # it falls
        # It leaves outward, away from the tank's axis.
        assert np.dot(jet[1] - jet[0], at.outward) > 0.0


def test_margin_color_turns_red_at_eta_c():
    assert margin_color(0.0) != SPILL_RGB
    assert margin_color(0.999) != SPILL_RGB
    assert margin_color(1.0) == SPILL_RGB
    assert margin_color(-1.5) == SPILL_RGB


# -- resampling --------------------------------------------------------------------------------
def test_grid_and_zero_order_hold():
    assert len(grid(0.0, 2.0, 25.0)) == 51
    assert len(grid(1.0, 0.5, 25.0)) == 0
    with pytest.raises(ValueError, match='rate'):
        grid(0.0, 1.0, 0.0)
    arrays = recorded_like(1.0)
    track = resample(50.0, **arrays)
    assert len(track) == 51
    k = 10
    exact = int(round(track.t[k] * 1000.0))
    assert track.eta[k] == arrays['eta'][exact]
    np.testing.assert_array_equal(track.q[k], arrays['q'][exact])


# -- animation ---------------------------------------------------------------------------------
def _rim_point(q_t: float, eta: float) -> np.ndarray:
    """Just inside the right rim (the side eta > 0 lifts the liquid to), world (x, y)."""
    at = pose(START[0], START[1], q_t, eta, SYSTEM)
    return at.tank[3] - 0.008 * at.across - 0.006 * at.up


def _mean_rgb(rgb: np.ndarray, pixel: tuple[int, int]) -> np.ndarray:
    row, column = pixel
    return rgb[row - 1:row + 2, column - 1:column + 2].reshape(-1, 3).mean(axis=0)


def _rim_pixel(figure: PourFigure, q_t: float, eta: float) -> np.ndarray:
    figure.show(0.0, (START[0], START[1], q_t), eta, 1)
    return _mean_rgb(figure.rgb(), figure.pixel(_rim_point(q_t, eta)))


RED = np.array(SPILL_RGB) * 255


def test_frame_rim_turns_red_when_the_liquid_spills():
    figure = PourFigure(SYSTEM, ETA_C)
    try:
        calm = _rim_pixel(figure, -ETA_C / 2, 0.3 * ETA_C)
        spilling = _rim_pixel(figure, -ETA_C / 2, 1.1 * ETA_C)
    finally:
        figure.close()
    assert np.all(calm > 200), calm  # background: the liquid is below the rim
    assert np.abs(spilling - RED).max() < 40, spilling


def test_frame_draws_the_stream_while_liquid_flows_out():
    q = (START[0], START[1], -0.6)
    at = pose(*q, 0.6, SYSTEM, 2.0e-3)
    point = stream(at, 0.006, SYSTEM.g)[6]  # half-way down the jet, outside the tank
    figure = PourFigure(SYSTEM, ETA_C)
    try:
        figure.show(0.0, q, 0.6, 3, 2.0e-3, 0.0)
        dry = _mean_rgb(figure.rgb(), figure.pixel(point))
        figure.show(0.0, q, 0.6, 3, 2.0e-3, 0.006, pouring=True)
        flowing = _mean_rgb(figure.rgb(), figure.pixel(point))
        title = figure.state.get_text()
    finally:
        figure.close()
    assert np.all(dry > 200), dry  # background
    assert np.abs(flowing - RED).max() < 60, flowing  # the stream, in the liquid's colour
    assert 'POURING' in title and 'SPILLING' not in title


def test_gif_has_25_fps_of_plant_time(tmp_path):
    duration = 2.0
    track = resample(FRAME_RATE, **recorded_like(duration, spill=True))
    paths = write_animation(track, SYSTEM, ETA_C, tmp_path / 'pour.gif')
    assert paths[0] == tmp_path / 'pour.gif'
    with Image.open(paths[0]) as gif:
        assert gif.n_frames == round(duration * FRAME_RATE) + 1
        assert gif.info['duration'] == pytest.approx(1000.0 / FRAME_RATE, abs=1)
        assert gif.size == (512, 256)
        # Through the GIF's palette too: the rim is red where the liquid spills, not elsewhere.
        figure = PourFigure(SYSTEM, ETA_C)
        try:
            for k, spills in ((int(np.argmax(track.eta)), True),
                              (int(np.argmin(np.abs(track.eta))), False)):
                q_t, eta = track.q[k, 2], track.eta[k]
                assert (eta >= ETA_C) == spills
                figure.show(track.t[k], track.q[k], eta, 1)
                pixel = figure.pixel(_rim_point(q_t, eta))
                gif.seek(k)
                color = _mean_rgb(np.asarray(gif.convert('RGB')), pixel)
                assert (np.abs(color - RED).max() < 40) == spills, (k, color)
        finally:
            figure.close()
    with pytest.raises(ValueError, match='Hz'):
        write_animation(resample(10.0, **recorded_like(0.2)), SYSTEM, ETA_C,
                        tmp_path / 'x.gif')


# -- scene -------------------------------------------------------------------------------------
def _decode():
    from foxglove.messages import SceneUpdate
    schema = SceneUpdate.get_schema()
    assert (schema.name, schema.encoding) == ('foxglove.SceneUpdate', 'protobuf')
    return scene_decoder(schema.data)


def test_scene_update_decodes_with_the_foxglove_schema():
    decode = _decode()
    calm = decode(scene_update(1.25, (START[0], START[1], -0.2), 0.1, SYSTEM, ETA_C).encode())
    entities = {e['id']: e for e in calm['entities']}
    assert set(entities) == {'arm', 'tank', 'liquid'}
    assert entities['arm']['timestamp'] == '1970-01-01T00:00:01.250Z'
    assert all(e['frameId'] == 'world' for e in entities.values())
    arm = entities['arm']['lines'][0]['points']
    # Foxglove (x, z) is the model's vertical plane: the grasp point (1, 1).
    assert arm[-1]['x'] == pytest.approx(1.0) and arm[-1]['z'] == pytest.approx(1.0)
    cube = entities['tank']['cubes'][0]
    assert cube['size']['z'] == pytest.approx(SYSTEM.h_t)
    quaternion = cube['pose']['orientation']
    assert -2 * math.asin(quaternion['y']) == pytest.approx(-0.2)
    triangles = entities['liquid']['triangles'][0]
    assert len(triangles['points']) % 3 == 0
    spill = decode(scene_update(0.0, (START[0], START[1], -0.2), 1.2 * ETA_C, SYSTEM,
                                ETA_C).encode())
    color = {e['id']: e for e in spill['entities']}['liquid']['triangles'][0]['color']
    assert (color.get('r', 0), color.get('g', 0)) == pytest.approx(SPILL_RGB[:2])
    assert triangles['color'] != color


def test_encoded_track_is_50_hz_and_skips_missing_data():
    arrays = recorded_like(1.0)
    track = resample(SCENE_RATE, **arrays)
    samples = list(encoded_track(track, SYSTEM, ETA_C, LIMITS))
    assert len(samples) == 51
    assert np.diff([s.plant_time_ns for s in samples]) == pytest.approx(20e6)
    signals = json.loads(samples[5].signals)
    assert signals['eta_c'] == ETA_C and signals['minus_eta_c'] == -ETA_C
    assert signals['u_limit'] == list(LIMITS) and signals['u'] == [1.0, 2.0, 3.0]
    arrays['liquid_t'] = arrays['liquid_t'][:0]
    arrays['eta'] = arrays['eta'][:0]
    arrays['liquid_angle'] = arrays['liquid_angle'][:0]
    assert list(encoded_track(resample(SCENE_RATE, **arrays), SYSTEM, ETA_C, LIMITS)) == []


# -- live server -------------------------------------------------------------------------------
def _non_loopback_address() -> str | None:
    """An IPv4 address of this machine's that is not loopback (a UDP connect sends nothing)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(('192.0.2.1', 9))
            address = probe.getsockname()[0]
        except OSError:
            return None
    return None if address.startswith('127.') or address == '0.0.0.0' else address


def test_live_view_streams_to_a_foxglove_client():
    track = resample(SCENE_RATE, **recorded_like(2.0))
    with LiveView(SYSTEM, ETA_C, LIMITS, port=0) as view:
        assert view.url == f'ws://127.0.0.1:{view.port}'
        position = iter(range(len(track)))

        def feed():
            k = next(position, None)
            if k is not None:
                view.submit(track.sample(k))

        seen = receive(view.url, SCENE_TOPIC, 20, 20.0, poll=feed)
    assert seen.subprotocol in SUBPROTOCOLS
    assert seen.received >= 20
    scene = seen.channels[SCENE_TOPIC]
    assert (scene['encoding'], scene['schemaName']) == ('protobuf', 'foxglove.SceneUpdate')
    assert seen.channels[SIGNALS_TOPIC]['encoding'] == 'json'
    entities = _decode()(seen.payloads[0])['entities']
    assert {e['id'] for e in entities} == {'arm', 'tank', 'liquid'}


def test_live_view_is_not_reachable_off_loopback_by_default():
    address = _non_loopback_address()
    if address is None:
        pytest.skip('this machine has no non-loopback IPv4 address to try')
    with LiveView(SYSTEM, ETA_C, LIMITS, port=0) as view:
        with pytest.raises(OSError):
            receive(f'ws://{address}:{view.port}', SCENE_TOPIC, 1, 5.0)
        # The same server answers on loopback: the refusal is the binding, not a dead server.
        assert receive(view.url, SCENE_TOPIC, 0, 5.0).subprotocol in SUBPROTOCOLS


def test_live_view_submit_never_blocks_and_refuses_a_bad_port():
    with pytest.raises(ValueError, match='port'):
        LiveView(SYSTEM, ETA_C, LIMITS, port=70000)
    sample = Sample(t=0.0, q=np.array([START[0], START[1], 0.0]), liquid_angle=0.0, eta=0.0,
                    phase=0, tank_reference=0.0, generalized_force=np.zeros(3))
    with LiveView(SYSTEM, ETA_C, LIMITS, port=0) as view:
        for _ in range(2000):
            view.submit(sample)
    assert view.sent + view.dropped >= 2000 - 256


# -- Foxglove layout ---------------------------------------------------------------------------
def test_shipped_layout_is_the_generated_one_and_plots_existing_signals():
    import re
    from pathlib import Path

    from slosh_analysis.foxglove_layout import layout_json
    from slosh_analysis.scene import SIGNALS_SCHEMA
    shipped = Path(__file__).resolve().parents[4] / 'docs' / 'foxglove' / 'slosh-layout.json'
    assert shipped.read_text() == layout_json(), (
        'docs/foxglove/slosh-layout.json is stale: python -m slosh_analysis.foxglove_layout '
        'docs/foxglove/slosh-layout.json')
    text = layout_json()
    assert f'"{SCENE_TOPIC}"' in text
    fields = set(re.findall(rf'"{SIGNALS_TOPIC}\.(\w+)', text))
    assert {'eta', 'eta_c', 'minus_eta_c', 'q_t', 'q_t_reference', 'u', 'u_limit'} <= fields
    assert fields <= set(SIGNALS_SCHEMA['properties'])


def test_live_view_on_a_taken_port_is_a_clear_error():
    with LiveView(SYSTEM, ETA_C, LIMITS, port=0) as view:
        with pytest.raises(RuntimeError, match=f'127.0.0.1:{view.port}'):
            LiveView(SYSTEM, ETA_C, LIMITS, port=view.port)


def test_frame_clock_shows_the_plant_time():
    figure = PourFigure(SYSTEM, ETA_C)
    try:
        frames = {}
        for t in (1.25, 7.5, 1.25):
            figure.show(t, (START[0], START[1], 0.0), 0.0, 0)
            frames.setdefault(t, []).append(figure.rgb()[:30])
    finally:
        figure.close()
    np.testing.assert_array_equal(*frames[1.25])
    changed = np.any(frames[1.25][0] != frames[7.5][0], axis=-1)
    assert changed.sum() > 20  # digits differ; the rest of the title line does not
    assert not changed[:, :40].any()  # 'plant time' label untouched


FAKE_FFMPEG = '''#!{python}
import sys
data = sys.stdin.buffer.read()
size = sys.argv[sys.argv.index('-s') + 1]
open(sys.argv[-1], 'w').write(f'{{size}} {{len(data)}}')
'''


def test_mp4_goes_through_ffmpeg_when_it_exists(tmp_path, monkeypatch):
    import sys

    import matplotlib
    fake = tmp_path / 'ffmpeg'
    fake.write_text(FAKE_FFMPEG.format(python=sys.executable))
    fake.chmod(0o755)
    monkeypatch.setitem(matplotlib.rcParams, 'animation.ffmpeg_path', str(fake))
    track = resample(FRAME_RATE, **recorded_like(0.4))
    paths = write_animation(track, SYSTEM, ETA_C, tmp_path / 'pour.gif')
    assert [p.name for p in paths] == ['pour.gif', 'pour.mp4']
    size, received = (tmp_path / 'pour.mp4').read_text().split()
    assert size == '512x256'
    assert int(received) == len(track) * 512 * 256 * 4  # every frame, RGBA, down the pipe


def test_frame_bar_is_eta_over_eta_c():
    figure = PourFigure(SYSTEM, ETA_C)
    try:
        lengths = []
        for ratio in (0.0, 0.5, 1.0):
            figure.show(0.0, (START[0], START[1], 0.0), ratio * ETA_C, 1)
            row = figure.rgb()[(figure._bar_rows.start + figure._bar_rows.stop) // 2]
            colored = np.flatnonzero(np.abs(row.astype(int) - np.array(margin_color(ratio))
                                            * 255).max(axis=1) < 8)
            lengths.append(len(colored))
    finally:
        figure.close()
    assert lengths[0] == 0
    assert lengths[2] == pytest.approx(2 * lengths[1], abs=2)
    assert lengths[1] == pytest.approx(0.5 * figure._bar_pixels_per_unit, abs=2)
