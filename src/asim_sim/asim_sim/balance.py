"""When balance is lost and when a push counts as recovered: defined once, used everywhere."""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class FallThresholds:
    """Balance is lost when any of these is crossed (the sim latches it until a reset).

    - the foot tilts beyond `max_foot_tilt` (rad): the sole is rolling on an edge;
    - a body other than the sole touches the ground;
    - the moving CoM drops below `min_com_height_ratio` x its nominal height.
    """

    max_foot_tilt: float = math.radians(5.0)
    min_com_height_ratio: float = 0.75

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
class RecoveryCriteria:
    """A push is recovered when the robot never falls and, within `settle_time` s after the
    push ends, is back near rest: CoM speed below `max_com_speed` and the CoM within
    `max_com_offset` of where the controller holds it."""

    settle_time: float = 4.0
    max_com_speed: float = 0.05
    max_com_offset: float = 0.05
