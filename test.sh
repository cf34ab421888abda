#!/usr/bin/env bash
# Set up the project's venv (first use only) and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")"
source scripts/venv.sh
exec python -m pytest "$@"
