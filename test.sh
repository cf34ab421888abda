#!/usr/bin/env bash
# Set up the project's venv (first use only) and run the tests (README, "Tests").
#   bash test.sh                 every tier: unit (two workers), stack (three), then realtime,
#                                each its own pytest run; a closing line sums the three
#   bash test.sh PYTEST ARGS     pytest with these arguments, e.g. `bash test.sh -m unit`
# Tiers (pytest markers): unit (in process, no DDS), stack (processes in lockstep or virtual
# time), realtime (the wall clock, judged against a baseline measured beside it).
set -euo pipefail
cd "$(dirname "$0")"
source scripts/venv.sh
if [ "$#" -gt 0 ]; then
  exec python -m pytest "$@"
fi
REPORTS="$(mktemp -d)"
trap 'rm -rf "$REPORTS"' EXIT
status=0
for tier in unit stack realtime; do
  workers=()
  [ "$tier" = unit ] && workers=(-n 2)
  # lockstep and virtual time do not depend on the load: three workers (their processes wait
  # on one another much of the time), one module each at a time
  [ "$tier" = stack ] && workers=(-n 3 --dist loadgroup)
  echo "=== tier $tier" >&2
  code=0
  python -m pytest -m "$tier" "${workers[@]}" --junitxml="$REPORTS/$tier.xml" || code=$?
  # 5: no test in the tier (a filtered run); anything else but 0 fails the suite
  if [ "$code" -ne 0 ] && [ "$code" -ne 5 ]; then status=1; fi
done
python - "$REPORTS" <<'PY'
import sys, pathlib, xml.etree.ElementTree as ET
total = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
for path in sorted(pathlib.Path(sys.argv[1]).glob("*.xml")):
    for suite in ET.parse(path).getroot().iter("testsuite"):
        for key in total:
            total[key] += int(suite.get(key, 0))
failed = total["failures"] + total["errors"]
passed = total["tests"] - failed - total["skipped"]
print(f"total: {passed} passed, {failed} failed, {total['skipped']} skipped")
PY
exit "$status"
