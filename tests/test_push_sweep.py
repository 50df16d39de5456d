"""scripts/push_sweep.py as a user runs it: the graph sweep on a short case, the single-process
sweep to a bracketed limit, and the outputs the issue names (JSON fields, table, plot)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from asim_experiments.harness import ROOT
from asim_ros.config import preset_overrides

SWEEP = ROOT / 'scripts' / 'push_sweep.py'
FIELDS = {'body', 'point', 'direction', 'duration', 'proposed_max_impulse', 'standard_max_impulse',
          'j_lip', 'j_lip_at_point', 'resolution', 'max_foot_tilt_deg'}


def sweep(tmp_path: Path, *args: str, timeout: float) -> dict:
    out = tmp_path / 'out'
    run = subprocess.run([sys.executable, str(SWEEP), '--body', 'link3', '--point', '0', '0', '1.0',
                          '--directions', '+x', '--out', str(out), *args],
                         capture_output=True, text=True, timeout=timeout)
    assert run.returncode == 0, run.stdout + run.stderr
    assert (out / 'push_sweep.md').read_text().startswith('| body |')
    assert (out / 'push_sweep.png').stat().st_size > 10_000
    result = json.loads((out / 'push_sweep.json').read_text())
    assert len(result['cases']) == 1 and FIELDS <= set(result['cases'][0])
    case = result['cases'][0]
    assert result['settings'] == {'single_process': '--single-process' in args,
                                  'mode': 'realtime' if 'realtime' in args else 'lockstep',
                                  'overrides': [o for i, a in enumerate(args) if a in ('--set', '--preset')
                                                for o in (preset_overrides(args[i + 1]) if a == '--preset'
                                                          else [args[i + 1]])]}
    # The top of link3 (2.25 m at the nominal posture) is above the CoM (1.93 m).
    assert 0.8 * case['j_lip'] < case['j_lip_at_point'] < case['j_lip']
    return case


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_graph_sweep_of_one_trial(tmp_path, mode):
    # 2 N*s is recovered and the next probe (4) is above --max-impulse: one trial on a real graph.
    case = sweep(tmp_path, '--frameworks', 'standard', '--max-impulse', '3', '--mode', mode, timeout=600)
    if mode == 'realtime':
        assert 'Realtime trials' in (tmp_path / 'out' / 'push_sweep.md').read_text()
    assert case['standard_max_impulse'] == 2.0
    assert case['standard_trials'] == [[2.0, True]]
    assert case['proposed_max_impulse'] is None


def test_an_unknown_body_is_refused_before_any_trial(tmp_path):
    run = subprocess.run([sys.executable, str(SWEEP), '--body', 'tail', '--single-process',
                          '--out', str(tmp_path / 'out')], capture_output=True, text=True, timeout=300)
    assert run.returncode == 2 and 'tail' in run.stderr, run.stdout + run.stderr
    assert not (tmp_path / 'out').exists()


def test_realtime_is_refused_where_there_is_no_wall_clock(tmp_path):
    for extra in (['--single-process'], ['--random', '3']):
        run = subprocess.run([sys.executable, str(SWEEP), '--mode', 'realtime', *extra,
                              '--out', str(tmp_path / 'out')], capture_output=True, text=True, timeout=300)
        assert run.returncode == 2 and '--mode' in run.stderr, run.stdout + run.stderr
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('override, says', [
    (['--set', 'mpc.cwc_margin=0.1'], "no parameter 'cwc_margin'"),
    (['--preset', 'soft'], "unknown preset 'soft'"),
])
def test_a_misspelt_override_or_preset_is_refused_before_any_trial(tmp_path, override, says):
    # Neither the nodes nor the single-process loop would notice a misspelt parameter: the sweep
    # would measure the defaults under the name of the change.
    for mode in ([], ['--single-process']):
        run = subprocess.run([sys.executable, str(SWEEP), *mode, *override,
                              '--out', str(tmp_path / 'out')], capture_output=True, text=True, timeout=300)
        assert run.returncode == 2 and says in run.stderr, run.stdout + run.stderr
    assert not (tmp_path / 'out').exists()


def test_the_outputs_say_how_the_trials_ran(tmp_path):
    # A preset is recorded as the overrides it stands for, in order among the --set ones.
    sweep(tmp_path, '--single-process', '--frameworks', 'standard', '--max-impulse', '3',
          '--preset', 'contact_consistent', '--set', 'wbc.posture_kp=50', timeout=300)
    table = (tmp_path / 'out' / 'push_sweep.md').read_text()
    assert 'Single-process trials' in table and '`wbc.anchor=contact_consistent`, `wbc.posture_kp=50`' in table


def test_single_process_sweep_brackets_the_limit(tmp_path):
    case = sweep(tmp_path, '--single-process', '--resolution', '0.5', timeout=600)
    for framework in ('proposed', 'standard'):
        trials = case[f'{framework}_trials']
        best = case[f'{framework}_max_impulse']
        # Bracketed: a recovered trial at the answer, a failed one within the resolution above it.
        assert [best, True] in trials, trials
        assert any(not ok and best < j <= best + 0.5 for j, ok in trials), trials
        assert 2.0 <= best < 8.0


def test_a_flat_sole_criterion_counts_rocking_on_the_toe_as_a_failure(tmp_path):
    # The proposed framework recovers 5 N*s on link3 only by rocking on its toe (2-4 deg);
    # with the sole held to 0.5 deg its limit lies below 4 N*s (3.69 at 0.1 N*s resolution).
    case = sweep(tmp_path, '--single-process', '--frameworks', 'proposed', '--resolution', '0.5',
                 '--max-tilt', '0.5', timeout=600)
    assert case['max_foot_tilt_deg'] == 0.5
    assert 2.0 <= case['proposed_max_impulse'] < 4.0
    assert [4.0, False] in case['proposed_trials']


@pytest.mark.parametrize('preset, folder', [
    ('contact_consistent', 'contact_consistent_graph'),
    ('contact_consistent_soft_hip', 'contact_consistent_soft_hip'),
    ('contact_consistent_release', 'contact_consistent_release'),
    ('contact_consistent_release_lz_price', 'contact_consistent_release_lz_price'),
])
def test_each_preset_is_what_its_committed_sweeps_ran(preset, folder):
    # `--preset NAME` reproduces the committed figures it is named after (README), flat sole too.
    sweeps = sorted((ROOT / 'results' / folder).glob('**/push_sweep.json'))
    assert sweeps
    for sweep_json in sweeps:
        assert json.loads(sweep_json.read_text())['settings']['overrides'] == preset_overrides(preset), sweep_json
