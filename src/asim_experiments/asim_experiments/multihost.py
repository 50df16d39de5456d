"""The graph across two hosts, made on one machine: two network namespaces joined by one veth
pair with link-local addresses (169.254.21.1/30 and .2/30) and nothing else, so nothing can
leave them. Used by tests/test_multihost.py and `scripts/bench.py --multihost`.

Host A runs the control process (sim, interface, wbc), host B the planner and the recorder;
both run scripts/run.sh with `--network subnet --transport udp`: Fast DDS must not take the two
namespaces, which share /dev/shm and the host name, for one host and use shared memory between
them (with udp every message goes through the veth, which `link(False)` proves by stopping it).

Needs root (namespaces, links, qdiscs) and iproute2's `ip` and `tc`; `unavailable()` says why
not. Every namespace and link carries a name prefix with the pid of the process that made it:
`remove_leftovers()` removes those of a process that is gone (a run that crashed).
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from asim_ros.process import running

ROOT = Path(os.environ.get('ASIM_ROOT', Path(__file__).resolve().parents[3]))
PREFIX = 'asimmh'
SUBNET = '169.254.21.'          # the /30: .1 host A, .2 host B


def unavailable() -> str:
    """Why two test hosts cannot be made here, or '' when they can."""
    if os.geteuid() != 0:
        return 'needs root (network namespaces, veth links and qdiscs)'
    for tool in ('ip', 'tc'):
        if shutil.which(tool) is None:
            return f'needs iproute2 ("{tool}" not found)'
    probe = f'{PREFIX}{os.getpid()}probe'
    made = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f'cannot create a network namespace: {made.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'delete', probe], capture_output=True)
    return ''


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise RuntimeError(f'ip {" ".join(args)}: {done.stderr.strip()}')
    return done


def remove_leftovers() -> list[str]:
    """Removes the namespaces (and with them their links and qdiscs) that a process of this
    module left behind when it died; kills what still runs in them. Returns their names."""
    removed = []
    listed = _ip('netns', 'list', check=False).stdout.split('\n')
    for line in listed:
        name = line.split(' ')[0].strip()
        m = re.fullmatch(rf'{PREFIX}(\d+)(?:[ab]|probe)', name)
        if not m or running(int(m.group(1))):
            continue
        _remove_namespace(name)
        removed.append(name)
    return removed


def _remove_namespace(name: str):
    pids = _ip('netns', 'pids', name, check=False).stdout.split()
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, ValueError):
            os.kill(int(pid), signal.SIGKILL)
    deadline = time.monotonic() + 10
    while pids and time.monotonic() < deadline:
        pids = _ip('netns', 'pids', name, check=False).stdout.split()
        time.sleep(0.05)
    # Deleting one end of a veth deletes both; the namespace's own loopback goes with it.
    for link in json.loads(_ip('-n', name, '-j', 'link', 'show', check=False).stdout or '[]'):
        if link.get('ifname', 'lo') != 'lo':
            _ip('-n', name, 'link', 'delete', link['ifname'], check=False)
    _ip('netns', 'delete', name, check=False)


@dataclass
class Counters:
    """What one end of the veth sent and received (the kernel's interface counters)."""
    tx_bytes: int
    tx_packets: int
    rx_bytes: int
    rx_packets: int

    def __sub__(self, other: 'Counters') -> 'Counters':
        return Counters(self.tx_bytes - other.tx_bytes, self.tx_packets - other.tx_packets,
                        self.rx_bytes - other.rx_bytes, self.rx_packets - other.rx_packets)


class HostPair:
    """Network namespaces `a` and `b` joined by one veth pair; `create()`, then `remove()`
    (always: use it as a context manager)."""

    def __init__(self):
        tag = f'{PREFIX}{os.getpid()}'
        self.netns = {'a': f'{tag}a', 'b': f'{tag}b'}
        self.link_name = {'a': f'{tag}a', 'b': f'{tag}b'}    # the veth end in each namespace
        self.address = {'a': SUBNET + '1', 'b': SUBNET + '2'}

    def __enter__(self) -> 'HostPair':
        self.create()
        return self

    def __exit__(self, *exc):
        self.remove()

    def create(self):
        remove_leftovers()
        self.remove()                       # this process's own, from an interrupted fixture
        try:
            for host in 'ab':
                _ip('netns', 'add', self.netns[host])
            _ip('link', 'add', self.link_name['a'], 'netns', self.netns['a'], 'type', 'veth',
                'peer', 'name', self.link_name['b'], 'netns', self.netns['b'])
            for host in 'ab':
                ns = self.netns[host]
                # IPv4 link-local only: no IPv6 (no router solicitations or other chatter).
                self.run(host, ['sysctl', '-qw', 'net.ipv6.conf.all.disable_ipv6=1',
                                'net.ipv6.conf.default.disable_ipv6=1'])
                _ip('-n', ns, 'link', 'set', 'lo', 'up')
                _ip('-n', ns, 'address', 'add', f'{self.address[host]}/30', 'dev', self.link_name[host])
            self.link(True)
            # A DDS participant looks at the interfaces once, when it is made: one made before
            # the link runs never uses it.
            self.wait_link_up()
        except Exception:
            self.remove()
            raise

    def remove(self):
        for host in 'ab':
            _remove_namespace(self.netns[host])

    def exists(self) -> bool:
        names = _ip('netns', 'list', check=False).stdout
        return any(self.netns[h] in names for h in 'ab')

    # -- what runs on a host ---------------------------------------------------------------
    def prefix(self, host: str) -> list[str]:
        """The command prefix that runs a program on `host`."""
        return ['ip', 'netns', 'exec', self.netns[host]]

    def run(self, host: str, command: list[str], **kwargs) -> subprocess.CompletedProcess:
        kwargs.setdefault('check', True)
        kwargs.setdefault('capture_output', True)
        kwargs.setdefault('text', True)
        kwargs.setdefault('timeout', 60)
        return subprocess.run(self.prefix(host) + command, **kwargs)

    # -- the link ----------------------------------------------------------------------------
    def link(self, up: bool):
        """Both ends up or down (down: a cut cable; what was queued on the link is dropped)."""
        for host in 'ab':
            _ip('-n', self.netns[host], 'link', 'set', self.link_name[host], 'up' if up else 'down')

    def wait_link_up(self, timeout: float = 10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            states = [self._link_json(h).get('operstate') for h in 'ab']
            if all(s == 'UP' for s in states):
                return
            time.sleep(0.02)
        raise RuntimeError(f'veth not up after {timeout} s')

    def limit(self, rate: str, burst: str = '16kb', latency: str = '100ms', hosts: str = 'ab'):
        """A thin link: a token bucket (tc tbf) on the egress of each end in `hosts`."""
        for host in hosts:
            self.run(host, ['tc', 'qdisc', 'replace', 'dev', self.link_name[host], 'root', 'tbf',
                            'rate', rate, 'burst', burst, 'latency', latency])

    def unlimit(self):
        for host in 'ab':
            self.run(host, ['tc', 'qdisc', 'delete', 'dev', self.link_name[host], 'root'], check=False)

    def qdisc_stats(self, host: str) -> dict:
        """The root qdisc's counters on `host`'s end (sent, dropped, overlimits, backlog)."""
        out = self.run(host, ['tc', '-s', '-j', 'qdisc', 'show', 'dev', self.link_name[host]]).stdout
        for q in json.loads(out or '[]'):
            if q.get('root'):
                keys = ('kind', 'bytes', 'packets', 'drops', 'overlimits', 'backlog', 'qlen')
                return {k: q.get(k) for k in keys}
        return {}

    def _link_json(self, host: str, stats: bool = False) -> dict:
        args = ['-n', self.netns[host], '-j'] + (['-s'] if stats else []) + ['link', 'show', self.link_name[host]]
        out = json.loads(_ip(*args).stdout)
        return out[0] if out else {}

    def counters(self, host: str) -> Counters:
        s = self._link_json(host, stats=True)['stats64']
        return Counters(s['tx']['bytes'], s['tx']['packets'], s['rx']['bytes'], s['rx']['packets'])

    def interfaces(self, host: str) -> dict[str, Counters]:
        """Every interface of `host` but its loopback, with its counters."""
        out = {}
        for link in json.loads(_ip('-n', self.netns[host], '-j', '-s', 'link', 'show').stdout):
            if link['ifname'] != 'lo':
                s = link['stats64']
                out[link['ifname']] = Counters(s['tx']['bytes'], s['tx']['packets'],
                                               s['rx']['bytes'], s['rx']['packets'])
        return out


# -- the graph split across the two hosts ---------------------------------------------------------

def network_args(pair: HostPair, host: str) -> list[str]:
    """run.sh's (and push.sh's) options for a node on `host`: discovery beyond the host, the
    other host as a static peer, UDP only."""
    other = 'b' if host == 'a' else 'a'
    return ['--network', 'subnet', '--peer', pair.address[other], '--transport', 'udp']


def network_environment(pair: HostPair, host: str) -> dict[str, str]:
    """The DDS variables run.sh sets on `host` with network_args (computed by scripts/network.sh
    itself, so that a probe of this process joins the graph exactly as the nodes do)."""
    names = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS', 'FASTDDS_BUILTIN_TRANSPORTS',
             'FASTRTPS_DEFAULT_PROFILES_FILE')
    script = (f'ASIM_ROOT={ROOT}; source {ROOT}/scripts/network.sh; '
              f'asim_network subnet {pair.address["b" if host == "a" else "a"]} udp >&2; '
              + '; '.join(f'echo "{n}=${{{n}:-}}"' for n in names))
    out = subprocess.run(['bash', '-c', script], capture_output=True, text=True, check=True, timeout=30).stdout
    return dict(line.split('=', 1) for line in out.splitlines() if '=' in line)


class ProbeProcess:
    """A probe on `host`, in a process of its own inside the host's namespace, with the host's
    network settings: it prints the simulation time as /clock brings it, keeps /diagnostics and
    the plans' DDS timestamps (source and reception, wall clock), and writes them to a JSON file
    when it is told to stop. (A probe made in this process inside a namespace would leave Fast
    DDS's picture of the local interfaces behind for the probes made later in the root namespace.)"""

    def __init__(self, pair: HostPair, host: str, domain_id: int, out: Path):
        import threading

        self.out = out
        env = dict(os.environ, **network_environment(pair, host), ROS_DOMAIN_ID=str(domain_id))
        self.proc = subprocess.Popen([*pair.prefix(host), sys.executable, '-m', 'asim_experiments.multihost',
                                      'probe', str(domain_id), str(out)],
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
                                     start_new_session=True)
        self.sim_time = -1.0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            if line.startswith('clock '):
                self.sim_time = float(line.split()[1])

    def stop(self) -> dict:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)
        try:
            return json.loads(self.out.read_text())
        except (OSError, ValueError):
            return {'diagnostics': [], 'plans': []}


