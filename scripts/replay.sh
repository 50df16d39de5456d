#!/usr/bin/env bash
# Replays a recorded asim bag: every message republished with its original type and timing
# (scaled by --rate), /clock driven from the bag.
# Usage: scripts/replay.sh BAG [--rate R] [--topics T ...] [--start S] [--loop] [--delay D] [--no-clock]
#        scripts/replay.sh --help
set -euo pipefail

ASIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/env.sh"
exec python -m asim_bag.replay "$@"
