# Template MPC. The design it shares with the interface is in asim_interface/config/interface.yaml,
# the friction in asim_description/config/robot.yaml.
mpc:
  ros__parameters:
    framework: proposed          # proposed: contact-aware with the task model; standard: LIP only
    replan_period: 0.01          # s of sim time between solves (100 Hz)
    horizon_steps: 40            # knots; with knot_dt the horizon is 3.0 s: a 1 s horizon ends before
                                 # a large push is caught and lets the template drift (results/push_recovery.md)
    knot_dt: 0.075               # s
    cwc_method: tight            # tight (h*l_x_dot kept exact) or vertex (the poster's inner approximation)
    cwc_sole_margin: 0.0         # m; the task's CoP rows keep this far from heel and toe (the
                                 # template's CoP keeps the whole sole). 0.2 (with max_iter 20000)
                                 # lifts the trunk's push limits by 0.75 N*s, but plans then need
                                 # slack and the solve p99 grows to ~46 ms (results/push_recovery.md)
    weight_com_x: 100.0          # 1/m^2, CoM over the support centre
    weight_l_x: 1.0              # 1/(N*s)^2, template at rest
    weight_u_lip: 10.0           # 1/m^2, CoP near the support centre
    slack_weight_linear: 10000.0     # exact penalty of contact slacks (per fraction of the weight)
    slack_weight_quadratic: 1000.0
    eps_abs: 1.0e-4
    eps_rel: 1.0e-3
    max_iter: 1500
    time_limit: 0.015            # s per solve in realtime mode (lockstep disables it: deterministic)
    template_offset_x: 0.0       # m, the template starts this far from the measured CoM