def _probe_main(domain_id: int, out: Path) -> int:
    """The probe process (ProbeProcess)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from asim_msgs.msg import LipTrajectory
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock

    from asim_ros.messages import history_qos, peek_stamp_ns

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    parent = os.getppid()
    rclpy.init(domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f'multihost_probe_{os.getpid()}')
    clock, diagnostics, plans = [], [], []
    node.create_subscription(Clock, '/clock', clock.append, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, history_qos(1000))
    # The plans are taken with their DDS timestamps: a node that is not spun, drained here.
    taker = rclpy.create_node(f'multihost_plans_{os.getpid()}', start_parameter_services=False)
    sub = taker.create_subscription(LipTrajectory, '/asim/lip_trajectory', lambda *_: None,
                                    QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    shown = None
    try:
        while not stop and os.getppid() == parent:
            executor.spin_once(timeout_sec=0.02)
            handle = sub.handle
            with handle:
                while True:
                    got = handle.take_message(LipTrajectory, True)
                    if got is None:
                        break
                    data, info = got
                    plans.append((peek_stamp_ns(data), info.get('source_timestamp') or 0,
                                  info.get('received_timestamp') or time.time_ns()))
            if clock and clock[-1] is not shown:
                shown = clock[-1]
                print(f'clock {shown.clock.sec + shown.clock.nanosec * 1e-9:.3f}', flush=True)
                del clock[:-1]
    finally:
        statuses = []
        for array in diagnostics:
            for status in array.status:
                level = int.from_bytes(status.level, 'little') if isinstance(status.level, bytes) else int(status.level)
                statuses.append((status.name, level, status.message, {kv.key: kv.value for kv in status.values}))
        out.write_text(json.dumps({'diagnostics': statuses, 'plans': plans}))
        executor.shutdown()
        taker.destroy_node()
        node.destroy_node()
        rclpy.shutdown()
    return 0


# push.sh on host B takes a few seconds to start and find the sim's service across the link: its
# push is scheduled this far ahead (s of simulation time), so that it starts when asked. Its
# request reached the sim 4-6 s after it was started on a loaded 2-core machine (with 5 s ahead,
# some pushes came after their start time and were refused).
PUSH_LEAD_S = 8.0


@dataclass
class Event:
    """Something done to the run once the simulation reaches `at` s: 'push' (scripts/push.sh on
    host B, scheduled PUSH_LEAD_S later in simulation time), 'cut' (the link down for `seconds` of wall
    time), 'thin' (the link limited to `rate` for `seconds`) or 'mark' (only the time and the
    link's counters, e.g. for a steady-state rate)."""
    kind: str
    at: float
    seconds: float = 0.0
    rate: str = ''
    push: tuple = ('--body', 'link3', '--fx', '30', '--pz', '1.0', '--duration', '0.1')
    # filled in as it happens
    wall_start_ns: int = 0
    wall_end_ns: int = 0
    sim_start: float = 0.0
    sim_end: float = 0.0
    during: Counters | None = None          # what crossed the link meanwhile (host A's end)
    counters: Counters | None = None        # host A's end when it happened
    qdisc: dict | None = None
    outcome: str = ''


@dataclass
class SplitRun:
    """What a run of the graph split across hosts A and B left: host B's bag, the logs, what the
    probe on host A saw live, the link's counters."""
    mode: str
    duration: float
    bag: Path | None = None
    logs: dict = None
    events: list = None
    diagnostics: list = None                # (wall ns, node, level, message, values) seen on host A
    plans_at_a: list = None                 # (stamp, source ns, reception ns) of plans received on host A
    link: dict = None                       # host -> Counters over the run
    wall_s: float = 0.0


def run_split(pair: HostPair, tmp: Path, mode: str = 'realtime', duration: float = 20.0,
              events: list[Event] = (), extra_a: tuple = (), timeout: float = 240.0) -> SplitRun:
    """Host A runs the control process (sim, interface, wbc, composed), host B the mpc and the
    recorder, both through scripts/run.sh in one ROS domain; a probe on host A follows /clock and
    /diagnostics and times the plans' arrival; `events` happen at their simulation times. Both
    graphs are stopped whatever happens (host B's once host A's has finished, so that the bag is
    closed with everything that arrived)."""
    from .harness import Graph, unique_domain_id

    tmp.mkdir(parents=True, exist_ok=True)
    domain = unique_domain_id()
    bags = tmp / f'bags_{domain}'         # this run's bag alone
    result = SplitRun(mode, duration, events=list(events), diagnostics=[], logs={})
    graphs: list = []
    pushes: list = []
    try:
        a = Graph(tmp, '--only', 'sim,interface,wbc', '--mode', mode, '--duration', f'{duration:g}',
                  '--wait-for', 'mpc', '--wait-for', 'recorder', *network_args(pair, 'a'), *extra_a,
                  domain_id=domain, prefix=tuple(pair.prefix('a')), name='_host_a')
        graphs.append(a)
        b = Graph(tmp, '--only', 'mpc,recorder', '--mode', mode, '--bag-dir', str(bags), *network_args(pair, 'b'),
                  domain_id=domain, prefix=tuple(pair.prefix('b')), name='_host_b')
        graphs.append(b)
        probe = ProbeProcess(pair, 'a', domain, tmp / f'probe_{domain}.json')
        try:
            def sim_time():
                return probe.sim_time

            def ended():
                return a.proc.poll() is not None

            def wait_until(predicate, limit, what):
                deadline = time.monotonic() + limit
                while not predicate():
                    if time.monotonic() > deadline:
                        raise AssertionError(f'timed out after {limit} s waiting for {what}')
                    time.sleep(0.02)

            def wait_sim(t, what):
                wait_until(lambda: sim_time() >= t or ended(), timeout, what)

            def pause(seconds):
                deadline = time.monotonic() + seconds
                wait_until(lambda: time.monotonic() >= deadline, seconds + 10, 'the event')

            start_counters = {h: pair.counters(h) for h in 'ab'}
            t0 = time.monotonic()
            for event in sorted(result.events, key=lambda e: e.at):
                wait_sim(event.at, f'{event.at} s of simulation for the {event.kind}')
                if a.proc.poll() is not None:
                    event.outcome = 'run ended first'
                    continue
                event.sim_start = sim_time()
                event.wall_start_ns = time.time_ns()
                before = event.counters = pair.counters('a')
                if event.kind == 'mark':
                    pass
                elif event.kind == 'push':
                    cmd = [*pair.prefix('b'), str(ROOT / 'scripts' / 'push.sh'), *network_args(pair, 'b'),
                           *event.push, '--at', f'{round(event.sim_start + PUSH_LEAD_S, 2):.2f}']
                    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
                    pushes.append((event, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                                           text=True, env=env)))
                elif event.kind == 'cut':
                    pair.link(False)
                    try:
                        down = pair.counters('a')
                        pause(event.seconds)
                        event.during = pair.counters('a') - down
                    finally:
                        pair.link(True)
                    pair.wait_link_up()
                elif event.kind == 'thin':
                    pair.limit(event.rate)
                    try:
                        pause(event.seconds)
                        event.qdisc = {h: pair.qdisc_stats(h) for h in 'ab'}
                    finally:
                        pair.unlimit()
                    event.during = pair.counters('a') - before
                else:
                    raise ValueError(f'unknown event {event.kind!r}')
                event.wall_end_ns = time.time_ns()
                event.sim_end = sim_time()
            wait_until(ended, timeout, f'the {duration:g} s run to end on host A')
            result.wall_s = time.monotonic() - t0
            result.link = {h: pair.counters(h) - start_counters[h] for h in 'ab'}
        finally:
            seen = probe.stop()
            result.diagnostics = [tuple(d) for d in seen['diagnostics']]
            result.plans_at_a = [tuple(p) for p in seen['plans']]
        for event, proc in pushes:
            out, _ = proc.communicate(timeout=60)
            event.outcome = f'push.sh exit {proc.returncode}: {out.strip()[-300:]}'
    finally:
        for g in graphs:                 # host A's first: host B's recorder then closes the bag
            g.stop()
        for proc in (p for _, p in pushes):
            if proc.poll() is None:
                proc.kill()
        result.logs = {name: g.log_path.read_text() if g.log_path.exists() else '' for name, g in
                       zip(('a', 'b'), graphs)}
    found = sorted(bags.glob('*.mcap'))
    result.bag = found[0] if found else None
    return result


