"""asim_sim: the robot description, the MuJoCo simulation of the balancer and its node."""
