"""Shared start-up of the Python tools in scripts/: run them inside the project's environment
(setup + env.sh) when they are started from a bare shell. Standard library only."""
from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ensure_environment(script_file: str) -> None:
    spec = importlib.util.spec_from_file_location(
        'asim_scripts_env', ROOT / 'src' / 'asim_sim' / 'asim_sim' / 'scripts_env.py')
    scripts_env = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(scripts_env)
    scripts_env.ensure_environment(script_file, ROOT)
