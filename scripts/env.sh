# Sourced by every asim script: the project's Python environment, the built workspace and the
# ROS settings that keep all DDS traffic on this machine's loopback.
# Usage: source scripts/env.sh   (after scripts/setup.sh has run once)

ASIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export ASIM_ROOT
ASIM_VENV="${ASIM_VENV:-$ASIM_ROOT/.venv}"
export ASIM_VENV

if [ ! -x "$ASIM_VENV/bin/python" ]; then
  echo "asim: no Python environment at $ASIM_VENV; run scripts/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi

# shellcheck disable=SC1091
source "$ASIM_VENV/bin/activate"
# The ROS wheels install their share/ and lib/ into the environment's root.
export AMENT_PREFIX_PATH="$ASIM_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$ASIM_VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"

if [ -f "$ASIM_ROOT/install/setup.bash" ]; then
  # colcon's setup scripts read unset variables; relax nounset while sourcing them.
  case $- in *u*) _asim_nounset=1; set +u ;; *) _asim_nounset=0 ;; esac
  # shellcheck disable=SC1091
  COLCON_CURRENT_PREFIX="$ASIM_ROOT/install" source "$ASIM_ROOT/install/setup.bash"
  [ "$_asim_nounset" = 1 ] && set -u
  unset _asim_nounset
fi

# No DDS traffic may leave this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Unbuffered Python so that node logs reach files and terminals as they happen.
export PYTHONUNBUFFERED=1
