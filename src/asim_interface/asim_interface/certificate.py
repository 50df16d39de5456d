"""The certificate of approximate simulation, step by step: the output error, the simulation
function V and the bound V(t0) exp(-lambda (t - t0)) it must stay under since the last restart.

The guarantee holds while the task model really follows u_task, so the bound restarts (t0 = now,
V(t0) = V) whenever something outside the theory acts: at start-up, on a template reset, during
a push and at its end, while a contact constraint is violated, and while the plan is stale.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .design import InterfaceDesign

RESTART_REASONS = ('start', 'reset', 'push', 'contact', 'stale plan')


@dataclass(frozen=True)
class CertificateValue:
    error: float        # ||y1 - y2||
    v: float            # simulation function
    bound: float        # certified bound on V (and so on the error)
    holds: bool         # error <= V and V <= bound, within tolerance
    start_time: float   # t0 of the current bound, s
    reason: str         # why the bound last restarted


class CertifiedBound:
    """Evaluates the certificate along a run and keeps the restart bookkeeping."""

    def __init__(self, design: InterfaceDesign, tolerance: float, floor: float):
        """`tolerance`: relative slack of the checks. `floor`: absolute slack on V <= bound, the
        level of error that the anchor's realisation of u_task (sampling, a compliant contact)
        keeps up even when the template is tracked perfectly. Both are the interface node's
        parameters (config/interface.yaml: certificate_tolerance, certificate_floor)."""
        self.design = design
        self.tolerance = tolerance
        self.floor = floor
        self.start_time: float | None = None
        self.v0 = 0.0
        self.reason = ''

    def update(self, t: float, x_task: np.ndarray, x_lip: np.ndarray, restart: str = '') -> CertificateValue:
        """Certificate at time t (s); `restart` names a reason to restart the bound now."""
        if restart and restart not in RESTART_REASONS:
            raise ValueError(f'unknown restart reason {restart!r}')
        error = self.design.output_error(x_task, x_lip)
        v = self.design.simulation_function(x_task, x_lip)
        if restart or self.start_time is None:
            self.start_time, self.v0, self.reason = t, v, restart or 'start'
        bound = self.design.error_bound(self.v0, t - self.start_time)
        tol = self.tolerance
        holds = error <= v * (1 + tol) + tol and v <= bound * (1 + tol) + self.floor + tol
        return CertificateValue(error, v, bound, bool(holds), self.start_time, self.reason)
