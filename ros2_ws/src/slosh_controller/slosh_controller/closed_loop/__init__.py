"""Offline closed loop of the slosh controller: scenarios, nonlinear runs, linearization."""

from slosh_controller.closed_loop.linear import LINEAR_MODELS, LinearClosedLoop, linearize
from slosh_controller.closed_loop.nonlinear import ClosedLoopResult, simulate_tilt
from slosh_controller.closed_loop.scenarios import TiltScenario, backward_tilt, forward_tilt

__all__ = ['LINEAR_MODELS', 'ClosedLoopResult', 'LinearClosedLoop', 'TiltScenario',
           'backward_tilt', 'forward_tilt', 'linearize', 'simulate_tilt']
