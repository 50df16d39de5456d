"""Largest recovered push, by bisection, for each framework: the push-recovery comparison.

For every case (body, point, direction, duration) and framework, pushes of growing impulse are
applied from rest at the nominal posture, with /asim/reset between trials, in lockstep mode, each
push scheduled PUSH_DELAY s of simulation time into its trial's episode (so each trial is
deterministic). A trial is recovered by the criteria of asim_sim.balance.RecoveryCriteria; the
largest recovered impulse is found to the requested resolution. One graph per framework runs in
parallel, each in its own ROS domain. Single-process trials run the same modules without ROS
(asim_experiments.closed_loop), each on freshly built controllers: a tool to explore parameters
before measuring them in the graph (the results are not the graph's).

scripts/push_sweep.py is the command line; its --help describes the outputs.
"""
from __future__ import annotations

import json
import multiprocessing
import signal
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from queue import Empty

from asim_experiments.harness import ROOT
from asim_ros.config import yaml_parameters
from asim_ros.messages import seconds, stamp_ns
from asim_ros.topics import PUSH_SERVICE, RESET_SERVICE, ROBOT_STATE

# s of simulation time from the start of a trial's episode (its reset) to the push.
PUSH_DELAY = 0.5
# Resets of a trial whose push call was served too late (after its start time) before giving up.
MAX_PUSH_ATTEMPTS = 3
# s of wall time without a robot state from a live graph before it counts as stalled: a lockstep
# graph publishes one per step, a loaded machine slows that down, it does not stop it.
STALL_TIMEOUT = 120.0

# Default cases: the top of the trunk (link3, at the arms' joint) and the tip of an arm (link4).
DEFAULT_CASES = (('link3', (0.0, 0.0, 1.0)), ('link4', (0.0, 0.0, 1.05)))


def cases_from(args) -> list[dict]:
    if args.body:
        bodies = [(args.body, tuple(args.point or (0.0, 0.0, 0.0)))]
    else:
        bodies = list(DEFAULT_CASES)
    return [dict(body=b, point=list(p), direction=d, duration=args.duration)
            for b, p in bodies for d in args.directions]


def case_error(sim, cases) -> str:
    """Why `sim` would refuse the push of one of the cases ('' when it takes them all)."""
    for c in cases:
        reason = sim.validate_push(c['body'], [1.0, 0.0, 0.0], c['point'], c['duration'])
        if reason:
            return reason
    return ''


@dataclass(frozen=True)
class Observation:
    """What one trial saw from its push request on (asim_sim.balance.RecoverySamples), the end of
    its push (s) and the CoM position the controller holds (m): enough for any RecoveryCriteria."""

    samples: object
    push_end: float
    centre: float

    def assess(self, criteria) -> tuple[bool, str]:
        """(recovered, why) by `criteria` (asim_sim.balance.RecoveryCriteria)."""
        return criteria.assess_samples(self.samples, self.push_end, self.centre)


