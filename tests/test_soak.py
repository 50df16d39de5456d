"""scripts/soak.sh as a user runs it: a short realtime soak reports its figures and a complete bag,
and leaves no temporary file behind (neither its own nor run.sh's); a failed run keeps its
folder and says where."""
from __future__ import annotations

import json
import os
import subprocess
from types import SimpleNamespace

from asim_experiments import soak
from asim_experiments.harness import ROOT


def test_short_soak_reports_a_complete_bag_and_cleans_up(tmp_path):
    scratch = tmp_path / 'tmp'
    scratch.mkdir()
    out = tmp_path / 'soak.json'
    env = dict(os.environ, TMPDIR=str(scratch))
    run = subprocess.run([str(ROOT / 'scripts' / 'soak.sh'), '0.1', '--sample', '2', '--json', str(out)],
                         capture_output=True, text=True, timeout=300, env=env)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    result = json.loads(out.read_text())
    assert result['bag']['complete'] and result['graph_exit_status'] == 0
    assert result['samples'] and all(s['rss_mb'] for s in result['samples'])
    assert 'Bag complete: True' in run.stdout
    assert not list(scratch.glob('asim-soak-*')), 'the passed run left its temporary folder'
    assert not list(scratch.glob('asim-run-*')), "run.sh left its parameter file"


def test_failed_soak_keeps_its_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(soak.tempfile, 'tempdir', str(tmp_path))
    failed = {'bag': {'complete': False, 'problem': 'no bag written'}, 'graph_exit_status': 1}
    seen = []

    def run_in(args, work):
        (work / 'run.log').write_text('the graph stopped\n')
        seen.append(work)
        return failed

    monkeypatch.setattr(soak, 'soak_in', run_in)
    assert soak.soak(SimpleNamespace()) is failed
    assert (seen[0] / 'run.log').exists()
    assert str(seen[0]) in capsys.readouterr().err

    passed = {'bag': {'complete': True}, 'graph_exit_status': 0}
    monkeypatch.setattr(soak, 'soak_in', lambda args, work: seen.append(work) or passed)
    soak.soak(SimpleNamespace())
    assert not seen[1].exists()
