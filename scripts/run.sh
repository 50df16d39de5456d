#!/usr/bin/env bash
# Brings up the asim node graph: sim, template MPC, interface, whole-body controller, markers,
# recorder.
#
# Usage: scripts/run.sh [options]
#   --framework proposed|standard   control framework (default: proposed)
#   --mode realtime|lockstep        realtime: physics paced to the wall clock;
#                                   lockstep: each step waits for its torque answer (default: realtime)
#   --duration S                    stop after S seconds of simulation time (default: until Ctrl-C)
#   --bag-dir DIR                   where the recorder writes its bag (default: bags/)
#   --no-record                     do not start the recorder
#   --no-markers                    do not start the markers node (/asim/markers for Foxglove)
#   --viewer                        open MuJoCo's interactive viewer on the simulation (needs a
#                                   display: without DISPLAY or WAYLAND_DISPLAY it says so and
#                                   the graph runs headless)
#   --only NODE[,NODE...]           start only these nodes (sim, mpc, interface, wbc, markers,
#                                   recorder)
#   --compose control|none          control: sim, interface and wbc share one process (the 1 kHz
#                                   chain, composed on one executor); none: one process per node
#                                   (default: control)
#   --wait-for NODE                 the sim also waits for this node (another node started on its
#                                   own, a test probe) to subscribe the robot state before its
#                                   first step, in both modes (repeatable)
#   --set NODE.PARAM=VALUE          override one ROS parameter of one node (repeatable),
#                                   e.g. --set sim.initial_posture=[0.1,0,-0.78,0.78];
#                                   NODE "all" sets it for every node, e.g. --set all.friction=0.3
#   --network localhost|subnet      localhost: DDS discovery and traffic stay on this machine's
#                                   loopback; subnet: discovery by multicast on every interface
#                                   (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET), for a graph split
#                                   across hosts (docs/multihost.md) (default: localhost)
#   --peer ADDR[,ADDR...]           discover the nodes on these hosts by unicast as well
#                                   (ROS_STATIC_PEERS; repeatable); implies --network subnet
#   --transport default|udp         udp: no shared memory, every message through UDP
#                                   (FASTDDS_BUILTIN_TRANSPORTS=UDPv4), for "hosts" that share
#                                   one machine (network namespaces); needs subnet or a peer
#                                   (default: Fast DDS's own choice)
#   -h, --help                      this text
#
# Every process started here is stopped on Ctrl-C, SIGTERM, the end of --duration or when any
# node exits; the recorder is stopped last so that it keeps every message. If this script dies
# (even by SIGKILL), every node stops by itself within a second. Each process gets the CPU
# share of its role (docs/speed.md); ASIM_SCHEDULING=off leaves every process as started. The
# ROS domain is $ROS_DOMAIN_ID (default 0); by default DDS traffic stays on loopback.
set -euo pipefail

ASIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
usage() { sed -n '2,43p' "$0" | sed 's/^# \{0,1\}//'; }

FRAMEWORK=proposed
MODE=realtime
DURATION=0
BAG_DIR="$ASIM_ROOT/bags"
RECORD=1
MARKERS=1
VIEWER=0
ONLY=""
COMPOSE=control
declare -a SETS=()
declare -a WAIT_FOR=()
NETWORK=localhost
PEERS=""
TRANSPORT=default
while [ $# -gt 0 ]; do
  case "$1" in
    --framework) FRAMEWORK="${2:?--framework needs a value}"; shift 2 ;;
    --mode) MODE="${2:?--mode needs a value}"; shift 2 ;;
    --duration) DURATION="${2:?--duration needs a value}"; shift 2 ;;
    --bag-dir) BAG_DIR="${2:?--bag-dir needs a value}"; shift 2 ;;
    --no-record) RECORD=0; shift ;;
    --no-markers) MARKERS=0; shift ;;
    --viewer) VIEWER=1; shift ;;
    --only) ONLY="${2:?--only needs a value}"; shift 2 ;;
    --compose) COMPOSE="${2:?--compose needs control or none}"; shift 2 ;;
    --wait-for) WAIT_FOR+=("${2:?--wait-for needs a node name}"); shift 2 ;;
    --set) SETS+=("${2:?--set needs NODE.PARAM=VALUE}"); shift 2 ;;
    --network) NETWORK="${2:?--network needs localhost or subnet}"; shift 2 ;;
    --peer) PEERS+="${PEERS:+,}${2:?--peer needs an address}"; shift 2 ;;
    --transport) TRANSPORT="${2:?--transport needs default or udp}"; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "run.sh: unknown option '$1' (try --help)" >&2; exit 2 ;;
  esac
