"""The names and types of the graph's topics and services: the public contract, in one place.

Nodes, tools and tests name topics through these constants; the recorder's default list
(config/recorder.yaml of asim_bag) is checked against them by its tests.
"""
from __future__ import annotations

CLOCK = '/clock'
JOINT_STATES = '/joint_states'
ROBOT_STATE = '/asim/robot_state'
PUSH_EVENT = '/asim/push_event'
LIP_TRAJECTORY = '/asim/lip_trajectory'
MOMENTUM_RATE = '/asim/momentum_rate'
CERTIFICATE = '/asim/certificate'
JOINT_TORQUE = '/asim/joint_torque'
# What the contact-consistent anchor did for each state (wbc.anchor: contact_consistent only).
ANCHOR = '/asim/anchor'
# Steps the sim took without the controller's answer to their state (late or missing).
LATE_TORQUE = '/asim/late_torque'
DIAGNOSTICS = '/diagnostics'
MARKERS = '/asim/markers'
# Written by the recorder into its bag, never published: what it could not record as it
# happened (asim_bag.gaps).
RECORDING_GAPS = '/asim/recording_gaps'

PUSH_SERVICE = '/asim/push'
# A /asim/push request with this body pushes nothing: the sim answers it at once (not accepted),
# so that a client can learn that the service's answers reach it before it sends a real push.
# DDS matches a service's request and reply topics independently, and the sim's middleware waits
# only 100 ms for its reply writer to know a new client: across a slow link the push could be
# applied and its answer lost.
PUSH_PROBE_BODY = ''
RESET_SERVICE = '/asim/reset'

# topic -> message type, in the order a bag lists them
TYPES = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    ROBOT_STATE: 'asim_msgs/msg/RobotState',
    PUSH_EVENT: 'asim_msgs/msg/PushEvent',
    LIP_TRAJECTORY: 'asim_msgs/msg/LipTrajectory',
    MOMENTUM_RATE: 'asim_msgs/msg/MomentumRate',
    CERTIFICATE: 'asim_msgs/msg/Certificate',
    JOINT_TORQUE: 'asim_msgs/msg/JointTorque',
    ANCHOR: 'asim_msgs/msg/AnchorReport',
    LATE_TORQUE: 'asim_msgs/msg/LateTorque',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    MARKERS: 'visualization_msgs/msg/MarkerArray',
    RECORDING_GAPS: 'diagnostic_msgs/msg/DiagnosticArray',
}
