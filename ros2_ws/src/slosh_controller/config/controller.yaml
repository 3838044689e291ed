# Parameters of /slosh_controller with their defaults (the spec table in
# slosh_controller/parameters.py is the source of truth; test/test_node_logic.py checks that
# they agree).
# Use: slosh-controller --ros-args --params-file $(ros2 pkg prefix slosh_controller)/share/slosh_controller/config/controller.yaml
slosh_controller:
  ros__parameters:
    # gains.p/i/d, k1, k2, torque_limits, motor_limits and joint_names default to the
    # pouring-system description's (model_file: design.paper_gains, k1, k2, torque_limits,
    # motor_limits, the names of joint_map); set them here to override (joint_names: the
    # names only, the signs and offsets stay the description's).
    settle_tolerance: 0.01        # rad, |e_t| bound of the settle rule
    settle_rate_tolerance: 0.05   # rad/s, |dq_t| bound of the settle rule
    settle_dwell: 0.2             # s of phase time the settle conditions must hold
    default_tilt_timeout: 30.0    # s of phase time, for a goal with timeout 0
    state_timeout: 0.1            # wall s without a valid state -> stop commanding
    nominal_period: 0.001         # s, integration step before the plant period is known
    antiwindup_strategy: back_calculation  # 'back_calculation' | 'conditional_integration' | 'none'
    tracking_time_constant: 0.1   # s, back-calculation time constant
    derivative_on_measurement: false
    status_decimation: 100        # ~/status every N cycles (1 = every cycle)
    feedback_period: 0.04         # wall s between Tilt feedback messages (0 = every cycle)
    tank_reference: step          # 'step' (the paper's) | 'zvd' (model-designed), for goals with ''
    zvd:
      forward: [1.2, 2.4, 0.006]  # delay s, duration s, offset rad of the 'zvd' forward tilt
      backward: [-0.06, 0.4, 0.0] # the same, backward (delay < 0: a lead)
    state_queue_depth: 1          # /joint_states reader depth (read-only)
    executor: events              # 'events' | 'multi_threaded' (read-only)
    realtime_priority: 0          # SCHED_FIFO of the whole process, 0 = off (read-only)
    autostart: false              # true: configure + activate at start; false: wait for
                                  # `ros2 lifecycle set /slosh_controller configure`, `activate`
    volume_feedback: model        # 'model' | 'load_cell': a Pour goal's volume estimate
    load_cell:
      noise: 0.005                # load-cell sample sd / full-tank weight (the filter's)
    pour:
      flow_rate: 0.00014          # m^3/s, hold flow rate of a Pour goal with flow_rate 0
      timeout: 30.0               # s of phase time, for a Pour goal with timeout 0
