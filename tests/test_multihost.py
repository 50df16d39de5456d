"""The graph across two hosts, made here as two network namespaces joined by one veth pair with
link-local addresses only (asim_experiments.multihost): host A runs the control process (sim,
interface, wbc, composed), host B the mpc and the recorder, both through scripts/run.sh with
--network subnet --peer ... --transport udp. A push sent from host B, the bag written on host B,
a cut link, a thin link; and the default, --network localhost, sends nothing over the link.

Needs root and iproute2 (CI runs as root); skips, saying why, elsewhere. The namespaces (and with
them the link, its qdisc and anything left running in them) are removed at the end whatever
happens, and those a crashed earlier run left behind are removed first.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess

import pytest

from asim_experiments import multihost
from asim_experiments.harness import ROOT, Graph, unique_domain_id

REASON = multihost.unavailable()
pytestmark = pytest.mark.skipif(bool(REASON), reason=f'two test hosts cannot be made here: {REASON}')


@pytest.fixture(scope='module')
def hosts():
    pair = multihost.HostPair()
    try:
        pair.create()
        yield pair
    finally:
        pair.remove()
        assert not pair.exists(), 'a test namespace was left behind'


@pytest.fixture
def link(hosts):
    """The pair with its link up and unlimited before and after each test."""
    hosts.unlimit()
    hosts.link(True)
    hosts.wait_link_up()
    try:
        yield hosts
    finally:
        hosts.unlimit()
        hosts.link(True)


def show(name, figures):
    print(f'\n{name}: ' + json.dumps(figures, indent=1, default=str))


def assert_ran(run):
    assert run.bag is not None, run.logs['b'][-3000:]
    assert 'simulation finished' in run.logs['a'], run.logs['a'][-3000:]


def test_the_default_network_sends_nothing_over_the_link(link, tmp_path):
    """Both hosts run a graph on the default --network localhost, in one ROS domain, with the
    link up: neither sees the other, and not one packet crosses the link."""
    assert list(link.interfaces('a')) == [link.link_name['a']]     # the veth is the only way out
    before = {h: link.counters(h) for h in 'ab'}
    domain = unique_domain_id()
    a = Graph(tmp_path, '--mode', 'lockstep', '--duration', '3', '--no-markers', '--bag-dir', str(tmp_path / 'a'),
              domain_id=domain, prefix=tuple(link.prefix('a')), name='_a')
    b = Graph(tmp_path, '--only', 'sim', '--mode', 'realtime', '--duration', '3', domain_id=domain,
              prefix=tuple(link.prefix('b')), name='_b')
    try:
        assert a.wait(180) == 0, a.log()[-3000:]
        assert b.wait(120) == 0, b.log()[-3000:]
    finally:
        a.stop()
        b.stop()
    for h in 'ab':
        d = link.counters(h) - before[h]
        assert (d.tx_packets, d.rx_packets) == (0, 0), f'host {h}: {d}'
    from asim_bag.bag import BagReader
    (bag,) = (tmp_path / 'a').glob('*.mcap')
    clock = BagReader(bag).info().channels['/clock']
    assert len(clock.offered_qos) == 1, 'host A saw the sim of host B'


def test_balances_20_s_and_recovers_a_push_sent_from_host_b_recorded_completely(link, tmp_path):
    run = multihost.run_split(link, tmp_path, 'realtime', 20.0,
                              [multihost.Event('mark', 4.0), multihost.Event('push', 4.0),
                               multihost.Event('mark', 16.0)])
    assert_ran(run)
    figures = multihost.figures(run)
    show('realtime, 20 s, push from host B', figures)
    push = [e for e in run.events if e.kind == 'push'][0]
    assert 'accepted' in push.outcome, push.outcome
    assert figures['complete'], figures                   # every topic gap-free, one joint state per step
    assert figures['joint_states']['distinct_stamps'] == 20_001
    assert not figures['fallen']
    assert figures['com_x_range_mm'] > 1.0                # the push moved the robot
    assert figures['topics']['/asim/push_event']['messages'] == 1
    assert figures['recording_gaps'] == []
    # Traffic crossed the link: the recording, and the plans the other way.
    assert figures['link_a_to_b_kB_per_s'] > 0.5 * figures['recording_kB_per_s']
    assert figures['link_b_to_a_kB_per_s'] > 0
    assert figures['plan_latency_b_to_a_ms']['p50'] < 20


def test_a_lockstep_run_across_the_hosts_is_recorded_completely(link, tmp_path):
    run = multihost.run_split(link, tmp_path, 'lockstep', 8.0)
    assert_ran(run)
    figures = multihost.figures(run)
    show('lockstep, 8 s', {k: figures[k] for k in ('complete', 'joint_states', 'wall_s', 'stale_steps',
                                                   'plan_age_at_use_ms', 'fallen')})
    assert figures['complete'], figures
    assert figures['joint_states']['distinct_stamps'] == 8_001
    assert figures['stale_steps'] == 0                    # lockstep waits for every plan
    assert not figures['fallen']


def test_a_cut_link_holds_the_template_on_host_a_and_the_mpc_rejoins(link, tmp_path):
    """The link down for 2 s of a realtime run: on host A the interface holds the template and
    says so on /diagnostics, the robot keeps balancing; nothing crosses the link meanwhile; once
    it is back, fresh plans are used again within 2 s; host B's bag marks what came late."""
    run = multihost.run_split(link, tmp_path, 'realtime', 12.0, [multihost.Event('cut', 4.0, seconds=2.0)])
    assert_ran(run)
    figures = multihost.figures(run)
    show('cut link, 2 s', figures)
    (cut,) = figures['events']
    assert cut['link_during'] == {'tx_bytes': 0, 'tx_packets': 0, 'rx_bytes': 0, 'rx_packets': 0}
    # the template held over the cut's stretch of simulation, less the plan timeout (counted in
    # sim time: a loaded machine may simulate less than 2 s in the cut's 2 s of wall time)
    assert cut['stale_steps'] > 0.8 * 1000 * (cut['until_sim_s'] - cut['at_sim_s'] - 0.1), cut
    stale_said = [d for d in run.diagnostics if d[0] == 'interface' and 'stale' in d[2]]
    assert stale_said, 'the interface did not report the stale plan on /diagnostics'
    assert not figures['fallen']
    assert cut['plans_fresh_again_after_s'] is not None and cut['plans_fresh_again_after_s'] < 2.0, cut
    assert cut['sim_late'] == 0
    # Then the graph is as before: plans are used as they come (a few late ones, as on one host).
    assert cut['stale_steps_later'] < 0.05 * cut['steps_later'], cut
    # The recorder got what was sent meanwhile late, and the bag says so, with the stretch.
    late = [g for g in multihost.recording_gaps_of(run) if g.kind == 'late' and g.topic == '/joint_states']
    assert late, figures['recording_gaps']
    assert late[0].max_delay_s > 1.0
    assert cut['recorder_silent_s_max'] > 0.5 or cut['recorder_behind_s_max'] > 0.5, cut
    assert abs(late[0].from_stamp_ns / 1e9 - cut['at_sim_s']) < 0.5
    # ... and the tools see it: plot.py lists it in its summary, replay names it first.
    plot = subprocess.run([str(ROOT / 'scripts' / 'plot.py'), str(run.bag), '-o', str(tmp_path / 'plots')],
                          capture_output=True, text=True, timeout=300)
    assert plot.returncode == 0, plot.stdout + plot.stderr
    summary = json.loads((tmp_path / 'plots' / 'summary.json').read_text())
    assert any(g['topic'] == '/joint_states' and g['kind'] == 'late' for g in summary['recording_gaps'])
    replay = subprocess.run([str(ROOT / 'scripts' / 'replay.sh'), str(run.bag), '--topics', '/asim/recording_gaps',
                             '--no-clock', '--delay', '0', '--rate', '20', '--quiet'],
                            capture_output=True, text=True, timeout=300)
    assert replay.returncode == 0, replay.stdout + replay.stderr
    assert 'recording gap' in replay.stderr and '/joint_states' in replay.stderr, replay.stderr


