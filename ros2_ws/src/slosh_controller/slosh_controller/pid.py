"""The PID of eq. (4) with control_toolbox's shape: ``Pid.compute_command(error, error_dot, dt)``.

``command = p e + i_term + d de``, clamped to ``[u_clamp_min, u_clamp_max]``. The state is
the integral term itself, ``i_term = i * int e dt`` (control_toolbox's ``i_term_``), so a
live change of ``i`` leaves the command continuous (bumpless); a change of ``p`` or ``d``
moves it by ``dp e`` or ``dd de`` only. The anti-windup strategies are control_toolbox's
(``antiwindup_strategy``: ``none``, ``back_calculation`` with ``tracking_time_constant``,
``conditional_integration``). The compiled law of eqs. (3)-(4) runs the same two functions
(:func:`~slosh_controller.law_kernel.pid_command`,
:func:`~slosh_controller.law_kernel.pid_integrate`) with the clamp set where
``|u_3| <= u_p,3``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from slosh_controller.law_kernel import ANTIWINDUP_CODES, pid_command, pid_integrate


@dataclass
class Pid:
    """A PID with control_toolbox's names; see the module docstring."""

    p: float
    i: float
    d: float
    u_clamp_min: float = -math.inf
    u_clamp_max: float = math.inf
    antiwindup_strategy: str = 'back_calculation'
    tracking_time_constant: float = 0.1
    i_term: float = 0.0
    """``i * int e dt`` so far."""

    def __post_init__(self) -> None:
        """Reject a strategy, clamp or time constant that makes the PID meaningless."""
        if self.antiwindup_strategy not in ANTIWINDUP_CODES:
            raise ValueError(f'antiwindup_strategy must be one of {tuple(ANTIWINDUP_CODES)}, '
                             f'got {self.antiwindup_strategy!r}')
        if not self.u_clamp_min <= self.u_clamp_max:
            raise ValueError(f'u_clamp_min {self.u_clamp_min!r} > u_clamp_max '
                             f'{self.u_clamp_max!r}')
        if not (math.isfinite(self.tracking_time_constant)
                and self.tracking_time_constant > 0.0):
            raise ValueError(f'tracking_time_constant must be finite and > 0, got '
                             f'{self.tracking_time_constant!r}')

    def compute_command(self, error: float, error_dot: float, dt: float) -> float:
        """Return the clamped command and advance ``i_term`` by ``dt`` (s, >= 0)."""
        if not (math.isfinite(error) and math.isfinite(error_dot)):
            raise ValueError(f'error and error_dot must be finite, got {error!r}, '
                             f'{error_dot!r}')
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f'dt must be finite and >= 0 s, got {dt!r}')
        _, _, unclamped = pid_command(self.p, self.i_term, self.d, error, error_dot)
        command = min(max(unclamped, self.u_clamp_min), self.u_clamp_max)
        self.i_term = pid_integrate(self.i, self.i_term, error, dt, command, unclamped,
                                    ANTIWINDUP_CODES[self.antiwindup_strategy],
                                    self.tracking_time_constant)
        return command

    def reset(self) -> None:
        """Zero the integral term."""
        self.i_term = 0.0


__all__ = ['Pid']
