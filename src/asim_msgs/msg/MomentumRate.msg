# Momentum-rate command u_task = dh_G/dt from the approximate-simulation interface,
# u_task = R u_lip + Q x_lip + K (x_task - P x_lip), with the states it came from.
std_msgs/Header header            # stamp: the /joint_states stamp it answers; frame_id: "world"
float64 k_dot                     # N*m, rate of centroidal angular momentum about +y
float64 l_x_dot                   # N, rate of linear momentum along x
float64 l_z_dot                   # N, rate of linear momentum along z
float64[5] x_task                 # measured task state [x m, z m, k N*m*s, l_x N*s, l_z N*s]
float64[5] x_lip                  # template state at this time, same layout
float64 u_lip                     # m, template CoP (world x)
builtin_interfaces/Time plan_stamp  # stamp of the template plan used
bool plan_stale                   # true: the plan is older than allowed and the template is held
