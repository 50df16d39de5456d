# Whole-body controller. The torque limit comes from the shared robot limits (asim_sim/config/sim.yaml).
wbc:
  ros__parameters:
    framework: proposed        # proposed: feedback linearization of u_task; standard: QP tracker of the LIP
    posture_kp: 100.0          # 1/s^2, null-space posture task back to the nominal posture
    posture_kd: 20.0           # 1/s
    command_timeout: 0.02      # s of sim time; older commands are stale and the watchdog takes over
    watchdog_damping: 5.0      # N*m*s/rad, safe torque tau = -d * qdot while commands are stale
