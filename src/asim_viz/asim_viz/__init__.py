"""asim_viz: pictures of the balancer: Foxglove/RViz markers (CoM, CoP, support polygon, LIP and
its plan, pushes), the markers node, and offscreen rendering of recorded runs.
"""