# -- what a run says ------------------------------------------------------------------------------

def recording_gaps_of(run: SplitRun) -> list:
    from asim_bag import gaps
    return gaps.read(run.bag) if run.bag else []


def _percentiles(values, scale=1.0) -> dict:
    import numpy as np
    if not len(values):
        return {}
    a = np.asarray(values, dtype=float) * scale
    return {'p50': round(float(np.percentile(a, 50)), 3), 'p99': round(float(np.percentile(a, 99)), 3),
            'max': round(float(a.max()), 3)}


def _sim_statuses(run: SplitRun) -> list[dict]:
    return [dict(values, message=message) for name, _, message, values in run.diagnostics if name == 'sim']


def figures(run: SplitRun) -> dict:
    """The figures of one split run, from host B's bag and the probe on host A: completeness,
    bytes per second by topic, delays from host A to host B's recorder, plan latency from host B
    to host A, plan age at use, staleness, the gaps the recorder marked, and per event what
    changed."""
    from rclpy.serialization import deserialize_message
    from asim_msgs.msg import MomentumRate, RobotState

    from asim_bag import gaps as recording_gaps
    from asim_bag.bag import BagReader
    from asim_bag.check import completeness
    from asim_ros import topics
    from asim_ros.messages import peek_stamp_ns

    out: dict = {'mode': run.mode, 'duration_s': run.duration, 'wall_s': round(run.wall_s, 1)}
    if run.bag is None:
        out['bag'] = None
        return out
    check = completeness(run.bag, 0.001)
    out['complete'] = check['complete']
    out['topic_gaps'] = {t: v['gaps'] for t, v in check['topics'].items() if v['gaps']}
    out['joint_states'] = check['joint_states']
    per_topic: dict = {}
    state_sent: dict[int, int] = {}         # robot state stamp -> published on host A (wall ns)
    commands = []                           # (stamp, plan stamp, stale, published wall ns)
    fallen, com = False, []
    for m in BagReader(run.bag).messages():
        t = per_topic.setdefault(m.topic, {'messages': 0, 'bytes': 0, 'delay_ms': []})
        t['messages'] += 1
        t['bytes'] += len(m.data)
        t['delay_ms'].append((m.log_time - m.publish_time) / 1e6)
        if m.topic == topics.ROBOT_STATE:
            state_sent[peek_stamp_ns(m.data)] = m.publish_time
            if len(state_sent) % 10 == 1:      # one state in ten is enough for these two
                s = deserialize_message(m.data, RobotState)
                fallen |= bool(s.fallen)
                com.append(s.com_x)
        elif m.topic == topics.MOMENTUM_RATE:
            c = deserialize_message(m.data, MomentumRate)
            commands.append((peek_stamp_ns(m.data), c.plan_stamp.sec * 1_000_000_000 + c.plan_stamp.nanosec,
                             bool(c.plan_stale), m.publish_time))
    seconds = run.duration or 1.0
    out['topics'] = {topic: {'messages': v['messages'], 'kB_per_s': round(v['bytes'] / seconds / 1e3, 1),
                             'delay_ms': _percentiles(v['delay_ms'])}
                     for topic, v in sorted(per_topic.items()) if topic != recording_gaps.TOPIC}
    out['recording_kB_per_s'] = round(sum(v['bytes'] for t, v in per_topic.items()
                                          if t != recording_gaps.TOPIC) / seconds / 1e3, 1)
    marks = [e for e in run.events if e.kind == 'mark']
    if len(marks) >= 2:
        (m0, m1), wall = marks[:2], (marks[1].wall_start_ns - marks[0].wall_start_ns) / 1e9
        d = m1.counters - m0.counters
        out['link_a_to_b_kB_per_s'] = round(d.tx_bytes / wall / 1e3, 1)
        out['link_b_to_a_kB_per_s'] = round(d.rx_bytes / wall / 1e3, 1)
        out['link_a_to_b_packets_per_s'] = round(d.tx_packets / wall)
    commands.sort()
    ages = [(t - p) / 1e6 for t, p, _, _ in commands]
    out['plan_age_at_use_ms'] = _percentiles(ages)
    out['stale_steps'] = sum(1 for c in commands if c[2])
    latency = [(r - s) / 1e6 for _, s, r in run.plans_at_a or [] if s]
    out['plan_latency_b_to_a_ms'] = _percentiles(latency)
    round_trip = [(r - state_sent[t]) / 1e6 for t, _, r in run.plans_at_a or [] if t in state_sent]
    out['state_to_plan_at_a_ms'] = _percentiles(round_trip)
    out['fallen'] = fallen
    out['com_x_range_mm'] = round(1e3 * (max(com) - min(com)), 1) if com else None
    marked = recording_gaps.read(run.bag)
    out['recording_gaps'] = [g.describe() for g in marked]
    sims = _sim_statuses(run)
    if sims:
        last = sims[-1]
        out['sim'] = {k: last.get(k) for k in ('steps', 'late', 'missing', 'overruns', 'late_fraction')}
    # The recorder's own statuses, as it recorded them (what it said while it happened).
    from diagnostic_msgs.msg import DiagnosticArray
    recorder = []
    for m in BagReader(run.bag).messages(topics=[topics.DIAGNOSTICS]):
        for status in deserialize_message(m.data, DiagnosticArray).status:
            if status.name == 'recorder':
                recorder.append(dict({kv.key: kv.value for kv in status.values}, message=status.message,
                                     log_ns=m.log_time))
    events = []
    for e in run.events:
        if e.kind == 'mark':
            continue
        item = {'kind': e.kind, 'at_sim_s': round(e.sim_start, 2), 'until_sim_s': round(e.sim_end, 2),
                'wall_s': round((e.wall_end_ns - e.wall_start_ns) / 1e9, 2), 'outcome': e.outcome}
        if e.kind in ('cut', 'thin'):
            # Stale commands from the event's start to 2 s after its end, and afterwards (the graph
            # as before?); fresh plans again: the first command on a plan made from a state after
            # the link was back (its publication on host A, from the link's return).
            start, settled = e.sim_start * 1e9, (e.sim_end + 2.0) * 1e9
            stale = [c for c in commands if c[2] and start <= c[0] <= settled]
            item['stale_steps'] = len(stale)
            item['stale_steps_later'] = sum(1 for c in commands if c[2] and c[0] > settled)
            item['steps_later'] = sum(1 for c in commands if c[0] > settled)
            if stale:
                item['stale_from_s'], item['stale_to_s'] = stale[0][0] / 1e9, stale[-1][0] / 1e9
            back = [c for c in commands if not c[2] and c[1] >= e.sim_end * 1e9]
            item['plans_fresh_again_after_s'] = round((back[0][3] - e.wall_end_ns) / 1e9, 3) if back else None
            item['link_during'] = vars(e.during) if e.during else None
            if e.qdisc:
                item['qdisc'] = e.qdisc
            during = [s for s in sims if e.sim_start <= float(s.get('sim_time', 0)) <= e.sim_end + 1.0]
            if len(during) >= 2:
                item['sim_overruns'] = int(during[-1]['overruns']) - int(during[0]['overruns'])
                item['sim_late'] = int(during[-1]['late']) - int(during[0]['late'])
                # Each status's factor covers the second before it: the lowest one shows the worst
                # second, the mean whether the loop kept real time over the event and the second after.
                rtf = [float(s['rtf']) for s in during]
                item['sim_rtf_min'] = min(rtf)
                item['sim_rtf_mean'] = round(sum(rtf) / len(rtf), 4)
            delays = {}
            for m in BagReader(run.bag).messages(topics=[topics.JOINT_STATES, topics.ROBOT_STATE, topics.CLOCK,
                                                         topics.LIP_TRAJECTORY, topics.CERTIFICATE]):
                if m.publish_time >= e.wall_start_ns - 1_000_000_000:
                    d = delays.setdefault(m.topic, 0.0)
                    delays[m.topic] = max(d, (m.log_time - m.publish_time) / 1e9)
            item['max_delay_at_recorder_s'] = {t: round(v, 2) for t, v in sorted(delays.items())}
            said = [v for v in recorder if e.wall_start_ns <= v['log_ns'] <= e.wall_end_ns + 2_000_000_000]
            item['recorder_behind_s_max'] = max((float(v.get('behind_s', 0)) for v in said), default=0.0)
            item['recorder_silent_s_max'] = max((float(v.get('silent_s', 0)) for v in said), default=0.0)
            item['recorder_said'] = sorted({v['message'].split('; ', 1)[1].split(' on ')[0] for v in said
                                            if '; ' in v['message']})
            item['recorder_missing'] = max((int(v.get('missing', 0)) for v in said), default=0)
        events.append(item)
    out['events'] = events
    return out


