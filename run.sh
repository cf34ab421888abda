#!/usr/bin/env bash
# Set up the project's venv (first use only), then run the default experiment through all
# five node processes in lockstep, recorded to an MCAP bag, and analyse the bag:
#   out/default/summary.json, out/default/bag/, out/default/analysis/{report.md,metrics.json,figures/}
# Extra arguments go to run_experiment.py (e.g. --mode realtime, --law smc).
set -euo pipefail
cd "$(dirname "$0")"
source scripts/venv.sh
OUT="${OUT:-out/default}"
rm -rf "$OUT"
python scripts/run_experiment.py --config config/experiments/default.yaml --out "$OUT" "$@"
python scripts/analyze_bag.py "$OUT/bag" --out "$OUT/analysis"
echo "report: $OUT/analysis/report.md   figures: $OUT/analysis/figures/"
