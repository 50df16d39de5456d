"""Task-space (centroidal) quantities of the anchor, from the fixed-foot pinocchio model.

Task state x_task = [x, z, k, l_x, l_z]: CoM of the moving bodies (m), centroidal angular
momentum about +y (N*m*s), linear momentum (N*s). Task input u_task = [k_dot, l_x_dot, l_z_dot].
pinocchio orders the centroidal momentum as [linear(3); angular(3)], so the planar rows must
be picked explicitly: getting them wrong still balances at rest and fails at the first push.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from asim_description import robot

# Rows of pinocchio's 6-D centroidal momentum in u_task order: angular y, linear x, linear z.
PLANAR_MOMENTUM_ROWS = (4, 0, 2)
TASK_STATE_NAMES = ('x', 'z', 'k', 'l_x', 'l_z')
TASK_INPUT_NAMES = ('k_dot', 'l_x_dot', 'l_z_dot')


class CentroidalModel:
    """Centroidal map and task state of the moving bodies (link2..link5), foot flat."""

    def __init__(self, model: pin.Model | None = None):
        self.model = model if model is not None else robot.load_pinocchio_fixed_foot()
        self.data = self.model.createData()
        self.mass = robot.moving_mass(self.model)
        self.nv = self.model.nv
        self._rows = np.array(PLANAR_MOMENTUM_ROWS)

    def task_state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """x_task = [x, z, k, l_x, l_z] at joint positions q and velocities v."""
        hg = pin.computeCentroidalMomentum(self.model, self.data, q, v)
        com = self.data.com[0]
        return np.array([com[0], com[2], hg.angular[1], hg.linear[0], hg.linear[2]])

    def maps(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_task, A, a) with u_task = A q_ddot + a: A is the planar centroidal map (3 x nv),
        a = A_dot v its drift, both in u_task order."""
        # computeCentroidalMapTimeVariation leaves data.hg as it was and its drift depends on
        # what the data last held: compute the momentum at this state first.
        pin.computeCentroidalMomentum(self.model, self.data, q, v)
        d_ag = pin.computeCentroidalMapTimeVariation(self.model, self.data, q, v)
        ag = self.data.Ag
        hg = ag @ v
        com = self.data.com[0]
        x_task = np.array([com[0], com[2], hg[4], hg[0], hg[2]])
        return x_task, ag.take(self._rows, axis=0), d_ag.take(self._rows, axis=0) @ v   # (copies)
