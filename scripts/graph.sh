# shellcheck shell=bash
# One experiment's node graph for the launch-free scripts (sourced after procs.sh by
# experiment.sh on one host and vehicle.sh on a vehicle; ROOT and RUN set by the caller):
#
#   graph_setup NAME RECORDERS REALTIME DURATION SEED
#       PARAMS, NODES (experiments/NAME.yaml, NAME.nodes), SIM_ARGS (start_subscribers:
#       RECORDERS + the IMU consumers, so the sim starts once every one listens; duration,
#       seed, time mode) and CTL_ARGS (the controller's vision_delay, below)
#   start_graph [VSLAM_PARAMS_FILE]   start the nodes of NODES; OUTPUTS: their output topics
#   run_sim LABEL                     run sim_node to its end, stop the graph; non-zero if
#                                     the sim failed (warns when lockstep answers timed out);
#                                     = start_sim (SIM_ARGS), then wait_sim LABEL
#   link_env PEER                     the DDS settings of one graph across two hosts
#                                     (vehicle.sh, ground.sh; after env.sh)
graph_setup() {
  local name="$1" recorders="$2" realtime="$3" duration="$4" seed="$5" node subs
  PARAMS="$ROOT/experiments/$name.yaml"
  read -r -a NODES < "$ROOT/experiments/$name.nodes"
  REALTIME_RUN="$realtime"
  subs="$recorders"
  for node in "${NODES[@]}"; do
    case "$node" in dcm|controller) subs=$(( subs + 1 )) ;; esac
  done
  SIM_ARGS=(--params-file "$PARAMS" -p "start_subscribers:=$subs")
  # Floats for the double parameters even when given as "30".
  [ -n "$duration" ] && SIM_ARGS+=(-p "duration:=$(python -c "print(float('$duration'))")")
  [ -n "$seed" ] && SIM_ARGS+=(-p "seed:=$seed")
  [ "$realtime" = 1 ] && SIM_ARGS+=(-p time_mode:=realtime)
  # In lockstep with lockstep_vision, a frame's pose is certain to have arrived only from
  # t_frame + vision_delay on (the sim waits for its /vslam/status then): the controller uses
  # a pose from then on, so every run of the same flight is the same (controller_node's
  # vision_delay, the sim's rounded to its physics ticks as the sim rounds it).
  CTL_ARGS=()
  if [ "$realtime" = 0 ]; then
    local delay
    delay="$(python - "$PARAMS" <<'PY'
import sys
import yaml
p = (yaml.safe_load(open(sys.argv[1])) or {}).get('/sim_node', {}).get('ros__parameters', {})
if p.get('time_mode') == 'lockstep' and p.get('lockstep_vision', False):
    rate = float(p.get('physics_rate_hz', 1200))
    print(round(float(p.get('vision_delay', 0.1)) * rate) / rate)
PY
)"
    [ -n "$delay" ] && CTL_ARGS+=(-p "vision_delay:=$delay")
  fi
  return 0
}

start_graph() {
  local extra="${1:-}" node
  local vslam_args=(--ros-args --params-file "$PARAMS")
  [ -n "$extra" ] && vslam_args+=(--params-file "$extra")
  OUTPUTS=()
  for node in "${NODES[@]}"; do
    case "$node" in
      dcm) start dcm_node quad_attitude dcm_node --ros-args --params-file "$PARAMS"
           OUTPUTS+=(/imu/data) ;;
      controller) start controller_node quad_attitude controller_node --ros-args \
                    --params-file "$PARAMS" "${CTL_ARGS[@]}"
                  OUTPUTS+=(/motors/command /controller/status) ;;
      vslam) start vslam_node quad_vslam vslam_node "${vslam_args[@]}"
             OUTPUTS+=(/vslam/pose /vslam/status) ;;
      *) echo "unknown node '$node' in $PARAMS's .nodes" >&2; return 2 ;;
    esac
  done
}

start_sim() {
  SIM_T0=$(date +%s.%N)
  "$ROOT/scripts/ros2run" quad_sim sim_node --ros-args "${SIM_ARGS[@]}" \
    > "$RUN/logs/sim_node.log" 2>&1 &
  SIM_PID=$!
  PIDS+=($SIM_PID); NAMES+=(sim_node)
}

wait_sim() {
  local label="$1" rc t1
  set +e
  wait "$SIM_PID"
  rc=$?
  set -e
  t1=$(date +%s.%N)
  sleep 1.0  # let the recorder take the last messages (reliable ones are repaired meanwhile)
  cleanup
  if [ $rc -ne 0 ]; then
    echo "$label: sim_node exited with $rc; see $RUN/logs/sim_node.log" >&2
    tail -20 "$RUN/logs/sim_node.log" >&2
    return 1
  fi
  python -c "print('$label: done in %.1f s wall' % ($t1 - $SIM_T0))"
  # A lockstep run is the same on every machine unless an answer timed out (the machine too
  # busy for lockstep_timeout): then say so, its figures may differ from another run's.
  if [ "${REALTIME_RUN:-}" = 0 ]; then
    if grep -q 'lockstep timeouts=[1-9]' "$RUN/logs/sim_node.log" \
       || grep -q 'no /imu/data within' "$RUN/logs/controller_node.log" 2>/dev/null; then
      echo "$label: warning: lockstep answers timed out (see $RUN/logs); this run" \
        "depended on the machine's load" >&2
    fi
  fi
}

run_sim() {
  start_sim
  wait_sim "$1"
}

link_env() {
  # the domain: QUAD_DOMAIN_ID, else ROS_DOMAIN_ID (env.sh: 42) - the same on both hosts
  export ROS_DOMAIN_ID="${QUAD_DOMAIN_ID:-$ROS_DOMAIN_ID}"
  export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
  export ROS_STATIC_PEERS="$1"
  export FASTRTPS_DEFAULT_PROFILES_FILE="${QUAD_PEERS_PROFILE:-$ROOT/scripts/fastdds_peers.xml}"
  export ROS_LOG_DIR="$RUN/logs/ros"
}
