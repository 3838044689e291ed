"""The pour's verdict: ``summary.json`` and the table printed at the end.

The contract keys (docs/INTERFACES.md, "Outputs of slosh-pour") are ``gains``, ``tuning``,
``forward``, ``backward``, ``outpour`` (with phase II), ``spilled``, ``constraints_held`` and
``paper_gains``. Non-finite numbers are written as ``null`` (a settling time of ``null``
means "not settled").
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ['format_pour_error', 'format_table', 'json_ready', 'write_summary']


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


def format_pour_error(outpour: dict[str, Any]) -> str:
    """Return the one line that gives the pour error of an ``outpour`` block."""
    return (f"pour error {100.0 * outpour['pour_error']:+.2f} %: poured "
            f"{outpour['poured_volume']:.4e} m^3 of {outpour['commanded_volume']:.4e} m^3 "
            f"commanded; {outpour['dribbles']} dribble(s), "
            f"{outpour['spilled_volume_tilting']:.3e} m^3 spilled in the tilting phases")


TANK_REFERENCE_COLUMNS = ('step', 'zvd')
"""Tank references of the table's tuned columns (docs/CONVENTIONS.md, "Tank reference")."""


def _columns(summary: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """Return the columns: this pour, the paper's gains with a step, tuned with each reference.

    The pour's own run comes first (the verdict row reads ``verdict | PASS``); when it tuned,
    it is the column of its reference. The other columns come from the offline runs
    (``paper_gains``, ``paper_gains['tuned']``).
    """
    paper = summary.get('paper_gains') or {}
    reference = summary.get('tank_reference') or 'step'
    offline = paper.get('tuned') or {}
    tuned = bool(summary.get('tuning'))
    columns = [(f'tuned, {reference} (this pour)' if tuned
                else f'this pour (--gains, {reference})', summary),
               ("paper's gains, step (offline)", paper)]
    columns += [(f'tuned, {name} (offline)', offline[name]) for name in TANK_REFERENCE_COLUMNS
                if name in offline and not (tuned and name == reference)]
    return columns


def format_table(summary: dict[str, Any]) -> str:
    """Return the human-readable table of a summary.

    Parameters
    ----------
    summary : dict
        As written to ``summary.json``.

    Returns
    -------
    str
        Columns (:func:`_columns`): the paper's gains with a step, the pour, and the gains
        tuned with each tank reference. Rows: gains, tuning, then per phase max|eta| vs
        eta_c, min/max q_t, max|u_i| vs the limits, settling time, tracking RMS and spill;
        the verdict last.
    """
    eta_c = summary.get('eta_c')
    limits = summary.get('torque_limits') or []
    tuning = summary.get('tuning')
    columns = _columns(summary)
    rows: list[tuple[str, ...]] = []

    def row(label: str, cell: Any) -> None:
        rows.append((label, *(cell(data) for _, data in columns)))

    def pour_only(text: str) -> Any:
        return lambda data: text if data is summary else ''

    row('gains p, i, d', lambda data: _vector([(data.get('gains') or {}).get(k)
                                               for k in 'pid'], 4) if data.get('gains') else '')
    if tuning:
        row('tuning', pour_only(f"{_num(tuning.get('elapsed'), 1)} s, "
                                f"{tuning.get('evaluations')} evaluations"))
    else:
        row('tuning', pour_only('skipped (--gains)'))
    row('eta_c', pour_only(f'{_num(eta_c)} rad'))
    row('torque limits u_p', pour_only(f'{_vector(limits)} N m'))
    for phase in ('forward', 'backward'):
        def of(data: dict[str, Any]) -> dict[str, Any]:
            return data.get(phase) or {}

        row(f'{phase}: max |eta|', lambda data: f"{_num(of(data).get('max_abs_eta'))} rad"
            if of(data) else '')
        row(f'{phase}: min q_t, max q_t', lambda data: (
            f"{_num(of(data).get('min_tank_angle'))}, {_num(of(data).get('max_tank_angle'))} "
            'rad') if of(data) else '')
        row(f'{phase}: max |u_i|', lambda data: (
            f"{_vector(of(data).get('max_abs_generalized_force'))} N m") if of(data) else '')
        row(f'{phase}: settling time (eta)',
            lambda data: _seconds(of(data).get('settling_time')) if of(data) else '')
        row(f'{phase}: tracking RMS arm, tank', lambda data: (
            f"{_num((of(data).get('tracking_rms') or {}).get('arm'), 6)}, "
            f"{_num((of(data).get('tracking_rms') or {}).get('tank'), 6)} rad")
            if of(data) else '')
        row(f'{phase}: spilled', lambda data: _num(of(data).get('spilled')) if of(data) else '')
        row(f'{phase}: constraints held',
            lambda data: _num(of(data).get('constraints_held')) if of(data) else '')
    outpour = summary.get('outpour')
    if outpour:
        row('pour: commanded, poured', pour_only(
            f"{outpour['commanded_volume']:.4e}, {outpour['poured_volume']:.4e} m^3"))
        row('pour error', pour_only(f"{100.0 * outpour['pour_error']:+.2f} %"))
        row('pour: duration, peak flow', pour_only(
            f"{_num(outpour.get('duration'), 3)} s, {outpour['peak_flow_rate']:.3e} m^3/s"))
        row('pour: dribbles', pour_only(str(outpour['dribbles'])))
        row('spilled volume (tilting)',
            pour_only(f"{outpour['spilled_volume_tilting']:.3e} m^3"))
    row('spilled', lambda data: _num(data.get('spilled')) if data else '')
    row('constraints held', lambda data: _num(data.get('constraints_held')) if data else '')
    row('verdict', pour_only('PASS' if summary.get('passed') else 'FAIL'))

    header = ('', *(name for name, _ in columns))
    widths = [max(len(r[i]) for r in [*rows, header]) for i in range(len(header))]
    rule = '+'.join('-' * (w + 2) for w in widths)
    lines = [rule, ' | '.join(h.ljust(w) for h, w in zip(header, widths)), rule]
    lines += [' | '.join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    lines.append(rule)
    return '\n'.join(line.rstrip() for line in lines)
