"""The contact-consistent anchor layer in the graph (wbc.anchor=contact_consistent), started
through scripts/run.sh in lockstep and recorded: it balances and recovers a push; every answered
state is reported on /asim/anchor and recorded, and the wbc's diagnostics count the stages; a
push that sends the anchor out of its exact stage restarts the certified bound, with reason
"contact", after each step it did not certify; the certificate on the bag; plot.py on the bag;
a push beyond the capture point with the release is released, uncertified and recovered; a
template change and an unknown release are refused in the graph; check_certificate.py refuses bad input. Both ways of
realising the interface (wbc.anchor_realisation: decay, the default, and interface) are run."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
from asim_msgs.msg import RobotState
from asim_msgs.srv import Push
from geometry_msgs.msg import Point, Vector3

from asim_bag import series
from asim_experiments.certificate_check import check_bag
from asim_interface.robot_models import template_and_contact
from asim_ros import topics
from asim_ros.config import yaml_parameters
from asim_ros.diagnostics import latest_statuses
from asim_ros.messages import ns_from_stamp, stamp_ns
from asim_sim.balance import RecoveryCriteria
from asim_wbc.contact_consistent import REALISATIONS, STAGES
from asim_experiments.harness import PROBE_NODE, ROOT

PROBE = PROBE_NODE
ANCHOR = 'wbc.anchor=contact_consistent'
DURATION = 7.0          # s of sim time
PUSH_AT = 2.0           # s of sim time
PUSH_S = 0.1
IMPULSE = 3.5           # N*s on the top of the trunk: recovered, with the anchor out of its exact stage
PERIOD_NS = 1_000_000
TEMPLATE, CONTACT = template_and_contact(yaml_parameters('sim')['friction'])


@pytest.fixture(scope='module', params=REALISATIONS)
def realisation(request):
    return request.param


def record_pushed_run(module_graphs, name: str, sets, impulse: float, options=()):
    """A lockstep run with the anchor's `sets` (after run.sh's `options`) and one push of `impulse`
    on the top of the trunk, recorded: (bag path, messages of the bag by topic, the graph's log)."""
    bags = module_graphs.tmp_path / f'bags_{name}'
    sets = [*options, *(a for s in (ANCHOR, *sets) for a in ('--set', s))]
    graph, probe = module_graphs.start('--mode', 'lockstep', '--duration', str(DURATION), *sets,
                                       '--bag-dir', str(bags), '--wait-for', PROBE)
    states = probe.record(RobotState, topics.ROBOT_STATE, depth=10000)     # the sim waits for it
    request = Push.Request(body='link3', force=Vector3(x=impulse / PUSH_S), point=Point(z=1.0),
                           duration=PUSH_S, start_time=PUSH_AT)
    answer = probe.call(Push, topics.PUSH_SERVICE, request, timeout=60)
    assert answer.accepted, answer.message
    probe.spin_until(lambda: graph.proc.poll() is not None, 400, 'the run to end')
    assert graph.proc.returncode == 0, graph.log()[-3000:]
    assert states, 'no robot state received'
    found = sorted(bags.glob('*.mcap'))
    assert len(found) == 1, found
    recorded = {t: [] for t in (topics.ROBOT_STATE, topics.JOINT_STATES, topics.JOINT_TORQUE,
                                topics.ANCHOR, topics.CERTIFICATE, topics.DIAGNOSTICS)}
    report = series.read(found[0], {t: recorded[t].append for t in recorded})
    assert not report.truncated and not report.undecodable, report
    return found[0], recorded, graph.log()


@pytest.fixture(scope='module')
def run(module_graphs, realisation):
    """The recorded run: (bag path, messages of the bag by topic, the graph's log)."""
    return record_pushed_run(module_graphs, realisation, [f'wbc.anchor_realisation={realisation}'], IMPULSE)


def push_span(recorded) -> tuple[int, int]:
    pushed = [stamp_ns(s) for s in recorded[topics.ROBOT_STATE] if s.push_active]
    assert pushed, 'the push was never applied'
    return pushed[0], pushed[-1] + PERIOD_NS


def test_the_graph_balances_and_recovers_the_push(run):
    _, recorded, _ = run
    states = recorded[topics.ROBOT_STATE]
    assert stamp_ns(states[-1]) >= (DURATION - 0.01) * 1e9
    start, end = push_span(recorded)
    assert start == pytest.approx(PUSH_AT * 1e9, abs=PERIOD_NS)
    before = [s for s in states if stamp_ns(s) < start]
    assert max(abs(s.com_x - (s.foot_x + CONTACT.sole_centre)) for s in before) < 0.02
    recovered, why = RecoveryCriteria().assess_states(states, end / 1e9, CONTACT.sole_centre, TEMPLATE.mass)
    assert recovered, why


def test_every_answered_state_is_reported_recorded_and_counted(run):
    _, recorded, log = run
    reports = {stamp_ns(r): r for r in recorded[topics.ANCHOR]}
    torques = [stamp_ns(m) for m in recorded[topics.JOINT_TORQUE]]
    assert len(reports) == len(recorded[topics.ANCHOR])             # one report per state
    assert set(reports) == set(torques)                              # for every answered state
    # Every state the sim stepped from was answered (its last state ends the run unanswered).
    states = sorted({stamp_ns(m) for m in recorded[topics.JOINT_STATES]})
    assert set(states[:-1]) == set(torques) and len(torques) == round(DURATION * 1e9 / PERIOD_NS)
    for r in reports.values():
        assert r.stage in STAGES
        assert r.certified == ((r.exact and r.stage != 'released') or r.stage == 'decay')
        assert r.exact <= (r.stage in ('exact', 'template', 'decay', 'released'))
        assert not r.template_changed and r.u_lip_used == r.u_lip_plan   # the graph moves no template
        if r.exact:
            assert list(r.u_task) == pytest.approx(list(r.u_task_interface), abs=1e-6)
    # The wbc's diagnostics count the stages of what it answered up to their stamp.
    last = [a for a in recorded[topics.DIAGNOSTICS] if any(s.name == 'wbc' for s in a.status)][-1]
    values = latest_statuses([last])['wbc']
    upto = ns_from_stamp(last.header.stamp)
    for stage in STAGES:
        expected = sum(r.stage == stage for t, r in reports.items() if t <= upto)
        assert int(values[f'anchor_{stage}']) == expected, (stage, values)
    assert int(values['answered']) == sum(1 for t in reports if t <= upto)
    assert "'anchor_exact': " in log and "'uncertified_steps': " in log      # the end-of-run summaries


def test_each_uncertified_step_restarts_the_bound_with_reason_contact(run, realisation):
    _, recorded, _ = run
    start, end = push_span(recorded)
    certificates = {stamp_ns(c): c for c in recorded[topics.CERTIFICATE]}
    not_exact = [stamp_ns(r) for r in recorded[topics.ANCHOR] if not r.exact and stamp_ns(r) >= end]
    assert len(not_exact) > 10, 'the push did not send the anchor out of its exact stage'
    uncertified = sorted(stamp_ns(r) for r in recorded[topics.ANCHOR] if not r.certified)
    after_push = [t for t in uncertified if t >= end]
    if realisation == 'interface':
        assert after_push == sorted(not_exact)      # without the decay stage, not exact is not certified
    assert all(t > start for t in uncertified)         # standing still, every answer was certified
    for t in after_push:
        following = certificates.get(t + PERIOD_NS)
        if following is None:
            continue                                   # the run ended on this step
        # The certificate of the state the uncertified step led to starts a new bound there.
        assert ns_from_stamp(following.bound_start) == t + PERIOD_NS, t
        assert following.restart_reason == 'contact', (t, following.restart_reason)


def test_the_certificate_on_the_recorded_run(run, realisation):
    bag, recorded, _ = run
    figures = check_bag(bag)
    print(json.dumps(figures, indent=1))
    assert figures['certificates'] == len(recorded[topics.CERTIFICATE]) == round(DURATION * 1e9 / PERIOD_NS)
    assert figures['error_le_v_everywhere']
    assert figures['longest_stretch_s'] >= PUSH_AT - 0.01
    if realisation == 'interface':
        assert figures['stretches_checked'] > 5     # restarts after the push, each checked
    else:
        # Every step certified: one bound before the push and one from its end to the run's.
        assert figures['stretches_checked'] >= 2
        assert figures['longest_stretch_s'] >= DURATION - PUSH_AT - PUSH_S - 0.01
    # The bound decays as certified wherever the foot stayed flat on the ground: its only
    # violations come within 20 ms of a lost contact or a CoP on the sole's edge (the model's
    # foot is fixed). The unconstrained anchor's bound, which stands over the steps it does not
    # realise, breaks with the foot flat too.
    assert figures['decay_violations_with_foot_flat'] == 0, figures
    assert figures['decay_violations_with_foot_still'] <= figures['decay_violations_with_foot_flat']
    anchor = figures['anchor']
    assert anchor['answered_states'] == anchor['reports'] == figures['certificates']
    if realisation == 'interface':
        assert 0.5 < anchor['exact_share'] < 1.0
        assert anchor['certified_share'] == anchor['exact_share']
    else:
        # The decay stage trades u_task against the posture task where V's decay leaves room:
        # it keeps the certificate without realising the interface exactly.
        assert anchor['exact_share'] < anchor['certified_share'] and anchor['certified_share'] > 0.9


def test_plot_reads_the_bag_with_the_anchor_reports(run, tmp_path):
    bag, recorded, _ = run
    done = subprocess.run([sys.executable, str(ROOT / 'scripts' / 'plot.py'), str(bag), '-o', str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert 'Traceback' not in done.stderr
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['message_counts'][topics.ANCHOR] == len(recorded[topics.ANCHOR])
    assert set(summary['figures']) == {'certificate', 'com_cop', 'momentum', 'torques', 'anchor'}
    stages = summary['anchor']['stages']
    assert sum(stages.values()) == len(recorded[topics.ANCHOR])
    assert 0 < summary['anchor']['certified_percent'] <= 100
    assert summary['anchor']['exact_percent'] <= summary['anchor']['certified_percent']


RELEASED_IMPULSE = 4.5  # N*s on the top of the trunk: the capture point leaves the sole for a while


@pytest.fixture(scope='module')
def released_run(module_graphs):
    """A push beyond the capture point with wbc.anchor_release: capture_point and the softer
    design (the preset contact_consistent_release, as a user names it), recorded: the messages of
    the bag by topic."""
    return record_pushed_run(module_graphs, 'released', [], RELEASED_IMPULSE,
                             options=('--preset', 'contact_consistent_release'))[1]


def test_a_push_beyond_the_capture_point_is_released_uncertified_and_recovered(released_run):
    states = released_run[topics.ROBOT_STATE]
    start, end = push_span(released_run)
    reports = released_run[topics.ANCHOR]
    released = sorted(stamp_ns(r) for r in reports if r.stage == 'released')
    assert released, 'no step was released'
    assert released[0] > start                         # standing still, nothing was released
    assert not any(r.certified for r in reports if r.stage == 'released')
    certificates = {stamp_ns(c): c for c in released_run[topics.CERTIFICATE]}
    for t in released:
        following = certificates.get(t + PERIOD_NS)
        if following is not None:
            assert ns_from_stamp(following.bound_start) == t + PERIOD_NS, t
            assert following.restart_reason == 'contact', (t, following.restart_reason)
    # Once the capture point is back over the sole the anchor's other stages answer again.
    assert any(r.stage != 'released' and stamp_ns(r) > released[-1] for r in reports)
    recovered, why = RecoveryCriteria().assess_states(states, end / 1e9, CONTACT.sole_centre, TEMPLATE.mass)
    assert recovered, why


@pytest.mark.parametrize('parameter', ['anchor_max_template_change', 'anchor_flywheel_torque_limit'])
def test_a_template_change_is_refused_in_the_graph(graph_factory, parameter):
    graph, _ = graph_factory('--only', 'wbc', '--set', ANCHOR, '--set', f'wbc.{parameter}=0.1')
    assert graph.wait(60) == 2
    log = graph.log()
    assert f'wbc.{parameter}=0.1' in log and 'single-process loop' in log, log[-2000:]
    assert 'Traceback' not in log


@pytest.mark.parametrize('setting, why', [
    ('wbc.anchor_release=sometimes', ("unknown release 'sometimes'", 'capture_point')),
    ('wbc.anchor_compromise_weights=[1.0,-1.0,1.0]',
     ('compromise_weights must be 3 finite positive numbers', '-1.0')),
])
def test_a_bad_anchor_choice_is_refused(graph_factory, setting, why):
    # The message says what was wrong and, for a choice, what the choices are.
    graph, _ = graph_factory('--only', 'wbc', '--set', ANCHOR, '--set', setting)
    assert graph.wait(60) == 2
    log = graph.log()
    assert all(part in log for part in why), log[-2000:]
    assert 'Traceback' not in log


def test_check_certificate_refuses_what_is_not_a_bag_and_a_set_without_a_run(tmp_path):
    script = str(ROOT / 'scripts' / 'check_certificate.py')
    not_a_bag = tmp_path / 'x.mcap'
    not_a_bag.write_text('hello')
    done = subprocess.run([sys.executable, script, str(not_a_bag)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and 'not a readable bag' in done.stderr, done.stderr
    done = subprocess.run([sys.executable, script, str(not_a_bag), '--set', ANCHOR],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and '--set and --preset need --record' in done.stderr, done.stderr
    done = subprocess.run([sys.executable, script, '--record', str(tmp_path / 'run'), '--set', 'wbc.anchr=x'],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "wbc has no parameter 'anchr'" in done.stderr, done.stderr
    done = subprocess.run([sys.executable, script, '--record', str(tmp_path / 'run'), '--preset', 'soft'],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "unknown preset 'soft'" in done.stderr, done.stderr
    assert not (tmp_path / 'run').exists()
