"""asim_experiments: experiments on the asim graph and on its controllers without ROS: the graph
harness, the closed loop in one process, recovery criteria, push sweeps, recovery bounds, soak
and benchmarks.
"""
