# Progress of a running PID tuning, published by /slosh_tuner.
uint32 evaluations            # objective evaluations so far
uint32 feasible_evaluations   # of which satisfied every constraint
float64 best_settling_time    # s, best feasible settling time so far; inf if none
float64[3] best_f             # f1, f2, f3 of the best candidate (paper's names: f1 = p, f2 = d, f3 = i)
float64[3] box_lower          # current search box, lower corner [f1, f2, f3]
float64[3] box_upper          # current search box, upper corner [f1, f2, f3]
float64 elapsed               # s of wall time since the tuning started
