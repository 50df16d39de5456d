"""The checker's reading of the fixed-foot premise from one ground-truth state."""
from asim_msgs.msg import RobotState

from asim_experiments.certificate_check import EDGE, SLIP_SPEED, TURN_RATE, foot_flat, foot_still


def standing(**fields) -> RobotState:
    state = RobotState(in_contact=True, cop_margin=0.1)
    for name, value in fields.items():
        setattr(state, name, value)
    return state


def test_a_foot_held_flat_and_still_meets_both():
    state = standing(foot_vx=1e-8, foot_pitch_rate=1e-8)
    assert foot_flat(state) and foot_still(state)


def test_a_sliding_or_turning_flat_foot_is_flat_but_not_still():
    for state in (standing(foot_vx=2 * SLIP_SPEED), standing(foot_vz=-2 * SLIP_SPEED),
                  standing(foot_pitch_rate=2 * TURN_RATE)):
        assert foot_flat(state) and not foot_still(state)


def test_a_lifted_foot_or_a_cop_on_the_edge_is_neither():
    for state in (standing(in_contact=False), standing(cop_margin=EDGE / 2), standing(cop_margin=float('nan'))):
        assert not foot_flat(state) and not foot_still(state)
