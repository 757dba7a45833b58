#!/usr/bin/env bash
# The ground-station side of a flight split across two hosts: records the vehicle's graph
# over the link, optionally serves a live view, and evaluates the flight once stopped.
#
#   scripts/ground.sh NAME --peer VEHICLE_ADDR [--out DIR] [--images none|raw|compressed]
#                          [--live-view PORT] [--no-eval]
#
# Start it before scripts/vehicle.sh NAME on the vehicle; stop it (Ctrl-C, SIGINT or
# SIGTERM) once the vehicle says "done": the recorder closes the bag, then, unless
# --no-eval, `evaluate` writes DIR/report.json (merged, as scripts/experiment.sh does) and
# DIR/summary.md. --images: which camera frames cross the link into the bag: none (default:
# estimates, status and sensors only), raw (/camera/image_raw, ~18 MB/s at 60 Hz) or
# compressed (/camera/image_raw/compressed: vehicle.sh --compress). --live-view PORT:
# quad_sim live_view on ws://0.0.0.0:PORT (Foxglove; docs/foxglove_layout.json).
# ROS_DOMAIN_ID: QUAD_DOMAIN_ID, else ROS_DOMAIN_ID, else 42 - the same on both hosts.
# Bag in DIR/NAME/bag, logs in DIR/NAME/logs (DIR default out/ground).
# Every process started here is stopped here, by PID.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
NAME="${1:-}"
[ -n "$NAME" ] && [ -f "$ROOT/experiments/$NAME.yaml" ] || {
  echo "usage: $0 NAME --peer VEHICLE_ADDR [--out DIR] [--images none|raw|compressed]" \
       "[--live-view PORT] [--no-eval]" >&2
  exit 2
}
shift
OUT="$ROOT/out/ground"; PEER=""; IMAGES=none; LIVE_PORT=""; EVAL=1
while [ $# -gt 0 ]; do
  case "$1" in
    --peer) PEER="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --images) IMAGES="$2"; shift 2 ;;
    --live-view) LIVE_PORT="$2"; shift 2 ;;
    --no-eval) EVAL=0; shift ;;
    *) echo "ground.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$PEER" ] || { echo "ground.sh: --peer VEHICLE_ADDR is needed" >&2; exit 2; }
EXCLUDE=(/rosout /parameter_events /vslam/debug_image /vslam/debug_image/compressed)
case "$IMAGES" in
  none) EXCLUDE+=(/camera/image_raw /camera/image_raw/compressed) ;;
  raw) EXCLUDE+=(/camera/image_raw/compressed) ;;
  compressed) EXCLUDE+=(/camera/image_raw) ;;
  *) echo "ground.sh: --images none|raw|compressed" >&2; exit 2 ;;
esac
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
STOP=0
trap 'STOP=1' INT TERM      # end the recording, then evaluate

start bag_record quad_sim bag_record -o "$RUN/bag" --all -x "${EXCLUDE[@]}" \
  --ros-args -p use_sim_time:=true
REC_PID=${PIDS[-1]}
if [ -n "$LIVE_PORT" ]; then
  start live_view quad_sim live_view --ros-args -p host:=0.0.0.0 -p "port:=$LIVE_PORT"
fi
echo "ground $NAME: recording (peer $PEER, domain $DOMAIN, images $IMAGES; logs in" \
  "$RUN/logs); stop with Ctrl-C after the vehicle is done"
set +e
while [ $STOP = 0 ] && kill -0 "$REC_PID" 2>/dev/null; do
  wait "$REC_PID"     # returns early on a trapped signal
done
set -e
trap 'exit 130' INT TERM
cleanup
if ! grep -q 'subscribed /imu/data ' "$RUN/logs/bag_record.log"; then
  echo "ground $NAME: the recorder never saw the vehicle's /imu/data (discovery across the" \
    "link failed?); see $RUN/logs/bag_record.log" >&2
  exit 1
fi
echo "ground $NAME: bag $RUN/bag"
if [ "$EVAL" = 1 ]; then
  "$ROOT/scripts/ros2run" quad_sim evaluate "$RUN/bag" --name "$NAME" --out "$OUT" --merge
fi
