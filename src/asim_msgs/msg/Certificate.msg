# Approximate-simulation certificate, published by the interface each control step.
# error = ||y1 - y2|| <= V(x1, x2) = sqrt((x1 - P x2)^T M (x1 - P x2)), and with gamma = 0
# V(t) <= bound = V(t0) exp(-lambda (t - t0)) since the last restart t0.
std_msgs/Header header            # stamp: the /joint_states stamp this answers
float64 error                     # output error ||y1 - y2|| (mixed units, as the outputs)
float64 v                         # simulation function value
float64 bound                     # certified bound at this time
float64 lambda_rate               # 1/s, certified decay rate lambda
bool holds                        # error <= V and V <= bound (both within tolerance)
builtin_interfaces/Time bound_start  # t0: when the bound was last restarted
string restart_reason             # why it restarted at t0 ("start", "push", "reset", "contact",
                                  # "stale plan", "late torque")
