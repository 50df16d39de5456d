# Parameters of the recorder node (what goes into the bag and how it is written).
recorder:
  ros__parameters:
    framework: unknown          # proposed / standard: goes into the bag's name and custom data (run.sh sets it)
    layout: file                # file: one .mcap; directory: rosbag2's layout with metadata.yaml
    bag_path: ""                # the bag to write; empty: <bag_dir>/<YYYYmmdd-HHMMSS>_<framework>.mcap
    bag_dir: bags               # where the default name goes
    topics:                     # TOPIC:TYPE; a topic nobody publishes does not appear in the bag
      - /clock:rosgraph_msgs/msg/Clock
      - /joint_states:sensor_msgs/msg/JointState
      - /asim/robot_state:asim_msgs/msg/RobotState
      - /asim/push_event:asim_msgs/msg/PushEvent
      - /asim/lip_trajectory:asim_msgs/msg/LipTrajectory
      - /asim/momentum_rate:asim_msgs/msg/MomentumRate
      - /asim/certificate:asim_msgs/msg/Certificate
      - /asim/joint_torque:asim_msgs/msg/JointTorque
      - /asim/anchor:asim_msgs/msg/AnchorReport
      - /asim/late_torque:asim_msgs/msg/LateTorque
      - /diagnostics:diagnostic_msgs/msg/DiagnosticArray
      - /asim/markers:visualization_msgs/msg/MarkerArray
    queue_depth: 5000           # per-topic reader queue (KEEP_LAST): 5 s of a 1 kHz topic
    compression: zstd           # zstd, lz4 or none
    chunk_size: 1048576         # bytes per MCAP chunk
    flush_period: 0.5           # s between forced chunk flushes: what a kill -9 can lose
    poll_period: 0.005          # s between passes over the queues
    graph_period: 1.0           # s between looks at the graph (new publishers, their QoS)
    linger_idle: 0.25           # s without a message after a stop signal before the bag is closed
    linger_max: 3.0             # s at most of lingering
    gap_threshold: 0.5          # s a message may arrive later than its topic usually does before the
                                # bag marks it late (/asim/recording_gaps, asim_bag.gaps)
