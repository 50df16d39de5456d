"""asim_sim: the MuJoCo simulation of the balancer (physics, time, pushes, balance and fall rules),
its node, viewer and push client.
"""
