"""The ``markers`` node: the robot, CoM, CoP, support polygon, the LIP and its plan, and pushes as
visualization_msgs/MarkerArray on /asim/markers (frame ``world``), so that Foxglove's 3D panel
(or RViz) shows the robot from a live graph or a bag, without tf.

A thin adapter over asim_viz.markers. One MarkerArray per ``period`` of simulation time, stamped
with the state it shows; its first marker is DELETEALL, so markers that no longer apply (the CoP
without contact, a push that ended) disappear, also when a bag is played from the middle.

The node is not spun: like the recorder it takes messages from its subscriptions itself, every
``poll_period`` of wall time. /asim/robot_state (1 kHz) is read with a queue of one, so only the
newest state is ever taken and deserialized (a callback per state would cost the shared CPU a
thousand Python dispatches a second for thirty pictures); of the plans, the newest one stamped
at or before the state drawn is parsed (a plan for a newer state can arrive between reading the
state queue and the plan queue), push events are all kept. Malformed messages are counted and dropped, never raised.
"""
from __future__ import annotations

import signal
import sys
import time

import rclpy
from asim_msgs.msg import LipTrajectory, PushEvent, RobotState
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from asim_viz import markers as mk
from asim_ros.diagnostics import OK, Diagnostics
from asim_ros.messages import PLAN_QOS, control_qos, history_qos, DropCounter, MalformedMessage, peek_stamp_ns, stamp_from_ns
from asim_ros.params import ParameterError, declare
from asim_ros.process import prepare
from asim_ros.topics import LIP_TRAJECTORY, MARKERS, PUSH_EVENT, ROBOT_STATE

# Plans kept unparsed until a state at or after their stamp is drawn (the mpc sends 100 a
# second, the node draws 30 pictures: a few suffice).
PENDING_PLANS = 8

_TYPES = {mk.CUBE: Marker.CUBE, mk.SPHERE: Marker.SPHERE, mk.CYLINDER: Marker.CYLINDER,
          mk.ARROW: Marker.ARROW, mk.LINE_STRIP: Marker.LINE_STRIP,
          mk.LINE_LIST: Marker.LINE_LIST, mk.TEXT: Marker.TEXT_VIEW_FACING}


def to_marker(spec: mk.MarkerSpec, stamp, frame: str = mk.FRAME) -> Marker:
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame
    m.ns, m.id = spec.ns, spec.id
    m.type = _TYPES[spec.kind]
    m.action = Marker.ADD
    p = m.pose.position
    p.x, p.y, p.z = (float(v) for v in spec.position)
    o = m.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in spec.orientation)
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in spec.scale)
    m.color = ColorRGBA(r=float(spec.colour[0]), g=float(spec.colour[1]), b=float(spec.colour[2]),
                        a=float(spec.colour[3]))
    m.points = [Point(x=float(a), y=float(b), z=float(c)) for a, b, c in spec.points]
    if spec.kind == mk.TEXT:
        m.text = spec.text
    m.lifetime = Duration()      # forever: the next array's DELETEALL replaces it
    m.frame_locked = False
    return m


def marker_array(specs, stamp, frame: str = mk.FRAME) -> MarkerArray:
    clear = Marker()
    clear.header.stamp = stamp
    clear.header.frame_id = frame
    clear.action = Marker.DELETEALL
    return MarkerArray(markers=[clear] + [to_marker(s, stamp, frame) for s in specs])


