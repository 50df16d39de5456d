# Sourced by scripts/run.sh after scripts/env.sh: where DDS discovery and traffic may go.
#
#   asim_network NETWORK PEERS TRANSPORT
#     NETWORK    localhost (env.sh's default: nothing leaves the loopback) or subnet
#                (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: multicast discovery on every interface)
#     PEERS      addresses (or host names) of the other hosts, comma or space separated, for
#                ROS_STATIC_PEERS: unicast discovery, for networks without multicast; a peer
#                implies discovery beyond this host (SUBNET)
#     TRANSPORT  default (Fast DDS's own: shared memory between processes on one host, UDP
#                otherwise) or udp (FASTDDS_BUILTIN_TRANSPORTS=UDPv4: every message goes through
#                the network stack, also between processes that Fast DDS takes to be on one
#                host, e.g. network namespaces of one machine)
#
# Every process gets the DDS profile asim_ros/profiles/participant.xml (heartbeats every 100 ms:
# what a reader missed is repaired at once). With localhost rmw_fastrtps uses transports of its
# own (shared memory and UDP to 127.0.0.1 only): neither ROS_STATIC_PEERS nor
# FASTDDS_BUILTIN_TRANSPORTS is set. Beyond the host sends are non-blocking. A
# FASTDDS_BUILTIN_TRANSPORTS or FASTRTPS_DEFAULT_PROFILES_FILE of the caller's is kept (a profile
# of one's own turns the composed process's intra-process delivery off).

asim_network() {
  local network="$1" peers="$2" transport="$3"
  case "$network" in localhost|subnet) ;; *) echo "run.sh: --network must be localhost or subnet, got '$network'" >&2; return 2 ;; esac
  case "$transport" in default|udp) ;; *) echo "run.sh: --transport must be default or udp, got '$transport'" >&2; return 2 ;; esac
  peers="$(echo "$peers" | tr ', ' ';;' | tr -s ';')"
  peers="${peers#;}"; peers="${peers%;}"
  if [ -n "$peers" ]; then
    local peer
    IFS=';' read -r -a _asim_peers <<< "$peers"
    for peer in "${_asim_peers[@]}"; do
      if ! [[ "$peer" =~ ^[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?$ ]]; then
        echo "run.sh: --peer takes an IPv4 address or a host name, got '$peer'" >&2; return 2
      fi
    done
    network=subnet
  fi
  if [ "$network" = localhost ]; then
    if [ "$transport" = udp ]; then
      echo "run.sh: --transport udp needs --network subnet or --peer (on localhost rmw_fastrtps chooses its transports itself)" >&2
      return 2
    fi
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    unset ROS_STATIC_PEERS
    asim_dds_profile
    return 0
  fi
  export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
  if [ -n "$peers" ]; then export ROS_STATIC_PEERS="$peers"; else unset ROS_STATIC_PEERS; fi
  # Non-blocking sends: a socket buffer filled by a thin link drops a datagram (DDS repairs it,
  # or the recorder counts it lost) instead of stalling the publisher, the 1 kHz loop among them.
  if [ "$transport" = udp ]; then
    export FASTDDS_BUILTIN_TRANSPORTS='UDPv4?non_blocking=true&sockets_size=4194304'
  elif [ -z "${FASTDDS_BUILTIN_TRANSPORTS:-}" ]; then
    export FASTDDS_BUILTIN_TRANSPORTS='DEFAULT?non_blocking=true'
  fi
  asim_dds_profile
  return 0
}

# Heartbeats every 100 ms instead of 3 s, unless the caller has a profile of their own; a composed
# process takes the same profile with its own endpoints ignored (asim_ros.intra_process).
asim_dds_profile() {
  if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ]; then
    export FASTRTPS_DEFAULT_PROFILES_FILE="$ASIM_ROOT/src/asim_ros/asim_ros/profiles/participant.xml"
  fi
}

# One line for run.sh's start-up message.
asim_network_summary() {
  if [ "$ROS_AUTOMATIC_DISCOVERY_RANGE" = LOCALHOST ]; then
    echo "network=localhost"
  else
    echo "network=subnet peers=${ROS_STATIC_PEERS:-none} transports=${FASTDDS_BUILTIN_TRANSPORTS:-default}"
  fi
}

# For scripts that take the network options among their own (push.sh): applies them and leaves
# the other arguments in ASIM_ARGS.
asim_network_from_args() {
  local network=localhost peers="" transport=default
  ASIM_ARGS=()
  while [ $# -gt 0 ]; do
    case "$1" in
      --network) network="${2:?--network needs localhost or subnet}"; shift 2 ;;
      --peer) peers+="${peers:+,}${2:?--peer needs an address}"; shift 2 ;;
      --transport) transport="${2:?--transport needs default or udp}"; shift 2 ;;
      *) ASIM_ARGS+=("$1"); shift ;;
    esac
  done
  asim_network "$network" "$peers" "$transport"
}
