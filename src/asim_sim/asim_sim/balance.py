"""When balance is lost and when a push counts as recovered: defined once, used everywhere."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FallThresholds:
    """Balance is lost when any of these is crossed (the sim latches it until a reset).

    - the foot tilts beyond `max_foot_tilt` (rad): the sole is rolling on an edge;
    - a body other than the sole touches the ground;
    - the moving CoM drops below `min_com_height_ratio` x its nominal height.
    """

    max_foot_tilt: float            # sim.yaml: fall_max_foot_tilt_deg
    min_com_height_ratio: float     # sim.yaml: fall_min_com_height_ratio

    def __post_init__(self):
        if not (0.0 < self.max_foot_tilt < math.pi / 2):
            raise ValueError(f'max_foot_tilt must be in (0, pi/2) rad, got {self.max_foot_tilt}')
        if not (0.0 < self.min_com_height_ratio < 1.0):
            raise ValueError(f'min_com_height_ratio must be in (0, 1), got {self.min_com_height_ratio}')

    def fall_reason(self, foot_pitch: float, com_z: float, nominal_com_z: float,
                    other_body_on_ground: str | None) -> str:
        """Empty string while standing, otherwise why balance is lost."""
        if abs(foot_pitch) > self.max_foot_tilt:
            return f'foot tilted {math.degrees(foot_pitch):.1f} deg (limit {math.degrees(self.max_foot_tilt):.1f})'
        if other_body_on_ground:
            return f'{other_body_on_ground} touched the ground'
        if com_z < self.min_com_height_ratio * nominal_com_z:
            return f'CoM dropped to {com_z:.3f} m (limit {self.min_com_height_ratio * nominal_com_z:.3f} m)'
        return ''


@dataclass(frozen=True)
class RecoverySamples:
    """A run's samples as RecoveryCriteria judges them: time t (s), the moving CoM's x relative
    to the foot (m), its speed from the linear momentum (m/s), the fallen flag and the foot's
    tilt (rad). One run judged under several criteria is read once."""

    t: tuple
    com_x: tuple
    com_speed: tuple
    fallen: tuple
    foot_tilt: tuple

    @classmethod
    def from_ground_truth(cls, truths, moving_mass: float) -> 'RecoverySamples':
        """From the simulator's ground truth samples (BalancerSim.ground_truth())."""
        return cls(tuple(g.time for g in truths), tuple(g.com[0] - g.foot[0] for g in truths),
                   tuple(g.l[0] / moving_mass for g in truths), tuple(bool(g.fallen) for g in truths),
                   tuple(g.foot[2] for g in truths))

    @classmethod
    def from_states(cls, states, moving_mass: float) -> 'RecoverySamples':
        """From the sim's /asim/robot_state messages."""
        from asim_ros.messages import seconds

        return cls(tuple(seconds(s.header.stamp) for s in states), tuple(s.com_x - s.foot_x for s in states),
                   tuple(s.l_x / moving_mass for s in states), tuple(bool(s.fallen) for s in states),
                   tuple(s.foot_pitch for s in states))

    @property
    def fell(self) -> bool:
        return any(self.fallen)

    @property
    def max_foot_tilt_deg(self) -> float:
        """The largest foot tilt of the run, degrees (0 without samples)."""
        return max((abs(math.degrees(a)) for a in self.foot_tilt), default=0.0)


@dataclass(frozen=True)
class RecoveryCriteria:
    """A push is recovered when the robot never falls and, within `settle_time` s after the
    push ends, is back near rest: CoM speed below `max_com_speed` and the CoM within
    `max_com_offset` of where the controller holds it.

    `max_foot_tilt_deg` (None: not checked) is a stricter option: the sole must also stay flat,
    its tilt never above that many degrees. Both controllers assume a flat foot; the fall
    threshold (5 deg) still counts a recovery that rocked on the toe."""

    settle_time: float = 4.0
    max_com_speed: float = 0.05
    max_com_offset: float = 0.05
    max_foot_tilt_deg: float | None = None

    def assess_ground_truth(self, truths, push_end: float, centre: float, moving_mass: float) -> tuple[bool, str]:
        """`assess` on the simulator's ground truth samples (BalancerSim.ground_truth())."""
        return self.assess_samples(RecoverySamples.from_ground_truth(truths, moving_mass), push_end, centre)

    def assess_states(self, states, push_end: float, centre: float, moving_mass: float) -> tuple[bool, str]:
        """`assess` on the sim's /asim/robot_state messages."""
        return self.assess_samples(RecoverySamples.from_states(states, moving_mass), push_end, centre)

    def assess_samples(self, samples: RecoverySamples, push_end: float, centre: float) -> tuple[bool, str]:
        """`assess` on a run's RecoverySamples."""
        return self.assess(samples.t, samples.com_x, samples.com_speed, samples.fallen, push_end, centre,
                           samples.foot_tilt)

    def assess(self, t, com_x, com_speed, fallen, push_end: float, centre: float = 0.0,
               foot_tilt=None) -> tuple[bool, str]:
        """(recovered, why) from a run's samples: time t (s), CoM x (m) and speed (m/s), the
        fallen flag and, when max_foot_tilt_deg is set, the foot's tilt (rad), for a push that
        ended at `push_end` (s)."""
        t = np.asarray(t, dtype=float)
        if t.size == 0:
            return False, 'no samples'
        if np.any(np.asarray(fallen, dtype=bool)):
            return False, 'fell'
        if self.max_foot_tilt_deg is not None:
            if foot_tilt is None:
                raise ValueError('max_foot_tilt_deg needs the foot tilt samples')
            worst = float(np.degrees(np.max(np.abs(np.asarray(foot_tilt, dtype=float)))))
            if worst > self.max_foot_tilt_deg:
                return False, f'sole tilted {worst:.2f} deg (limit {self.max_foot_tilt_deg} deg)'
        deadline = push_end + self.settle_time
        if t[-1] < deadline:
            return False, f'run ended at {t[-1]:.2f} s, before the settle deadline {deadline:.2f} s'
        i = int(np.searchsorted(t, deadline))
        offset = abs(float(com_x[i]) - centre)
        speed = abs(float(com_speed[i]))
        if offset > self.max_com_offset or speed > self.max_com_speed:
            return False, (f'not back at rest {self.settle_time:.1f} s after the push: CoM offset '
                           f'{offset:.3f} m, speed {speed:.3f} m/s')
        return True, f'recovered: CoM offset {offset:.3f} m, speed {speed:.3f} m/s after {self.settle_time:.1f} s'
