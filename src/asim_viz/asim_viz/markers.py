"""What there is to see of a run, as plain marker descriptions: free of ROS, shared by the
markers node (which turns them into visualization_msgs/Marker) and by the video renderer (which
draws them into MuJoCo's scene).

Inputs are the recorded topics, read through duck typing so that rclpy messages, messages decoded
by another reader and test doubles all work:

- the robot (/asim/robot_state): the foot pose and the joint positions set MuJoCo's qpos, and
  forward kinematics of the one description (models/balancer.xml) places every link;
- the CoM and the CoP of the same state, the sole as the support polygon;
- the template (/asim/lip_trajectory): the LIP point mass at the state's time (propagated exactly
  from the last knot before it, input held), its leg from the template CoP, the planned CoM and
  CoP over the horizon;
- pushes (/asim/push_event): an arrow ending at the point of application, drawn while the push
  acts and for ``push_hold`` seconds after it (a 0.1 s push would otherwise last three frames).

Everything is in the world frame (x forward, z up, the robot's plane is y = 0). Quaternions are
(w, x, y, z), MuJoCo's order. Template positions are taken as world positions: the plan's "foot"
frame is the world frame placed where the foot stood at the start, the same as long as the foot
has not slid.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, List, Optional, Sequence, Tuple

import numpy as np

from asim_description import robot
from asim_interface.template import IX, LipTemplate, template_on_plan
from asim_ros.messages import NS, ns_from_stamp

FRAME = 'world'

# Marker kinds (the names of visualization_msgs/Marker types they map to).
CUBE, SPHERE, CYLINDER, ARROW, LINE_STRIP, LINE_LIST, TEXT = (
    'cube', 'sphere', 'cylinder', 'arrow', 'line_strip', 'line_list', 'text')

# Colours (r, g, b, a).
COM_COLOUR = (0.85, 0.1, 0.1, 1.0)
COP_COLOUR = (0.1, 0.7, 0.2, 1.0)
SUPPORT_COLOUR = (0.1, 0.7, 0.2, 1.0)
NO_CONTACT_COLOUR = (0.6, 0.6, 0.6, 1.0)
LIP_COLOUR = (0.15, 0.35, 0.9, 1.0)
LIP_MASS_COLOUR = (0.15, 0.35, 0.9, 0.45)   # see-through: the CoM shows inside it
PLAN_COLOUR = (0.15, 0.35, 0.9, 0.6)
PLAN_COP_COLOUR = (0.1, 0.6, 0.6, 0.8)
PUSH_COLOUR = (1.0, 0.55, 0.0, 1.0)
TEXT_COLOUR = (0.1, 0.1, 0.1, 1.0)
FALLEN_TINT = (0.9, 0.2, 0.2)


@dataclass
class MarkerSpec:
    """One thing to draw. ``points`` are used by arrows (tail, head) and lines; ``scale``
    follows visualization_msgs: full extents for shapes, (shaft diameter, head diameter, head
    length) for arrows, (line width, -, -) for lines, (-, -, text height) for text."""
    ns: str
    id: int
    kind: str
    position: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: Tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    scale: Tuple[float, float, float] = (0.1, 0.1, 0.1)
    colour: Tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    points: List[Tuple[float, float, float]] = field(default_factory=list)
    text: str = ''


# --------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------

def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


@dataclass
class StateView:
    """The part of a RobotState the pictures need."""
    stamp_ns: int
    foot: Tuple[float, float, float]          # x, z, pitch
    joints: Tuple[float, ...]                 # joint1..joint4
    com: Tuple[float, float]                  # moving CoM x, z
    cop_x: float                              # NaN without contact
    in_contact: bool
    fallen: bool
    episode: int

    @classmethod
    def from_msg(cls, msg) -> 'StateView':
        """Raises ValueError on a message that cannot be drawn (wrong sizes, NaN pose)."""
        joints = tuple(float(x) for x in msg.joint_position)
        foot = (float(msg.foot_x), float(msg.foot_z), float(msg.foot_pitch))
        com = (float(msg.com_x), float(msg.com_z))
        if len(joints) != len(robot.ACTUATED_JOINTS):
            raise ValueError(f'{len(joints)} joint positions, expected {len(robot.ACTUATED_JOINTS)}')
        if not _finite(*joints, *foot, *com):
            raise ValueError('robot state with non-finite pose or CoM')
        return cls(stamp_ns=ns_from_stamp(msg.header.stamp), foot=foot, joints=joints, com=com,
                   cop_x=float(msg.cop_x), in_contact=bool(msg.in_contact),
                   fallen=bool(msg.fallen), episode=int(msg.episode))


@dataclass
class PlanView:
    """The template plan of one LipTrajectory."""
    stamp_ns: int
    t: np.ndarray            # s, knot times after stamp (N + 1)
    lip_x: np.ndarray        # m (N + 1)
    lip_l_x: np.ndarray      # N*s (N + 1)
    u_lip: np.ndarray        # m (N)
    mass: float
    com_height: float
    omega: float
    episode: int
    framework: str = ''

    @classmethod
    def from_msg(cls, msg) -> 'PlanView':
        """Raises ValueError on an inconsistent plan (sizes, non-finite values)."""
        t = np.asarray(msg.t, dtype=float)
        lip_x = np.asarray(msg.lip_x, dtype=float)
        lip_l_x = np.asarray(msg.lip_l_x, dtype=float)
        u = np.asarray(msg.u_lip, dtype=float)
        n = len(u)
        if n < 1 or len(t) != n + 1 or len(lip_x) != n + 1 or len(lip_l_x) != n + 1:
            raise ValueError(f'plan sizes t={len(t)}, lip_x={len(lip_x)}, lip_l_x={len(lip_l_x)}, '
                             f'u_lip={n} do not fit N + 1, N + 1, N + 1, N')
        mass, h, omega = float(msg.mass), float(msg.com_height), float(msg.omega)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(lip_x)) and np.all(np.isfinite(lip_l_x))
                and np.all(np.isfinite(u)) and _finite(mass, h, omega)):
            raise ValueError('plan with non-finite values')
        if mass <= 0 or h <= 0 or omega <= 0 or np.any(np.diff(t) <= 0):
            raise ValueError('plan with non-positive mass, height, omega or knot steps')
        return cls(stamp_ns=ns_from_stamp(msg.header.stamp), t=t, lip_x=lip_x, lip_l_x=lip_l_x,
                   u_lip=u, mass=mass, com_height=h, omega=omega, episode=int(msg.episode),
                   framework=str(getattr(msg, 'framework', '')))

    def at(self, t_ns: int) -> Tuple[float, float]:
        """(template CoM x, template CoP x) at absolute time ``t_ns``: exact LIP motion from
        the last knot before it with that interval's CoP held (clamped to the horizon)."""
        tau = (t_ns - self.stamp_ns) / NS
        if tau <= self.t[0]:
            return float(self.lip_x[0]), float(self.u_lip[0])
        if tau >= self.t[-1]:
            return float(self.lip_x[-1]), float(self.u_lip[-1])
        template = LipTemplate(self.mass, self.com_height, g=self.omega ** 2 * self.com_height)
        x_lip, u = template_on_plan(template, self.t, self.lip_x, self.lip_l_x, self.u_lip, tau)
        return float(x_lip[IX]), u


