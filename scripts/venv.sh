#!/usr/bin/env bash
# Create the project's virtual environment (.venv) on first use, reuse it after.
# Reinstalls when setup.py changes. Sourced by run.sh and test.sh.
# Then builds the interface packages no wheel ships (interfaces/: tf2_msgs, control_msgs) into
# it, on first use and whenever their definitions, their build or the installation change
# (scripts/build_interfaces.sh: cmake and g++, installed with apt-get only when missing and
# running as root; otherwise it says what is missing).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMP="$VENV/.ur5_smfc-installed"
WANT="$(cat "$ROOT/setup.py" "$ROOT/package.xml" | sha256sum | cut -d' ' -f1)"
if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV" >&2
  python3 -m venv "$VENV"
fi
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANT" ]; then
  echo "[setup] installing ur5_smfc and its dependencies into $VENV" >&2
  "$VENV/bin/python" -m pip install --quiet --upgrade pip
  "$VENV/bin/python" -m pip install --quiet -e "$ROOT[test]" 2> >(grep -v "is ignored: it is neither" >&2)
  # compile the 1 kHz kernels once, into numba's on-disk cache (never on the 1 kHz path)
  "$VENV/bin/python" -m ur5_smfc.core.jit >&2
  echo "$WANT" > "$STAMP"
fi
INTERFACES_STAMP="$VENV/.ur5_smfc-interfaces-built"
INTERFACES_WANT="$( (echo "$WANT"; cd "$ROOT" && find interfaces scripts/build_interfaces.sh -type f | LC_ALL=C sort |
  xargs sha256sum) | sha256sum | cut -d' ' -f1)"
if [ ! -f "$INTERFACES_STAMP" ] || [ "$(cat "$INTERFACES_STAMP")" != "$INTERFACES_WANT" ]; then
  bash "$ROOT/scripts/build_interfaces.sh" "$VENV"
  echo "$INTERFACES_WANT" > "$INTERFACES_STAMP"
fi
export PATH="$VENV/bin:$PATH"
# Every process that touches DDS stays on loopback, in a domain of this run's own.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 101 ))}"
export MPLBACKEND=Agg
