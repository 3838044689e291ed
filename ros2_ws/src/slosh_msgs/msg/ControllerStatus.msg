# Status of /slosh_controller, published every status_decimation control steps.
uint8 IDLE=0
uint8 FORWARD=1
uint8 BACKWARD=2
uint8 POUR=3                  # phase II: a Pour goal (docs/OUTPOURING.md)
std_msgs/Header header        # stamp = time of the joint state the step used
uint8 phase                   # IDLE, FORWARD, BACKWARD or POUR
float64 phase_time            # s since the current phase started
float64 tank_reference        # rad, reference of the tank angle q_t
float64[3] tracking_error     # rad, q_d - q for arm_joint_1, arm_joint_2, and the tank angle q_t
float64 p_term                # PID proportional term (generalized force, N*m)
float64 i_term                # PID integral term (N*m)
float64 d_term                # PID derivative term (N*m)
float64[3] generalized_force  # N*m, u, eq. (3), after saturation
float64[3] effort             # N*m, tau sent to the robot
bool[3] saturated             # per component of u: true if clipped to its torque limit
bool state_stale              # true if no joint state arrived within state_timeout
uint32 rejected_states        # joint-state messages rejected (wrong names, sizes, non-finite) so far
uint64 skipped_states          # states never answered: a newer one was answered instead (stamp gaps) so far
uint64 late_answers            # commands sent more than one state period after their state's stamp so far
bool[3] motor_saturated        # per motor torque tau_i: true if clipped to design.motor_limits
