# Evaluation of one closed-loop response against the constraints of the paper.
bool feasible                       # true if every constraint holds
float64 settling_time               # s, of eta; inf if not settled
float64 max_abs_eta                 # rad, max |eta| over the response
float64 max_abs_tank_angle          # rad, max |q_t| over the response
float64[3] max_abs_generalized_force  # N*m, max |u_i| over the response
float64 max_abs_imag                # 1/s, largest |Im| of the closed-loop poles; linear reports only, NaN otherwise
float64 slowest_real_part           # 1/s, real part of the slowest closed-loop pole; linear reports only, NaN otherwise
float64 eta_margin                  # rad, eta_c - max|eta| (< 0: constraint (8) violated)
float64 tank_margin                 # rad, eta_c - max|q_t| (< 0: constraint (9) violated)
float64[3] torque_margin            # N*m, u_p,i - max|u_i| (< 0: torque limit i violated)
string violations                   # comma-separated names of the violated constraints; empty if feasible