@dataclass
class PushView:
    """One PushEvent."""
    body: str
    force: Tuple[float, float, float]       # N, world
    point: Tuple[float, float, float]       # m, body frame
    start_ns: int
    duration: float                         # s
    impulse: float                          # N*s, magnitude

    @classmethod
    def from_msg(cls, msg) -> 'PushView':
        force = (float(msg.force.x), float(msg.force.y), float(msg.force.z))
        point = (float(msg.point.x), float(msg.point.y), float(msg.point.z))
        duration = float(msg.duration)
        if not _finite(*force, *point, duration) or duration < 0:
            raise ValueError('push event with non-finite values')
        if str(msg.body) not in robot.BODIES:
            raise ValueError(f'push event on unknown body {msg.body!r}')
        impulse = float(np.linalg.norm(force)) * duration
        return cls(body=str(msg.body), force=force, point=point, start_ns=ns_from_stamp(msg.start),
                   duration=duration, impulse=impulse)

    def shown_at(self, t_ns: int, hold: float) -> bool:
        return self.start_ns <= t_ns <= self.start_ns + int(round((self.duration + hold) * NS))

    def active_at(self, t_ns: int) -> bool:
        return self.start_ns <= t_ns < self.start_ns + int(round(self.duration * NS))


def index_at_or_before(stamps: Sequence[int], t_ns: int) -> int:
    """Index of the last of the ascending ``stamps`` that is at or before ``t_ns``; -1 if none."""
    return int(np.searchsorted(stamps, t_ns, side='right')) - 1


