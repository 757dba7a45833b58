# shellcheck shell=bash
# Process bookkeeping for the launch-free scripts (sourced): every process started with
# `start` (or added to PIDS/NAMES) is stopped by `cleanup`, by PID: SIGINT, then SIGKILL
# whatever is left after 10 s. The caller sets ROOT and RUN (logs go to $RUN/logs/LABEL.log)
# and installs the traps:  trap cleanup EXIT; trap 'exit 130' INT TERM
PIDS=()
NAMES=()
cleanup() {
  local pid i
  for pid in "${PIDS[@]}"; do
    kill -0 "$pid" 2>/dev/null && kill -INT "$pid" 2>/dev/null || true
  done
  for _ in $(seq 100); do
    local alive=0
    for pid in "${PIDS[@]}"; do kill -0 "$pid" 2>/dev/null && alive=1; done
    [ $alive = 0 ] && break
    sleep 0.1
  done
  for i in "${!PIDS[@]}"; do
    pid="${PIDS[$i]}"
    if kill -0 "$pid" 2>/dev/null; then
      echo "${NAMES[$i]:-process} (pid $pid) ignored SIGINT; killing" >&2
      kill -KILL "$pid" 2>/dev/null || true
    fi
  done
  PIDS=()
  NAMES=()
}
start() {  # start LABEL PKG EXE ARGS...: scripts/ros2run PKG EXE ARGS in the background
  local label="$1"; shift
  "$ROOT/scripts/ros2run" "$@" > "$RUN/logs/$label.log" 2>&1 &
  PIDS+=($!); NAMES+=("$label")
}
