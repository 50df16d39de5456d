#!/usr/bin/env bash
# Replays a recorded asim bag: every message republished with its original type and timing
# (scaled by --rate), /clock driven from the bag.
# Usage: scripts/replay.sh BAG [--rate R] [--topics T ...] [--start S] [--loop] [--delay D] [--no-clock]
#                         [--network localhost|subnet] [--peer ADDR] [--transport default|udp]
#        scripts/replay.sh --help
# The network options are run.sh's (scripts/network.sh), and so is the DDS profile: a reader that
# missed a replayed message has it repaired within 100 ms.
set -euo pipefail

ASIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/env.sh"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/network.sh"
asim_network_from_args "$@" || exit 2
exec python -m asim_bag.replay "${ASIM_ARGS[@]+"${ASIM_ARGS[@]}"}"
