"""Tests of the pour's timing, its offline-column cache and its post-processing pool (no ROS)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from slosh_bringup.offline_columns import (
    PAPER_COLUMN,
    ColumnCache,
    OfflineColumn,
    offline_columns,
    paper_gains_block,
)
from slosh_bringup.paper_gains import paper_gain_figures
from slosh_bringup.post_processing import PostProcessing
from slosh_bringup.stage_timer import TIMING_STAGES, StageTimer, format_timing, run_timed
from slosh_model.description import load_description
from slosh_model.parameters import parameter_file_path, system_file_path


class FakeClock:
    """Monotonic seconds that advance only when told."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_timer_sums_the_laps_of_each_stage_and_counts_the_total() -> None:
    clock = FakeClock()
    timer = StageTimer(clock)
    with timer.stage('startup') as lap:
        clock.now += 2.5
    assert lap.seconds == 2.5
    for seconds in (1.0, 4.0):  # the reset and the forward tilt are both 'forward'
        with timer.stage('forward'):
            clock.now += seconds
    with pytest.raises(RuntimeError), timer.stage('pour'):  # a failing stage still counts
        clock.now += 0.5
        raise RuntimeError('the goal aborted')
    timer.add('figures', 3.25)
    clock.now += 1.0
    timing = timer.timing()
    assert list(timing) == [*TIMING_STAGES, 'total']
    assert timing['startup'] == 2.5 and timing['forward'] == 5.0 and timing['pour'] == 0.5
    assert timing['figures'] == 3.25 and timing['tuning'] is None
    assert timing['total'] == 9.0
    assert format_timing(timing) == ('timing: startup 2.5 s, forward 5.0 s, pour 0.5 s, '
                                     'figures 3.2 s; total 9.0 s')


def test_a_stage_outside_the_contract_is_refused_by_name() -> None:
    timer = StageTimer()
    with pytest.raises(ValueError, match="'tune'"), timer.stage('tune'):
        pass
    assert timer.seconds == {}


def test_run_timed_returns_the_value_and_a_lap() -> None:
    value, seconds = run_timed('figures', sum, [1, 2, 3])
    assert value == 6 and seconds >= 0.0


def _columns(model_file: str = '', seed: int = 1, references: tuple[str, ...] = ()
             ) -> list[OfflineColumn]:
    path = system_file_path(model_file).resolve() if model_file else parameter_file_path()
    description = load_description(path)
    return offline_columns(description.model_id, description.source,
                           description.config.design.paper_gains, seed, references)


def _figures_of(column: OfflineColumn) -> dict:
    """Stand-in for the offline loop: figures that say which inputs made them."""
    return {'inputs': column.inputs, 'forward': {'max_abs_eta': 0.1, 'settling_time': None}}


def test_the_cache_returns_what_was_stored_and_misses_any_changed_input(tmp_path: Path
                                                                        ) -> None:
    cache = ColumnCache(tmp_path)
    paper, zvd = _columns(references=('zvd',))
    assert cache.load(paper) == (None, 'no entry')
    cache.store(paper, _figures_of(paper))
    assert cache.load(paper) == (json.loads(json.dumps(_figures_of(paper))), 'hit')
    assert cache.load(zvd)[0] is None  # another column of the same pour
    other_seed = _columns(seed=2, references=('zvd',))[1]
    other_model = _columns('compact_arm')[0]
    assert other_model.inputs['model_id'] != paper.inputs['model_id']
    other_code = OfflineColumn(paper.name, {**paper.inputs, 'code': '0' * 64})
    for changed in (other_seed, other_model, other_code):
        assert cache.key(changed) != cache.key(paper)
        assert cache.load(changed) == (None, 'no entry'), changed.inputs


def test_a_corrupt_or_stale_entry_is_a_miss_never_trusted(tmp_path: Path) -> None:
    cache = ColumnCache(tmp_path)
    (paper,) = _columns()
    path = cache.store(paper, _figures_of(paper))
    good = path.read_text()
    entry = json.loads(good)

    def load_after(text: str) -> str:
        path.write_text(text)
        figures, reason = cache.load(paper)
        assert figures is None, reason
        return reason

    assert 'unreadable' in load_after(good[:len(good) // 2])
    assert 'JSON object' in load_after('[1, 2]')
    edited = json.loads(good)
    edited['figures']['forward']['max_abs_eta'] = 0.05
    assert 'checksum' in load_after(json.dumps(edited))
    assert 'other inputs' in load_after(json.dumps({**entry, 'inputs': {**entry['inputs'],
                                                                       'seed': 7}}))
    assert 'format' in load_after(json.dumps({**entry, 'format': 0}))
    path.write_text(good)
    assert cache.load(paper)[1] == 'hit'


def test_a_second_pour_takes_the_paper_column_from_the_cache_bit_identical(tmp_path: Path
                                                                          ) -> None:
    """The pool computes the column the cache misses, as the pour's own process would."""
    cache = ColumnCache(tmp_path)
    (paper,) = _columns()
    timer = StageTimer()
    with PostProcessing(timer) as post:
        cached, missed = post.submit_columns(cache, [paper])
        assert cached == {} and list(missed) == [paper]
        computed = missed[paper].result(timeout=600.0)
        missed[paper].result(timeout=600.0)  # taken twice, booked once
    assert timer.seconds['offline_columns'] == missed[paper].seconds > 0.0
    assert computed == paper_gain_figures('')  # in a worker: the same numbers
    cache.store(paper, computed)
    with PostProcessing(StageTimer()) as post:  # the next pour
        cached, missed = post.submit_columns(cache, [paper])
    assert missed == {} and cached == {PAPER_COLUMN: computed}
    assert paper_gains_block(cached) == {**computed, 'tuned': {}}
    # The pour writes the figures through JSON either way: the same text.
    assert json.dumps(cached[PAPER_COLUMN]) == json.dumps(computed)
