"""The paper's tilting phases as closed-loop scenarios (docs/CONVENTIONS.md, "Phases").

- Forward (Phase I, Section IV): the grasp point moves (1, 1) -> (1.27, 1.27) in 2 s on the
  quintic line while the tank is commanded to -eta_c, from Section IV's initial values.
- Backward (Phase III): the tank returns from -eta_c to 0, from rest at the forward end pose;
  the arm holds (default) or returns along the path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from slosh_controller.law import PhaseReference, TankReference
from slosh_model.description import initial_state, load_config
from slosh_model.kinematics import inverse_kinematics
from slosh_model.parameters import ModelConfig
from slosh_model.trajectories import GraspLine, HoldPosition

DEFAULT_HORIZON = 20.0
"""s: long enough for the paper's gains to settle eta after a 2 s arm motion."""

BackwardArm = Literal['hold', 'return']


@dataclass(frozen=True)
class TiltScenario:
    """Initial state, references and horizon of one closed-loop run.

    ``q0`` and ``q_dot0`` are (..., 4): a batch of initial states is allowed.
    """

    name: str
    q0: np.ndarray
    q_dot0: np.ndarray
    reference: PhaseReference
    horizon: float

    @property
    def final_eta(self) -> float:
        """Final eta at rest at the target: the liquid level (q_p = 0) against q_t = target."""
        return -self.reference.tank.target


def forward_tilt(config: ModelConfig | None = None, *, q0: np.ndarray | None = None,
                 q_dot0: np.ndarray | None = None, target: float | None = None,
                 grasp_end: tuple[float, float] | None = None, duration: float | None = None,
                 horizon: float = DEFAULT_HORIZON) -> TiltScenario:
    """Section IV's forward tilt; every default is the paper's."""
    config = config or load_config()
    q_default, q_dot_default = initial_state('section_iv', config)
    q0 = q_default if q0 is None else np.asarray(q0, dtype=float)
    q_dot0 = q_dot_default if q_dot0 is None else np.asarray(q_dot0, dtype=float)
    path = config.grasp_path
    start = tuple(_grasp_point(q0, config))
    arm = GraspLine(start=start, end=grasp_end or path.end,
                    duration=duration or path.duration, system=config.system)
    tank = TankReference(target=-config.design.critical_angle if target is None else target)
    return TiltScenario('forward', q0, q_dot0, PhaseReference(arm, tank), horizon)


def backward_tilt(config: ModelConfig | None = None, *, arm: BackwardArm = 'hold',
                  q0: np.ndarray | None = None, q_dot0: np.ndarray | None = None,
                  target: float = 0.0, duration: float | None = None,
                  horizon: float = DEFAULT_HORIZON) -> TiltScenario:
    """Phase III from rest at the forward end pose (tank at -eta_c, liquid level)."""
    config = config or load_config()
    path = config.grasp_path
    if q0 is None:
        q_arm = inverse_kinematics(np.asarray(path.end), config.system)
        q0 = np.array([q_arm[0], q_arm[1], -config.design.critical_angle, 0.0])
    q0 = np.asarray(q0, dtype=float)
    q_dot0 = np.zeros(4) if q_dot0 is None else np.asarray(q_dot0, dtype=float)
    if arm == 'hold':
        trajectory = HoldPosition((float(q0[..., 0].flat[0]), float(q0[..., 1].flat[0])))
    elif arm == 'return':
        trajectory = GraspLine(start=tuple(_grasp_point(q0, config)), end=path.start,
                               duration=duration or path.duration, system=config.system)
    else:
        raise ValueError(f"arm must be 'hold' or 'return', got {arm!r}")
    return TiltScenario('backward', q0, q_dot0,
                        PhaseReference(trajectory, TankReference(target=target)), horizon)


def _grasp_point(q: np.ndarray, config: ModelConfig) -> np.ndarray:
    from slosh_model.kinematics import grasp_point
    first = np.asarray(q, dtype=float).reshape(-1, 4)[0]
    return grasp_point(first[0], first[1], config.system)
