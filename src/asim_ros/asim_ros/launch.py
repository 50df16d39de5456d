"""Brings up the asim node graph: sim, template MPC, interface, whole-body controller, markers,
recorder (scripts/run.sh, after it has set up the workspace and the DDS network variables).

usage: scripts/run.sh [options]
  --framework proposed|standard   control framework (default: proposed)
  --mode realtime|lockstep        realtime: physics paced to the wall clock;
                                  lockstep: each step waits for its torque answer (default: realtime)
  --duration S                    stop after S seconds of simulation time (default: until Ctrl-C)
  --bag-dir DIR                   where the recorder writes its bag (default: bags/)
  --no-record                     do not start the recorder
  --no-markers                    do not start the markers node (/asim/markers for Foxglove)
  --viewer                        open MuJoCo's interactive viewer on the simulation (needs a
                                  display: without DISPLAY or WAYLAND_DISPLAY it says so and
                                  the graph runs headless)
  --only NODE[,NODE...]           start only these nodes (sim, mpc, interface, wbc, markers,
                                  recorder)
  --compose control|none          control: sim, interface and wbc share one process (the 1 kHz
                                  chain, composed on one executor); none: one process per node
                                  (default: control)
  --wait-for NODE                 the sim also waits for this node (another node started on its
                                  own, a test probe) to subscribe the robot state before its
                                  first step, in both modes (repeatable)
  --set NODE.PARAM=VALUE          override one ROS parameter of one node (repeatable),
                                  e.g. --set sim.initial_posture=[0.1,0,-0.78,0.78];
                                  NODE "all" sets it for every node, e.g. --set all.friction=0.3
  --preset NAME                   the --set options of a named preset of
                                  src/asim_ros/config/presets.yaml, e.g. --preset contact_consistent_release
                                  (the contact-consistent anchor's variants); a later --set wins
  --network localhost|subnet      localhost: DDS discovery and traffic stay on this machine's
                                  loopback; subnet: discovery by multicast on every interface
                                  (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET), for a graph split
                                  across hosts (docs/multihost.md) (default: localhost)
  --peer ADDR[,ADDR...]           discover the nodes on these hosts by unicast as well
                                  (ROS_STATIC_PEERS; repeatable); implies --network subnet
  --transport default|udp         udp: no shared memory, every message through UDP
                                  (FASTDDS_BUILTIN_TRANSPORTS=UDPv4), for "hosts" that share
                                  one machine (network namespaces); needs subnet or a peer
                                  (default: Fast DDS's own choice)
  -h, --help                      this text

Every process started here is stopped on Ctrl-C, SIGTERM, the end of --duration or when any
node exits; the recorder is stopped last so that it keeps every message. If the launcher dies
(even by SIGKILL), every node stops by itself within a second. Each process gets the CPU share
of its role (docs/speed.md); ASIM_SCHEDULING=off leaves every process as started. The ROS
domain is $ROS_DOMAIN_ID (default 0); by default DDS traffic stays on loopback.

The network options are applied by scripts/network.sh before this module runs (they set
environment variables); the rest are parsed here. Only the standard library is imported at the
top, so that `--help` needs no workspace.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

from asim_ros.process import running

FRAMEWORKS = ('proposed', 'standard')
MODES = ('realtime', 'lockstep')
COMPOSE = ('control', 'none')
# Stop order: the control chain first (no new steps), the tools last (the recorder keeps all).
STOP_ORDER = ('control', 'sim', 'mpc', 'interface', 'wbc', 'markers', 'recorder')
STOP_WAIT_S = 10.0


class UsageError(Exception):
    """A bad option: reported as `run.sh: ...`, exit status 2, nothing started."""


@dataclass
class Options:
    framework: str = ''         # '': the YAML's (wbc.framework)
    mode: str = ''              # '': the YAML's (sim.mode)
    duration: str = '0'
    bag_dir: Path | None = None
    record: bool = True
    markers: bool = True
    viewer: bool = False
    only: str = ''
    compose: str = 'control'
    wait_for: list = field(default_factory=list)
    sets: list = field(default_factory=list)


def parse(argv: list[str], root: Path | None = None) -> Options:
    """The options of run.sh (its network options already taken by scripts/network.sh); a
    --preset reads the presets of the checkout at `root` (the installed ones without it)."""
    from asim_ros.config import preset_overrides

    o, args = Options(), list(argv)
    flags = {'--no-record': ('record', False), '--no-markers': ('markers', False), '--viewer': ('viewer', True)}
    valued = {'--framework': 'framework', '--mode': 'mode', '--duration': 'duration', '--bag-dir': 'bag_dir',
              '--only': 'only', '--compose': 'compose'}
    while args:
        arg = args.pop(0)
        if arg in flags:
            setattr(o, *flags[arg])
        elif arg in (*valued, '--wait-for', '--set', '--preset'):
            if not args:
                raise UsageError(f'{arg} needs a value')
            value = args.pop(0)
            if arg == '--wait-for':
                o.wait_for.append(value)
            elif arg == '--set':
                o.sets.append(value)
            elif arg == '--preset':
                try:
                    o.sets.extend(preset_overrides(value, root))
                except ValueError as exc:
                    raise UsageError(f'--preset: {exc}') from None
            else:
                setattr(o, valued[arg], Path(value) if arg == '--bag-dir' else value)
        else:
            raise UsageError(f"unknown option '{arg}' (try --help)")
    for name, allowed in (('framework', FRAMEWORKS), ('mode', MODES), ('compose', COMPOSE)):
        if getattr(o, name) and getattr(o, name) not in allowed:
            raise UsageError(f"--{name} must be {' or '.join(allowed)}, got '{getattr(o, name)}'")
    if not re.fullmatch(r'[0-9]+([.][0-9]+)?', o.duration):
        raise UsageError(f"--duration must be a non-negative number of seconds, got '{o.duration}'")
    return o


def with_yaml_defaults(o: Options, root: Path | None = None) -> Options:
    """The framework and the mode of the run when the options do not name them: the values in
    the packages' YAML, their one place."""
    from asim_ros.config import yaml_parameters

    o.framework = o.framework or yaml_parameters('wbc', source_root=root)['framework']
    o.mode = o.mode or yaml_parameters('sim', source_root=root)['mode']
    return o


