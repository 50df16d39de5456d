# Parameters of the sim node (the physics and time).
sim:
  ros__parameters:
    mode: realtime              # realtime: paced to the wall clock; lockstep: waits for each torque answer
    physics_dt: 0.001           # s, MuJoCo step
    control_period: 0.001       # s, one torque command per period (a multiple of physics_dt)
    clock_period: 0.01          # s between /clock messages; nodes control on message stamps, the
                                # clock serves timers and logs (at 1 kHz it would cost every node a callback per step)
    duration: 0.0               # s of simulation time to run, 0 = until stopped
    lockstep_timeout: 1.0       # s of wall time to wait for a torque answer before counting it missing
    reset_alignment: 0.01       # s; /asim/reset takes effect at the next step whose stamp is a multiple
                                # of this (the MPC's replanning period), so that the new episode starts
                                # on a replanning instant and no state of it is answered from an old plan
    lockstep_nodes: [""]        # nodes that must subscribe /joint_states before the first step (run.sh lists the graph)
    initial_posture: [0.0, 0.0, -0.7853981633974483, 0.7853981633974483]  # rad, joint1..joint4
    max_push_force: 1000.0      # N, larger pushes are rejected
    max_push_duration: 5.0      # s, longer pushes are rejected
    fall_max_foot_tilt_deg: 5.0       # deg, foot tilt beyond which balance is lost
    fall_min_com_height_ratio: 0.75   # fallen when the CoM drops below this fraction of nominal
    viewer: false               # open MuJoCo's interactive viewer (run.sh --viewer; needs a display)