def latest_plan(plans: Sequence[PlanView], t_ns: int, episode: Optional[int] = None,
                stamps: Optional[Sequence[int]] = None) -> Optional[PlanView]:
    """The newest plan made at or before ``t_ns`` (of ``episode`` when given); ``plans`` sorted
    by stamp, ``stamps`` their stamps (computed when not given)."""
    if stamps is None:
        stamps = [p.stamp_ns for p in plans]
    i = index_at_or_before(stamps, t_ns)
    while i >= 0:
        if episode is None or plans[i].episode == episode:
            return plans[i]
        if plans[i].episode < episode:
            return None
        i -= 1
    return None


# --------------------------------------------------------------------------------------------
# Geometry of the robot from its description
# --------------------------------------------------------------------------------------------

@dataclass
class GeomPose:
    name: str
    body: str
    position: np.ndarray          # world
    orientation: np.ndarray       # quaternion (w, x, y, z)
    size: np.ndarray              # box half extents
    rgba: np.ndarray


def _quat_from_mat(mat: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=float).reshape(9))
    return q


class RobotKinematics:
    """MuJoCo's model of the robot, posed from a recorded state by forward kinematics."""

    def __init__(self, model=None):
        import mujoco

        self._mj = mujoco
        self.model = model if model is not None else robot.load_mujoco()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._foot_qpos = [m.joint(n).qposadr[0] for n in robot.FOOT_JOINTS]
        self._joint_qpos = [m.joint(n).qposadr[0] for n in robot.ACTUATED_JOINTS]
        ground = m.geom(robot.GROUND_GEOM).id
        self.geoms = [i for i in range(m.ngeom) if i != ground]
        self.body_ids = {name: m.body(name).id for name in robot.BODIES}
        self.sole = robot.sole_geometry(m)
        sole = m.geom(robot.FOOT_GEOM)
        self._sole_id = sole.id
        self.sole_half_width = float(m.geom_size[sole.id][1])

    def set_state(self, foot: Sequence[float], joints: Sequence[float]) -> None:
        """Foot (x, z, pitch) and joint positions into qpos, then forward kinematics."""
        d = self.data
        d.qpos[:] = 0.0
        d.qpos[self._foot_qpos] = foot
        d.qpos[self._joint_qpos] = joints
        d.qvel[:] = 0.0
        self._mj.mj_kinematics(self.model, d)
        self._mj.mj_camlight(self.model, d)

    def geom_poses(self) -> List[GeomPose]:
        m, d = self.model, self.data
        out = []
        for i in self.geoms:
            out.append(GeomPose(name=m.geom(i).name, body=m.body(m.geom_bodyid[i]).name,
                                position=d.geom_xpos[i].copy(),
                                orientation=_quat_from_mat(d.geom_xmat[i]),
                                size=m.geom_size[i].copy(), rgba=m.geom_rgba[i].copy()))
        return out

    def body_point(self, body: str, point: Sequence[float]) -> np.ndarray:
        """A point given in a body's frame, in the world."""
        b = self.body_ids[body]
        return self.data.xpos[b] + self.data.xmat[b].reshape(3, 3) @ np.asarray(point, dtype=float)

    def sole_corners(self) -> List[np.ndarray]:
        """The sole's ground face (a rectangle) in the world, as a closed loop."""
        g = self._sole_id
        centre = self.data.geom_xpos[g]
        rot = self.data.geom_xmat[g].reshape(3, 3)
        hx, hy, hz = self.model.geom_size[g]
        local = [(-hx, -hy, -hz), (hx, -hy, -hz), (hx, hy, -hz), (-hx, hy, -hz), (-hx, -hy, -hz)]
        return [centre + rot @ np.array(p) for p in local]