def run_parameters(o: Options, nodes: list[str], bag_dir: Path) -> dict[str, dict[str, str]]:
    """The parameters this run gives each node from its options (YAML text of each value), before
    the --set overrides: they go into a last parameter file, so that they win over the packages'
    YAML (a command-line -p is a wildcard rule, and a node's own YAML section would outrank it)."""
    out = {}
    for node in nodes:
        p = {'framework': o.framework, 'mode': o.mode}
        if node == 'sim':
            waited = [n for n in (*nodes, *o.wait_for) if n != 'sim'] or ['']
            p.update(duration=o.duration, lockstep_nodes='[' + ', '.join(f'"{n}"' for n in waited) + ']')
            if o.viewer:
                p['viewer'] = 'true'
        elif node == 'recorder':
            p['bag_dir'] = f'"{bag_dir}"'     # the recorder names the bag (asim_bag.bag)
        elif node != 'markers':     # markers is not spun: it stamps from the states it draws
            p['use_sim_time'] = 'true'
        out[node] = p
    return out


def overrides_yaml(o: Options, nodes: list[str], bag_dir: Path) -> str:
    lines = []
    shared = [s.split('.', 1)[1] for s in o.sets if s.split('.', 1)[0] == 'all']
    if shared:
        lines += ['/**:', '  ros__parameters:'] + [f'    {kv.split("=", 1)[0]}: {kv.split("=", 1)[1]}' for kv in shared]
    for node, params in run_parameters(o, nodes, bag_dir).items():
        lines += [f'{node}:', '  ros__parameters:'] + [f'    {k}: {v}' for k, v in params.items()]
        # The `all` ones again, in their place: rcl takes the last value of a parameter in the
        # file, so each override wins over the ones before it, as in asim_ros.config.yaml_parameters.
        for s in o.sets:
            who, kv = s.split('.', 1)
            if who in (node, 'all'):
                lines.append(f'    {kv.split("=", 1)[0]}: {kv.split("=", 1)[1]}')
    return '\n'.join(lines) + '\n'


