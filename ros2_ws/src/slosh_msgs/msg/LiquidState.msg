# Ground-truth state of the liquid (equivalent pendulum), for monitoring only.
# Angles in rad, rates in rad/s, conventions of docs/CONVENTIONS.md.
std_msgs/Header header      # stamp = plant time
float64 liquid_angle        # q_p, rad: free surface vs horizontal
float64 liquid_rate         # dq_p/dt, rad/s
float64 eta                 # q_p - q_t, rad: free surface vs tank bottom
float64 eta_margin          # eta_c - |eta|, rad (< 0: spilling, constraint (8))
float64 tank_margin         # eta_c - |q_t|, rad (constraint (9))
bool spilling               # true while |eta| > eta_c
uint32 spill_episodes       # number of times spilling started since the last reset
float64 spill_duration      # s, total time spent spilling since the last reset
# Phase II (docs/OUTPOURING.md): the liquid as a variable volume.
float64 volume              # m^3 of liquid in the tank
float64 head                # m above the rim, perpendicular to the surface (0: no outflow)
float64 outflow_rate        # m^3/s over the rim
float64 poured_volume       # m^3 that left since the last reset
