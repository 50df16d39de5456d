# A push applied by the sim (published once, when the push starts).
std_msgs/Header header            # stamp: simulation time at which the push starts; frame_id: "world"
string body                       # name of the pushed body
geometry_msgs/Vector3 force       # N, world frame, constant over the push
geometry_msgs/Point point         # m, point of application in the body frame
builtin_interfaces/Time start     # simulation time of the first step with the force applied
float64 duration                  # s
geometry_msgs/Vector3 impulse     # N*s, force * duration, world frame