# The run's parameter overrides live in the temporary directory under this prefix and the
# launcher's pid, so that a later launch can remove the files of launchers that were killed
# (SIGKILL leaves no chance to remove one's own).
OVERRIDES_PREFIX = 'asim-run-'


def write_overrides(text: str, directory: str | None = None) -> str:
    """The path of a new file holding `text`, named after this process; first removes the files
    of launchers that are no longer running."""
    directory = directory or tempfile.gettempdir()
    for stale in Path(directory).glob(f'{OVERRIDES_PREFIX}*.yaml'):
        pid = stale.name[len(OVERRIDES_PREFIX):].split('-', 1)[0]
        if pid.isdigit() and not running(int(pid)):
            stale.unlink(missing_ok=True)
    fd, path = tempfile.mkstemp(prefix=f'{OVERRIDES_PREFIX}{os.getpid()}-', suffix='.yaml', dir=directory)
    with os.fdopen(fd, 'w') as f:
        f.write(text)
    return path


def say(line: str):
    print(f'[run.sh] {line}', file=sys.stderr, flush=True)


def exit_line(key: str, status: int) -> str:
    return f"process '{key}' exited (status {status}); stopping the graph"


_EXIT_LINE = re.compile(r"\[run\.sh\] process '[^']+' exited \(status [0-9]+\); stopping the graph")


def log_excerpt(log: str, lines: int = 40) -> str:
    """The part of a graph's log that says why it stopped. When a process exited first, what came
    before the launcher's line naming it is the cause; after it come the other processes
    stopping, and a process stopped while still importing prints a long traceback that would
    push the cause out of a plain tail. So: the lines up to that one, then the last few."""
    text = log.splitlines()
    first = next((i for i, line in enumerate(text) if _EXIT_LINE.search(line)), None)
    if first is None or first >= len(text) - lines:
        return '\n'.join(text[-lines:])
    tail = 5
    return '\n'.join([*text[max(0, first + 1 - lines):first + 1],
                      f'[... {len(text) - first - 1 - tail} lines of the other processes stopping ...]', *text[-tail:]])