def bench(tmp: Path, seconds: float = 20.0) -> dict:
    """`scripts/bench.py --multihost`: the cross-host figures, on two namespaces of this machine.
    A realtime run of `seconds` (the link's steady rate between 4 s and `seconds` - 4 s of
    simulation), a 2 s cut link and a 4 s thin link (4 Mbit/s each way), each a run of its own."""
    reason = unavailable()
    if reason:
        raise RuntimeError(f'--multihost: two test hosts cannot be made here: {reason}')
    out = {}
    with HostPair() as pair:
        steady = figures(run_split(pair, tmp / 'steady', 'realtime', seconds,
                                   [Event('mark', 4.0), Event('mark', seconds - 4.0)]))
        out['multihost_steady'] = {k: steady.get(k) for k in (
            'complete', 'recording_kB_per_s', 'link_a_to_b_kB_per_s', 'link_b_to_a_kB_per_s',
            'link_a_to_b_packets_per_s', 'plan_latency_b_to_a_ms', 'state_to_plan_at_a_ms', 'plan_age_at_use_ms',
            'stale_steps', 'sim')}
        out['multihost_steady']['kB_per_s_by_topic'] = {t: v['kB_per_s'] for t, v in steady['topics'].items()}
        for name, event, duration in (('cut', Event('cut', 4.0, seconds=2.0), 12.0),
                                      ('thin', Event('thin', 4.0, seconds=4.0, rate='4mbit'), 14.0)):
            f = figures(run_split(pair, tmp / name, 'realtime', duration, [event]))
            out[f'multihost_{name}'] = dict(f['events'][0], complete=f['complete'], fallen=f['fallen'],
                                            recording_gaps=f['recording_gaps'])
    return out


if __name__ == '__main__':
    if len(sys.argv) == 4 and sys.argv[1] == 'probe':
        sys.exit(_probe_main(int(sys.argv[2]), Path(sys.argv[3])))
    sys.exit('usage: python -m asim_experiments.multihost probe DOMAIN_ID OUT.json')
