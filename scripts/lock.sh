#!/usr/bin/env bash
# Regenerate requirements.lock from requirements.in: resolve in a throw-away venv and pin
# every distribution pip installed, under its PyPI project name. (`pip freeze` is not usable:
# the ROS wheels' metadata names, e.g. action_msgs, are not their PyPI names, ros-action-msgs.)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
python3.11 -m venv "$TMP/venv"
"$TMP/venv/bin/python" -m pip install --disable-pip-version-check -r "$ROOT/requirements.in" \
  | tee "$TMP/install.log" | grep -v "^Requirement already\|^Collecting\|^  " || true
{
  echo '# Pinned runtime + build + test dependencies: every distribution a fresh venv gets from'
  echo '# requirements.in, under its PyPI project name. Regenerate with scripts/lock.sh.'
  grep '^Successfully installed' "$TMP/install.log" | tr ' ' '\n' | tail -n +3 \
    | sed -E 's/^(.*)-([0-9][^-]*)$/\1==\2/' | sort -f
} > "$ROOT/requirements.lock"
echo "lock.sh: $(grep -c '==' "$ROOT/requirements.lock") pins written to requirements.lock"
