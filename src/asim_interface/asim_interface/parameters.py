"""The approximate-simulation design as ROS parameters: one declaration for every node that needs
it (the interface and the proposed MPC), checked before the node starts."""
from __future__ import annotations

from asim_ros.params import ParameterError, declare

from .design import DesignCheckError, InterfaceDesign, design_from_parameters
from .template import LipTemplate


def declare_design(node, template: LipTemplate) -> InterfaceDesign:
    """Design from `design_*` parameters; ParameterError naming the failed check otherwise."""
    params = {
        'design_decay_rate': declare(node, 'design_decay_rate', float, 'certified rate lambda, 1/s',
                                     lambda v: v > 0, 'lambda must be positive'),
        'design_state_weights': declare(node, 'design_state_weights', 'floats', 'LQR weights of the task error',
                                        lambda v: len(v) == 5 and min(v) > 0, '5 positive weights'),
        'design_input_weights': declare(node, 'design_input_weights', 'floats', 'LQR weights of u_task',
                                        lambda v: len(v) == 3 and min(v) > 0, '3 positive weights'),
        'design_moment_weight': declare(node, 'design_moment_weight', float,
                                        'LQR weight of the foot moment of the correction, 1/(N*m)^2',
                                        lambda v: v >= 0, 'must be >= 0'),
    }
    try:
        return design_from_parameters(template, params)
    except DesignCheckError as exc:
        raise ParameterError(f'approximate-simulation design check failed ({exc}); '
                             f'adjust design_decay_rate or the design weights') from exc