class Trials:
    """One running graph of one framework; each trial resets, pushes and watches the robot.

    A graph that stops, or stops publishing, raises RuntimeError with what of its log says why."""

    def __init__(self, framework: str, log_dir: Path, criteria, sets: list[str], domain_id: int | None = None,
                 mode: str = 'lockstep'):
        from asim_msgs.msg import RobotState

        from asim_interface.robot_models import template_and_contact
        from asim_experiments.harness import PROBE_NODE, Graph, Probe, set_arguments

        self.framework = framework
        self.criteria = criteria
        sim = yaml_parameters('sim', sets)
        self.template, self.contact = template_and_contact(sim['friction'])  # judges trials
        self.period_ns = int(round(sim['control_period'] * 1e9))
        # Nothing is recorded or watched: no markers either (they would only cost CPU).
        self.graph = Graph(log_dir, '--framework', framework, '--mode', mode, '--no-record',
                           '--no-markers', '--wait-for', PROBE_NODE, *set_arguments(sets),
                           domain_id=domain_id)
        self.probe = Probe(self.graph.domain_id)
        self.states = self.probe.record(RobotState, ROBOT_STATE, depth=2000)
        try:
            self.spin(lambda: len(self.states) > 10, 180, f'the {framework} graph to start')
        except RuntimeError:
            self.close()
            raise

    def close(self):
        self.probe.close()
        self.graph.stop()

    def failure(self, what: str) -> RuntimeError:
        return RuntimeError(f'the {self.framework} graph (domain {self.graph.domain_id}): {what}; '
                            f'its log:\n{self.graph.excerpt()}')

    def spin(self, predicate, timeout: float, what: str):
        """Probe.spin_until, but a graph that exited or went silent is an error at once."""
        progress = [len(self.states), time.monotonic()]

        def done():
            code = self.graph.proc.poll()
            if code is not None:
                raise self.failure(f'exited with status {code} while waiting for {what}')
            if len(self.states) != progress[0]:
                progress[:] = [len(self.states), time.monotonic()]
            elif time.monotonic() - progress[1] > STALL_TIMEOUT:
                raise self.failure(f'no robot state for {STALL_TIMEOUT:.0f} s while waiting for {what}')
            return predicate()
        try:
            self.probe.spin_until(done, timeout, what)
        except AssertionError as exc:
            raise self.failure(str(exc)) from None

    def call(self, srv_type, name: str, request):
        if self.graph.proc.poll() is not None:
            raise self.failure(f'exited with status {self.graph.proc.poll()} before a call to {name}')
        try:
            return self.probe.call(srv_type, name, request)
        except AssertionError as exc:
            raise self.failure(str(exc)) from None

    def now(self) -> float:
        s = self.states[-1].header.stamp
        return seconds(s)

    def run_until(self, t_end: float, stop=lambda s: False):
        self.spin(lambda: self.now() >= t_end or stop(self.states[-1]), 600, f'sim time {t_end:.2f} s')

    def trial(self, case: dict, impulse: float) -> tuple[bool, str]:
        """(recovered, why) of one push of `impulse` N*s."""
        return self.observe(case, impulse).assess(self.criteria)

    def observe(self, case: dict, impulse: float) -> Observation:
        """One push of `impulse` N*s from rest, watched until `criteria` can judge it."""
        from asim_msgs.srv import Push
        from std_srvs.srv import Trigger

        request = Push.Request()
        request.body = case['body']
        request.point.x, request.point.y, request.point.z = case['point']
        request.duration = case['duration']
        request.force.x = (1.0 if case['direction'] == '+x' else -1.0) * impulse / case['duration']
        # Only the newest state is needed from before this trial (the list would grow by one
        # state per simulated millisecond over a long series of trials).
        del self.states[:-1]
        for _ in range(MAX_PUSH_ATTEMPTS):
            episode = self.states[-1].episode
            answer = self.call(Trigger, RESET_SERVICE, Trigger.Request())
            if not answer.success:
                raise RuntimeError(f'reset refused: {answer.message}')
            self.spin(lambda: self.states[-1].episode > episode, 60, 'the reset')
            reset_at = next(s for s in self.states if s.episode == self.states[-1].episode).header.stamp
            # The push starts a fixed time into the new episode (the controllers have
            # re-initialised and the robot is at rest): every trial starts from the same state, at
            # the same phase of the replanning period, so a sweep gives the same answer each time.
            push_at = seconds(reset_at) + PUSH_DELAY
            request.start_time = push_at
            start = len(self.states)
            answer = self.call(Push, PUSH_SERVICE, request)
            if answer.accepted:
                break
            if 'has passed' not in answer.message:
                raise RuntimeError(f'push refused: {answer.message}')
            # A loaded machine served the call after the push instant: the trial starts again.
            print(f'  (the push call came after its start time; trial repeated: {answer.message})', flush=True)
        else:
            raise RuntimeError(f'push refused {MAX_PUSH_ATTEMPTS} times: {answer.message}')
        push_end = push_at + case['duration']
        self.run_until(push_end + self.criteria.settle_time + 0.01, stop=lambda s: s.fallen)
        window = [s for s in self.states[start:] if s.episode == self.states[-1].episode]
        # A probe that fell behind the graph would lose states to the writer's history: a trial
        # judged on what is left could miss its fall or its tilt.
        stamps = [stamp_ns(s) for s in window]
        if any(b - a != self.period_ns for a, b in zip(stamps, stamps[1:])):
            raise self.failure(f'robot states missing in the trial of {impulse:.2f} N*s')
        from asim_sim.balance import RecoverySamples

        return Observation(RecoverySamples.from_states(window, self.template.mass), push_end, self.contact.sole_centre)


