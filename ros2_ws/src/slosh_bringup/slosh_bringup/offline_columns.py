"""The summary's offline comparison columns, each computed once and cached by what it depends on.

A pour's table compares its own tilts with columns of the offline closed loop
(:mod:`slosh_bringup.paper_gains`): the paper's gains, and the tunings of the tank references
the pour did not run. Each column is a pure function of its :class:`OfflineColumn` inputs: the
description's ``model_id`` (the resolved values, the paper's gains among them), the gains, the
tank reference, the seed of an offline tuning, and the code and numerics that compute it
(:func:`code_fingerprint`: the sources of slosh_model, slosh_controller, slosh_tuner and the
column module, and the numpy, scipy and numba versions). The SHA-256 of those inputs, in
canonical JSON, names the column's cache entry ``<cache>/offline_columns/<key>.json``.

An entry is used only if it parses, names the same key and the same inputs, and its column
matches the SHA-256 stored beside it; anything else (a truncated file, an edited value, an
entry of other inputs) is a miss, recomputed and written again (atomically: a temporary file,
then a rename).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ['CACHE_FORMAT', 'PAPER_COLUMN', 'ColumnCache', 'OfflineColumn', 'code_fingerprint',
           'compute_column', 'offline_columns', 'paper_gains_block']

CACHE_FORMAT = 1
"""Version of an entry's layout; another one is a miss."""
PAPER_COLUMN = 'paper'
"""Name of the paper-gains column (the others are named by their tank reference)."""
_SOURCE_PACKAGES = ('slosh_model', 'slosh_controller', 'slosh_tuner')
_SOURCE_MODULES = ('slosh_bringup.paper_gains',)
_NUMERIC_DISTRIBUTIONS = ('numpy', 'scipy', 'numba')


@dataclass(frozen=True)
class OfflineColumn:
    """One offline column: its name, what it depends on, and the description file to load.

    ``inputs`` is the whole cache key; ``model_file`` only says where the description is read
    (its resolved values are ``inputs['model_id']``).
    """

    name: str
    inputs: dict[str, Any] = field(hash=False)
    model_file: str = ''


def _canonical(value: Any) -> bytes:
    return json.dumps(value, sort_keys=True, separators=(',', ':')).encode()


def _sha256(value: Any) -> str:
    return hashlib.sha256(_canonical(value)).hexdigest()


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Return the SHA-256 of the offline loop's sources and the numeric libraries' versions."""
    digest = hashlib.sha256()
    files: list[Path] = []
    for package in _SOURCE_PACKAGES:
        for location in importlib.util.find_spec(package).submodule_search_locations:
            root = Path(location)
            files += sorted(p for p in root.rglob('*') if p.suffix in ('.py', '.yaml'))
    files += [Path(importlib.util.find_spec(module).origin) for module in _SOURCE_MODULES]
    for path in files:
        digest.update(path.name.encode() + b'\0' + path.read_bytes() + b'\0')
    for distribution in _NUMERIC_DISTRIBUTIONS:
        digest.update(f'{distribution}=={importlib.metadata.version(distribution)}\0'.encode())
    return digest.hexdigest()


def offline_columns(model_id: str, model_file: str, paper_gains: Sequence[float], seed: int,
                    tuned_references: Sequence[str]) -> list[OfflineColumn]:
    """Return the columns of a pour: the paper's gains, then one tuning per tank reference.

    Parameters
    ----------
    model_id : str
        The description's id (:func:`slosh_model.description.model_id`).
    model_file : str
        The description's file ('' = the packaged Table I).
    paper_gains : sequence of float
        The description's paper gains (f1, f2, f3).
    seed : int
        Seed of the offline tunings.
    tuned_references : sequence of str
        The tank references to tune offline (those the pour did not tune).
    """
    code = code_fingerprint()
    paper = OfflineColumn(PAPER_COLUMN, {
        'column': PAPER_COLUMN, 'model_id': model_id, 'gains': [float(f) for f in paper_gains],
        'tank_reference': 'step', 'seed': None, 'code': code}, model_file)
    tuned = [OfflineColumn(reference, {
        'column': 'tuned', 'model_id': model_id, 'gains': None, 'tank_reference': reference,
        'seed': int(seed), 'code': code}, model_file) for reference in tuned_references]
    return [paper, *tuned]


def compute_column(column: OfflineColumn) -> dict[str, Any]:
    """Compute one column with the offline closed loop (a process pool's task)."""
    from slosh_bringup.paper_gains import paper_gain_figures, tuned_figures
    if column.name == PAPER_COLUMN:
        return paper_gain_figures(column.model_file)
    return tuned_figures(column.inputs['tank_reference'], column.inputs['seed'],
                         column.model_file)


def paper_gains_block(figures: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Return ``summary.json``'s ``paper_gains``: the paper column, the tunings in ``tuned``."""
    return {**figures[PAPER_COLUMN],
            'tuned': {name: value for name, value in figures.items() if name != PAPER_COLUMN}}


class ColumnCache:
    """The entries of ``<directory>/offline_columns``.

    Parameters
    ----------
    directory : path-like
        The cache's root (``slosh-pour``: ``runs/.cache``).
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory) / 'offline_columns'

    @staticmethod
    def key(column: OfflineColumn) -> str:
        """Return the SHA-256 of the column's inputs (its entry's name)."""
        return _sha256({'format': CACHE_FORMAT, 'inputs': column.inputs})

    def path(self, column: OfflineColumn) -> Path:
        """Return the file of the column's entry."""
        return self.directory / f'{self.key(column)}.json'

    def load(self, column: OfflineColumn) -> tuple[dict[str, Any] | None, str]:
        """Return (the cached figures, 'hit') or (None, why it is a miss)."""
        path = self.path(column)
        try:
            entry = json.loads(path.read_text())
        except FileNotFoundError:
            return None, 'no entry'
        except (OSError, ValueError) as error:
            return None, f'unreadable entry ({error})'
        if not isinstance(entry, dict):
            return None, 'entry is no JSON object'
        if entry.get('format') != CACHE_FORMAT or entry.get('key') != self.key(column):
            return None, 'entry of another format or key'
        if entry.get('inputs') != column.inputs:
            return None, 'entry of other inputs'
        figures = entry.get('figures')
        try:
            intact = entry.get('sha256') == _sha256(figures)
        except (TypeError, ValueError):
            intact = False
        if not intact or not isinstance(figures, dict):
            return None, 'figures do not match their checksum'
        return figures, 'hit'

    def store(self, column: OfflineColumn, figures: dict[str, Any]) -> Path:
        """Write the column's entry atomically and return its path."""
        self.directory.mkdir(parents=True, exist_ok=True)
        entry = {'format': CACHE_FORMAT, 'key': self.key(column), 'inputs': column.inputs,
                 'sha256': _sha256(figures), 'figures': figures}
        path = self.path(column)
        handle, temporary = tempfile.mkstemp(dir=self.directory, prefix=path.stem,
                                             suffix='.tmp')
        try:
            with os.fdopen(handle, 'w') as stream:
                json.dump(entry, stream, indent=1)
            os.replace(temporary, path)
        except BaseException:
            Path(temporary).unlink(missing_ok=True)
            raise
        return path
