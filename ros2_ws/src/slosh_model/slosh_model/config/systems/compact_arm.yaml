# A second pouring system, shipped and tested beside Table I: a shorter, lighter arm
# (0.9 m / 0.8 m links) carrying a smaller tank (0.12 m wide, 0.14 m high) filled to 0.11 m.
# Same schema as the packaged pouring_system.yaml (docs/INTERFACES.md). Left out, hence
# derived (`slosh-model show compact_arm` prints them with their equations):
#   table1.m_p (1000 R W h_s = 1.584 kg), table1.l_p (eq. (2): 0.0384 m),
#   design.critical_angle (eq. (7): 0.4636 rad), design.torque_limits (the motion rule:
#   2 x the peak |u| of eq. (3) along its tilts, [163.1, 93.33, 1.645] N m).

table1:
  m1: 8.0           # kg: an aluminium link of 0.9 m
  m2: 6.0           # kg
  l1: 0.9           # m
  l2: 0.8           # m
  I1: 0.54          # kg m^2 about the CM: m1 l1^2 / 12 (a uniform bar)
  I2: 0.32          # kg m^2: m2 l2^2 / 12
  lc1: 0.45         # m: the bars' middles
  lc2: 0.4          # m
  m_t: 1.2          # kg, tank with its gripper flange
  l_t: 0.035        # m, CR (5 mm above the 0.14 m rim) to the free surface at h_s = 0.11
  l_ct: 0.075       # m, free surface to the tank's CM (0.035 m above the bottom)
  I_t: 3.6e-3       # kg m^2 about the CM: radius of gyration 0.055 m
  R: 0.12           # m, distance between the walls
  h_t: 0.14         # m, tank height
  h_s: 0.11         # m, liquid level at rest
  c: 1.5            # N s/m, viscous coefficient of the pendulum model
  g: 9.81           # m/s^2
  tank_depth: 0.12  # m, W
  liquid_density: 1000.0   # kg/m^3, water
  discharge_coefficient: 0.6

design:
  k1: 11.0          # 1/s, as the paper's
  k2: 30.0          # 1/s^2
  max_imag: 17.0    # rad/s, i_m: just above the liquid's sqrt(g / l_p) = 16.0 rad/s, as the
                    # paper's 15 sits just above Table I's 14.9 rad/s
  paper_gains: [1.8566, 2.4191, 0.5634]   # the paper's gains, the reference row of a pour

initial_values:
  section_iv:       # the grasp point starts at grasp_path.start, the tank slightly disturbed
    q: [1.513572722460577, -1.574268555994198, 0.01, 0.02]
    q_dot: [0.0, 0.0, 0.05, -0.02]
  tuning:           # Section III's offsets; the arm sweeps the pour's own configurations
    tank_offset_fraction: 0.5
    liquid_angle_fraction: 0.0833333333333333333
    tank_rate: 0.09817477042468103
    liquid_rate: 0.04908738521234052
    arm_start: [1.513572722460577, -1.574268555994198]   # IK of grasp_path.start
    arm_end: [1.245928724283949, -0.9841020704373182]    # IK of grasp_path.end

grasp_path:         # 45 degrees out, from 1.20 m to 1.50 m of the 1.7 m reach
  start: [0.85, 0.85]
  end: [1.06, 1.06]
  duration: 2.0
