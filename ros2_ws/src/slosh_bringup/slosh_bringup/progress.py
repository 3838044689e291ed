r"""Progress output on stderr: step lines, and a bar that redraws itself on a terminal.

On a TTY the bar is redrawn in place (``\r``) at most 10 times a second; otherwise (a log
file, CI) it prints a plain line at most once every ``plain_interval`` seconds.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ['ProgressBar', 'step_line']


def step_line(text: str, stream: TextIO | None = None) -> None:
    """Print one progress line, ``[pour] text``, to stderr."""
    stream = stream or sys.stderr
    print(f'[pour] {text}', file=stream, flush=True)


class ProgressBar:
    """A one-line progress bar.

    Parameters
    ----------
    label : str
        Shown before the bar.
    stream : text stream, optional
        Default ``sys.stderr``.
    width : int, optional
        Characters of the bar.
    plain_interval : float, optional
        Seconds between plain lines when the stream is not a TTY.
    """

    def __init__(self, label: str, stream: TextIO | None = None, width: int = 30,
                 plain_interval: float = 1.0) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.width = width
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self.interval = 0.1 if self.tty else plain_interval
        self._last = -float('inf')
        self._drawn = False

    def update(self, fraction: float | None, text: str = '', force: bool = False) -> None:
        """Show ``fraction`` (clipped to [0, 1]) and a short text.

        Parameters
        ----------
        fraction : float or None
            Progress in [0, 1]; None when the total is unknown (no bar, text only).
        text : str, optional
            Numbers to show after the bar.
        force : bool, optional
            Draw even if the last update was less than the interval ago.
        """
        now = time.monotonic()
        if not force and now - self._last < self.interval:
            return
        self._last = now
        if fraction is None:
            line = f'[pour] {self.label}: {text}'
        else:
            fraction = min(max(fraction, 0.0), 1.0)
            filled = round(fraction * self.width)
            bar = '#' * filled + '-' * (self.width - filled)
            line = f'[pour] {self.label} [{bar}] {100 * fraction:3.0f}% {text}'
        if self.tty:
            self.stream.write('\r' + line + '\x1b[K')
            self._drawn = True
        else:
            self.stream.write(line + '\n')
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line on a terminal."""
        if self.tty and self._drawn:
            self.stream.write('\n')
            self.stream.flush()
        self._drawn = False
