"""Start-up of the Python tools in scripts/: run them inside the project's environment.

A script started from a bare shell (``scripts/plot.py BAG``) re-executes itself under
``scripts/env.sh`` after ``scripts/setup.sh`` (which installs and builds what is missing and
returns at once when nothing changed). A script started where env.sh is already in force (the
project's interpreter, the same ``ASIM_ROOT``), or one that was already re-executed, goes on as
it is. Standard library only: it runs before the environment exists.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKER = 'ASIM_SCRIPT_ENV'   # set to 1 in the re-executed process


def _same(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


def in_environment(root: Path) -> bool:
    """True when this process already runs with scripts/env.sh of ``root`` in force."""
    if os.environ.get(MARKER) == '1':
        return True
    env_root, venv = os.environ.get('ASIM_ROOT'), os.environ.get('ASIM_VENV')
    return bool(env_root and venv and _same(env_root, root) and _same(sys.prefix, venv))


def ensure_environment(script: str | os.PathLike, root: str | os.PathLike = ROOT) -> None:
    """Re-run ``script`` (with this process's arguments) under the project's environment
    unless it already runs in it. Does not return when it re-executes."""
    script, root = Path(script).resolve(), Path(root).resolve()
    if in_environment(root):
        return
    setup = root / 'scripts' / 'setup.sh'
    try:
        rc = subprocess.run([str(setup)], check=False).returncode
    except OSError as exc:
        print(f'{script.name}: cannot run {setup}: {exc.strerror}', file=sys.stderr)
        sys.exit(1)
    if rc != 0:
        print(f'{script.name}: scripts/setup.sh failed (exit code {rc}); see its messages above',
              file=sys.stderr)
        sys.exit(rc)
    cmd = f'source "{root}/scripts/env.sh" && {MARKER}=1 exec python "{script}" "$@"'
    os.execvp('bash', ['bash', '-c', cmd, script.stem, *sys.argv[1:]])
