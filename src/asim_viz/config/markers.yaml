# Parameters of the markers node (/asim/markers for Foxglove's 3D panel or RViz).
markers:
  ros__parameters:
    period: 0.0333333333        # s of simulation time between marker arrays (30 Hz)
    poll_period: 0.005          # s of wall time between looks at the subscriptions (lockstep runs 2-3x real time)
    framework: unknown          # shown in the caption (run.sh sets it)
    caption: true               # a text marker with framework, time and the push shown
    push_hold: 0.5              # s a push arrow stays after the push ended
    push_arrow_m_per_n: 0.02    # m of arrow per N of push force (kept within 0.25..1.5 m)
