"""scripts/push_sweep.py --random as a user runs it: two seeded pushes on a real graph and in one
process, with complete and consistent outputs; a graph that dies is an error with its log."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from asim_experiments.random_pushes import sample_pushes, wilson_interval
from asim_description.robot import link_length
from asim_experiments.harness import ROOT

SWEEP = ROOT / 'scripts' / 'push_sweep.py'
COMPARE = ROOT / 'scripts' / 'compare_random_pushes.py'
RESULTS = ROOT / 'results' / 'random_pushes'
PUSH_FIELDS = {'index', 'body', 'point', 'direction', 'duration', 'impulse', 'force', 'height', 'frameworks'}
OUTCOME_FIELDS = {'fell', 'max_tilt_deg', 'recovered', 'why'}


def random_run(tmp_path: Path, *args: str, timeout: float):
    out = tmp_path / 'out'
    return out, subprocess.run([sys.executable, str(SWEEP), '--random', '2', '--seed', '5', '--out', str(out), *args],
                               capture_output=True, text=True, timeout=timeout)


def check_outputs(out: Path, frameworks: list[str], single_process: bool, overrides: list[str]) -> dict:
    result = json.loads((out / 'random_pushes.json').read_text())
    settings = result['settings']
    assert (settings['seed'], settings['pushes'], settings['single_process']) == (5, 2, single_process)
    assert settings['overrides'] == overrides and settings['frameworks'] == frameworks
    assert settings['impulse_range'] == [1.0, 6.0] and settings['duration_range'] == [0.05, 0.2]
    assert settings['max_tilt_deg'] == 0.5 and settings['fall_threshold_deg'] == 5.0
    # The pushes are the seed's.
    lengths = {b: link_length(b) for b in settings['bodies']}
    expected = sample_pushes(2, 5, lengths, 0.001)
    assert len(result['pushes']) == 2
    for i, (push, drawn) in enumerate(zip(result['pushes'], expected)):
        assert PUSH_FIELDS <= set(push) and push['index'] == i
        assert {k: push[k] for k in drawn} == drawn
        assert push['force'] * push['duration'] == pytest.approx(push['impulse'] * (1 if push['direction'] == '+x' else -1))
        assert set(push['frameworks']) == set(frameworks)
        for outcome in push['frameworks'].values():
            assert OUTCOME_FIELDS <= set(outcome)
            flat, threshold = outcome['recovered']['flat_sole'], outcome['recovered']['fall_threshold']
            # One trial, two verdicts: the flat sole is the stricter one, and it says why.
            assert not flat or threshold
            assert flat == (threshold and outcome['max_tilt_deg'] <= 0.5)
            assert not (outcome['fell'] and threshold)
            if threshold and not flat:
                assert 'sole tilted' in outcome['why']['flat_sole']
    # The counts, their intervals and the table agree with the trials.
    table = (out / 'random_pushes.md').read_text()
    for fw in frameworks:
        for criterion in ('fall_threshold', 'flat_sole'):
            s = result['summary'][fw][criterion]
            k = sum(p['frameworks'][fw]['recovered'][criterion] for p in result['pushes'])
            assert (s['recovered'], s['pushes']) == (k, 2)
            assert s['ci95'] == pytest.approx(list(wilson_interval(k, 2)))
        for line in (f'| {fw} | fall threshold (sole tilt < 5°) | {result["summary"][fw]["fall_threshold"]["recovered"]}/2 |',
                     f'| {fw} | sole flat (tilt ≤ 0.5°) | {result["summary"][fw]["flat_sole"]["recovered"]}/2 |'):
            assert line in table, table
    assert (out / 'random_pushes.png').stat().st_size > 10_000
    return result


def test_two_random_pushes_on_a_graph(tmp_path):
    out, run = random_run(tmp_path, '--frameworks', 'standard', timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    check_outputs(out, ['standard'], False, [])
    assert 'the lockstep graph' in (out / 'random_pushes.md').read_text()


def test_two_random_pushes_in_one_process_for_both_frameworks(tmp_path):
    out, run = random_run(tmp_path, '--single-process', '--set', 'wbc.posture_kp=50', timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    check_outputs(out, ['proposed', 'standard'], True, ['wbc.posture_kp=50'])
    table = (out / 'random_pushes.md').read_text()
    assert 'single-process trials' in table and '`wbc.posture_kp=50`' in table


def test_a_graph_that_dies_is_an_error_with_its_log(tmp_path):
    # The mpc refuses a horizon of no steps and stops: the benchmark says so with the graph's
    # log instead of waiting for states that never come.
    out, run = random_run(tmp_path, '--frameworks', 'standard', '--set', 'mpc.horizon_steps=0', timeout=600)
    assert run.returncode != 0, run.stdout + run.stderr
    assert 'the standard graph' in run.stderr and 'horizon_steps' in run.stderr, run.stderr[-3000:]
    assert not (out / 'random_pushes.json').exists()


@pytest.mark.parametrize('option', [['--body', 'link3'], ['--resolution', '0.5'], ['--impulse-range', '3', '2'],
                                    ['--duration-range', '0', '0.1']])
def test_options_that_do_not_fit_random_pushes_are_refused(tmp_path, option):
    out, run = random_run(tmp_path, *option, timeout=120)
    assert run.returncode == 2 and option[0] in run.stderr, run.stdout + run.stderr
    assert not out.exists()


def test_random_push_options_without_random_are_refused(tmp_path):
    run = subprocess.run([sys.executable, str(SWEEP), '--seed', '3', '--out', str(tmp_path / 'out')],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and '--seed' in run.stderr, run.stdout + run.stderr


def test_the_committed_random_pushes_compare_as_the_readme_says(tmp_path):
    # The README's p-values: the contact-consistent anchor against the standard framework on the
    # 3-6 N*s pushes of seed 1 (the two frameworks' results in two folders of the same pushes).
    out = tmp_path / 'c.json'
    run = subprocess.run([sys.executable, str(COMPARE), str(RESULTS / 'impulses_3_6_release_lz_price/random_pushes.json'),
                          str(RESULTS / 'impulses_3_6/random_pushes.json'), '--json', str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert '| flat_sole | 68 | 41 | 28 | 1 | 1.1e-07 |' in run.stdout, run.stdout
    criteria = json.loads(out.read_text())['criteria']
    assert (criteria['fall_threshold']['only_a'], criteria['fall_threshold']['only_b']) == (5, 0)
    # Results of other pushes (another seed) are refused, and nothing is written.
    other = tmp_path / 'other.json'
    run = subprocess.run([sys.executable, str(COMPARE), str(RESULTS / 'impulses_3_6/random_pushes.json'),
                          str(RESULTS / 'impulses_3_6_release_seed2/random_pushes.json'), '--json', str(other)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and 'do not hold the same pushes' in run.stderr and not other.exists()
