# The pouring system of "Sloshing Control in Tilting Phases of the Pouring Process".
# This file is the single source of truth for Table I and for the paper's design
# constants (Section III) and initial values (Sections III and IV). slosh_model loads it;
# the ROS nodes read the same file. SI units, radians. Conventions: docs/CONVENTIONS.md.
# It is also the template of a description of your own system: m_p, l_p,
# design.critical_angle, design.torque_limits, design.motor_limits and design.max_imag may be
# left out and are then derived (`slosh-model show FILE` prints them with their
# equations); a value given wins, as Table I's l_p = 0.0442 and the paper's eta_c = 0.404 do
# here.

table1:
  m1: 10.0          # kg, mass of the 1st link
  m2: 10.0          # kg, mass of the 2nd link
  l1: 1.0           # m, length of the 1st link
  l2: 1.0           # m, length of the 2nd link
  I1: 2.0           # kg m^2, moment of inertia of the 1st link (about its center of mass)
  I2: 2.0           # kg m^2, moment of inertia of the 2nd link (about its center of mass)
  lc1: 0.5          # m, 1st link's center of mass from the 1st joint
  lc2: 0.5          # m, 2nd link's center of mass from the 2nd joint
  m_t: 1.68         # kg, tank mass
  l_t: 0.033        # m, tank's center of rotation (CR) to the free surface
  l_ct: 0.113       # m, free surface to the tank's center of mass
  I_t: 7.193e-3     # kg m^2, tank's moment of inertia (about its center of mass)
  R: 0.14           # m, distance between the walls of the tank
  h_t: 0.17         # m, height of the tank
  h_s: 0.14         # m, liquid level at rest
  m_p: 2.744        # kg, pendulum mass (the liquid's mass)
  l_p: 0.0442       # m, pendulum length
  c: 1.88           # N s/m, liquid coefficient of viscosity
  g: 9.81           # m/s^2, gravity acceleration
  tank_depth: 0.14  # m, W: the tank's inner size perpendicular to the tilting plane (a cube)
  liquid_density: 1000.0        # kg/m^3, water: m_p = 1000 R W h_s = 2.744 kg
  discharge_coefficient: 0.6    # C_d of the outflow over the rim (docs/OUTPOURING.md)

design:              # Section III
  critical_angle: 0.404                   # rad, eta_c as the paper sets it (eq. (7) gives 0.4049)
  torque_limits: [572.79, 191.69, 12.96]  # N m, u_p,i on the generalized forces u
  k1: 11.0                                # 1/s, inverse-dynamics derivative gain
  k2: 30.0                                # 1/s^2, inverse-dynamics proportional gain
  max_imag: 15.0                          # rad/s, i_m: bound on |Im| of closed-loop poles
  paper_gains: [1.8566, 2.4191, 0.5634]   # [f1, f2, f3] = [p, d, i] found by the paper

initial_values:
  section_iv:        # nonlinear simulations, Section IV: q = [q1, q2, q_t, q_p]
    q: [1.5707963267948966, -1.5707963267948966, 0.01, 0.02]
    q_dot: [0.0, 0.0, 0.05, -0.02]
  tuning:            # linearized tuning run, Section III, as offsets from the operating point
    tank_offset_fraction: 0.5        # delta q_t(0-) = eta_c / 2
    liquid_angle_fraction: 0.0833333333333333333  # q_p(0-) = eta_c / 12
    tank_rate: 0.09817477042468103   # delta dq_t(0-) = pi / 32 rad/s
    liquid_rate: 0.04908738521234052 # dq_p(0-) = pi / 64 rad/s
    arm_start: [0.7853981633974483, -0.6283185307179586]  # (q1, q2) = (pi/4, -pi/5), rad
    arm_end: [1.5707963267948966, 0.0]                    # (pi/2, 0): piecewise quadratic, 2 s

grasp_path:          # Section IV: straight line of the grasp point, quintic alpha(t)
  start: [1.0, 1.0]
  end: [1.2727922061357855, 1.2727922061357855]   # 1.8 (cos pi/4, sin pi/4)
  duration: 2.0
