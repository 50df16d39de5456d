#!/usr/bin/env bash
# Soak run: the graph in realtime for MINUTES, recorded, pushed at random times; reports memory
# per node and late steps over time and checks that the bag is complete.
# Usage: scripts/soak.sh MINUTES [--framework F] [--seed N] [--sample S] [--json FILE] [--md FILE] [--keep-bag DIR]
#   e.g. scripts/soak.sh 10 --json results/soak.json --md results/soak.md
# The log and the bag (without --keep-bag DIR) go to a temporary folder, kept only if the run fails.
# Exit status 0 when the run ended normally and its bag is complete. The run uses a ROS domain
# of its own.
set -euo pipefail
ASIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
case "${1:-}" in -h|--help|"") sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; [ -n "${1:-}" ] && exec python3 "$ASIM_ROOT/scripts/soak.py" --help; exit 2 ;; esac
"$ASIM_ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/env.sh"
exec python "$ASIM_ROOT/scripts/soak.py" "$@"
