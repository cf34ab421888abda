"""scripts/sweep.py end to end: a bad sweep file is refused before anything runs; SIGINT
halfway leaves the directory consistent and a rerun completes it with the results of an
uninterrupted sweep; the report's replay files reproduce their runs."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
import yaml

from ur5_smfc.core.simulation import simulate
from ur5_smfc.experiment_file import load_experiment
from ur5_smfc.sweep.engine import EngineOptions, execute
from ur5_smfc.sweep.plan import plan_runs
from ur5_smfc.sweep.spec import load_sweep
from ur5_smfc.sweep.store import RunStore, read_table

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "sweep.py"
EXPERIMENTS = ROOT / "config" / "experiments"
SMOKE = ROOT / "config" / "sweeps" / "smoke.yaml"


def _sweep(argv: list[str], timeout_s: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *argv], capture_output=True, text=True, timeout=timeout_s,
                          cwd=ROOT)


@pytest.mark.stack
def test_a_bad_sweep_file_exits_2_before_anything_runs(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    raw = yaml.safe_load(SMOKE.read_text())
    raw["base"] = str(EXPERIMENTS / "default.yaml")
    raw["laws"] = {k: str(EXPERIMENTS / Path(v).name) for k, v in raw["laws"].items()}
    raw["axes"]["payload_kg"] = [0.0, 7.0]
    bad.write_text(yaml.safe_dump(raw))
    out = tmp_path / "out"
    done = _sweep(["--config", str(bad), "--out", str(out), "--workers", "0"])
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == (f"error: {bad}: axes.payload_kg[1]=7.0 is invalid: "
                                   "expected a number in [0, 5] kg")
    assert not out.exists()
    assert _sweep(["--config", str(SMOKE), "--out", str(out), "--workers", "-1"]).returncode == 2
    assert not out.exists()


@pytest.mark.stack
def test_dry_run_lists_the_plan_and_writes_nothing(tmp_path: Path) -> None:
    done = _sweep(["--config", str(SMOKE), "--out", str(tmp_path / "out"), "--dry-run"])
    assert done.returncode == 0, done.stderr
    runs = plan_runs(load_sweep(SMOKE))
    assert "sweep smoke: 8 runs" in done.stdout and runs[7].run_id in done.stdout
    assert not (tmp_path / "out").exists()


@pytest.mark.stack
def test_report_and_replay_files_reproduce_the_runs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    done = _sweep(["--config", str(SMOKE), "--out", str(out), "--workers", "0", "--quiet"])
    assert done.returncode == 0, done.stderr
    rows = read_table(out / "results.parquet")
    assert len(rows) == 8 and [r["index"] for r in rows] == list(range(8))
    report = (out / "report.md").read_text()
    for needle in ("## Answers", "### Where the SMFC stops beating the SMC", "## Worst runs",
                   "figures/ep_vs_max_relative_error.png", "figures/heatmap_max_relative_error_delay_periods.png"):
        assert needle in report
    assert (out / "figures" / "ep_vs_delay_periods.png").stat().st_size > 0
    worst = max(rows, key=lambda r: r["E_p_m"])
    replay = out / "replay" / f"{worst['run_id']}.yaml"
    assert f"python scripts/simulate.py --config {out}/replay/{worst['run_id']}.yaml" in report
    assert simulate(load_experiment(replay)).metrics().position_error_m == worst["E_p_m"]
    again = _sweep(["--config", str(SMOKE), "--out", str(out), "--workers", "0", "--quiet"])
    assert "8 found done, 0 run now" in again.stdout
    assert read_table(out / "results.parquet") == rows


def _records(directory: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((directory / "runs").glob("*.json"))]


RUNS = 24  # the SIGINT sweep's: 2 laws x 12 points


@pytest.mark.stack
def test_sigint_halfway_then_resume(tmp_path: Path) -> None:
    # 24 runs of 1 s; once six are recorded the cluster's processes are frozen (SIGSTOP), the
    # SIGINT sent, then they go on (SIGCONT): at most the runs already under way can finish
    # after the sixth record, so the signal lands mid-sweep however fast the machine is.
    sweep = tmp_path / "sigint.yaml"
    sweep.write_text(yaml.safe_dump({
        "name": "sigint", "base": str(EXPERIMENTS / "default.yaml"), "duration_s": 1.0,
        "laws": {"smfc": str(EXPERIMENTS / "default.yaml"), "pd": str(EXPERIMENTS / "pd.yaml")},
        "axes": {"law": ["smfc", "pd"], "payload_kg": {"low": 0.0, "high": 5.0}},
        "sampling": {"method": "latin_hypercube", "samples": RUNS // 2, "seed": 1}}))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, str(SCRIPT), "--config", str(sweep), "--out", str(out), "--workers", "2",
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        deadline = time.monotonic() + 180
        while len(list((out / "runs").glob("*.json"))) < 6:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no runs recorded in 180 s"
            time.sleep(0.05)
        children = psutil.Process(proc.pid).children(recursive=True)
        for child in children:
            child.suspend()
        os.kill(proc.pid, signal.SIGINT)
        for child in children:
            child.resume()
        stdout, stderr = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    assert proc.returncode == 130, stderr
    assert "interrupted:" in stderr and "rerun the same command to resume" in stderr
    gone_by = time.monotonic() + 30
    while any(c.is_running() and c.status() != psutil.STATUS_ZOMBIE for c in children) and time.monotonic() < gone_by:
        time.sleep(0.1)
    assert not any(c.is_running() and c.status() != psutil.STATUS_ZOMBIE for c in children)
    # consistent: every record whole, no temporaries, the table holds exactly the records
    records = _records(out)
    assert 6 <= len(records) < RUNS
    assert not list((out / "runs").glob(".*"))
    table = read_table(out / "results.parquet")
    assert sorted(r["run_id"] for r in table) == sorted(r["run_id"] for r in records)
    # the rerun runs only the rest
    done = _sweep(["--config", str(sweep), "--out", str(out), "--workers", "0", "--quiet"])
    assert done.returncode == 0, done.stderr
    assert f"{len(records)} found done, {RUNS - len(records)} run now" in done.stdout
    resumed = read_table(out / "results.parquet")
    fresh = execute(plan_runs(load_sweep(sweep)), RunStore(tmp_path / "fresh"), EngineOptions(workers=0)).records
    timing = {"wall_time_s", "sim_wall_time_s", "worker", "index"}
    assert len(resumed) == RUNS
    for row in resumed:
        expected = {k: v for k, v in fresh[row["run_id"]].items() if k not in timing}
        got = {k: v for k, v in row.items() if k not in timing}
        assert {k: v for k, v in got.items() if not (isinstance(v, float) and math.isnan(v))} == {
            k: v for k, v in expected.items() if not (isinstance(v, float) and math.isnan(v))}
