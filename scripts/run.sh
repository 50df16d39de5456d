#!/usr/bin/env bash
# Brings up the asim node graph (sim, template MPC, interface, whole-body controller, markers,
# recorder) and supervises it until the simulation ends, a node exits, Ctrl-C or SIGTERM.
#
#   scripts/run.sh [--framework proposed|standard] [--mode realtime|lockstep] [--duration S] ...
#   scripts/run.sh --help         every option
#
# This script sets up the workspace (scripts/setup.sh), the environment (scripts/env.sh) and
# where DDS may go (scripts/network.sh: --network, --peer, --transport); the launcher,
# asim_ros.launch, parses the other options, starts the processes of the graph's table
# (asim_ros.graph) and stops them in order. It replaces this shell, so that signals sent to
# run.sh reach it.
set -euo pipefail

ASIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export ASIM_ROOT
for arg in "$@"; do
  case "$arg" in
    -h|--help) exec python3 "$ASIM_ROOT/src/asim_ros/asim_ros/launch.py" --help ;;   # stdlib only
  esac
done

"$ASIM_ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/env.sh"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/network.sh"
asim_network_from_args "$@" || exit 2
exec python3 -m asim_ros.launch "${ASIM_ARGS[@]+"${ASIM_ARGS[@]}"}"
