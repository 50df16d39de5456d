"""MuJoCo simulation of the planar balancer, free of ROS: physics, pushes, ground truth.

The sim steps physics at `physics_dt` and takes one torque command per control period. Torques
are clamped to the torque limit. Ground truth is computed after a forward pass at the new state,
so state, CoM, momentum and contact wrench all refer to the same instant.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from asim_description import robot
from .balance import FallThresholds

# s; a push may be scheduled at most this far ahead of the simulation time.
MAX_PUSH_LEAD = 60.0


@dataclass
class SimConfig:
    """The simulation's settings: the sim node's parameters (config/sim.yaml, with friction and
    torque limit from the robot's config/robot.yaml), see from_parameters."""
    physics_dt: float
    control_period: float
    friction: float
    torque_limit: float
    initial_posture: tuple
    max_push_force: float
    max_push_duration: float
    thresholds: FallThresholds

    def __post_init__(self):
        checks = {
            'physics_dt': 0.0 < self.physics_dt <= 0.01,
            'control_period': self.control_period >= self.physics_dt > 0.0,
            'friction': 0.0 < self.friction <= 5.0,
            'torque_limit': 0.0 < self.torque_limit <= 1e4,
            'max_push_force': self.max_push_force > 0.0,
            'max_push_duration': 0.0 < self.max_push_duration <= 60.0,
            'initial_posture': len(self.initial_posture) == len(robot.ACTUATED_JOINTS)
            and all(math.isfinite(x) for x in self.initial_posture),
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise ValueError('invalid simulation parameter(s): ' + ', '.join(
                f'{name}={getattr(self, name)!r}' for name in bad))
        ratio = self.control_period / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f'control_period={self.control_period} must be a multiple of physics_dt={self.physics_dt}')

    @property
    def substeps(self) -> int:
        return int(round(self.control_period / self.physics_dt))

    @classmethod
    def from_parameters(cls, params) -> 'SimConfig':
        """The config from the sim node's parameters (names as in config/sim.yaml)."""
        return cls(physics_dt=params['physics_dt'], control_period=params['control_period'],
                   friction=params['friction'], torque_limit=params['torque_limit'],
                   initial_posture=tuple(params['initial_posture']),
                   max_push_force=params['max_push_force'], max_push_duration=params['max_push_duration'],
                   thresholds=FallThresholds(math.radians(params['fall_max_foot_tilt_deg']),
                                             params['fall_min_com_height_ratio']))


@dataclass
class Push:
    body: str
    body_id: int
    force: np.ndarray   # N, world
    point: np.ndarray   # m, body frame
    start: float        # s, sim time of the first step with the force
    steps: int          # physics steps it lasts
    dt: float           # s, physics step

    @property
    def duration(self) -> float:
        return self.steps * self.dt


@dataclass
class GroundTruth:
    time: float
    foot: np.ndarray        # [x, z, pitch]
    foot_vel: np.ndarray    # [vx, vz, pitch_rate]
    com: np.ndarray         # moving CoM [x, z]
    com_total: np.ndarray   # whole-robot CoM [x, z]
    k: float
    l: np.ndarray           # moving momentum [x, z]
    l_total: np.ndarray     # whole-robot momentum [x, z]
    contact_force: np.ndarray  # [fx, fz] on the foot, world
    contact_moment: float      # about +y at the foot origin O
    cop_x: float
    cop_margin: float
    in_contact: bool
    push_active: bool
    fallen: bool
    fallen_reason: str


class BalancerSim:
    """The free-foot balancer in MuJoCo with pushes and ground-truth reporting."""

    def __init__(self, config: SimConfig):
        self.config = config
        self.model = robot.load_mujoco(friction=self.config.friction, timestep=self.config.physics_dt)
        lim = self.config.torque_limit
        self.model.actuator_ctrlrange[:] = [-lim, lim]
        self.model.actuator_ctrllimited[:] = 1
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._joint_qpos = np.array([m.joint(n).qposadr[0] for n in robot.ACTUATED_JOINTS])
        self._joint_dof = np.array([m.joint(n).dofadr[0] for n in robot.ACTUATED_JOINTS])
        self._foot_qpos = np.array([m.joint(n).qposadr[0] for n in robot.FOOT_JOINTS])
        self._foot_dof = np.array([m.joint(n).dofadr[0] for n in robot.FOOT_JOINTS])
        self.body_ids = {name: m.body(name).id for name in robot.BODIES}
        self._foot_body = self.body_ids['foot']
        self._moving_root = self.body_ids[robot.MOVING_ROOT]
        self._sole_geom = m.geom(robot.FOOT_GEOM).id
        self._ground_geom = m.geom(robot.GROUND_GEOM).id
        self.sole = robot.sole_geometry(m)
        self.total_mass = float(m.body_subtreemass[self._foot_body])
        self.moving_mass = float(m.body_subtreemass[self._moving_root])
        self._force6 = np.zeros(6)
        self.push: Push | None = None
        self.applied_torque = np.zeros(len(robot.ACTUATED_JOINTS))
        self.fallen_reason = ''
        self.reset()
        self.nominal_com_z = float(self.data.subtree_com[self._moving_root][2])

    # --- state ---------------------------------------------------------------------------
    def reset(self, time: float | None = None):
        """Back to the initial posture at rest; simulation time keeps running unless given."""
        keep_time = self.data.time if time is None else time
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._joint_qpos] = self.config.initial_posture
        self.data.time = keep_time
        self.push = None
        self.applied_torque[:] = 0.0
        self.data.ctrl[:] = 0.0
        self.fallen_reason = ''
        self._settle()
        self.data.time = keep_time
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_subtreeVel(self.model, self.data)

    def _settle(self, duration: float = 0.3):
        """Let the sole take the robot's weight with the joints held at the initial posture, so
        that control starts from a loaded, resting contact instead of an unloaded sole."""
        posture = np.asarray(self.config.initial_posture, dtype=float)
        for _ in range(int(round(duration / self.config.physics_dt))):
            mujoco.mj_step(self.model, self.data)
            self.data.qpos[self._joint_qpos] = posture
            self.data.qvel[self._joint_dof] = 0.0
        self.data.qvel[:] = 0.0

    @property
    def time(self) -> float:
        return float(self.data.time)

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._joint_qpos].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self._joint_dof].copy()

    # --- stepping --------------------------------------------------------------------------
    def step(self, torque: np.ndarray) -> None:
        """One control period with `torque` (clamped) held over its physics substeps."""
        lim = self.config.torque_limit
        self.applied_torque = np.clip(np.asarray(torque, dtype=float), -lim, lim)
        self.data.ctrl[:] = self.applied_torque
        for _ in range(self.config.substeps):
            self._apply_push_force()
            mujoco.mj_step(self.model, self.data)
        self._end_push_if_done()
        # Recompute derived quantities at the new state so that everything reported agrees.
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_subtreeVel(self.model, self.data)
        self._update_fallen()

    def _push_active_at(self, t: float) -> bool:
        p = self.push
        dt = self.config.physics_dt
        return p is not None and p.start - 0.5 * dt <= t < p.start + (p.steps - 0.5) * dt

    def _apply_push_force(self):
        self.data.xfrc_applied[:] = 0.0
        p = self.push
        if p is None or not self._push_active_at(self.data.time):
            return
        # xfrc_applied acts at the body's CoM: move the force from its point of application.
        lever = self.point_position(p.body, p.point) - self.data.xipos[p.body_id]
        self.data.xfrc_applied[p.body_id, :3] = p.force
        self.data.xfrc_applied[p.body_id, 3:] = np.cross(lever, p.force)

    def _end_push_if_done(self):
        p = self.push
        if p is not None and self.data.time >= p.start + (p.steps - 0.5) * self.config.physics_dt:
            self.push = None
            self.data.xfrc_applied[:] = 0.0

    @property
    def push_active(self) -> bool:
        return self.push is not None and self._push_active_at(self.data.time)

    # --- pushes ----------------------------------------------------------------------------
    def validate_push(self, body: str, force, point, duration: float) -> str:
        """Empty string when the push is acceptable, otherwise the reason it is not."""
        force = np.asarray(force, dtype=float)
        point = np.asarray(point, dtype=float)
        if body not in self.body_ids:
            return f'unknown body {body!r}; valid bodies: {", ".join(robot.BODIES)}'
        if not np.all(np.isfinite(force)):
            return f'force must be finite, got {force.tolist()}'
        if not np.all(np.isfinite(point)):
            return f'point must be finite, got {point.tolist()}'
        if not math.isfinite(duration):
            return f'duration must be finite, got {duration}'
        if duration <= 0.0:
            return f'duration must be > 0 s, got {duration}'
        if duration > self.config.max_push_duration:
            return f'duration {duration} s exceeds the maximum {self.config.max_push_duration} s'
        if duration < self.config.physics_dt * 0.5:
            return f'duration {duration} s is shorter than one physics step ({self.config.physics_dt} s)'
        magnitude = float(np.linalg.norm(force))
        if magnitude > self.config.max_push_force:
            return f'force magnitude {magnitude:.1f} N exceeds the maximum {self.config.max_push_force} N'
        if force[1] != 0.0:
            return f'the robot is planar (x-z): force.y must be 0, got {force[1]}'
        if float(np.linalg.norm(point)) > 5.0:
            return f'point {point.tolist()} is more than 5 m from the body origin'
        if self.push is not None:
            return 'another push is still active; wait until it ends (pushes are not queued)'
        return ''

    @staticmethod
    def validate_start_time(start_time: float, now: float) -> str:
        """Empty string when a push may start at `start_time` (s of sim time; 0 = at once)."""
        if not math.isfinite(start_time):
            return f'start_time must be finite, got {start_time}'
        if start_time < 0.0:
            return f'start_time must be >= 0 s (0: with the next step), got {start_time}'
        if 0.0 < start_time < now:
            return f'start_time {start_time} s has passed (simulation time is {now:.3f} s)'
        if start_time > now + MAX_PUSH_LEAD:
            return (f'start_time {start_time} s is more than {MAX_PUSH_LEAD:g} s ahead of the '
                    f'simulation time ({now:.3f} s)')
        return ''

    def point_position(self, body: str, point) -> np.ndarray:
        """World position (m) of `point`, given in the frame of `body`, at the current state."""
        i = self.body_ids[body]
        return self.data.xpos[i] + self.data.xmat[i].reshape(3, 3) @ np.asarray(point, dtype=float)

    def start_push(self, body: str, force, point, duration: float) -> Push:
        """Schedule a validated push to start with the next physics step."""
        reason = self.validate_push(body, force, point, duration)
        if reason:
            raise ValueError(reason)
        steps = max(1, int(round(duration / self.config.physics_dt)))
        self.push = Push(body=body, body_id=self.body_ids[body], force=np.asarray(force, dtype=float).copy(),
                         point=np.asarray(point, dtype=float).copy(), start=self.time, steps=steps,
                         dt=self.config.physics_dt)
        return self.push

    # --- ground truth ----------------------------------------------------------------------
    def _other_body_on_ground(self) -> str | None:
        ground, sole = self._ground_geom, self._sole_geom
        con = self.data.contact
        for g1, g2 in zip(con.geom1.tolist(), con.geom2.tolist()):
            if ground in (g1, g2):
                other = g2 if g1 == ground else g1
                if other != sole:
                    return self.model.body(self.model.geom_bodyid[other]).name
        return None

    def _update_fallen(self):
        if self.fallen_reason:
            return
        pitch = float(self.data.qpos[self._foot_qpos[2]])
        com_z = float(self.data.subtree_com[self._moving_root][2])
        self.fallen_reason = self.config.thresholds.fall_reason(
            pitch, com_z, self.nominal_com_z, self._other_body_on_ground())

    @property
    def fallen(self) -> bool:
        return bool(self.fallen_reason)

    def contact_wrench(self) -> tuple[np.ndarray, float, bool]:
        """Total ground force on the sole (world [fx, fz]) and its moment about +y at the foot
        origin O, with whether the sole touches the ground. Scalar arithmetic over the few sole
        contacts, their fields read once as lists: it runs at every step, and numpy's per-call
        cost on 3-vectors, or MuJoCo's per-contact struct views, were most of it."""
        d, m = self.data, self.model
        ox, _, oz = d.xpos[self._foot_body].tolist()
        sole, ground, f6 = self._sole_geom, self._ground_geom, self._force6
        con = d.contact
        geoms = zip(con.geom1.tolist(), con.geom2.tolist())
        frames, points = con.frame.tolist(), con.pos.tolist()
        fx = fz = moment = 0.0
        touching = False
        for i, (g1, g2) in enumerate(geoms):
            if not ((g1 == sole and g2 == ground) or (g1 == ground and g2 == sole)):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            # The contact frame's rows are the normal (from geom1 to geom2) and two tangents:
            # the world force is frame^T f. It acts on geom2, so flip it when the sole is geom1.
            n, t1, t2 = f6[:3].tolist()
            fr = frames[i]
            wx = fr[0] * n + fr[3] * t1 + fr[6] * t2
            wz = fr[2] * n + fr[5] * t1 + fr[8] * t2
            if g1 == sole:
                wx, wz = -wx, -wz
            px, _, pz = points[i]
            fx += wx
            fz += wz
            moment += (pz - oz) * wx - (px - ox) * wz
            touching = True
        return np.array([fx, fz]), moment, touching

    def ground_truth(self) -> GroundTruth:
        # It runs at every step: the x and z of a row are read by a plain slice ([::2]), cheaper
        # than an index list; the foot's rows, taken by index arrays, are copies already.
        d = self.data
        foot = d.qpos[self._foot_qpos]
        foot_vel = d.qvel[self._foot_dof]
        moving, whole = self._moving_root, self._foot_body
        com = d.subtree_com[moving, ::2].copy()
        com_total = d.subtree_com[whole, ::2].copy()
        l = self.moving_mass * d.subtree_linvel[moving, ::2]  # noqa: E741 (the paper's l)
        l_total = self.total_mass * d.subtree_linvel[whole, ::2]
        k = float(d.subtree_angmom[moving, 1])
        force, moment, touching = self.contact_wrench()
        origin_x = float(d.xpos[self._foot_body][0])
        if touching and force[1] > 1e-6:
            cop = origin_x - moment / force[1]
            margin = min(cop - (origin_x + self.sole.x_heel), (origin_x + self.sole.x_toe) - cop)
        else:
            cop, margin = math.nan, math.nan
        return GroundTruth(time=self.time, foot=foot, foot_vel=foot_vel, com=com, com_total=com_total,
                           k=k, l=l, l_total=l_total, contact_force=force, contact_moment=moment,
                           cop_x=cop, cop_margin=margin, in_contact=touching,
                           push_active=self.push_active, fallen=self.fallen,
                           fallen_reason=self.fallen_reason)
