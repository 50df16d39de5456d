# A run of control steps that did not apply the controller's answer to the state each started
# from: in realtime mode the answer missed the step's deadline, in lockstep mode it did not come
# within lockstep_timeout. Such a step applies the last torque that had arrived instead
# (zero-order hold), or zeros if none had. The certified bound does not cover these steps: the
# interface restarts it at each certificate from the run's first state until the run is over.
# The sim announces runs, not steps, because in the process-per-node realtime deployment most
# steps are late: a message when a run begins (late true), another when the run's steps go from
# zeros to a held answer (late true, missing false), and one at the first step after the run
# that applies its own answer again (late false).
std_msgs/Header header            # stamp: the /joint_states stamp of the state the step started from; frame_id: "world"
bool late                         # true: this step and the following ones are taken without their answer, until a message with false
bool missing                      # late: no torque had arrived yet (since the start or the last reset): zeros applied
builtin_interfaces/Time held_from # late and not missing: stamp of the state whose answer this step applied (zero otherwise)