# --------------------------------------------------------------------------------------------
# The markers
# --------------------------------------------------------------------------------------------

@dataclass
class MarkerStyle:
    """How the markers look. The push arrow's scale and hold time are the markers node's
    parameters (config/markers.yaml, see from_parameters); the sizes are fixed."""
    push_scale: float                 # m of arrow per N of force
    push_hold: float                  # s an arrow stays after its push ended
    com_radius: float = 0.06
    cop_radius: float = 0.06
    lip_radius: float = 0.1
    line_width: float = 0.02
    push_min_length: float = 0.25     # m
    push_max_length: float = 1.5      # m
    text_height: float = 0.15

    @classmethod
    def from_parameters(cls, params) -> 'MarkerStyle':
        """The style from the markers node's parameters (names as in config/markers.yaml)."""
        return cls(push_scale=params['push_arrow_m_per_n'], push_hold=params['push_hold'])


def _p(x: float, z: float, y: float = 0.0) -> Tuple[float, float, float]:
    return (float(x), float(y), float(z))


def push_arrow(kin: RobotKinematics, push: PushView, style: MarkerStyle
               ) -> Tuple[np.ndarray, np.ndarray]:
    """(tail, head) of the arrow of a push: it ends at the point of application and points
    along the force; its length grows with the force, within the style's limits."""
    head = kin.body_point(push.body, push.point)
    force = np.asarray(push.force, dtype=float)
    magnitude = float(np.linalg.norm(force))
    direction = force / magnitude if magnitude > 0 else np.array([1.0, 0.0, 0.0])
    length = min(max(style.push_scale * magnitude, style.push_min_length), style.push_max_length)
    return head - length * direction, head


