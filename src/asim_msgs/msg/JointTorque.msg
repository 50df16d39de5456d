# Joint torques for the actuated joints, from the whole-body controller.
std_msgs/Header header            # stamp: the /joint_states stamp these torques answer
string[] name                     # joint names, same order as effort
float64[] effort                  # N*m
