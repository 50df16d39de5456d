"""Lint as a test, as ros2/examples does: flake8 (pycodestyle and pyflakes, settings in .flake8)
on every Python file of the packages, the scripts and the tests."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(os.environ.get('ASIM_ROOT', Path(__file__).resolve().parents[1]))


def test_flake8_is_clean_on_the_whole_tree():
    run = subprocess.run([sys.executable, '-m', 'flake8', 'src', 'scripts', 'tests'], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
