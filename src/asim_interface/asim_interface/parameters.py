"""The approximate-simulation design as ROS parameters: one declaration for every node that needs
it (the interface and the proposed MPC), checked before the node starts."""
from __future__ import annotations

from asim_sim.params import ParameterError, declare

from .design import DesignCheckError, InterfaceDesign, design_interface, verify_design
from .template import LipTemplate


def declare_design(node, template: LipTemplate) -> InterfaceDesign:
    """Design from `design_*` parameters; ParameterError naming the failed check otherwise."""
    lam = declare(node, 'design_decay_rate', float, 'certified rate lambda, 1/s', lambda v: v > 0,
                  'lambda must be positive')
    state_weights = declare(node, 'design_state_weights', 'floats', 'LQR weights of the task error',
                            lambda v: len(v) == 5 and min(v) > 0, '5 positive weights')
    input_weights = declare(node, 'design_input_weights', 'floats', 'LQR weights of u_task',
                            lambda v: len(v) == 3 and min(v) > 0, '3 positive weights')
    moment_weight = declare(node, 'design_moment_weight', float,
                            'LQR weight of the foot moment of the correction, 1/(N*m)^2',
                            lambda v: v >= 0, 'must be >= 0')
    design = design_interface(template, lam, state_weights, input_weights, moment_weight)
    try:
        verify_design(design)
    except DesignCheckError as exc:
        raise ParameterError(f'approximate-simulation design check failed ({exc}); '
                             f'adjust design_decay_rate or the design weights') from exc
    return design