def test_a_thin_link_leaves_control_on_time_and_the_recorder_says_it_fell_behind(link, tmp_path):
    """The link limited to 4 Mbit/s each way for 4 s, below the recording's need: the 1 kHz
    loop on host A goes on (no late step, real time kept), the recording falls behind and the
    bag and the recorder's diagnostics say so."""
    run = multihost.run_split(link, tmp_path, 'realtime', 14.0,
                              [multihost.Event('thin', 4.0, seconds=4.0, rate='4mbit')])
    assert_ran(run)
    figures = multihost.figures(run)
    show('thin link, 4 Mbit/s for 4 s', figures)
    (thin,) = figures['events']
    assert figures['recording_kB_per_s'] * 8 / 1000 > 4, 'the link was not thinner than the recording'
    assert thin['qdisc']['a']['drops'] > 0 or thin['qdisc']['a']['overlimits'] > 0
    assert thin['sim_late'] == 0                  # control on host A answered every step in time
    # and kept stepping: the mean real-time factor over the event and the second after it, not the
    # lowest second. When the link returns, the control process's DDS sender thread resends the
    # backlog and the loop can lose most of one second (docs/multihost.md); a loop held up for
    # four of those five seconds would be below this floor.
    assert thin['sim_rtf_mean'] > 0.35, thin
    assert not figures['fallen']
    # Its /diagnostics said so while it happened: behind, or nothing arriving at all.
    assert max(thin['recorder_behind_s_max'], thin['recorder_silent_s_max']) > 0.5, thin
    assert any(g.kind in ('late', 'lost') for g in multihost.recording_gaps_of(run)), figures['recording_gaps']


def test_leftovers_of_a_crashed_run_are_removed(hosts):
    """A namespace whose maker is gone (here: a pid that cannot be alive) is removed; one whose
    maker lives (this process's) is kept."""
    dead = f'{multihost.PREFIX}{2 ** 22 + 1}a'
    os.system(f'ip netns add {dead}')
    try:
        removed = multihost.remove_leftovers()
        assert dead in removed
        assert hosts.exists()
    finally:
        os.system(f'ip netns delete {dead} 2>/dev/null')


def test_the_network_options_are_refused_when_wrong(tmp_path):
    for args, text in ((('--network', 'wan'), '--network must be localhost or subnet'),
                       (('--transport', 'udp'), '--transport udp needs --network subnet'),
                       (('--peer', '169.254.0.0/16'), '--peer takes an IPv4 address or a host name')):
        g = Graph(tmp_path, '--only', 'sim', '--duration', '1', *args, name='_' + args[0].strip('-'))
        try:
            assert g.wait(60) == 2
        finally:
            g.stop(signal.SIGKILL)
        assert text in g.log_path.read_text(), g.log_path.read_text()
