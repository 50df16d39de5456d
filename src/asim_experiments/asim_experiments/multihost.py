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
import ctypes
import json
import os
import re
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

PREFIX = 'asimmh'
SUBNET = '169.254.21.'          # the /30: .1 host A, .2 host B
CLONE_NEWNET = 0x40000000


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


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_leftovers() -> list[str]:
    """Removes the namespaces (and with them their links and qdiscs) that a process of this
    module left behind when it died; kills what still runs in them. Returns their names."""
    removed = []
    listed = _ip('netns', 'list', check=False).stdout.split('\n')
    for line in listed:
        name = line.split(' ')[0].strip()
        m = re.fullmatch(rf'{PREFIX}(\d+)(?:[ab]|probe)', name)
        if not m or _alive(int(m.group(1))):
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

    @contextlib.contextmanager
    def entered(self, host: str):
        """The calling thread in `host`'s network namespace for the block: sockets made there,
        and threads started there (a DDS participant's), stay in it afterwards."""
        libc = ctypes.CDLL(None, use_errno=True)
        home = os.open('/proc/thread-self/ns/net', os.O_RDONLY)
        target = os.open(f'/run/netns/{self.netns[host]}', os.O_RDONLY)
        try:
            if libc.setns(target, CLONE_NEWNET) != 0:
                raise OSError(ctypes.get_errno(), f'setns into {self.netns[host]}')
            try:
                yield
            finally:
                if libc.setns(home, CLONE_NEWNET) != 0:
                    raise OSError(ctypes.get_errno(), 'setns back home')
        finally:
            os.close(target)
            os.close(home)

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
            _ip_tc = ['tc', 'qdisc', 'replace', 'dev', self.link_name[host], 'root', 'tbf',
                      'rate', rate, 'burst', burst, 'latency', latency]
            self.run(host, _ip_tc)

    def unlimit(self):
        for host in 'ab':
            self.run(host, ['tc', 'qdisc', 'delete', 'dev', self.link_name[host], 'root'], check=False)

    def qdisc_stats(self, host: str) -> dict:
        """The root qdisc's counters on `host`'s end (sent, dropped, overlimits, backlog)."""
        out = self.run(host, ['tc', '-s', '-j', 'qdisc', 'show', 'dev', self.link_name[host]]).stdout
        for q in json.loads(out or '[]'):
            if q.get('root'):
                return {k: q.get(k) for k in ('kind', 'bytes', 'packets', 'drops', 'overlimits',
                                               'backlog', 'qlen')}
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


def network_args(pair: HostPair, host: str) -> list[str]:
    """run.sh's (and push.sh's) options for a node on `host`: discovery beyond the host, the
    other host as a static peer, UDP only."""
    other = 'b' if host == 'a' else 'a'
    return ['--network', 'subnet', '--peer', pair.address[other], '--transport', 'udp']
