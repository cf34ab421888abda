"""scripts/stress_suite.py: its burners starve the machine as it says, pytest's verdict
comes back, the burners end with it, and a bad value is refused before anything runs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "stress_suite.py"

# A test the script runs: a plain spinning loop that writes its longest gap [s] (the time
# the burners took the core from it) to $GAP_FILE.
PROBE = '''
import os, time

def test_spin():
    end = time.monotonic() + float(os.environ["SPIN_S"])
    last = time.monotonic()
    longest = 0.0
    while last < end:
        now = time.monotonic()
        longest, last = max(longest, now - last), now
    open(os.environ["GAP_FILE"], "w").write(repr(longest))
'''


def _run(args: list[str], env: dict[str, str] | None = None, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=timeout_s, check=False,
                          env={**os.environ, **(env or {})})


def _pids(stdout: str) -> list[int]:
    line = next(x for x in stdout.splitlines() if "burners on cpus" in x)
    return [int(p) for p in line.split("pids [")[1].rstrip("]").split(", ")]


def _probe(tmp_path: Path, args: list[str], spin_s: float) -> tuple[subprocess.CompletedProcess[str], float]:
    test = tmp_path / "test_probe.py"
    test.write_text(PROBE)
    gap = tmp_path / "gap"
    out = _run([*args, "--", "-q", "-p", "no:cacheprovider", str(test)],
               {"SPIN_S": str(spin_s), "GAP_FILE": str(gap)})
    if out.returncode == 2 and "is not allowed here" in out.stderr:
        pytest.skip(out.stderr.strip())
    return out, float(gap.read_text()) if gap.exists() else 0.0


@pytest.mark.parametrize(("args", "spin_s", "least_gap_s"), [
    (["--pattern", "stall", "--burst-ms", "200"], 5.0, 0.15),  # the first burst comes 1 to 4 s in
    (["--pattern", "steal", "--busy-ms", "4", "--period-ms", "10"], 1.0, 0.003),
], ids=["stall", "steal"])
@pytest.mark.realtime
def test_the_burners_take_the_cores_and_end_with_the_tests(tmp_path: Path, args: list[str], spin_s: float,
                                                            least_gap_s: float) -> None:
    out, gap_s = _probe(tmp_path, args, spin_s)
    assert out.returncode == 0, out.stdout + out.stderr
    assert gap_s >= least_gap_s, f"the spinning test's longest gap was {gap_s * 1e3:.1f} ms"
    assert "stress_suite: pytest exited 0" in out.stdout
    for pid in _pids(out.stdout):  # ended by PID (a reused PID would not be one of ours: checked by name)
        cmdline = Path(f"/proc/{pid}/cmdline")
        assert not cmdline.exists() or b"multiprocessing" not in cmdline.read_bytes(), pid


@pytest.mark.realtime  # beside burners at SCHED_FIFO 99
def test_a_failing_test_fails_the_run(tmp_path: Path) -> None:
    test = tmp_path / "test_fails.py"
    test.write_text("def test_fails():\n    assert False\n")
    out = _run(["--pattern", "steal", "--busy-ms", "1", "--", "-q", "-p", "no:cacheprovider", str(test)])
    if out.returncode == 2 and "is not allowed here" in out.stderr:
        pytest.skip(out.stderr.strip())
    assert out.returncode == 1 and "stress_suite: pytest exited 1" in out.stdout, out.stdout + out.stderr


@pytest.mark.parametrize(("args", "message"), [
    (["--pattern", "storm"], "invalid choice: 'storm'"),
    ([], "the following arguments are required: --pattern"),
    (["--pattern", "stall", "--burst-ms", "2000"], "--burst-ms=2000 is invalid: expected 1 to 900 ms"),
    (["--pattern", "steal", "--busy-ms", "10", "--period-ms", "10"], "--busy-ms=10 is invalid"),
    (["--pattern", "steal", "--period-ms", "0"], "--period-ms=0 is invalid"),
], ids=["pattern", "missing", "burst", "busy", "period"])
@pytest.mark.stack
def test_bad_values_are_refused_before_any_burner_starts(args: list[str], message: str) -> None:
    out = _run([*args, "--", "-q", "test/test_rotations.py"], timeout_s=30)
    assert out.returncode == 2 and message in out.stderr, out.stderr
    assert "burners on cpus" not in out.stdout
