#!/usr/bin/env bash
# Installs everything asim needs into a project-local Python environment and builds the ROS 2
# workspace. Idempotent: with nothing changed, a second run only checks and returns.
# Usage: scripts/setup.sh [--force]
set -euo pipefail

ASIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${ASIM_VENV:-$ASIM_ROOT/.venv}"
FORCE=0
case "${1:-}" in
  --force) FORCE=1 ;;
  -h|--help)
    sed -n '2,4p' "$0" | sed 's/^# \{0,1\}//'
    exit 0 ;;
  "") ;;
  *) echo "setup.sh: unknown option $1 (try --help)" >&2; exit 2 ;;
esac

say() { echo "[asim setup] $*" >&2; }
die() { echo "[asim setup] ERROR: $*" >&2; exit 1; }

# One setup at a time: push_sweep.py starts a graph per framework, and each run.sh calls this
# script; two colcon builds in the same workspace fail ("Error copying directory"), and the
# graph whose build failed never starts. The second one waits here, then finds nothing to do.
mkdir -p "$ASIM_ROOT/log"
if command -v flock >/dev/null; then
  exec 9>"$ASIM_ROOT/log/.asim-setup.lock"
  if ! flock -n 9; then
    say "another setup is running in this workspace; waiting for it to finish"
    flock 9
  fi
fi

PYTHON="${ASIM_PYTHON:-python3}"
command -v "$PYTHON" >/dev/null || die "python3 not found; install Python 3.10-3.13 (Debian: apt-get install python3 python3-venv)"
"$PYTHON" -c 'import sys; sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 13) else 1)' \
  || die "Python 3.10-3.13 is required (the ROS 2 Jazzy wheels exist for those); found $("$PYTHON" --version 2>&1)"
for tool in cmake make gcc g++; do
  command -v "$tool" >/dev/null || die "$tool not found; building asim_msgs needs it (Debian: apt-get install cmake build-essential)"
done

# 1. Python environment with pinned packages
if [ ! -x "$VENV/bin/python" ]; then
  say "creating Python environment in $VENV"
  "$PYTHON" -m venv "$VENV" || die "could not create a virtual environment (Debian: apt-get install python3-venv)"
fi
REQ="$ASIM_ROOT/scripts/requirements.txt"
req_hash=$(sha256sum "$REQ" | cut -d' ' -f1)
if [ "$FORCE" = 1 ] || [ "$(cat "$VENV/.asim-requirements" 2>/dev/null)" != "$req_hash" ]; then
  say "installing pinned Python packages (first run takes a few minutes)"
  "$VENV/bin/python" -m pip install --quiet --upgrade pip >/dev/null 2>&1 || true
  "$VENV/bin/python" -m pip install --quiet -r "$REQ" \
    || die "pip could not install scripts/requirements.txt (see the messages above for the missing package)"
  echo "$req_hash" > "$VENV/.asim-requirements"
  did_work=1
fi

# 2. Build the workspace when a package source changed
src_hash=$( (cd "$ASIM_ROOT" && find src -type f ! -name '*.pyc' ! -path '*/__pycache__/*' -print0 \
  | sort -z | xargs -0 sha256sum; echo "$req_hash") | sha256sum | cut -d' ' -f1)
if [ "$FORCE" = 1 ] || [ ! -f "$ASIM_ROOT/install/setup.bash" ] \
   || [ "$(cat "$ASIM_ROOT/install/.asim-src" 2>/dev/null)" != "$src_hash" ]; then
  say "building the workspace with colcon"
  # shellcheck disable=SC1091
  source "$VENV/bin/activate"
  export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
  py_includes=$("$VENV/bin/python" -c 'import sysconfig, numpy; print(sysconfig.get_paths()["include"] + ";" + numpy.get_include())')
  log="$ASIM_ROOT/log/asim-build.log"
  mkdir -p "$ASIM_ROOT/log"
  if ! (cd "$ASIM_ROOT" && colcon --log-base log build --base-paths src \
        --event-handlers console_direct- \
        --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF \
                     "-DASIM_PYTHON_INCLUDE_DIRS=$py_includes" \
        > "$log" 2>&1); then
    tail -n 40 "$log" >&2
    die "colcon build failed (full log: log/asim-build.log)"
  fi
  echo "$src_hash" > "$ASIM_ROOT/install/.asim-src"
  did_work=1
fi

# 3. Check that the pieces import together (only after something changed)
[ "${did_work:-0}" = 1 ] || exit 0
(
  # shellcheck disable=SC1091
  source "$ASIM_ROOT/scripts/env.sh"
  python - <<'PY' || die "the environment is incomplete (see the import error above)"
import mujoco, pinocchio, osqp, numpy, scipy, mcap, av, rclpy  # noqa: F401
from asim_msgs.msg import RobotState  # noqa: F401
PY
)
say "ready"
