#!/usr/bin/env bash
# Set up the project's venv (first use only) and run the default experiment.
set -euo pipefail
cd "$(dirname "$0")"
source scripts/venv.sh
exec python scripts/simulate.py --config config/experiments/default.yaml --out out/default "$@"
