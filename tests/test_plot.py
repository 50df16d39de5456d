"""scripts/plot.py on bags built here with known contents: figures, summary.json, a bag cut
short, a bag without the certificate topic, one with the contact-consistent anchor's reports,
and a file that is not a bag."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from asim_msgs.msg import AnchorReport, Certificate, JointTorque, MomentumRate, PushEvent, RobotState

from asim_bag import bag
from asim_ros.config import yaml_parameters
from asim_experiments.harness import ROOT

PLOT = ROOT / 'scripts' / 'plot.py'
FIGURES = ['certificate.png', 'com_cop.png', 'momentum.png', 'torques.png']

T0 = 1_700_000_000_000_000_000      # ns, log time of sim time 0
N = 200                             # control steps of the run
DT = 0.01                           # s between steps (sim time)
JOINTS = ['joint1', 'joint2', 'joint3', 'joint4']

# Known values the summary must report
MIN_MARGIN_STEP, MIN_MARGIN = 130, 0.0421          # smallest margin while in contact
NO_CONTACT = range(60, 66)                          # steps off the ground, margin -0.9 (ignored)
MAX_ERROR_STEP, MAX_ERROR = 52, 0.0789
FAILS = set(range(50, 60))                          # certificates with holds = false
FALL_STEP, FALL_REASON = 180, 'foot tilted 6.2 deg (limit 5.0)'
PUSHES = [   # body, start (s), duration (s), force x, force z
    ('link3', 0.5, 0.1, 40.0, 0.0),
    ('link2', 1.2, 0.05, -30.0, 4.0),
]
TOPICS = {
    '/asim/robot_state': 'asim_msgs/msg/RobotState',
    '/asim/certificate': 'asim_msgs/msg/Certificate',
    '/asim/momentum_rate': 'asim_msgs/msg/MomentumRate',
    '/asim/joint_torque': 'asim_msgs/msg/JointTorque',
    '/asim/push_event': 'asim_msgs/msg/PushEvent',
}


def _stamp(stamp, t: float) -> None:
    ns = round(t * 1e9)
    stamp.sec, stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


def robot_state(k: int) -> RobotState:
    t = k * DT
    m = RobotState()
    _stamp(m.header.stamp, t)
    m.header.frame_id = 'world'
    m.foot_x = 0.001 * k                       # the foot slides a little
    m.com_x = m.foot_x + 0.05 * math.sin(2 * math.pi * t)
    m.com_z = 0.9
    m.k = 0.3 * math.cos(2 * math.pi * t)
    m.in_contact = k not in NO_CONTACT
    m.cop_x = m.foot_x + 0.2 * math.sin(3 * t) if m.in_contact else math.nan
    m.cop_margin = 0.5 - abs(m.cop_x - m.foot_x) if m.in_contact else -0.9
    if k == MIN_MARGIN_STEP:
        m.cop_margin = MIN_MARGIN
    m.fallen = k >= FALL_STEP
    m.fallen_reason = FALL_REASON if m.fallen else ''
    return m


def certificate(k: int) -> Certificate:
    t = k * DT
    m = Certificate()
    _stamp(m.header.stamp, t)
    t0, reason = (0.5, 'push') if t >= 0.5 else (0.0, 'start')
    _stamp(m.bound_start, t0)
    m.restart_reason = reason
    m.lambda_rate = 2.0
    m.bound = 0.08 * math.exp(-2.0 * (t - t0))
    m.v = 0.5 * m.bound
    m.error = 0.4 * m.bound if k != MAX_ERROR_STEP else MAX_ERROR
    m.holds = k not in FAILS
    return m


def momentum_rate(k: int) -> MomentumRate:
    m = MomentumRate()
    _stamp(m.header.stamp, k * DT)
    m.x_lip = [0.001 * k + 0.04 * math.sin(2 * math.pi * k * DT), 0.9, 0.0, 0.0, 0.0]
    m.x_task = [0.0, 0.9, 0.0, 0.0, 0.0]
    return m


def joint_torque(k: int) -> JointTorque:
    m = JointTorque()
    _stamp(m.header.stamp, k * DT)
    m.name = list(JOINTS)
    m.effort = [(i + 1) * 5.0 * math.sin(2 * math.pi * k * DT + i) for i in range(len(JOINTS))]
    return m


def push_event(body, start, duration, fx, fz) -> PushEvent:
    m = PushEvent()
    _stamp(m.header.stamp, start)
    m.body = body
    m.force.x, m.force.z = fx, fz
    m.point.x = 0.05
    _stamp(m.start, start)
    m.duration = duration
    m.impulse.x, m.impulse.z = fx * duration, fz * duration
    return m


# The contact-consistent anchor's reports (a bag of its own): known stages and extremes
RELAXED = set(range(50, 60))                        # neither exact nor certified
RELEASED = set(range(100, 105))                     # released: not certified
MIN_CWC_STEP, MIN_CWC = 102, -0.75                  # the realised rate leaves the cone (rocking)
MAX_UNREALISED_STEP, MAX_UNREALISED = 55, 12.0      # N of u_task not realised
ANCHOR_TOPIC = {'/asim/anchor': 'asim_msgs/msg/AnchorReport'}


def anchor_report(k: int) -> AnchorReport:
    m = AnchorReport()
    _stamp(m.header.stamp, k * DT)
    m.header.frame_id = 'foot'
    m.stage = 'relaxed' if k in RELAXED else 'released' if k in RELEASED else 'decay' if k % 4 else 'exact'
    m.exact = m.stage == 'exact'
    m.certified = m.stage in ('exact', 'decay')
    m.u_task_interface = [0.1, -2.0, 0.5]
    unrealised = (MAX_UNREALISED if k == MAX_UNREALISED_STEP else 3.0 if k in RELAXED
                  else 0.0 if m.exact else 0.2)
    m.u_task = [0.1, -2.0 + unrealised, 0.5]        # the difference lies along l_x_dot
    m.cwc_margin = MIN_CWC if k == MIN_CWC_STEP else 1.0 + 0.5 * math.sin(k * DT)
    m.u_lip_plan = m.u_lip_used = 0.02
    return m


def write_bag(path: Path, topics=TOPICS, flush_every=None, **replaced) -> dict:
    """The run above, interleaved per step as the recorder would see it; returns the counts.
    `replaced`: another maker for a topic, by its last name (certificate=..., momentum_rate=...)."""
    counts = {t: 0 for t in topics}
    makers = {'/asim/robot_state': robot_state, '/asim/certificate': certificate,
              '/asim/momentum_rate': momentum_rate, '/asim/joint_torque': joint_torque,
              '/asim/anchor': anchor_report}
    makers.update({topic: replaced[topic.rsplit('/', 1)[1]] for topic in makers
                   if topic.rsplit('/', 1)[1] in replaced})
    pushes = {round(start / DT): (body, start, d, fx, fz) for body, start, d, fx, fz in PUSHES}
    with bag.BagWriter(path, **bag.writer_arguments(yaml_parameters('recorder')),
                       custom_data={'framework': 'proposed'}) as w:
        cids = {t: w.add_topic(t, ty, [bag.qos_profile(depth=100)]) for t, ty in topics.items()}
        for k in range(N):
            log = T0 + round(k * DT * 1e9)
            for i, (topic, make) in enumerate(makers.items()):
                if topic in cids:
                    w.write(cids[topic], bag.cdr(make(k)), log_time=log + 1000 * i, sequence=k + 1)
                    counts[topic] += 1
            if k in pushes and '/asim/push_event' in cids:
                w.write(cids['/asim/push_event'], bag.cdr(push_event(*pushes[k])), log_time=log + 9000)
                counts['/asim/push_event'] += 1
            if flush_every and (k + 1) % flush_every == 0:
                w.flush()
    return counts


def run_plot(*args, timeout=180):
    return subprocess.run([sys.executable, str(PLOT), *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


def assert_good_png(path: Path):
    import matplotlib.image as mpimg
    assert path.is_file(), path
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', path
    assert path.stat().st_size > 20_000, path         # a real figure, not an empty canvas
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] >= 300 and img.shape[1] >= 600, (path, img.shape)
    rgb = img[..., :3]
    # many distinct colours: lines, shading, text (an empty axes box has a handful)
    colours = np.unique((rgb.reshape(-1, 3) * 255).astype(np.uint8), axis=0)
    assert len(colours) > 50, (path, len(colours))
    assert float(rgb.std()) > 0.05, path


@pytest.fixture(scope='module')
def full_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp('plot')
    path = d / 'run.mcap'
    counts = write_bag(path, flush_every=20)
    return path, counts


def test_help():
    r = run_plot('--help', timeout=60)
    assert r.returncode == 0, r.stderr
    assert 'BAG' in r.stdout and 'summary.json' in r.stdout


def test_figures_and_summary(full_bag, tmp_path):
    path, counts = full_bag
    out = tmp_path / 'out'
    r = run_plot(path, '-o', out)
    assert r.returncode == 0, r.stderr
    assert 'Traceback' not in r.stderr
    for name in FIGURES:
        assert_good_png(out / name)
    s = json.loads((out / 'summary.json').read_text())
    assert s['truncated'] is False and s['truncation'] is None
    assert s['framework'] == 'proposed'
    assert s['max_error'] == MAX_ERROR
    assert s['max_error_at_s'] == pytest.approx(MAX_ERROR_STEP * DT)
    assert s['certificate_messages'] == N
    assert s['certificate_compliance_percent'] == pytest.approx(100.0 * (N - len(FAILS)) / N)
    restarts = s['bound_restarts']
    assert restarts['count'] == 2 and restarts['by_reason'] == {'start': 1, 'push': 1}
    assert [(x['start'], x['reason']) for x in restarts['first_spans']] == [(0.0, 'start'), (0.5, 'push')]
    assert restarts['longest_certified']['from_s'] == pytest.approx(0.5)
    assert s['min_cop_margin'] == MIN_MARGIN
    assert s['min_cop_margin_at_s'] == pytest.approx(MIN_MARGIN_STEP * DT)
    assert len(s['pushes']) == len(PUSHES)
    for got, (body, start, duration, fx, fz) in zip(s['pushes'], PUSHES):
        assert got['body'] == body
        assert got['start'] == pytest.approx(start, abs=1e-9)
        assert got['duration'] == duration
        assert got['impulse'] == {'x': pytest.approx(fx * duration), 'y': 0.0,
                                  'z': pytest.approx(fz * duration)}
    assert s['fallen'] is True and s['fallen_reason'] == FALL_REASON
    assert s['fallen_at_s'] == pytest.approx(FALL_STEP * DT)
    assert s['anchor'] is None                  # no /asim/anchor: the unconstrained anchor's run
    assert s['message_counts'] == counts
    assert s['message_count'] == sum(counts.values())
    assert s['duration_s'] == pytest.approx((N - 1) * DT, abs=1e-4)
    assert s['sim_duration_s'] == pytest.approx((N - 1) * DT)
    assert s['figures'] == {'certificate': 'certificate.png', 'com_cop': 'com_cop.png',
                            'momentum': 'momentum.png', 'torques': 'torques.png'}
    assert set(s['skipped']) == {'anchor'} and 'contact-consistent anchor' in s['skipped']['anchor']
    assert not (out / 'anchor.png').exists()


def test_anchor_reports_give_their_figure_and_figures(tmp_path):
    path = tmp_path / 'contact_consistent.mcap'
    counts = write_bag(path, topics={**TOPICS, **ANCHOR_TOPIC})
    out = tmp_path / 'out'
    r = run_plot(path, '-o', out)
    assert r.returncode == 0, r.stderr
    assert 'Traceback' not in r.stderr
    assert_good_png(out / 'anchor.png')
    s = json.loads((out / 'summary.json').read_text())
    assert s['figures']['anchor'] == 'anchor.png' and s['skipped'] == {}
    assert s['message_counts']['/asim/anchor'] == counts['/asim/anchor'] == N
    anchor = s['anchor']
    exact = sum(1 for k in range(N) if k % 4 == 0 and k not in RELAXED | RELEASED)
    assert anchor['stages'] == {'exact': exact, 'decay': N - exact - len(RELAXED) - len(RELEASED),
                                'relaxed': len(RELAXED), 'released': len(RELEASED)}
    assert anchor['exact_percent'] == pytest.approx(100.0 * exact / N)
    assert anchor['certified_percent'] == pytest.approx(100.0 * (N - len(RELAXED) - len(RELEASED)) / N)
    assert anchor['min_cwc_margin'] == MIN_CWC
    assert anchor['min_cwc_margin_at_s'] == pytest.approx(MIN_CWC_STEP * DT)
    assert anchor['max_unrealised'] == pytest.approx(MAX_UNREALISED)
    assert anchor['max_unrealised_at_s'] == pytest.approx(MAX_UNREALISED_STEP * DT)


def test_default_output_dir_is_next_to_the_bag(tmp_path):
    path = tmp_path / 'short.mcap'
    write_bag(path)
    r = run_plot(path)
    assert r.returncode == 0, r.stderr
    out = tmp_path / 'short_plots'
    assert (out / 'summary.json').is_file()
    assert all((out / name).is_file() for name in FIGURES)


def test_missing_certificate_topic_is_skipped_with_a_note(tmp_path):
    path = tmp_path / 'standard.mcap'
    topics = {t: ty for t, ty in TOPICS.items() if t != '/asim/certificate'}
    counts = write_bag(path, topics=topics)
    out = tmp_path / 'out'
    r = run_plot(path, '-o', out)
    assert r.returncode == 0, r.stderr
    assert 'Traceback' not in r.stderr
    assert not (out / 'certificate.png').exists()
    for name in FIGURES[1:]:
        assert_good_png(out / name)
    s = json.loads((out / 'summary.json').read_text())
    assert '/asim/certificate' in s['skipped']['certificate']
    assert 'certificate' not in s['figures']
    assert s['max_error'] is None and s['certificate_compliance_percent'] is None
    assert s['min_cop_margin'] == MIN_MARGIN and s['fallen'] is True
    assert s['message_counts'] == counts


def test_truncated_bag_is_plotted_as_far_as_readable(full_bag, tmp_path):
    path, counts = full_bag
    cut = tmp_path / 'cut.mcap'
    data = path.read_bytes()
    cut.write_bytes(data[:len(data) // 2])      # the recorder killed half way
    out = tmp_path / 'out'
    r = run_plot(cut, '-o', out)
    assert r.returncode == 0, r.stderr
    assert 'Traceback' not in r.stderr
    assert 'bag truncated:' in r.stderr and 'cut.mcap' in r.stderr
    for name in FIGURES:
        assert_good_png(out / name)
    s = json.loads((out / 'summary.json').read_text())
    assert s['truncated'] is True and 'cut.mcap' in s['truncation']
    got = s['message_counts']
    assert set(got) <= set(counts)
    n_state = got['/asim/robot_state']
    assert 0 < n_state < N
    assert sum(got.values()) < sum(counts.values())
    # what was read is the start of the run: the summary covers exactly that part
    assert s['sim_duration_s'] == pytest.approx((n_state - 1) * DT)
    assert s['certificate_messages'] == got['/asim/certificate']
    assert s['pushes'][0]['body'] == 'link3'


def test_not_a_bag(tmp_path):
    for name, content in [('notes.mcap', b'this is not a bag\n' * 100),
                          ('image.png', b'\x89PNG\r\n\x1a\n' + bytes(range(256)) * 4)]:
        path = tmp_path / name
        path.write_bytes(content)
        r = run_plot(path, '-o', tmp_path / 'out')
        assert r.returncode == 2, (name, r.returncode, r.stderr)
        assert 'Traceback' not in r.stderr
        assert 'not a readable bag' in r.stderr and name in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    r = run_plot(tmp_path / 'missing.mcap')
    assert r.returncode == 2 and 'Traceback' not in r.stderr
    assert 'no such file' in r.stderr


def restarting_certificate(k: int) -> Certificate:
    """From 0.2 s on the bound restarts every step ('contact'), as after a fall."""
    m = certificate(k)
    if k * DT >= 0.2:
        _stamp(m.bound_start, k * DT)
        m.restart_reason = 'contact'
    return m


def diverging_template(k: int) -> MomentumRate:
    """The template runs away once the robot lies on the ground."""
    m = momentum_rate(k)
    if k > FALL_STEP:
        m.x_lip[0] = -3.0e8 * (k - FALL_STEP)
    return m


def test_a_fallen_run_with_a_restart_every_step_stays_readable(tmp_path):
    path = tmp_path / 'fell.mcap'
    write_bag(path, certificate=restarting_certificate, momentum_rate=diverging_template)
    out = tmp_path / 'out'
    r = run_plot(path, '-o', out)
    assert r.returncode == 0, r.stderr
    for name in FIGURES:
        assert_good_png(out / name)
    summary_file = out / 'summary.json'
    s = json.loads(summary_file.read_text())
    restarts = s['bound_restarts']
    assert restarts['count'] > N // 2 and restarts['by_reason']['contact'] == restarts['count'] - 1
    assert restarts['spans'] == 2 and len(restarts['first_spans']) == 2     # start, then one span
    assert restarts['first_spans'][1]['start'] == pytest.approx(0.2)
    assert restarts['longest_certified'] == {'from_s': 0.0, 'duration_s': pytest.approx(0.2)}
    assert summary_file.stat().st_size < 20_000
    assert s['figures_end_s'] == pytest.approx(FALL_STEP * DT + 0.5)
