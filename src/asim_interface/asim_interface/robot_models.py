"""The balancer's template and contact parameters, read from its model (one place for both
frameworks, the MPC, the interface and the whole-body QP)."""
from __future__ import annotations

from .cwc import ContactParams, default_contact_params
from .template import LipTemplate


def template_and_contact(mu: float, pin_fixed=None) -> tuple[LipTemplate, ContactParams]:
    """(LipTemplate, ContactParams) of the robot description, with friction coefficient `mu`
    (the robot's `friction`, asim_description/config/robot.yaml).

    The template uses the moving mass (link2..link5) and its nominal CoM height; the contact
    parameters add the foot and knob as the fixed mass, with the sole read from the foot box.
    """
    from asim_description import robot

    model = pin_fixed if pin_fixed is not None else robot.load_pinocchio_fixed_foot()
    mass = robot.moving_mass(model)
    fixed_mass, fixed_com = robot.fixed_mass_and_com(model)
    sole = robot.sole_geometry()
    template = LipTemplate(mass, robot.nominal_com_height(model), g=robot.GRAVITY)
    contact = default_contact_params(mass, fixed_mass, sole.x_heel, sole.x_toe, mu=mu,
                                     fixed_com_x=float(fixed_com[0]), g=robot.GRAVITY)
    return template, contact