class InProcessTrials:
    """The trials of `Trials` without ROS (asim_experiments.closed_loop), on a closed loop built
    afresh for every trial (so no trial depends on the one before). It takes `Trials`' arguments;
    log_dir and domain_id have no use here, and the loop has no wall clock, so mode must be
    lockstep."""

    def __init__(self, framework: str, log_dir: Path, criteria, sets: list[str], domain_id: int | None = None,
                 mode: str = 'lockstep'):
        if mode != 'lockstep':
            raise ValueError(f'the single-process loop runs in lockstep only (it has no wall clock), not {mode!r}')
        self.framework, self.criteria, self.sets = framework, criteria, sets

    def close(self):
        pass

    def trial(self, case: dict, impulse: float) -> tuple[bool, str]:
        """(recovered, why) of one push of `impulse` N*s."""
        return self.observe(case, impulse).assess(self.criteria)

    def observe(self, case: dict, impulse: float) -> Observation:
        """One push of `impulse` N*s from rest, run until `criteria` can judge it."""
        from asim_experiments.closed_loop import ClosedLoop

        loop = ClosedLoop(self.framework, self.sets)
        push_step = int(round(PUSH_DELAY / loop.period))
        steps = push_step + int(round((case['duration'] + self.criteria.settle_time + 0.01) / loop.period))
        force = (1.0 if case['direction'] == '+x' else -1.0) * impulse / case['duration']
        push_end = loop.sim.time + push_step * loop.period + case['duration']
        push = (case['body'], [force, 0.0, 0.0], case['point'], case['duration'])
        truths = loop.run(steps, {push_step: push})
        from asim_sim.balance import RecoverySamples

        return Observation(RecoverySamples.from_ground_truth(truths, loop.template.mass), push_end,
                           loop.contact.sole_centre)


def bisect(trials: Trials, case: dict, resolution: float, upper: float, log) -> tuple[float, list]:
    """Largest recovered impulse (N*s) to `resolution`, and every trial (impulse, recovered)."""
    history = []

    def attempt(j):
        ok, why = trials.trial(case, j)
        history.append((j, ok))
        log(f'{trials.framework:8s} {case["body"]} {case["direction"]} {j:6.2f} N*s: '
            f'{"recovered" if ok else "FAILED"} ({why})')
        return ok

    lo, hi = 0.0, None
    probe_j = 2.0
    while probe_j <= upper:          # grow until a failure brackets the limit
        if attempt(probe_j):
            lo = probe_j
            probe_j *= 2.0
        else:
            hi = probe_j
            break
    if hi is None:
        return lo, history
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        if attempt(mid):
            lo = mid
        else:
            hi = mid
    return lo, history


