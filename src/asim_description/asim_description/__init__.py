"""asim_description: the balancer robot: its MJCF model, the facts every package reads (joints,
bodies, sole, masses) with loaders for MuJoCo and pinocchio, and its physical limits
(config/robot.yaml).
"""