class MarkersNode:
    """Owns the rclpy node, its subscriptions and the state between polls."""

    def __init__(self, node):
        self.node = node
        self.period = declare(node, 'period', float, 's of simulation time between marker arrays',
                              lambda v: 0.001 <= v <= 10.0)
        self.poll_period = declare(node, 'poll_period', float, 's of wall time between looks at the queues',
                                   lambda v: 0.0005 <= v <= 1.0)
        self.framework = declare(node, 'framework', str, 'shown in the caption')
        self.show_caption = declare(node, 'caption', bool, 'draw a text with framework, time and push')
        self.style = mk.MarkerStyle(
            push_hold=declare(node, 'push_hold', float, 's an arrow stays after its push',
                              lambda v: 0.0 <= v <= 10.0),
            push_scale=declare(node, 'push_arrow_m_per_n', float, 'm of arrow per N', lambda v: v > 0))
        self.kin = mk.RobotKinematics()
        self.state_sub = node.create_subscription(RobotState, ROBOT_STATE, _never_called,
                                                  control_qos('realtime'), raw=True)   # the newest only
        # Transient local: a markers node that matches the mpc late still gets its newest plans.
        self.plan_sub = node.create_subscription(LipTrajectory, LIP_TRAJECTORY, _never_called,
                                                 history_qos(PLAN_QOS.depth), raw=True)
        self.push_sub = node.create_subscription(PushEvent, PUSH_EVENT, _never_called,
                                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
                                                 raw=True)
        # Transient local like every publisher of the graph (5 s of history for a late recorder).
        self.pub = node.create_publisher(MarkerArray, MARKERS, history_qos(150))
        self.drops = DropCounter(node.get_logger())
        self.period_ns = int(round(self.period * 1e9))
        self.next_due = None
        self.plan = None
        self.plan_raws: list[tuple[int, bytes]] = []    # (stamp, CDR) of plans not drawn yet, oldest first
        self.pushes: list[mk.PushView] = []
        self.published = 0
        self.diagnostics = Diagnostics(node, self.report)
        node.get_logger().info(f'markers: /asim/markers every {self.period:g} s of simulation time')

    @staticmethod
    def _take_all(sub, msg_type):
        out = []
        handle = sub.handle
        with handle:
            while True:
                got = handle.take_message(msg_type, True)
                if got is None:
                    return out
                out.append(got[0])

    def poll(self) -> bool:
        """One look at the queues; True when a marker array went out."""
        self.diagnostics.maybe_publish()
        # States first: a push event or plan published before a state taken here is already in
        # its queue by the time that queue is read (taken the other way round, a push that began
        # between the two reads was missing from the state that shows it).
        states = self._take_all(self.state_sub, RobotState)
        for raw in self._take_all(self.push_sub, PushEvent):
            try:
                self.pushes.append(mk.PushView.from_msg(deserialize_message(raw, PushEvent)))
                self.pushes = self.pushes[-20:]
            except Exception as exc:   # noqa: BLE001  (bad CDR raises plain runtime errors)
                self.drops.drop(PUSH_EVENT, str(exc))
        for raw_plan in self._take_all(self.plan_sub, LipTrajectory):
            try:
                self.plan_raws.append((peek_stamp_ns(raw_plan), raw_plan))
            except MalformedMessage as exc:
                self.drops.drop(LIP_TRAJECTORY, str(exc))
        self.plan_raws = self.plan_raws[-PENDING_PLANS:]
        if not states:
            return False
        raw = states[-1]
        try:
            stamp = peek_stamp_ns(raw)
        except MalformedMessage as exc:
            self.drops.drop(ROBOT_STATE, str(exc))
            return False
        if self.next_due is not None and stamp < self.next_due - self.period_ns:
            self.next_due = None          # time went backwards: a new run (or a replay) began
            self.pushes.clear()
            self.plan = None
            # The old run's plans are stamped after this state; the new run's are kept.
            self.plan_raws = [(t, r) for t, r in self.plan_raws if t <= stamp]
        if self.next_due is not None and stamp < self.next_due:
            return False
        newest = mk.index_at_or_before([t for t, _ in self.plan_raws], stamp)
        if newest >= 0:
            raw_plan = self.plan_raws[newest][1]
            self.plan_raws = self.plan_raws[newest + 1:]
            try:
                self.plan = mk.PlanView.from_msg(deserialize_message(raw_plan, LipTrajectory))
            except Exception as exc:   # noqa: BLE001
                self.drops.drop(LIP_TRAJECTORY, str(exc))
        try:
            state = mk.StateView.from_msg(deserialize_message(raw, RobotState))
            plan = self.plan if self.plan is not None and self.plan.episode == state.episode \
                and self.plan.stamp_ns <= stamp else None
            caption = (mk.caption_text(self.framework, stamp, self.pushes, self.style.push_hold,
                                       state.fallen) if self.show_caption else '')
            specs = mk.build_markers(self.kin, state, plan, self.pushes, style=self.style, caption=caption)
        except Exception as exc:   # noqa: BLE001  (never crash on a bad state)
            self.drops.drop(ROBOT_STATE, str(exc))
            return False
        self.pub.publish(marker_array(specs, stamp_from_ns(stamp)))
        self.published += 1
        # The next array is due one period after this state, on the grid of the first one.
        if self.next_due is None:
            self.next_due = stamp
        while self.next_due <= stamp:
            self.next_due += self.period_ns
        return True

    def report(self):
        return OK, 'running', {'published': self.published, 'dropped': self.drops.total}

    def summary(self) -> str:
        return f'{self.published} marker arrays published; dropped: {self.drops.counts or 0}'


def _never_called(_msg):   # the node is never spun: messages are taken directly
    raise AssertionError('markers subscriptions are polled, not executed')


def main(args=None) -> int:
    for line in prepare():
        print(line, file=sys.stderr, flush=True)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    node = rclpy.create_node('markers', start_parameter_services=False)
    code = 0
    markers = None
    try:
        markers = MarkersNode(node)
        while not stop and rclpy.ok():
            markers.poll()
            time.sleep(markers.poll_period)
    except ParameterError as exc:
        print(f'markers: {exc}', flush=True)
        code = 2
    finally:
        if markers is not None:
            print(f'[markers] {markers.summary()}', flush=True)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == '__main__':
    raise SystemExit(main())