def sweep_framework(framework: str, cases: list[dict], args_dict: dict, domain_id, queue) -> dict:
    """Run in a child process: all cases for one framework on one graph."""
    from asim_sim.balance import RecoveryCriteria

    with tempfile.TemporaryDirectory(prefix=f'asim-sweep-{framework}-') as tmp:
        make = InProcessTrials if args_dict['single_process'] else Trials
        criteria = RecoveryCriteria(settle_time=args_dict['settle'], max_foot_tilt_deg=args_dict['max_tilt'])
        trials = make(framework, Path(tmp), criteria, args_dict['sets'], domain_id, args_dict['mode'])
        try:
            out = []
            for case in cases:
                best, history = bisect(trials, case, args_dict['resolution'], args_dict['max_impulse'],
                                       lambda line: queue.put(line))
                out.append(dict(best=best, history=history))
            return {framework: out}
        finally:
            trials.close()


def domain_ids(count: int) -> list:
    """A ROS domain of its own for each of `count` graphs started together (harness.unique_domain_id;
    consecutive picks of one process differ, so parallel graphs never share one)."""
    from asim_experiments.harness import unique_domain_id

    return [unique_domain_id() for _ in range(count)]


WORKER_STOP_TIMEOUT = 60.0   # s a stopped worker gets to tear its graph down before it is killed


class _Lines:
    """The `queue` a worker puts its progress lines on: the queue its result goes back on too."""

    def __init__(self, queue, index: int):
        self._queue, self._index = queue, index

    def put(self, line: str):
        self._queue.put(('line', self._index, line))


def _work(worker, job: tuple, index: int, queue):
    # The process ends as soon as its job does: a signal finds it either at work (where it
    # unwinds and stops its graph) or on its way out, never idle and waiting for more work.
    unwind_on_signals()
    try:
        queue.put(('result', index, worker(*job, _Lines(queue, index))))
    except BaseException as exc:     # Ctrl-C and SIGTERM too: the parent learns why it ended
        queue.put(('error', index, (type(exc).__name__, str(exc), traceback.format_exc())))
    finally:
        # Its graph is down: a signal from here on only ends the process.
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def in_parallel(worker, jobs: list[tuple], started: float) -> dict:
    """worker(*job, queue) for every job, each in a process of its own (one graph per framework);
    the lines the workers put on `queue` are printed as they come, with the time since `started`.
    Returns the union of the workers' dicts. A worker that fails raises RuntimeError here (with
    its message if it raised RuntimeError, else with its traceback), as does one that dies
    without a word; the other workers are then stopped (SIGTERM, which tears their graphs down)."""
    ctx = multiprocessing.get_context('spawn')
    queue = ctx.Queue()
    procs = [ctx.Process(target=_work, args=(worker, job, i, queue), name=f'worker-{job[0]}')
             for i, job in enumerate(jobs)]

    def show(line):
        print(f'[{time.monotonic() - started:6.0f} s] {line}', flush=True)

    results, pending = {}, set(range(len(jobs)))
    reported = set()        # workers that sent their result or error: done, on their way out
    failed = True
    try:
        for p in procs:
            p.start()
        while pending:
            # Exited before the read: whatever such a worker sent is already in the pipe.
            exited = {i for i in pending if procs[i].exitcode is not None}
            try:
                kind, i, payload = queue.get(timeout=0.2)
            except Empty:
                silent = sorted(exited & pending)
                if silent:
                    raise RuntimeError(f'the {jobs[silent[0]][0]} worker exited with status '
                                       f'{procs[silent[0]].exitcode} without a result') from None
                continue
            if kind == 'line':
                show(payload)
                continue
            reported.add(i)
            if kind == 'result':
                results.update(payload)
                pending.discard(i)
            else:
                name, message, trace = payload
                raise RuntimeError(message if name == 'RuntimeError' else f'the {jobs[i][0]} worker failed:\n{trace}')
        failed = False
    finally:
        _stop_workers(procs, queue, show, terminate=failed, spare=reported)
    return results


