"""The outpour block of summary.json on synthetic series (no ROS): docs/OUTPOURING.md's rules."""

from __future__ import annotations

import numpy as np
import pytest

from slosh_analysis.outpour import OUTPOUR_KEYS, flow_episodes, outpour_metrics, pour_error

DT = 1e-3
POUR_START, BACKWARD_START, END = 4.0, 9.0, 14.0


def series(*bursts: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t, Q and the cumulative outflow (rectangle rule, as a plant stepping at 1 kHz).

    Each burst is (start, end, rate): Q = rate on start <= t < end.
    """
    t = np.arange(0.0, END + DT / 2, DT)
    rate = np.zeros_like(t)
    for start, end, value in bursts:
        rate[(t >= start - 1e-9) & (t < end - 1e-9)] += value
    cumulative = np.concatenate([[0.0], np.cumsum(rate[1:] * DT)])
    return t, rate, cumulative


def metrics(*bursts, commanded: float = 5e-4) -> dict:
    t, rate, cumulative = series(*bursts)
    return outpour_metrics(t, rate, cumulative, commanded, POUR_START, BACKWARD_START)


def test_a_clean_pour_that_ends_in_the_backward_tilt() -> None:
    # 1e-4 m^3/s from 5 s to 9.5 s: the tail after the backward start is still the pour's.
    out = metrics((5.0, 9.5, 1e-4))
    assert set(out) >= set(OUTPOUR_KEYS)
    assert out['poured_volume'] == pytest.approx(4.5e-4, rel=1e-6)
    assert out['pour_error'] == pytest.approx((4.5e-4 - 5e-4) / 5e-4, rel=1e-6)
    assert out['duration'] == pytest.approx(9.5 - POUR_START)
    assert out['peak_flow_rate'] == pytest.approx(1e-4)
    assert out['dribbles'] == 0
    assert out['spilled_volume_tilting'] == 0.0
    assert (out['flow_start'], out['flow_end']) == pytest.approx((5.0, 9.5))
    assert out['flow_stopped'] is True
    assert out['left_volume'] == pytest.approx(out['poured_volume'])


def test_flow_in_the_forward_tilt_is_a_spill_not_poured() -> None:
    out = metrics((2.0, 2.5, 2e-5), (5.0, 9.5, 1e-4))
    assert out['spilled_before_pour'] == pytest.approx(1e-5, rel=1e-6)
    assert out['spilled_volume_tilting'] == pytest.approx(1e-5, rel=1e-6)
    assert out['poured_volume'] == pytest.approx(4.5e-4, rel=1e-6)
    assert out['dribbles'] == 0  # before the pour: a spill, not a dribble


def test_flow_again_in_the_backward_tilt_is_a_dribble_and_a_spill() -> None:
    out = metrics((5.0, 9.5, 1e-4), (10.0, 10.2, 1e-5))
    assert out['dribbles'] == 1
    assert out['spilled_after_stream'] == pytest.approx(2e-6, rel=1e-6)
    assert out['spilled_volume_tilting'] == pytest.approx(2e-6, rel=1e-6)
    assert out['poured_volume'] == pytest.approx(4.5e-4, rel=1e-6)
    assert out['flow_end'] == pytest.approx(9.5)
    assert len(out['flow_episodes']) == 2
    assert out['flow_episodes'][1]['volume'] == pytest.approx(2e-6, rel=1e-6)


def test_a_restart_inside_phase_two_is_a_dribble_but_still_poured() -> None:
    out = metrics((5.0, 7.0, 1e-4), (7.5, 9.2, 1e-4))
    assert out['dribbles'] == 1
    assert out['poured_volume'] == pytest.approx(3.7e-4, rel=1e-6)
    assert out['spilled_volume_tilting'] == 0.0
    assert out['flow_end'] == pytest.approx(9.2)


def test_volumes_add_up_to_what_left() -> None:
    out = metrics((1.0, 1.1, 1e-5), (5.0, 9.5, 1e-4), (11.0, 11.5, 3e-6))
    assert out['poured_volume'] + out['spilled_volume_tilting'] == pytest.approx(
        out['left_volume'], abs=1e-15)


def test_no_flow_at_all() -> None:
    out = metrics()
    assert out['poured_volume'] == 0.0 and out['pour_error'] == -1.0
    assert out['flow_start'] is None and out['flow_end'] is None and out['duration'] == 0.0
    assert out['dribbles'] == 0 and out['spilled_volume_tilting'] == 0.0
    assert out['flow_stopped'] is False


def test_a_stream_still_running_at_the_end_is_reported() -> None:
    out = metrics((5.0, END + 1.0, 1e-4))
    assert out['flow_stopped'] is False
    assert out['flow_end'] == pytest.approx(END)


def test_missing_samples_lose_no_volume() -> None:
    t, rate, cumulative = series((5.0, 9.5, 1e-4))
    keep = np.ones(len(t), dtype=bool)
    keep[5500:7000] = False  # the recorder missed 1.5 s of the stream
    full = outpour_metrics(t, rate, cumulative, 5e-4, POUR_START, BACKWARD_START)
    gappy = outpour_metrics(t[keep], rate[keep], cumulative[keep], 5e-4, POUR_START,
                            BACKWARD_START)
    assert gappy['poured_volume'] == pytest.approx(full['poured_volume'], rel=1e-12)
    assert gappy['dribbles'] == 0


def test_episodes_and_the_error() -> None:
    t = np.arange(6) * 0.1
    episodes = flow_episodes(t, np.array([0.0, 1.0, 1.0, 0.0, 2.0, 2.0]))
    assert [(e.first, e.last, e.stop) for e in episodes] == [(1, 2, 3), (4, 5, 5)]
    assert [e.start for e in episodes] == pytest.approx([0.1, 0.4])
    assert flow_episodes(t, np.zeros(6)) == []
    assert pour_error(1.01, 1.0) == pytest.approx(0.01)


@pytest.mark.parametrize('bad', [0.0, -1e-4, float('nan'), float('inf')])
def test_a_bad_commanded_volume_is_refused(bad: float) -> None:
    t, rate, cumulative = series()
    with pytest.raises(ValueError, match='commanded_volume'):
        outpour_metrics(t, rate, cumulative, bad, POUR_START, BACKWARD_START)


def test_mismatched_series_are_refused() -> None:
    with pytest.raises(ValueError, match='one length'):
        outpour_metrics(np.arange(3.0), np.zeros(3), np.zeros(2), 1e-4, 0.0, 1.0)
