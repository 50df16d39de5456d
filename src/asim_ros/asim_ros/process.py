"""What each asim process asks of the operating system: that it stops with its starter, and the
CPU share of its role. Free of ROS; every node's main calls `prepare()` before rclpy.init, so
that the threads DDS starts inherit the scheduling.

Roles (`ASIM_ROLE`, set by scripts/run.sh per process):
- `control`: the 1 kHz chain (sim, interface, wbc, composed or not). On a machine with two or
  more cores it gets the last core of its affinity set to itself and real-time scheduling
  (SCHED_FIFO, as ros2_control's controller manager asks for) where the system permits it; a
  log line says what was granted.
- `planner` (the mpc) and `background` (recorder, markers): the other cores. With two or more
  cores the planner's loop thread (its solves) also gets SCHED_FIFO, below every thread of the
  chain; background runs at a lower priority (nice), so that on any core count the chain and
  the planner come first.
Without a role (a node started by hand) nothing is changed.

Orphans: a node started by run.sh (`ASIM_LAUNCHER_PID`) asks the kernel for SIGTERM when its
parent dies (PR_SET_PDEATHSIG), however the parent dies, SIGKILL included; it checks right
after that the parent is still the launcher, since it may have died before the request.
"""
from __future__ import annotations

import ctypes
import os
import signal
import threading

PR_SET_PDEATHSIG = 1
# SCHED_FIFO priority of the control process: above every normal process, below the kernel's
# threaded interrupt handlers (50), which deliver the very packets the chain waits for.
CONTROL_FIFO_PRIORITY = 40
# ... and of the process's DDS threads, on the other cores.
DDS_FIFO_PRIORITY = 30
# ... and of the planner's loop thread there, below the chain's DDS threads that take its plans in.
PLANNER_FIFO_PRIORITY = 20
BACKGROUND_NICE = 10


def running(pid: int) -> bool:
    """Whether a process with this pid exists (another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def stop_with_parent(launcher_pid: int | None) -> None:
    """SIGTERM this process when its parent dies; exit now if the launcher is already gone."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        return   # not Linux: the launcher's own watcher still stops the graph
    if launcher_pid is not None and os.getppid() != launcher_pid:
        raise SystemExit(f'the process that started this node (pid {launcher_pid}) is gone')


def split_cores(cores: list[int]) -> tuple[set[int], set[int]]:
    """(control cores, other cores): the last core for the chain when there are two or more."""
    cores = sorted(cores)
    if len(cores) < 2:
        return set(cores), set(cores)
    return {cores[-1]}, set(cores[:-1])


