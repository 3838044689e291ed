# Parameters of /slosh_plant_sim with their defaults (the spec table in
# slosh_plant_sim/parameters.py is the source of truth; test_config.py checks that they agree).
# Use: slosh-plant-sim --ros-args --params-file $(ros2 pkg prefix slosh_plant_sim)/share/slosh_plant_sim/config/plant_sim.yaml
slosh_plant_sim:
  ros__parameters:
    clock_mode: realtime          # 'realtime' | 'lockstep' (read-only)
    rate: 1000.0                  # Hz, dt = 1/rate (read-only)
    command_timeout: 0.05         # s of plant time without a valid command -> brakes
    substeps: 1                   # RK4 substeps per period
    lockstep_timeout: 0.5         # wall s to wait for the answering command (lockstep)
    liquid_state_decimation: 10   # publish ~/liquid_state every N steps (1 = every step)
    max_catch_up: 0.1             # s of backlog worked off before re-anchoring (realtime)
    realtime_priority: 10         # SCHED_FIFO priority of the loop thread, 0 = off (read-only)
    busy_wait: 0.0                # s of the sleep to each deadline spent spinning (read-only)
    initial_preset: section_iv    # 'section_iv' | 'rest' (read-only)
    model_file: ''                # shared YAML with Table I; '' = slosh_model's packaged file
    load_cell.enabled: false      # publish ~/load_cell, the weight of tank plus liquid (read-only)
    load_cell.noise: 0.005        # noise std as a fraction of the full-tank weight
    load_cell.seed: 0             # seed of the load cell's noise (read-only)
