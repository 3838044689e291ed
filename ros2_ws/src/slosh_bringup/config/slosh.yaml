# Parameters of the slosh nodes for a pour (slosh-pour --params-file, default this file).
# Values are the nodes' defaults unless noted; the pour adds `-p clock_mode:=lockstep` (or
# realtime) for the plant on the command line, which overrides this file. Doubles are written
# with a decimal point: an int would make a double parameter INTEGER and be rejected.
slosh_plant_sim:
  ros__parameters:
    rate: 1000.0                # Hz, dt = 1 ms as in the paper's simulations
    substeps: 1                 # RK4 substeps per period
    command_timeout: 0.05       # s of plant time without a command -> brakes
    lockstep_timeout: 2.0       # wall s to wait for the controller's answer (lockstep); more
                                # than the default 0.5 so a loaded machine keeps it exact
    initial_preset: section_iv  # start and reset (empty arrays) at Section IV's values
    liquid_state_decimation: 1  # ~/liquid_state every step (default 10): the recording needs it

slosh_controller:
  ros__parameters:
    # gains.p/i/d (until the tuner applies its result), k1, k2 and torque_limits come from
    # the pouring-system description (slosh-pour --model-file; default the packaged Table I).
    state_timeout: 1.0          # wall s without a joint state before a goal aborts (default
                                # 0.1), for --realtime; in lockstep the pour sets it to its
                                # --stall-timeout (a lockstep plant waits: a pause is no fault)
    status_decimation: 1        # ~/status every control cycle: the recording needs each one
