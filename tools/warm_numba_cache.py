"""Compile every numba kernel of the workspace once, so that no node or test pays for it.

Run by tools/setup.sh after the build. Each call below goes through the public function a
node or test uses, so the cached specializations are the ones they need.
"""

import numpy as np

from slosh_controller.closed_loop import backward_tilt, forward_tilt, simulate_tilt
from slosh_controller.law import LawSettings, PidGains, TiltLaw, hold_reference
from slosh_controller.pour_action import warm_up_design
from slosh_model import dynamics
from slosh_model.description import initial_state, load_config
from slosh_model.liquid import rest_volume


def main() -> None:
    """Exercise the plant, law and closed-loop kernels on tiny inputs."""
    config = load_config()
    q, q_dot = initial_state()
    x = np.concatenate([q, q_dot])
    for system in (config.system, dynamics.chain_coefficients(config.system)):
        dynamics.forward_dynamics(q, q_dot, np.zeros(3), system)
        dynamics.plant_step(x, np.zeros(3), 1e-3, system)
        dynamics.arm_tank_inverse_dynamics(q[:3], q_dot[:3], np.zeros(3), system)
    with_volume = np.append(x, rest_volume(config.system))
    for system in (config.system, dynamics.volume_coefficients(config.system)):
        for braked in (False, True):
            dynamics.volume_plant_step(with_volume, np.zeros(3), 1e-3, system, braked=braked)
    dynamics.volume_coefficients(config.system).at_volume(rest_volume(config.system))
    warm_up_design(config)  # a small pour's design: the flow kernels
    gains = PidGains.from_paper(*config.design.paper_gains)
    law = TiltLaw(config.system, LawSettings(gains=gains))
    law.update(0.0, 1e-3, q[:3], q_dot[:3], hold_reference(q[:3]))
    for scenario in (forward_tilt(config, horizon=0.01), backward_tilt(config, horizon=0.01)):
        simulate_tilt(gains, scenario, config=config)
        simulate_tilt(PidGains(p=np.ones(2), i=np.ones(2), d=np.ones(2)), scenario,
                      config=config)


if __name__ == '__main__':
    main()
