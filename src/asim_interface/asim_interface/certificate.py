"""The certificate of approximate simulation, step by step: the output error, the simulation
function V and the bound V(t0) exp(-lambda (t - t0)) it must stay under since the last restart.

The guarantee holds while the task model really follows u_task, so the bound restarts (t0 = now,
V(t0) = V) whenever something outside the theory acts: at start-up, on a template reset, during
a push and at its end, while a contact constraint is violated (the commanded u_task outside the
exact CWC while the anchor sends no reports, or the anchor reporting a step that kept neither
u_task nor the decay of V), while the plan is stale, and after a step that the sim took without
the controller's answer to its state (late torque: it applied an older answer, or none).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cwc import ContactParams, satisfies_exact_cwc
from .design import InterfaceDesign

RESTART_REASONS = ('start', 'reset', 'push', 'contact', 'stale plan', 'late torque')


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


# The last state of a run of uncertified steps that is not over yet.
_OPEN = 1 << 63


class UncertifiedSteps:
    """Reports of steps outside the theory, each naming its state and why: the anchor's reports
    that its torque neither realised the interface's u_task nor kept V's decay (the
    contact-consistent anchor, /asim/anchor; reason 'contact', a step at a time), and the sim's
    reports of steps it took without the controller's answer to their state (/asim/late_torque;
    'late torque', a run at a time: from its first state until the sim says it is over). Each
    step restarts the bound at the first certificate of a later state, since the step from the
    reported state is the one outside the theory. A report that arrives after that certificate
    restarts the next one."""

    # Reports of states not certified yet are few (the anchor answers what the interface sent);
    # beyond this many they are merged into one from the newest, which keeps a restart pending.
    MAX_PENDING = 256

    def __init__(self):
        # (first, last state stamp in ns, reason) of uncertified steps not yet restarted for;
        # last is _OPEN while a run lasts.
        self.pending: list[tuple[int, int, str]] = []

    def report(self, t_ns: int, reason: str = 'contact'):
        """The step from the state at `t_ns` did not keep the certificate, for `reason` (one of
        RESTART_REASONS)."""
        self._add(int(t_ns), int(t_ns), reason)

    def begin_run(self, t_ns: int, reason: str) -> bool:
        """The steps from the state at `t_ns` on do not keep the certificate, until end_run.
        False when a run is open already: it goes on."""
        if self.run_open:
            return False
        self._add(int(t_ns), _OPEN, reason)
        return True

    def end_run(self, t_ns: int, reason: str):
        """The step from the state at `t_ns` keeps the certificate again: the open run's steps
        were those from the states before it. With no run open (its beginning went unseen) the
        step just before is taken as outside the theory."""
        if not self.run_open:
            self.report(int(t_ns) - 1, reason)
            return
        self.pending = [(first, last if last != _OPEN else int(t_ns) - 1, why)
                        for first, last, why in self.pending]
        self.pending = [p for p in self.pending if p[0] <= p[1]]

    @property
    def run_open(self) -> bool:
        return any(last == _OPEN for _, last, _ in self.pending)

    def _add(self, first: int, last: int, reason: str):
        if reason not in RESTART_REASONS:
            raise ValueError(f'unknown restart reason {reason!r}')
        self.pending.append((first, last, reason))
        if len(self.pending) > self.MAX_PENDING:
            newest = max(self.pending)
            self.pending = [(newest[0], max(p[1] for p in self.pending), newest[2])]

    def restart_due(self, t_ns: int) -> str:
        """The reason the certificate at `t_ns` must restart the bound, '' if none: that of the
        latest report of an earlier state. Each step counts once: what is left of a report is
        its steps from `t_ns` on."""
        due = [p for p in self.pending if p[0] < t_ns] if self.pending else None
        if not due:
            return ''
        self.pending = [p for p in self.pending if p[0] >= t_ns] + [
            (t_ns, last, why) for _, last, why in due if last >= t_ns]
        return max(due)[2]


class CertificateMonitor:
    """The certificate along a run of the graph, and the rules for when its bound restarts.

    It takes what the interface hears (pushes, the anchor's reports, the sim's late-torque
    announcements) and, for each command it sent, the state and template it used. The interface
    node only parses and publishes around it, so the rules are tested here without ROS. The
    reasons, checked in this order:
    - 'stale plan': the command held the template at rest for lack of a plan;
    - 'reset': the first command on a plan that restarted the template (/asim/reset);
    - 'push': a push acted over the step into this state;
    - 'contact', while the anchor sends no reports (the unconstrained anchor): u_task outside the
      exact CWC at the measured CoM, so that no torque realises it; once reports come, they
      decide instead (the decay stage may certify a command outside the cone);
    - the steps that UncertifiedSteps holds ('contact' from the anchor's reports, 'late
      torque' from the sim's).
    Reports of steps before the first certificate are dropped there: the bound starts at it
    anyway."""

    def __init__(self, design: InterfaceDesign, contact: ContactParams, *, tolerance: float, floor: float,
                 contact_tolerance: float):
        """`tolerance`, `floor`: CertifiedBound's. `contact_tolerance` (N): the slack of the CWC
        check. All three are the interface node's parameters (config/interface.yaml)."""
        self.bound = CertifiedBound(design, tolerance, floor)
        self.contact = contact
        self.contact_tolerance = contact_tolerance
        self.uncertified = UncertifiedSteps()
        self.pushes: list[tuple[int, int]] = []   # (start, end) of each push, ns
        self.anchor_reports = False     # set by the first report: the anchor says what it certified
        self.plan_used_ns = -1          # stamp of the plan the last certified command used

    def push(self, start_ns: int, duration: float, now_ns: int):
        """A push acts from `start_ns` for `duration` s; `now_ns`, the newest state, lets the
        pushes that ended before it go."""
        if not (np.isfinite(duration) and duration > 0):
            raise ValueError('push duration is not a positive number')
        start = int(start_ns)
        self.pushes = [p for p in self.pushes if p[1] > now_ns] + [(start, start + int(duration * 1e9))]

    def anchor_report(self, t_ns: int, certified: bool) -> bool:
        """The anchor's report of the step from the state at `t_ns`; True when it did not keep
        the certificate."""
        self.anchor_reports = True
        if not certified:
            self.uncertified.report(t_ns)
        return not certified

    def late_torque(self, t_ns: int, late: bool) -> bool:
        """The sim's announcement that its steps from the state at `t_ns` on were taken without
        the controller's answer (`late`), or that they are answered again; True when a run of
        late steps began."""
        if t_ns < 0:
            raise ValueError('negative stamp')
        if not late:
            self.uncertified.end_run(t_ns, 'late torque')
            return False
        return self.uncertified.begin_run(t_ns, 'late torque')

    def restart_reason(self, t_ns: int, x_task: np.ndarray, u_task: np.ndarray, stale: bool, plan_ns: int,
                       plan_reset: bool) -> str:
        """Why the bound must restart at the state `t_ns` for reasons of this command (the
        plan it used: its stamp `plan_ns`, and whether it restarted the template), '' while
        the theory applies."""
        if stale:
            return 'stale plan'
        if plan_reset and plan_ns != self.plan_used_ns:
            return 'reset'
        if any(start < t_ns <= end for start, end in self.pushes):
            return 'push'
        if self.anchor_reports:
            return ''
        if not satisfies_exact_cwc(x_task[[0, 1]], u_task[[1, 2]], u_task[0], self.contact,
                                   self.contact_tolerance):
            return 'contact'
        return ''

    def certify(self, t_ns: int, x_task: np.ndarray, x_lip: np.ndarray, u_task: np.ndarray, stale: bool,
                plan_ns: int, plan_reset: bool) -> CertificateValue:
        """The certificate of the command sent for the state at `t_ns`, in the order the
        commands were sent."""
        uncertified = self.uncertified.restart_due(t_ns)   # consumed whatever else restarts the bound
        if self.bound.start_time is None:
            uncertified = ''                                # the bound starts here in any case
        restart = self.restart_reason(t_ns, x_task, u_task, stale, plan_ns, plan_reset) or uncertified
        self.plan_used_ns = plan_ns
        return self.bound.update(t_ns / 1e9, x_task, x_lip, restart)
