"""The proposed framework's anchor layer chosen by the wbc parameters (`anchor` in
config/wbc.yaml), built one way for the wbc node and the single-process loop.

unconstrained: the feedback linearization of u_task (feedback_linearization.py).
contact_consistent: u_task realised within the exact CWC and the torque limits
(contact_consistent.py), on the contact of the robot description with the wbc's friction.
"""
from __future__ import annotations

from .contact_consistent import ANCHORS, STAGES, AnchorResult, ContactConsistentAnchor


def check_anchor(name) -> str:
    """`name` if it is one of ANCHORS; ValueError naming the choices otherwise."""
    if name not in ANCHORS:
        raise ValueError(f'unknown wbc.anchor {name!r}, expected one of {", ".join(ANCHORS)}')
    return name


def contact_consistent_anchor(wbc_params, design) -> ContactConsistentAnchor:
    """The contact-consistent anchor from the wbc parameters (names as in config/wbc.yaml, with
    the robot's `friction` and `torque_limit`) and the approximate-simulation design."""
    from asim_interface.robot_models import template_and_contact

    # The template too, so that the anchor does not load the robot description again for it.
    template, contact = template_and_contact(mu=wbc_params['friction'])
    return ContactConsistentAnchor.from_parameters(wbc_params, design, contact, template=template)


def stage_counts() -> dict:
    """Zero counts of the answers per stage, keyed `anchor_<stage>` (diagnostics, summaries)."""
    return {stage_key(stage): 0 for stage in STAGES}


def stage_key(stage: str) -> str:
    return f'anchor_{stage}'


def count(counts: dict, result: AnchorResult) -> None:
    """Count `result` in `counts` (from stage_counts)."""
    counts[stage_key(result.stage)] += 1