done
case "$FRAMEWORK" in proposed|standard) ;; *) echo "run.sh: --framework must be proposed or standard, got '$FRAMEWORK'" >&2; exit 2 ;; esac
case "$MODE" in realtime|lockstep) ;; *) echo "run.sh: --mode must be realtime or lockstep, got '$MODE'" >&2; exit 2 ;; esac
case "$COMPOSE" in control|none) ;; *) echo "run.sh: --compose must be control or none, got '$COMPOSE'" >&2; exit 2 ;; esac
if ! [[ "$DURATION" =~ ^[0-9]+([.][0-9]+)?$ ]]; then
  echo "run.sh: --duration must be a non-negative number of seconds, got '$DURATION'" >&2; exit 2
fi

"$ASIM_ROOT/scripts/setup.sh"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/env.sh"
# shellcheck disable=SC1091
source "$ASIM_ROOT/scripts/network.sh"
asim_network "$NETWORK" "$PEERS" "$TRANSPORT" || exit 2
# A node ignores a parameter it does not declare: a misspelt --set would leave the run at its
# defaults without a word, so each is checked against the YAML files first.
if [ "${#SETS[@]}" -gt 0 ]; then
  python3 -m asim_ros.config --root "$ASIM_ROOT" "${SETS[@]}" || { echo "run.sh: see the --set errors above (try --help)" >&2; exit 2; }
fi

# What to start comes from the graph's one table (asim_ros.graph): the nodes of the framework,
# the parameter files of each, the processes and the role of each.
graph_args=(--root "$ASIM_ROOT" --framework "$FRAMEWORK" --compose "$COMPOSE")
[ "$MARKERS" = 1 ] || graph_args+=(--no-markers)
[ "$RECORD" = 1 ] || graph_args+=(--no-record)
[ -n "$ONLY" ] && graph_args+=(--only "$ONLY")
GRAPH="$(python3 -m asim_ros.graph "${graph_args[@]}")" || exit 2
declare -a NODES=() PROCESSES=()
declare -A NODE_FILES=()
while IFS=$'\t' read -r -a row; do
  case "${row[0]}" in
    node) NODES+=("${row[1]}"); NODE_FILES[${row[1]}]="$(printf '%s\t' "${row[@]:2}")" ;;
    process) PROCESSES+=("$(printf '%s\t' "${row[@]:1}")") ;;
  esac
done <<< "$GRAPH"

mkdir -p "$BAG_DIR"
BAG_PATH="$BAG_DIR/$(date +%Y%m%d-%H%M%S)_${FRAMEWORK}.mcap"

# The viewer needs a display; without one the graph still runs, and says why there is no window.
if [ "$VIEWER" = 1 ] && [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ]; then
  echo "[run.sh] --viewer: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set), so no" \
       "viewer window; the graph runs headless. Render the recorded bag instead:" \
       "scripts/render.py BAG -o run.mp4" >&2
  VIEWER=0
fi

declare -A PIDS=()
# Per-run parameters go into a last params file, so that they win over the packages' YAML
# (a command-line -p is a wildcard rule, and a node's own YAML section would outrank it).
OVERRIDES="$(mktemp "${TMPDIR:-/tmp}/asim-run-XXXXXX.yaml")"
{
  shared=0
  for s in "${SETS[@]+"${SETS[@]}"}"; do
    if [ "${s%%.*}" = all ]; then
      [ "$shared" = 0 ] && { echo "/**:"; echo "  ros__parameters:"; shared=1; }
      kv="${s#*.}"; echo "    ${kv%%=*}: ${kv#*=}"
    fi
  done
  for node in "${NODES[@]}"; do
    echo "$node:"
    echo "  ros__parameters:"
    echo "    framework: $FRAMEWORK"
    echo "    mode: $MODE"
    case "$node" in
      sim)
        echo "    duration: $DURATION"
        lockstep_nodes=""
        for n in "${NODES[@]}" "${WAIT_FOR[@]+"${WAIT_FOR[@]}"}"; do
          [ "$n" != sim ] && lockstep_nodes+="\"$n\", "
        done
        [ -n "$lockstep_nodes" ] || lockstep_nodes='"", '
        echo "    lockstep_nodes: [${lockstep_nodes%, }]"
        [ "$VIEWER" = 1 ] && echo "    viewer: true" ;;
      recorder) echo "    bag_path: \"$BAG_PATH\"" ;;
      markers) ;;   # not spun: it stamps from the states it draws and needs no clock
      *) echo "    use_sim_time: true" ;;
    esac
    for s in "${SETS[@]+"${SETS[@]}"}"; do
      [ "${s%%.*}" = "$node" ] && { kv="${s#*.}"; echo "    ${kv%%=*}: ${kv#*=}"; }
    done
  done
} > "$OVERRIDES"

node_args() {   # the ROS arguments of one node: its name, its files in order, this run's overrides
  local node="$1" file
  local -a args=(--ros-args -r "__node:=$node")
  IFS=$'\t' read -r -a files <<< "${NODE_FILES[$node]}"
  for file in "${files[@]}"; do [ -f "$file" ] && args+=(--params-file "$file"); done
  args+=(--params-file "$OVERRIDES")
  printf '%s\n' "${args[@]}"
}

