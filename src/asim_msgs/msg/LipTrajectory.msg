# Plan of the template MPC over its horizon, published by the mpc node after each solve.
# Template state x_lip = [x, z, k, l_x, l_z] with z = com_height, k = 0, l_z = 0; only x and
# l_x move. Knot i is at time header.stamp + t[i]. Between knots the template input u_lip
# is held constant (zero-order hold) and the LIP is propagated exactly.
# Positions are x along the ground in the frame of the fixed-foot model ("foot": the world
# frame placed at the foot origin O as it stood at the start; the same as "world" while the
# foot has not slid).

std_msgs/Header header            # stamp: the state time the plan starts from; frame_id: "foot"
string framework                  # "proposed" or "standard"
float64 replan_period             # s, a new plan is made at every multiple of this
bool template_reset               # true: the template was (re)started from the measured state
uint32 episode                    # RobotState.episode this plan belongs to
float64 mass                      # kg, moving mass used by the template (l_x = mass * dx/dt)
float64 com_height                # m, template CoM height h
float64 omega                     # 1/s, sqrt(g / h)

float64[] t                       # s, knot times relative to header.stamp (N + 1 entries)
float64[] lip_x                   # m, template CoM x at each knot (N + 1)
float64[] lip_l_x                 # N*s, template linear momentum at each knot (N + 1)
float64[] u_lip                   # m, template CoP (world x) held over each interval (N)

# Predicted task-space (centroidal) state and input, proposed framework only (else empty)
float64[] task_x                  # m (N + 1)
float64[] task_z                  # m (N + 1)
float64[] task_k                  # N*m*s (N + 1)
float64[] task_l_x                # N*s (N + 1)
float64[] task_l_z                # N*s (N + 1)
float64[] task_k_dot              # N*m (N)
float64[] task_l_x_dot            # N (N)
float64[] task_l_z_dot            # N (N)

# Solver report
string solver_status              # OSQP status text
int32 iterations
float64 solve_time_ms             # wall time of the solve
bool converged                    # false: the plan is the best available, not an optimum
bool slack_active                 # true: a softened constraint was violated in this plan
float64 max_slack                 # largest slack value (constraint units)
