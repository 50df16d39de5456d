#!/usr/bin/env bash
# Runs all asim tests: the unit tests of each package (plain Python, no ROS graph) and the
# integration tests that start the graph through scripts/run.sh in their own ROS domains.
# Usage: scripts/test.sh [pytest arguments]   e.g. scripts/test.sh -k push -x
# The end of the output lists the 20 slowest tests: where the suite's time goes.
set -euo pipefail
ASIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
case "${1:-}" in -h|--help) sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;; esac
"$ASIM_ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/env.sh"
cd "$ASIM_ROOT"
# A domain of its own for this run unless the caller chose one; tests pick theirs per graph.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 101 + $$ % 100 ))}"
# Each package's unit tests, then the integration tests of the graph.
exec python -m pytest -p no:cacheprovider -W ignore::DeprecationWarning --durations=20 src/*/test tests "$@"