WATCHER=""
stop_all() {
  trap - INT TERM EXIT
  [ -n "$WATCHER" ] && kill "$WATCHER" 2>/dev/null
  local order=(control sim mpc interface wbc markers recorder) proc pid
  for proc in "${order[@]}"; do
    pid="${PIDS[$proc]:-}"
    [ -n "$pid" ] || continue
    if kill -0 "$pid" 2>/dev/null; then
      kill -INT "$pid" 2>/dev/null || true
      for _ in $(seq 1 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      if kill -0 "$pid" 2>/dev/null; then
        echo "[run.sh] $proc did not stop within 10 s; killing it" >&2
        kill -KILL "$pid" 2>/dev/null || true
      fi
    fi
    wait "$pid" 2>/dev/null || true
  done
  rm -f "$OVERRIDES"
  echo "[run.sh] all nodes stopped" >&2
}
trap 'stop_all; exit 130' INT
trap 'stop_all; exit 143' TERM
trap 'stop_all' EXIT

# Each process asks the OS for the CPU share of its role (asim_ros.process): the chain gets a
# core of its own and real-time scheduling where permitted, the planner the other cores, the
# recorder and the markers node those at a lower priority. ASIM_LAUNCHER_PID: every node stops
# when this script dies, however it dies.
export ASIM_LAUNCHER_PID=$$
start() {   # start PROC ROLE EXE ARGS...: one process, in its own session, so that a terminal
            # Ctrl-C reaches only this script, which then stops the processes in order
  local proc="$1" role="$2"; shift 2
  [ "${ASIM_SCHEDULING:-on}" = off ] && role=""
  ASIM_ROLE="$role" setsid "$@" < /dev/null &
  PIDS[$proc]=$!
}
record_pid() {   # tests use this list to make sure no node outlives them
  [ -n "${ASIM_PID_FILE:-}" ] && echo "$1 $2" >> "$ASIM_PID_FILE"
  return 0
}
executable() {
  local pkg="$1" exe="$ASIM_ROOT/install/$1/lib/$1/$2"
  if [ ! -x "$exe" ]; then
    echo "run.sh: '$2' of $pkg is not built ($exe missing)" >&2
    exit 1
  fi
  echo "$exe"
}

declare -a COMPOSED=()
for row in "${PROCESSES[@]}"; do
  IFS=$'\t' read -r -a p <<< "$row"
  [ "${p[0]}" = control ] && COMPOSED=("${p[@]:4}")
done
echo "[run.sh] framework=$FRAMEWORK mode=$MODE duration=${DURATION}s domain=$ROS_DOMAIN_ID $(asim_network_summary) nodes: ${NODES[*]}" \
     "(composed: ${COMPOSED[*]:-none})" >&2
for row in "${PROCESSES[@]}"; do
  IFS=$'\t' read -r -a p <<< "$row"    # key role package executable node...
  proc="${p[0]}" role="${p[1]}"
  exe=$(executable "${p[2]}" "${p[3]}") || exit 1
  members=("${p[@]:4}")
  if [ "$proc" = control ]; then      # the composed process: each node with its own arguments
    cmd=()
    for node in "${members[@]}"; do
      mapfile -t args < <(node_args "$node")
      cmd+=(--node "$node" "${args[@]}")
    done
  else
    mapfile -t cmd < <(node_args "$proc")
  fi
  start "$proc" "$role" "$exe" "${cmd[@]}"
  for node in "${members[@]}"; do record_pid "$node" "${PIDS[$proc]}"; done
done
[ "$RECORD" = 1 ] && [ -z "$ONLY" ] && echo "[run.sh] recording to $BAG_PATH" >&2

# A program that started this script (a test, a benchmark) may name itself in ASIM_PARENT_PID:
# if it dies without stopping the graph, the graph stops by itself.
if [ -n "${ASIM_PARENT_PID:-}" ]; then
  ( while kill -0 "$ASIM_PARENT_PID" 2>/dev/null; do sleep 1; done; kill -TERM $$ 2>/dev/null ) &
  WATCHER=$!
fi

# Run until the sim finishes (--duration) or any node exits.
status=0
set +e
wait -n "${PIDS[@]}"
status=$?
set -e
for proc in "${!PIDS[@]}"; do
  if ! kill -0 "${PIDS[$proc]}" 2>/dev/null; then
    if { [ "$proc" = sim ] || [ "$proc" = control ]; } && [ "$status" = 0 ]; then
      echo "[run.sh] simulation finished" >&2
    else
      echo "[run.sh] process '$proc' exited (status $status); stopping the graph" >&2
    fi
  fi
done
exit "$status"
