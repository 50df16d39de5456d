#!/usr/bin/env bash
# Push the running robot from a shell through /asim/push and print the answer.
# Usage: scripts/push.sh [--body B] [--fx N] [--fz N] [--px M] [--pz M] [--duration S] [--at T] [--reset]
#                       [--network localhost|subnet] [--peer ADDR] [--transport default|udp]
#   e.g. scripts/push.sh --body link3 --fx 40 --pz 1.0 --duration 0.1
#   The network options are run.sh's: from another host, those of the graph (docs/multihost.md).
# Exit status: 0 accepted (--reset: done), 1 rejected, 2 no service or no answer, 130 interrupted.
# Uses $ROS_DOMAIN_ID like run.sh.
set -euo pipefail
ASIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ASIM_ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/env.sh"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/network.sh"
asim_network_from_args "$@" || exit 2
exec python -m asim_sim.push_client "${ASIM_ARGS[@]+"${ASIM_ARGS[@]}"}"