class Role:
    """The scheduling of one process, applied in two steps: `prepare()` before rclpy.init, so
    that the threads DDS starts inherit it, and `enter_loop()` in the thread that will run the
    process's loop, once everything is constructed.

    The control role keeps its loop thread alone on its core: the DDS threads of the process
    (receive, events, flow control) go to the other cores. Measured here: with every thread on
    the chain's core, a publish to another process cost ~90 us in the graph, as a receive thread
    woken by the reader's reply competed with the loop; with the threads apart, ~17 us."""

    def __init__(self, role: str):
        if role not in ('', 'control', 'planner', 'background'):
            raise ValueError(f'unknown process role {role!r} (control, planner or background)')
        self.role = role
        try:
            self.allowed = sorted(os.sched_getaffinity(0))
        except (AttributeError, OSError):
            self.allowed = []
        self.control_cores, self.other_cores = split_cores(self.allowed)

    def prepare(self) -> list[str]:
        if not self.role:
            return []
        if not self.allowed:
            return [f'{self.role}: no CPU affinity on this system; scheduling left as it is']
        notes = []
        cores = self.other_cores
        if cores != set(self.allowed):
            os.sched_setaffinity(0, cores)
        if self.role != 'control':
            notes.append(f'{self.role}: on core(s) {sorted(cores)} of {self.allowed}')
        if self.role == 'background':
            os.nice(BACKGROUND_NICE)
            notes.append(f'{self.role}: nice +{BACKGROUND_NICE}')
        return notes

    def enter_loop(self) -> list[str]:
        """Called by the thread that runs the loop (sched_setaffinity(0) and sched_setscheduler(0)
        act on the calling thread only)."""
        if self.role == 'planner' and self.allowed:
            return self._planner_priority()
        if self.role != 'control' or not self.allowed:
            return []
        os.sched_setaffinity(0, self.control_cores)
        notes = [f'control: loop thread on core(s) {sorted(self.control_cores)}, the DDS threads on '
                 f'{sorted(self.other_cores)} (of {self.allowed})']
        if len(self.allowed) < 2:
            # One core: a real-time loop that is busy would starve the planner it waits for.
            notes.append('control: one core only, so no real-time scheduling')
            return notes
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(CONTROL_FIFO_PRIORITY))
            # The process's other threads (DDS receive and event threads, started by now) take
            # the plans and the readers' acknowledgements in: on the busy other core they must
            # not wait behind the planner and the recorder, or a lost sample waits for DDS's
            # repair and the interface holds the template (stale plans, measured).
            others = [int(tid) for tid in os.listdir('/proc/self/task') if int(tid) != threading.get_native_id()]
            normal = [tid for tid in others if _stays_normal(tid)]
            for tid in others:
                if tid in normal:
                    continue
                try:
                    os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(DDS_FIFO_PRIORITY))
                except OSError:
                    pass          # a thread that has ended meanwhile
            kept = f', {len(normal)} at normal priority (repair sender)' if normal else ''
            notes.append(f'control: SCHED_FIFO priority {CONTROL_FIFO_PRIORITY}, its {len(others) - len(normal)} other '
                         f'threads {DDS_FIFO_PRIORITY}{kept}')
        except (AttributeError, PermissionError, OSError) as exc:
            notes.append(f'control: real-time scheduling not permitted here ({exc}); '
                         'running at normal priority')
        return notes

    def _planner_priority(self) -> list[str]:
        """The planner's loop thread at SCHED_FIFO. At normal priority, on the other cores, the
        recorder, the markers node and the mpc's own DDS threads took turns inside its solves:
        measured in 30 s realtime runs of the graph, the solve's p99 was 1.9-2.6 ms, and 0.72-0.75 ms
        with the priority (three runs each; the chain's late steps unchanged). A solve is bounded
        (OSQP's iteration limit), so the others still get the core between plans. Its DDS threads
        keep normal priority: they only queue the states for it."""
        if len(self.allowed) < 2:
            return ['planner: one core only, so no real-time scheduling (the chain comes first)']
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PLANNER_FIFO_PRIORITY))
        except (AttributeError, PermissionError, OSError) as exc:
            return [f'planner: real-time scheduling not permitted here ({exc}); running at normal priority']
        return [f'planner: loop thread SCHED_FIFO priority {PLANNER_FIFO_PRIORITY}']


def _stays_normal(tid: int) -> bool:
    """Fast DDS's asynchronous sender thread (dds.asyn.*), which sends the repairs a reader asks
    for, keeps normal priority. A reader that falls behind (a cut link in a graph across hosts, a
    slow subscriber on a loaded machine) asks for seconds of history at once; at real-time
    priority the sender then took the other core from everything else there, the readers it was
    repairing included, so that they fell further behind. Measured after a cut link: the control
    process stalled for good."""
    try:
        with open(f'/proc/self/task/{tid}/comm') as f:
            return f.read().startswith('dds.asyn')
    except OSError:
        return False


def role_from_environment(environ=os.environ) -> Role:
    """What a node's process does first: stop with its launcher; its role (ASIM_ROLE)."""
    launcher = environ.get('ASIM_LAUNCHER_PID')
    if launcher:
        stop_with_parent(int(launcher))
    return Role(environ.get('ASIM_ROLE', ''))


def prepare(environ=os.environ) -> list[str]:
    """For a process whose loop is its main thread's from the start (recorder, markers)."""
    role = role_from_environment(environ)
    return role.prepare() + role.enter_loop()
