"""The safety check the controller runs on itself: the tank moving against the command.

A joint map with a wrong sign (the description's ``joint_map``, docs/CONVENTIONS.md "Joint
space") makes the law push the tank one way while it moves the other, or control an angle
that is not the tank's. :class:`AgainstCommandCheck` watches every cycle of a running Tilt
or Pour goal, in plant time, and fires on either of two rules:

1. *The tank runs away from its command.* A cycle moves against the command when the tank's
   rate opposes its error, ``e_t * dq_t < 0`` with ``e_t = q_dt - q_t``, and
   ``|dq_t| >= AGAINST_RATE``. The rule fires in an unbroken run of such cycles that has
   lasted ``AGAINST_TIME`` s, in which ``|e_t|`` has grown by more than ``ERROR_GROWTH``
   rad since the run began, and in which the tank has not slowed down: ``|dq_t|`` at least
   its value at the run's first cycle. A wrong sign feeds the error back positively, so the
   tank speeds away; an overshoot past a target (a fast step response's, however large) is
   braked by the law from the crossing on and never fires. A cycle not on the law's torque
   (see rule 2) breaks the run: a driver that held a late command let the tank run on.
2. *The tank accelerates against the law's command.* Eq. (3) commands the tank's
   acceleration: with the model's D-bar, C-bar, G-bar the tank moves as ``ddq_t = v_3``
   (plus the share of a clamped u_3, ``law_kernel``'s ``tank_acceleration``); only the
   liquid the law leaves out, and model errors, make it differ. The residual
   ``r = ddq_t(measured) - v_3``, the measured acceleration the difference of two
   consecutive rates over their stamps, is low-passed with ``RESIDUAL_TIME_CONSTANT``; the
   rule fires when ``|r|`` exceeds ``RESIDUAL_LIMIT``. A wrong sign of the tank joint flips
   both the measured angle and the torque, so the tank's own loop still looks stable from
   the measurements (rule 1 may never fire); but gravity, ``G_3 = G_3(q_t)`` of the true
   angle, then acts on the measured angle with the wrong sign and the wrong value, a
   residual of tens of rad/s^2. The rule judges only a moving tank, ``|dq_t| >=
   AGAINST_RATE`` on both rates of the difference: a still one (at rest, or held by a
   driver's brakes while the controller was late, whatever the law commands) says nothing of
   the sign, and the filter starts again from 0 when the tank moves. Nor does an interval
   that did not run on the law's torque: after a gap of states (states went unanswered,
   ``StateInput.after_gap``), or while a driver that echoes its commands in the state's
   effort (:class:`TorqueEcho`) reports another tank torque than the last one sent. The
   driver then held an older command (a late one, on a loaded machine) or braked; the
   filter starts again from 0 there too.

Why neither fires on a correct controller: the tank follows its command through the
inverse-dynamics PD and the PID; it moves away from it only briefly, pushed by an initial
rate against the command (Section IV starts at ``dq_t = +0.05`` rad/s against the forward
tilt), the liquid's reaction or a backward tilt's start on the rim, or slowing down past a
target it overshot, and the residual of the model errors stays a few rad/s^2. The thresholds hold a
wide margin on the offline runs of the step and 'zvd' references, forward and backward, on
the nominal plant and the detuned ones (c +-50 %, tank mass and liquid level +-10 %);
``test/test_direction_check.py`` measures both figures and shows the rules fire for flipped
signs.

Limits: a flipped tank sign whose mirror image is also a rest pose of gravity (zero offset
and ``q1 + q2 = 0``) looks right to every joint measurement until the arm moves; the check
then fires when the asymmetry shows. The residual differentiates the measured rate: a
driver with noisy rates needs a longer ``RESIDUAL_TIME_CONSTANT``.
"""

from __future__ import annotations

import math

AGAINST_RATE = 0.1
"""rad/s: the least |dq_t| that counts as moving: against the command (rule 1), or at all
(rule 2)."""
AGAINST_TIME = 0.05
"""s of phase time: the least duration of an unbroken run against the command, rule 1."""
ERROR_GROWTH = 0.05
"""rad: the growth of |e_t| within one such run at which rule 1 fires."""
RESIDUAL_TIME_CONSTANT = 0.05
"""s: time constant of the low-pass filter of the acceleration residual, rule 2."""
RESIDUAL_LIMIT = 15.0
"""rad/s^2: the filtered |ddq_t - v_3| at which rule 2 fires."""
AGAINST_COMMAND = 'tank moves against the command: check joint_map signs'
"""The reason of a goal the check aborts (the action result's message)."""