def build_markers(kin: RobotKinematics, state: StateView, plan: Optional[PlanView] = None,
                  pushes: Iterable[PushView] = (), *, style: MarkerStyle,
                  caption: str = '') -> List[MarkerSpec]:
    """Everything to draw at the time of ``state``. ``plan`` is the template plan in force then
    (None: no template drawn), ``pushes`` the pushes of the run (those shown at this time are
    drawn)."""
    t = state.stamp_ns
    kin.set_state(state.foot, state.joints)
    out: List[MarkerSpec] = []

    for i, g in enumerate(kin.geom_poses()):
        rgba = tuple(float(c) for c in g.rgba)
        if state.fallen:
            rgba = (*(0.5 * c + 0.5 * f for c, f in zip(rgba[:3], FALLEN_TINT)), rgba[3])
        out.append(MarkerSpec('links', i, CUBE, tuple(g.position), tuple(g.orientation),
                              tuple(2.0 * g.size), rgba, text=g.body))

    out.append(MarkerSpec('com', 0, SPHERE, _p(*state.com), scale=(2 * style.com_radius,) * 3,
                          colour=COM_COLOUR))
    # The CoM's ground projection, to compare with the CoP and the sole.
    out.append(MarkerSpec('com', 1, LINE_STRIP, scale=(0.5 * style.line_width, 0, 0),
                          colour=COM_COLOUR[:3] + (0.5,),
                          points=[_p(*state.com), _p(state.com[0], state.foot[1])]))

    corners = [tuple(float(c) for c in p) for p in kin.sole_corners()]
    out.append(MarkerSpec('support_polygon', 0, LINE_STRIP, scale=(style.line_width, 0, 0),
                          colour=SUPPORT_COLOUR if state.in_contact else NO_CONTACT_COLOUR,
                          points=corners))
    if state.in_contact and math.isfinite(state.cop_x):
        ground_z = min(p[2] for p in corners)
        out.append(MarkerSpec('cop', 0, CYLINDER, _p(state.cop_x, ground_z + 0.005),
                              scale=(2 * style.cop_radius, 2 * style.cop_radius, 0.01),
                              colour=COP_COLOUR))

    if plan is not None:
        x_lip, u_lip = plan.at(t)
        h = plan.com_height
        out.append(MarkerSpec('lip', 0, SPHERE, _p(x_lip, h), scale=(2 * style.lip_radius,) * 3,
                              colour=LIP_MASS_COLOUR))
        out.append(MarkerSpec('lip', 1, LINE_STRIP, scale=(style.line_width, 0, 0),
                              colour=LIP_COLOUR, points=[_p(u_lip, 0.0), _p(x_lip, h)]))
        # The plan from now on: knots after t, starting at the template's present position.
        knots = plan.stamp_ns + np.round(plan.t * NS).astype(np.int64)
        ahead = [i for i in range(len(knots)) if knots[i] > t]
        com_points = [_p(x_lip, h)] + [_p(plan.lip_x[i], h) for i in ahead]
        cop_points = [_p(u_lip, 0.01)] + [_p(plan.u_lip[min(i, len(plan.u_lip) - 1)], 0.01)
                                          for i in ahead]
        if len(com_points) >= 2:
            out.append(MarkerSpec('lip_plan', 0, LINE_STRIP, scale=(0.6 * style.line_width, 0, 0),
                                  colour=PLAN_COLOUR, points=com_points))
            out.append(MarkerSpec('lip_plan', 1, LINE_STRIP, scale=(0.6 * style.line_width, 0, 0),
                                  colour=PLAN_COP_COLOUR, points=cop_points))

    shown = [p for p in pushes if p.shown_at(t, style.push_hold) and p.body in kin.body_ids]
    for i, push in enumerate(shown):
        tail, head = push_arrow(kin, push, style)
        colour = PUSH_COLOUR if push.active_at(t) else PUSH_COLOUR[:3] + (0.45,)
        d = 2.5 * style.line_width
        out.append(MarkerSpec('push', 2 * i, ARROW, scale=(d, 2.2 * d, 3 * d), colour=colour,
                              points=[tuple(float(c) for c in tail), tuple(float(c) for c in head)]))
        out.append(MarkerSpec('push', 2 * i + 1, TEXT, tuple(float(c) for c in tail + [0, 0, 0.15]),
                              scale=(0, 0, style.text_height), colour=colour,
                              text=f'{push.impulse:.2f} N*s'))

    if caption:
        out.append(MarkerSpec('caption', 0, TEXT, _p(state.foot[0], 3.6),
                              scale=(0, 0, style.text_height), colour=TEXT_COLOUR, text=caption))
    return out


def caption_text(framework: str, t_ns: int, pushes: Iterable[PushView], hold: float,
                 fallen: bool = False) -> str:
    """'proposed  t = 3.42 s  push 4.00 N*s on link3' (the push while it is shown)."""
    parts = [framework or 'unknown framework', f't = {t_ns / NS:6.2f} s']
    shown = [p for p in pushes if p.shown_at(t_ns, hold)]
    if shown:
        p = shown[-1]
        parts.append(f'push {p.impulse:.2f} N*s on {p.body}')
    if fallen:
        parts.append('FALLEN')
    return '   '.join(parts)
