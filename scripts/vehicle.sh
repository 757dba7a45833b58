#!/usr/bin/env bash
# The vehicle side of a flight split across two hosts (vehicle + ground station, one ROS
# graph over the link): the experiment's nodes and sim_node, no recorder (the ground's
# scripts/ground.sh records). Start the ground first.
#
#   scripts/vehicle.sh NAME --peer GROUND_ADDR [--out DIR] [--duration S] [--realtime]
#                           [--seed N] [--compress] [--debug-view] [--recorders N]
#                           [--recorder-wait S]
#
# NAME as for scripts/experiment.sh (experiments/NAME.yaml and NAME.nodes); the same time
# mode (lockstep by default, --realtime) and the same controller vision_delay, so a split
# flight is the one experiment.sh flies on one host. --compress adds quad_vslam
# image_compress (/camera/image_raw/compressed for the ground); --debug-view another one for
# /vslam/debug_image/compressed (the live view's V-SLAM overlay; vslam_node then draws it,
# ~1.2 MB/s more on the link per ground reader). --recorders N (default 1):
# recorders on the ground that must see the first sample: the sim waits for N more
# /imu/data_raw subscribers (start_subscribers, as experiment.sh counts its recorder), and
# before the sim starts, this script waits (up to --recorder-wait s, default 60) until a
# node named bag_record has subscribed every output of the nodes (what experiment.sh reads
# from its recorder's log). ROS_DOMAIN_ID: QUAD_DOMAIN_ID, else ROS_DOMAIN_ID, else 42 - the
# same on both hosts. Logs in DIR/NAME/logs (DIR default out/vehicle).
# Every process started here is stopped here, by PID.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
NAME="${1:-}"
[ -n "$NAME" ] && [ -f "$ROOT/experiments/$NAME.yaml" ] || {
  echo "usage: $0 NAME --peer GROUND_ADDR [--out DIR] [--duration S] [--realtime]" \
       "[--seed N] [--compress] [--debug-view] [--recorders N] [--recorder-wait S]" >&2
  exit 2
}
shift
OUT="$ROOT/out/vehicle"; PEER=""; DURATION=""; REALTIME=0; SEED=""; COMPRESS=0
DEBUG_VIEW=0; RECORDERS=1; RECORDER_WAIT=60
while [ $# -gt 0 ]; do
  case "$1" in
    --peer) PEER="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --duration) DURATION="$2"; shift 2 ;;
    --realtime) REALTIME=1; shift ;;
    --seed) SEED="$2"; shift 2 ;;
    --compress) COMPRESS=1; shift ;;
    --debug-view) DEBUG_VIEW=1; shift ;;
    --recorders) RECORDERS="$2"; shift 2 ;;
    --recorder-wait) RECORDER_WAIT="$2"; shift 2 ;;
    *) echo "vehicle.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$PEER" ] || { echo "vehicle.sh: --peer GROUND_ADDR is needed" >&2; exit 2; }
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
RUN="$OUT/$NAME"
rm -rf "$RUN"; mkdir -p "$RUN/logs"

# shellcheck source=/dev/null
source "$ROOT/scripts/env.sh"
# shellcheck source=procs.sh
source "$ROOT/scripts/procs.sh"
# shellcheck source=graph.sh
source "$ROOT/scripts/graph.sh"
link_env "$PEER"      # the graph spans both hosts (README, "Vehicle + ground station")
DOMAIN="$ROS_DOMAIN_ID"
trap cleanup EXIT
trap 'exit 130' INT TERM
# As experiment.sh, with the ground's recorder(s) counted in start_subscribers.
graph_setup "$NAME" "$RECORDERS" "$REALTIME" "$DURATION" "$SEED"
# discovery across a link takes longer than on one host
SIM_ARGS+=(-p "lockstep_start_wait:=$(python -c "print(float('$RECORDER_WAIT'))")")

start_graph
if [ "$COMPRESS" = 1 ]; then
  start image_compress quad_vslam image_compress
  OUTPUTS+=(/camera/image_raw/compressed)
fi
if [ "$DEBUG_VIEW" = 1 ]; then
  start compress_debug quad_vslam image_compress --ros-args -r __node:=compress_debug \
    -p topic:=/vslam/debug_image
fi

# Before the sim starts, the ground's recorder must have subscribed the nodes' outputs (a
# reliable message published before the match is lost to it): wait for its subscriptions
# in the graph (this host's view: they have crossed the link then).
if [ "$RECORDERS" -gt 0 ]; then
  echo "vehicle $NAME: waiting for the ground's bag_record (peer $PEER, domain $DOMAIN)"
  if ! python - "$RECORDER_WAIT" "${OUTPUTS[@]}" > "$RUN/logs/wait_recorder.log" 2>&1 <<'PY'
import sys
import time

import rclpy

wait, topics = float(sys.argv[1]), sys.argv[2:]
rclpy.init()
node = rclpy.create_node('vehicle_wait_recorder')
deadline = time.monotonic() + wait
missing = topics
while missing and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
    missing = [t for t in topics
               if not any(i.node_name == 'bag_record'
                          for i in node.get_subscriptions_info_by_topic(t))]
print('missing: ' + ' '.join(missing) if missing else 'recorder subscribed ' + ' '.join(topics))
node.destroy_node()
rclpy.try_shutdown()
sys.exit(1 if missing else 0)
PY
  then
    echo "vehicle: warning: no bag_record subscribed every output of ${NODES[*]} after" \
      "$RECORDER_WAIT s ($(tail -1 "$RUN/logs/wait_recorder.log")); starting anyway" >&2
  fi
fi
echo "vehicle $NAME: running (logs in $RUN/logs)"
run_sim "vehicle $NAME"