def _stop_workers(procs, queue, show, terminate: bool, spare=frozenset()):
    # With `terminate`, SIGTERM to those still running (a KeyboardInterrupt in them that stops
    # their graphs); SIGKILL to any left after WORKER_STOP_TIMEOUT. The queue is read meanwhile: a
    # process that still has data for it cannot exit until that is read. A worker in `spare` has
    # sent its last message and is exiting: a SIGTERM then could break into its queue's
    # hand-over (the feeder thread left waiting, and the process with it, until the SIGKILL).
    for i, p in enumerate(procs):
        if terminate and i not in spare and p.is_alive():
            p.terminate()
    deadline = time.monotonic() + WORKER_STOP_TIMEOUT
    while any(p.is_alive() for p in procs) and time.monotonic() < deadline:
        try:
            kind, _, payload = queue.get(timeout=0.2)
            if kind == 'line':
                show(payload)
        except Empty:
            pass
    for p in procs:
        if p.is_alive():
            p.kill()
        p.join()
    queue.close()


def write_outputs(cases, results, args, j_lip, j_lip_at_points):
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for i, case in enumerate(cases):
        row = dict(body=case['body'], point=case['point'], direction=case['direction'],
                   duration=case['duration'], j_lip=round(j_lip, 3),
                   j_lip_at_point=round(j_lip_at_points[i], 3), resolution=args.resolution,
                   max_foot_tilt_deg=args.max_tilt)
        for fw in ('proposed', 'standard'):
            row[f'{fw}_max_impulse'] = results[fw][i]['best'] if fw in results else None
            row[f'{fw}_trials'] = results[fw][i]['history'] if fw in results else []
        rows.append(row)
    json_path = args.json or args.out / 'push_sweep.json'
    how = {'single_process': bool(args.single_process), 'mode': args.mode, 'overrides': list(args.set)}
    json_path.write_text(json.dumps({'cases': rows, 'settings': how}, indent=2) + '\n')

    lines = ['| body | point (m, body frame) | direction | duration (s) | proposed (N·s) | standard (N·s) '
             '| proposed / standard | J_LIP (N·s) | J_LIP at the push height (N·s) |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        p, s = r['proposed_max_impulse'], r['standard_max_impulse']
        ratio = f'{p / s:.2f}' if p is not None and s else 'n/a'
        fmt = lambda v: 'n/a' if v is None else f'{v:.2f}'  # noqa: E731
        lines.append(f'| {r["body"]} | {tuple(r["point"])} | {r["direction"]} | {r["duration"]} | '
                     f'{fmt(p)} | {fmt(s)} | {ratio} | {r["j_lip"]:.2f} | {r["j_lip_at_point"]:.2f} |')
    lines.append('')
    flat = '' if args.max_tilt is None else f', the sole never tilted more than {args.max_tilt}°'
    lines.append(f'Resolution {args.resolution} N·s; recovered = not fallen{flat} and back at rest '
                 f'{args.settle} s after the push. J_LIP at the push height = J_LIP h / H: the impulse at '
                 f'the push point (height H at the nominal posture) that brings the robot as much '
                 f'angular momentum about the ground as J_LIP at the CoM height h.')
    if args.single_process:
        lines.append('')
        lines.append('Single-process trials (`--single-process`: the same controllers without ROS).')
    if args.mode == 'realtime':
        lines.append('')
        lines.append('Realtime trials (`--mode realtime`: the graph paced to the wall clock, one framework '
                     'after the other; a trial depends on the machine\'s load, so a rerun may differ).')
    if args.set:
        lines.append('')
        lines.append('Parameters changed from the packages\' YAML: '
                     + ', '.join(f'`{item}`' for item in args.set) + '.')
    (args.out / 'push_sweep.md').write_text('\n'.join(lines) + '\n')

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(rows), 1, figsize=(9, 1.6 + 1.3 * len(rows)), sharex=True, squeeze=False)
    for ax, r in zip(axes[:, 0], rows):
        for k, (fw, colour) in enumerate((('proposed', 'tab:blue'), ('standard', 'tab:orange'))):
            for j, ok in r[f'{fw}_trials']:
                ax.plot(j, k, 'o' if ok else 'x', color=colour if ok else 'tab:red', ms=7)
            best = r[f'{fw}_max_impulse']
            if best is not None:
                ax.plot([best], [k], '|', color=colour, ms=22, mew=3)
        ax.axvline(r['j_lip'], color='k', ls='--', lw=1, label='J_LIP')
        ax.axvline(r['j_lip_at_point'], color='k', ls=':', lw=1, label='J_LIP at the push height')
        ax.set_yticks([0, 1], ['proposed', 'standard'])
        ax.set_ylim(-0.6, 1.6)
        ax.set_title(f'{r["body"]} at {tuple(r["point"])}, {r["direction"]}, {r["duration"]} s', fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc='upper right', fontsize=8)
    axes[-1, 0].set_xlabel('push impulse (N·s)   o recovered, x failed, | largest recovered')
    fig.tight_layout()
    fig.savefig(args.out / 'push_sweep.png', dpi=110)
    return rows, json_path


