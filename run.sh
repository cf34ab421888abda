#!/usr/bin/env bash
# Set up the project's venv (first use only), then run the default experiment through all
# five node processes in lockstep, recorded to an MCAP bag, and analyse the bag. Each
# experiment, law and mode has a folder of its own, out/<experiment>_<law>_<mode>:
#   out/default_smfc_lockstep/{summary.json,bag/,params.yaml,logs/,analysis/{report.md,metrics.json,figures/}}
# Extra arguments go to run_experiment.py: `--law smc` writes out/default_smc_lockstep,
# `--mode realtime` (the same experiment, the paper's gains, on the 1 kHz wall clock)
# out/default_smfc_realtime; a --config given here wins over the default one (for instance
# config/experiments/realtime.yaml, gains for a busy machine: out/realtime_smfc_realtime).
# A rerun of the same experiment, law and mode replaces that folder, and only it. OUT=DIR
# (or --out DIR) chooses the folder instead; it is never deleted (run_experiment.py refuses
# one that holds a bag already).
set -euo pipefail
cd "$(dirname "$0")"
source scripts/venv.sh
ARGS=(--config config/experiments/default.yaml "$@")  # a later --config wins (argparse)
OWN_FOLDER=1
for arg in "$@"; do [[ "$arg" == --out || "$arg" == --out=* ]] && OWN_FOLDER=0; done
if [[ -n "${OUT:-}" ]]; then
  OWN_FOLDER=0
  ARGS+=(--out "$OUT")
fi
OUT="$(python scripts/run_experiment.py "${ARGS[@]}" --print-out-dir)"
if [[ "$OWN_FOLDER" == 1 ]]; then
  rm -rf -- "$OUT"  # this experiment, law and mode's previous run
fi
python scripts/run_experiment.py "${ARGS[@]}" --out "$OUT"
python scripts/analyze_bag.py "$OUT/bag" --out "$OUT/analysis"
echo "report: $OUT/analysis/report.md   figures: $OUT/analysis/figures/"
