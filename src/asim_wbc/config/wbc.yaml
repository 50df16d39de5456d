# Whole-body controller. The torque limit comes from the shared robot limits (asim_description/config/robot.yaml).
wbc:
  ros__parameters:
    framework: proposed        # proposed: feedback linearization of u_task; standard: QP tracker of the LIP
    posture_kp: 100.0          # 1/s^2, null-space posture task back to the nominal posture
    posture_kd: 20.0           # 1/s
    saturation_posture_weight: 0.1   # proposed: when a torque limit binds, the torque within the limits
                                     # minimising |u_task error|^2 + w |posture acceleration error|^2
    # Proposed framework: the anchor layer. unconstrained: the feedback linearization above;
    # contact_consistent: torques within the exact CWC and the torque limits that keep the
    # certificate, see anchor_realisation (asim_wbc/contact_consistent.py). In the graph it takes
    # the template state and input from /asim/momentum_rate, publishes what it did for each state
    # on /asim/anchor (the interface restarts its bound where the step was not certified), and moves
    # no template CoP (anchor_max_template_change must be 0: only the single-process loop runs the
    # template on the input used). The design comes from asim_interface/config/interface.yaml.
    anchor: unconstrained
    anchor_cop_margin: 0.02          # m, contact_consistent: the CoP keeps this far from heel and toe
    anchor_friction_margin: 0.0      # contact_consistent: friction coefficient scaled by (1 - this)
    anchor_max_template_change: 0.0  # m, contact_consistent: largest change of the template CoP per period
                                     # (0: realised within the cone or the compromise; 0.1 and 1 measured worse;
                                     # > 0 in the single-process loop only, the graph refuses it)
    anchor_flywheel_torque_limit: 0.0      # N*m, contact_consistent: |template flywheel torque| the anchor
                                           # may use to realise the interface (0: the plain LIP;
                                           # > 0 in the single-process loop only, the graph refuses it)
    anchor_flywheel_momentum_limit: 2.0    # N*m*s, |template k| beyond which the flywheel only returns
    anchor_flywheel_return_rate: 2.0       # 1/s, the template flywheel's own torque -rate * k
    anchor_momentum_cap: 0.0               # N*m*s, contact_consistent: angular momentum the limbs may store
                                           # (0: no cap); beyond it k is returned at the rate below
    anchor_momentum_cap_rate: 4.0          # 1/s
    anchor_realisation: decay        # contact_consistent: decay, the compromise nearest the interface's
                                     # u_task within the cone and the torque limits in which V still decays
                                     # at lam (certified without the interface exact); interface, u_task
                                     # exactly where feasible, else that compromise without the decay
    anchor_compromise_weights: [1.0, 1.0, 1.0]  # contact_consistent: price of what the torque leaves of
                                     # u_task's k_dot, l_x_dot, l_z_dot in the decay and relaxed stages
    anchor_release: none             # contact_consistent: capture_point, the plain feedback linearization while
                                     # the measured capture point is beyond the sole (no flat-sole recovery is
                                     # left by the template's measure; those steps are not certified); none
    anchor_solver: daqp              # contact_consistent: QP solver (daqp, proxsuite, osqp)
    command_timeout: 0.05      # s of sim time; older commands are stale and the watchdog takes over
    watchdog_damping: 5.0      # N*m*s/rad, safe torque tau = -d * qdot while commands are stale
    # Standard framework only: the whole-body QP tracker of the LIP plan.
    plan_timeout: 0.1          # s of sim time; an older plan is stale and the watchdog takes over
    lockstep_plan_wait: 1.0    # s of wall time to wait, in lockstep, for the plan of the current period
    qp_kp_com: [9.0, 100.0]    # 1/s^2, CoM PD on the LIP error (x) and on the nominal height (z)
    qp_kd_com: [6.0, 20.0]     # 1/s; (9, 6) is critically damped at 3 rad/s, stiffer chatters on friction
    qp_kd_angular: 2.0         # 1/s, angular momentum regulated to zero
