#!/usr/bin/env bash
# Set up the project's venv (first use only), then run the default experiment through all
# five node processes in lockstep, recorded to an MCAP bag, and analyse the bag:
#   out/default/summary.json, out/default/bag/, out/default/analysis/{report.md,metrics.json,figures/}
# Extra arguments go to run_experiment.py (e.g. --law smc). With --mode realtime the
# experiment is config/experiments/realtime.yaml (the default with gains for the real-time
# loop's delay) and the output out/realtime; a --config given here still wins.
set -euo pipefail
cd "$(dirname "$0")"
source scripts/venv.sh
CONFIG=config/experiments/default.yaml
NAME=default
if [[ " $* " == *" --mode realtime "* || " $* " == *" --mode=realtime "* ]]; then
  CONFIG=config/experiments/realtime.yaml
  NAME=realtime
fi
OUT="${OUT:-out/$NAME}"
rm -rf "$OUT"
python scripts/run_experiment.py --config "$CONFIG" --out "$OUT" "$@"
python scripts/analyze_bag.py "$OUT/bag" --out "$OUT/analysis"
echo "report: $OUT/analysis/report.md   figures: $OUT/analysis/figures/"
