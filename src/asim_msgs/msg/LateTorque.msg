# A control step that did not apply the controller's answer to the state it started from,
# published by the sim when it takes such a step: in realtime mode the answer missed the step's
# deadline, in lockstep mode it did not come within lockstep_timeout. The step applied the last
# torque that had arrived instead (zero-order hold), or zeros if none had. The certified bound
# does not cover such a step: the interface restarts it, reason "late torque".
std_msgs/Header header            # stamp: the /joint_states stamp of the state the step started from; frame_id: "world"
bool missing                      # no torque had arrived yet (since the start or the last reset): zeros applied
builtin_interfaces/Time held_from # stamp of the state whose answer was applied instead (zero when missing)
