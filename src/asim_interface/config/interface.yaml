# The approximate-simulation design (K by LQR, M and the certified rate lambda), shared by the
# interface and the MPC: run.sh passes this file to both, so they use the same K.
/**:
  ros__parameters:
    design_decay_rate: 0.8                           # 1/s, certified lambda; must stay below the
                                                     # slowest decay rate of A1 + B1 K (0.935 with these weights)
    design_state_weights: [25.0, 25.0, 1.0, 1.0, 1.0]  # LQR weights of e = [x, z, k, l_x, l_z] (SI)
    design_input_weights: [1.0, 1.0, 1.0]            # LQR weights of u_task = [k_dot, l_x_dot, l_z_dot]
    design_moment_weight: 0.3                        # 1/(N*m)^2, LQR weight of the foot moment
                                                     # k_dot + h l_x_dot - m g e_x of the correction:
                                                     # > 0 couples CoM errors into k_dot (hip strategy),
                                                     # 0 gives the decoupled LQR (k_dot = -k)

interface:
  ros__parameters:
    plan_timeout: 0.1            # s of sim time; an older plan is stale and the template is held at rest
    lockstep_plan_wait: 1.0      # s of wall time to wait, in lockstep, for the plan of the current period
    certificate_tolerance: 0.05  # relative slack of the `holds` checks: the anchor realises u_task
                                 # only up to sampling and contact compliance (measured below 1%)
    certificate_floor: 1.0e-3    # absolute slack on V <= bound: the realisation noise of the anchor
    contact_tolerance: 0.01      # N (and N*m); a commanded u_task outside the exact contact wrench cone
                                 # by more than this is a contact violation: the bound restarts
