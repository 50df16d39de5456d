"""The planar balancer, read from its one description file by MuJoCo and by pinocchio.

Conventions used across asim (all planar, world x-z plane, rotations about +y):
- The MuJoCo model has a free foot (foot_x, foot_z, foot_pitch) and four actuated hinges.
- The pinocchio *fixed-foot* model locks the foot to the ground: its configuration is the
  four actuated joints only, in ACTUATED_JOINTS order.
- "Moving" quantities (mass, CoM, momentum) cover link2..link5, the bodies that move while
  the foot is flat. The foot and the knob (link1) are welded to the ground in that case: their
  weight enters the contact wrench, but they carry no momentum. pinocchio's centerOfMass on
  the fixed-foot model is the moving CoM (bodies welded to the universe are left out), while
  MuJoCo's whole-robot CoM (subtree of the foot) includes them.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

MODEL_PATH = Path(__file__).resolve().parent / 'models' / 'balancer.xml'

GRAVITY = 9.81
ACTUATED_JOINTS = ('joint1', 'joint2', 'joint3', 'joint4')
FOOT_JOINTS = ('foot_x', 'foot_z', 'foot_pitch')
BODIES = ('foot', 'link1', 'link2', 'link3', 'link4', 'link5')
FIXED_BODIES = ('foot', 'link1')
MOVING_ROOT = 'link2'
FOOT_GEOM = 'foot_sole'
GROUND_GEOM = 'ground'
# Nominal posture: trunk (link2, link3) vertical, arms at -45 and +45 degrees from link3.
NOMINAL_POSTURE = (0.0, 0.0, -np.pi / 4, np.pi / 4)
# The robot is mirror-symmetric about the vertical plane through the foot origin (the sole
# centred on it, the two arms alike and hinged at one point): in the mirror image (x -> -x) every
# joint angle changes sign and the arms, joint3 and joint4, swap. Joint i of the image takes the
# negated value of joint MIRROR_JOINTS[i]. The nominal posture is its own image. A point of a
# body has its image on MIRROR_BODIES' body (itself if not named), its body-frame x negated.
MIRROR_JOINTS = (0, 1, 3, 2)
MIRROR_BODIES = {'link4': 'link5', 'link5': 'link4'}


def mirrored(joint_values) -> np.ndarray:
    """The mirror image of joint positions, velocities, accelerations or torques
    (MIRROR_JOINTS): one row per actuated joint, any number of columns (a trajectory)."""
    return -np.asarray(joint_values, dtype=float)[list(MIRROR_JOINTS)]


def mirrored_point(body: str, point) -> tuple[str, tuple[float, ...]]:
    """The mirror image of a point given in a body's frame: (body of the image, its point)
    (MIRROR_BODIES, body-frame x negated)."""
    x, *rest = point
    return MIRROR_BODIES.get(body, body), (-float(x), *(float(c) for c in rest))


@dataclass(frozen=True)
class SoleGeometry:
    """Sole extent along x relative to the foot origin O (sole centre)."""

    x_heel: float
    x_toe: float

    @property
    def half_length(self) -> float:
        return 0.5 * (self.x_toe - self.x_heel)

    @property
    def centre(self) -> float:
        return 0.5 * (self.x_toe + self.x_heel)


def load_mujoco(friction: float | None = None, timestep: float | None = None):
    """MuJoCo model of the free-foot robot. `friction` overrides the sliding friction of
    every geom pair involving the sole (MuJoCo takes the max of the two geoms)."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    if timestep is not None:
        model.opt.timestep = timestep
    if friction is not None:
        model.geom_friction[:, 0] = friction
    return model


def sole_geometry(mj_model=None) -> SoleGeometry:
    """Sole extent read from the foot box in the description."""
    import mujoco

    model = mj_model if mj_model is not None else load_mujoco()
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FOOT_GEOM)
    centre = float(model.geom_pos[gid][0])
    half = float(model.geom_size[gid][0])
    return SoleGeometry(centre - half, centre + half)


def link_length(body: str, mj_model=None) -> float:
    """Length (m) of a link along its local z axis, from its joint (the body origin) to its
    tip: the top end of the link's box in the description."""
    import mujoco

    model = mj_model if mj_model is not None else load_mujoco()
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid < 0:
        raise ValueError(f'unknown body {body!r}; valid bodies: {", ".join(BODIES)}')
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == bid]
    if (len(geoms) != 1 or model.geom_type[geoms[0]] != mujoco.mjtGeom.mjGEOM_BOX
            or not np.allclose(model.geom_quat[geoms[0]], (1.0, 0.0, 0.0, 0.0))):
        raise ValueError(f'{body} is not a link made of one box aligned with its frame')
    g = geoms[0]
    return float(model.geom_pos[g][2] + model.geom_size[g][2])


def load_pinocchio_full():
    """pinocchio model with the foot free in the plane (one composite joint first)."""
    import pinocchio as pin

    return pin.buildModelFromMJCF(str(MODEL_PATH))


def load_pinocchio_fixed_foot():
    """pinocchio model with the foot locked flat at the origin: 4 actuated joints.

    The MJCF reader merges the foot's slide/slide/hinge into one composite joint; locking it
    at zero welds the foot and the knob to the universe.
    """
    import pinocchio as pin

    full = load_pinocchio_full()
    if full.njoints != len(ACTUATED_JOINTS) + 2:
        raise RuntimeError(f'unexpected joint layout in {MODEL_PATH}: {list(full.names)}')
    reduced = pin.buildReducedModel(full, [1], pin.neutral(full))
    names = tuple(reduced.names[1:])
    if names != ACTUATED_JOINTS:
        raise RuntimeError(f'fixed-foot model joints {names} differ from {ACTUATED_JOINTS}')
    return reduced


def moving_mass(pin_fixed) -> float:
    """Mass of the bodies that move while the foot is flat (link2..link5)."""
    return float(sum(pin_fixed.inertias[i].mass for i in range(1, pin_fixed.njoints)))


def fixed_mass_and_com(pin_fixed) -> tuple[float, np.ndarray]:
    """Mass and world CoM of the parts welded to the ground (foot + knob) in the fixed model."""
    inertia = pin_fixed.inertias[0]
    return float(inertia.mass), np.array(inertia.lever)


def nominal_com_height(pin_fixed, posture=NOMINAL_POSTURE) -> float:
    """Height of the moving CoM at the nominal posture: the template's h."""
    import pinocchio as pin

    data = pin_fixed.createData()
    com = pin.centerOfMass(pin_fixed, data, np.asarray(posture, dtype=float))
    return float(com[2])