class Graph:
    """The started processes, stopped in order whatever ends the run."""

    def __init__(self):
        self.procs: dict[str, subprocess.Popen] = {}
        self.stopping = threading.Event()
        self.reason = 0            # the signal that asked for the stop, if one did

    def start(self, key: str, role: str, cmd: list[str]):
        env = dict(os.environ, ASIM_ROLE='' if os.environ.get('ASIM_SCHEDULING', 'on') == 'off' else role)
        # A session of its own: a terminal's Ctrl-C reaches only the launcher, which then stops
        # the processes in order.
        self.procs[key] = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, env=env, start_new_session=True)

    def first_exit(self) -> tuple[str, int] | None:
        """Wait until a process exits or a stop is asked for: (key, status) or None."""
        while not self.stopping.is_set():
            for key, proc in self.procs.items():
                status = proc.poll()
                if status is not None:
                    return key, (128 - status if status < 0 else status)
            self.stopping.wait(0.05)
        return None

    def stop_all(self):
        for key in STOP_ORDER:
            proc = self.procs.get(key)
            if proc is None or proc.poll() is not None:
                continue
            try:
                proc.send_signal(signal.SIGINT)
                proc.wait(STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                say(f'{key} did not stop within {STOP_WAIT_S:g} s; killing it')
                proc.kill()
                proc.wait()
        say('all nodes stopped')


def _watch_parent(pid: int, graph: Graph):
    """A program that started the graph (a test, a benchmark) may name itself in ASIM_PARENT_PID:
    if it dies without stopping the graph, the graph stops by itself."""
    while not graph.stopping.is_set():
        if not running(pid):
            graph.reason = signal.SIGTERM
            graph.stopping.set()
            return
        graph.stopping.wait(1.0)


def launch(o: Options, root: Path) -> int:
    from asim_ros import graph as table
    from asim_ros.config import override_errors, parameter_files

    # A node ignores a parameter it does not declare: a misspelt --set would leave the run at its
    # defaults without a word, so each is checked against the YAML files first.
    with_yaml_defaults(o, root)
    errors = override_errors(o.sets, root)
    if errors:
        for error in errors:
            print(error, file=sys.stderr)
        raise UsageError('see the --set errors above (try --help)')
    try:
        nodes = table.nodes_of(o.framework, o.markers, o.record, o.only)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    processes = table.processes(nodes, o.compose)
    executables = {}
    for key, _, package, executable, _ in processes:
        exe = root / 'install' / package / 'lib' / package / executable
        if not os.access(exe, os.X_OK):
            print(f"run.sh: '{executable}' of {package} is not built ({exe} missing)", file=sys.stderr)
            return 1
        executables[key] = exe

    bag_dir = o.bag_dir or root / 'bags'
    bag_dir.mkdir(parents=True, exist_ok=True)
    if o.viewer and not (os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')):
        say('--viewer: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set), so no viewer window; '
            'the graph runs headless. Render the recorded bag instead: scripts/render.py BAG -o run.mp4')
        o.viewer = False
    overrides = write_overrides(overrides_yaml(o, nodes, bag_dir.resolve()))

    def node_args(node: str) -> list[str]:
        files = [str(p) for p in parameter_files(node, root) if p.exists()]
        return ['--ros-args', '-r', f'__node:={node}', *(a for p in files for a in ('--params-file', p)),
                '--params-file', overrides]

    graph = Graph()

    def on_signal(signum, _frame):
        graph.reason = graph.reason or signum
        graph.stopping.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    # Every node stops when the launcher dies, however it dies (asim_ros.process).
    os.environ['ASIM_LAUNCHER_PID'] = str(os.getpid())
    composed = next((members for key, *_, members in processes if key == 'control'), [])
    say(f'framework={o.framework} mode={o.mode} duration={o.duration}s domain={os.environ.get("ROS_DOMAIN_ID", "0")} '
        f'{network_summary()} nodes: {" ".join(nodes)} (composed: {" ".join(composed) or "none"})')
    try:
        pid_file = os.environ.get('ASIM_PID_FILE')    # tests make sure no node outlives them
        for key, role, _, _, members in processes:
            if key == 'control':
                cmd = [a for node in members for a in ('--node', node, *node_args(node))]
            else:
                cmd = node_args(key)
            graph.start(key, role, [str(executables[key]), *cmd])
            if pid_file:
                with open(pid_file, 'a') as f:
                    f.writelines(f'{node} {graph.procs[key].pid}\n' for node in members)
        if o.record and not o.only:
            say(f'recording into {bag_dir}/')
        parent = os.environ.get('ASIM_PARENT_PID')
        if parent:
            threading.Thread(target=_watch_parent, args=(int(parent), graph), daemon=True).start()
        exited = graph.first_exit()
        if exited is None:
            status = 128 + int(graph.reason)
        else:
            key, status = exited
            if key in ('sim', 'control') and status == 0:
                say('simulation finished')
            else:
                say(exit_line(key, status))
        return status
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        graph.stopping.set()
        graph.stop_all()
        os.unlink(overrides)


def network_summary() -> str:
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST') == 'LOCALHOST':
        return 'network=localhost'
    return (f'network=subnet peers={os.environ.get("ROS_STATIC_PEERS") or "none"} '
            f'transports={os.environ.get("FASTDDS_BUILTIN_TRANSPORTS") or "default"}')


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if '-h' in args or '--help' in args:
        print(__doc__.split('\nThe network options')[0].rstrip())
        return 0
    try:
        if not os.environ.get('ASIM_ROOT'):
            raise UsageError('ASIM_ROOT is not set: start the graph with scripts/run.sh')
        root = Path(os.environ['ASIM_ROOT'])
        return launch(parse(args, root), root)
    except UsageError as exc:
        print(f'run.sh: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    raise SystemExit(main())
