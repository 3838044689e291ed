"""The pour's verdict: ``summary.json`` and the table printed at the end.

The contract keys (docs/INTERFACES.md, "Outputs of slosh-pour") are ``gains``, ``tuning``,
``forward``, ``backward``, ``spilled``, ``constraints_held`` and ``paper_gains``. Non-finite
numbers are written as ``null`` (a settling time of ``null`` means "not settled").
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ['format_table', 'json_ready', 'write_summary']


def json_ready(value: Any) -> Any:
    """Return ``value`` with NaN/inf replaced by None and numpy scalars made plain."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if hasattr(value, 'tolist'):
        return json_ready(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_summary(summary: dict[str, Any], path: str | Path) -> Path:
    """Write the summary as indented, strict JSON."""
    path = Path(path)
    path.write_text(json.dumps(json_ready(summary), indent=2, allow_nan=False) + '\n')
    return path


def _num(value: Any, digits: int = 4) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float) and not math.isfinite(value):
        return '-'
    return f'{value:.{digits}f}'


def _seconds(value: Any) -> str:
    return 'not settled' if value is None else f'{value:.3f} s'


def _vector(values: Sequence[float] | None, digits: int = 2) -> str:
    if not values:
        return '-'
    return ', '.join(_num(v, digits) for v in values)


def format_table(summary: dict[str, Any]) -> str:
    """Return the human-readable table of a summary.

    Parameters
    ----------
    summary : dict
        As written to ``summary.json``.

    Returns
    -------
    str
        Rows: gains, tuning, then per phase max|eta| vs eta_c, min/max q_t, max|u_i| vs the
        limits, settling time, tracking RMS and spill, each next to the paper gains' offline
        figure; the verdict last.
    """
    eta_c = summary.get('eta_c')
    limits = summary.get('torque_limits') or []
    gains = summary.get('gains') or {}
    paper = summary.get('paper_gains') or {}
    tuning = summary.get('tuning')
    rows: list[tuple[str, str, str]] = []

    def row(label: str, value: str, reference: str = '') -> None:
        rows.append((label, value, reference))

    paper_gains = paper.get('gains') or {}
    row('gains p, i, d', _vector([gains.get('p'), gains.get('i'), gains.get('d')], 4),
        _vector([paper_gains.get('p'), paper_gains.get('i'), paper_gains.get('d')], 4)
        if paper_gains else '')
    if tuning:
        row('tuning', f"{_num(tuning.get('elapsed'), 1)} s, {tuning.get('evaluations')} "
            'evaluations')
    else:
        row('tuning', 'skipped (--gains)')
    row('eta_c', f'{_num(eta_c)} rad')
    row('torque limits u_p', f'{_vector(limits)} N m')
    for phase in ('forward', 'backward'):
        data = summary.get(phase) or {}
        ref = paper.get(phase) or {}
        rms = data.get('tracking_rms') or {}
        ref_rms = ref.get('tracking_rms') or {}
        row(f'{phase}: max |eta|', f"{_num(data.get('max_abs_eta'))} rad (<= {_num(eta_c)})",
            f"{_num(ref.get('max_abs_eta'))} rad")
        row(f'{phase}: min q_t, max q_t',
            f"{_num(data.get('min_tank_angle'))}, {_num(data.get('max_tank_angle'))} rad",
            f"{_num(ref.get('min_tank_angle'))}, {_num(ref.get('max_tank_angle'))} rad")
        row(f'{phase}: max |u_i|', f"{_vector(data.get('max_abs_generalized_force'))} N m",
            f"{_vector(ref.get('max_abs_generalized_force'))} N m")
        row(f'{phase}: settling time (eta)', _seconds(data.get('settling_time')),
            _seconds(ref.get('settling_time')) if ref else '')
        row(f'{phase}: tracking RMS arm, tank',
            f"{_num(rms.get('arm'), 6)}, {_num(rms.get('tank'), 6)} rad",
            f"{_num(ref_rms.get('arm'), 6)} rad (arm)" if ref_rms else '')
        row(f'{phase}: spilled', _num(data.get('spilled')), _num(ref.get('spilled')))
        row(f'{phase}: constraints held', _num(data.get('constraints_held')),
            _num(ref.get('constraints_held')))
    row('spilled', _num(summary.get('spilled')), _num(paper.get('spilled')))
    row('constraints held', _num(summary.get('constraints_held')),
        _num(paper.get('constraints_held')))
    row('verdict', 'PASS' if summary.get('passed') else 'FAIL')

    header = ('', 'this pour', "paper's gains (offline)")
    widths = [max(len(r[i]) for r in [*rows, header]) for i in range(3)]
    rule = '+'.join('-' * (w + 2) for w in widths)
    lines = [rule, ' | '.join(h.ljust(w) for h, w in zip(header, widths)), rule]
    lines += [' | '.join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    lines.append(rule)
    return '\n'.join(line.rstrip() for line in lines)