class AgainstCommandCheck:
    """The two rules of the module docstring over one goal's cycles (floats, no allocation)."""

    def __init__(self) -> None:
        self._since = math.nan
        """Phase time at which the current run against the command began (nan: none)."""
        self._start_error = 0.0
        """|e_t| at the run's first cycle."""
        self._start_rate = 0.0
        """|dq_t| at the run's first cycle."""
        self._last_time = math.nan
        self._last_rate = 0.0
        self._last_acceleration = 0.0
        """The law's tank acceleration of the last cycle (it acts until this one)."""
        self.residual = 0.0
        """rad/s^2: the filtered acceleration residual."""
        self.largest_growth = 0.0
        """rad: the largest growth of |e_t| within a run so far (for studies and tests)."""
        self.largest_residual = 0.0
        """rad/s^2: the largest |filtered residual| so far (for studies and tests)."""

    def update(self, phase_time: float, tank_error: float, tank_rate: float,
               tank_acceleration: float, law_torque: bool = True) -> bool:
        """Account one cycle; True when the tank moves against the command.

        Parameters
        ----------
        phase_time : float, s. tank_error : float, rad — e_t = q_dt - q_t.
        tank_rate : float, rad/s — the measured dq_t.
        tank_acceleration : float, rad/s^2 — what the law commands from this cycle on.
        law_torque : bool — the interval since the last cycle ran on the law's torque (else
        rule 1 breaks its run and rule 2 skips it).
        """
        residual_fires = self._residual(phase_time, tank_rate, tank_acceleration, law_torque)
        return self._runs_away(phase_time, tank_error, tank_rate, law_torque) or residual_fires

    def _residual(self, phase_time: float, tank_rate: float, tank_acceleration: float,
                  law_torque: bool) -> bool:
        interval = phase_time - self._last_time  # nan at the first cycle
        if not law_torque or min(abs(tank_rate), abs(self._last_rate)) < AGAINST_RATE:
            self.residual = 0.0  # not the law's torque, or a still tank: nothing of the sign
        elif interval > 0.0:
            measured = (tank_rate - self._last_rate) / interval
            weight = min(interval / RESIDUAL_TIME_CONSTANT, 1.0)
            self.residual += weight * (measured - self._last_acceleration - self.residual)
            self.largest_residual = max(self.largest_residual, abs(self.residual))
        self._last_time, self._last_rate = phase_time, tank_rate
        self._last_acceleration = tank_acceleration
        return abs(self.residual) > RESIDUAL_LIMIT

    def _runs_away(self, phase_time: float, tank_error: float, tank_rate: float,
                   law_torque: bool) -> bool:
        if not law_torque or tank_error * tank_rate >= 0.0 or abs(tank_rate) < AGAINST_RATE:
            self._since = math.nan
            return False
        if math.isnan(self._since):
            self._since, self._start_error = phase_time, abs(tank_error)
            self._start_rate = abs(tank_rate)
            return False
        if abs(tank_rate) < self._start_rate:
            return False  # slowing down: braked towards the command (an overshoot)
        growth = abs(tank_error) - self._start_error
        self.largest_growth = max(self.largest_growth, growth)
        return phase_time - self._since >= AGAINST_TIME and growth > ERROR_GROWTH


class TorqueEcho:
    """Whether the tank ran on the law's torque, from the effort a driver reports.

    The plant, like a driver that reports the command in force as the effort, echoes the
    tank torque it holds in each state. Once a state's tank effort has equalled the torque
    sent last (exactly: the float64 goes through unchanged), the driver is known to echo, and
    from then on a state whose effort differs says that the law's torque was not in force (a
    late command, the brakes). A driver that reports no effort, or a measured one that never
    equals the command, is never known to echo: every interval counts as the law's.
    """

    def __init__(self) -> None:
        self.echoes = False
        """True once a state's tank effort equalled the torque sent before it."""
        self._sent = math.nan
        self._last_in_force = True

    def in_force(self, reported: float) -> bool:
        """Take a state's tank effort; True if the interval before it ran on the law's torque.

        The interval between two states runs on the torque of one of them (the one just
        answered, or the one before, as the driver steps before or after the answer), so both
        must report the torque sent.
        """
        matches = reported == self._sent
        self.echoes = self.echoes or matches
        in_force = matches or not self.echoes
        both, self._last_in_force = in_force and self._last_in_force, in_force
        return both

    def sent(self, torque: float) -> None:
        """Note the tank torque just published (robot convention, N m)."""
        self._sent = torque


__all__ = ['AGAINST_COMMAND', 'AGAINST_RATE', 'AGAINST_TIME', 'ERROR_GROWTH',
           'RESIDUAL_LIMIT', 'RESIDUAL_TIME_CONSTANT', 'AgainstCommandCheck', 'TorqueEcho']
