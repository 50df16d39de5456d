"""The planar centroidal quantities of the fixed-foot model."""
import numpy as np
import pinocchio as pin

from asim_interface.centroidal import CentroidalModel
from asim_description import robot


def test_maps_do_not_depend_on_what_was_computed_before():
    model = CentroidalModel()
    rng = np.random.default_rng(3)
    q1, v1 = np.array(robot.NOMINAL_POSTURE) + 0.2, rng.normal(size=4)
    q2, v2 = np.array(robot.NOMINAL_POSTURE) - 0.1, rng.normal(size=4)
    fresh = CentroidalModel().maps(q2, v2)
    model.task_state(q1, v1)            # leave the data at another state
    after = model.maps(q2, v2)
    for a, b in zip(fresh, after):
        assert np.allclose(a, b, atol=1e-12)
    assert np.allclose(after[0], model.task_state(q2, v2))


def test_maps_give_the_momentum_rate_of_forward_dynamics():
    model = CentroidalModel()
    rng = np.random.default_rng(4)
    q, v = np.array(robot.NOMINAL_POSTURE) + rng.normal(scale=0.2, size=4), rng.normal(size=4)
    tau = rng.normal(scale=5.0, size=4)
    qdd = pin.aba(model.model, model.model.createData(), q, v, tau)
    x_task, a_map, drift = model.maps(q, v)
    # Finite difference of the task state's momentum along the motion.
    dt = 1e-6
    q_next = pin.integrate(model.model, q, v * dt + 0.5 * qdd * dt * dt)
    ahead = model.task_state(q_next, v + qdd * dt)
    rate = (ahead[[2, 3, 4]] - x_task[[2, 3, 4]]) / dt
    assert np.allclose(a_map @ qdd + drift, rate, atol=1e-3)