def unwind_on_signals():
    """The first SIGINT or SIGTERM unwinds (KeyboardInterrupt), so that every graph is torn down
    on the way out; later ones are ignored, since they would break off that teardown half done
    (a worker gets Ctrl-C's SIGINT and then in_parallel's SIGTERM). The teardown is bounded by its
    own timeouts (Graph.stop, WORKER_STOP_TIMEOUT)."""
    def interrupt(*_):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise KeyboardInterrupt
    signal.signal(signal.SIGINT, interrupt)
    signal.signal(signal.SIGTERM, interrupt)


def run(args) -> int:
    """The sweep of the command line `args` (scripts/push_sweep.py): bisect every case for every
    framework, one worker process per framework, then write the reports; the exit status."""
    unwind_on_signals()
    from asim_interface.robot_models import template_and_contact
    from asim_interface.template import capture_impulse_at_height, capture_impulse_limit
    from asim_sim.simulation import BalancerSim, SimConfig
    from asim_sim.balance import RecoveryCriteria
    from asim_ros.config import override_errors

    errors = override_errors(args.set, ROOT)
    if errors:
        print('\n'.join(f'push_sweep.py: error: {e}' for e in errors), file=sys.stderr)
        return 2
    if args.settle is None:
        args.settle = RecoveryCriteria().settle_time

    sim_params = yaml_parameters('sim', args.set)
    template, contact = template_and_contact(sim_params['friction'])
    j_lip = capture_impulse_limit(template, contact.half_length)
    cases = cases_from(args)
    nominal = BalancerSim(SimConfig.from_parameters(sim_params))
    reason = case_error(nominal, cases)
    if reason:
        print(f'push_sweep.py: error: {reason}', file=sys.stderr)
        return 2
    j_lip_at_points = [capture_impulse_at_height(template, contact.half_length,
                                                 float(nominal.point_position(c['body'], c['point'])[2]))
                       for c in cases]
    print(f'{len(cases)} case(s) x {len(args.frameworks)} framework(s); J_LIP = {j_lip:.2f} N*s', flush=True)
    started = time.monotonic()
    settings = dict(settle=args.settle, max_tilt=args.max_tilt, resolution=args.resolution,
                    max_impulse=args.max_impulse, sets=args.set, single_process=args.single_process,
                    mode=args.mode)
    domains = domain_ids(len(args.frameworks))
    jobs = [(fw, cases, settings, d) for fw, d in zip(args.frameworks, domains)]
    if args.mode == 'realtime':     # two realtime graphs would compete for the cores
        results = {}
        for job in jobs:
            results.update(in_parallel(sweep_framework, [job], started))
    else:
        results = in_parallel(sweep_framework, jobs, started)
    rows, json_path = write_outputs(cases, results, args, j_lip, j_lip_at_points)
    print((args.out / 'push_sweep.md').read_text())
    print(f'wrote {json_path}, {args.out / "push_sweep.md"}, {args.out / "push_sweep.png"} '
          f'in {time.monotonic() - started:.0f} s')
    return 0
