"""scripts/analyze_bag.py end to end, in subprocesses, on synthetic bags (no ROS node running)."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from test_analysis import N_STEPS, Run, _truncated_copy, assert_real_png, check_figures, expected, write_bag
from test_batched_references import MIXED, batches, write_batched_bag
from ur5_smfc.analysis.bag_analysis import metrics_from_bag

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "analyze_bag.py"

# Runs the script's main() in a fresh interpreter, then checks what it imported.
_PROBE = """
import runpy, sys
sys.argv = [{script!r}] + {args!r}
try:
    runpy.run_path({script!r}, run_name="__main__")
    code = 0
except SystemExit as exit_:
    code = exit_.code
import matplotlib
assert "rclpy" not in sys.modules, "rclpy was imported on the analysis path"
assert not any(m.startswith("rclpy.") for m in sys.modules)
assert matplotlib.get_backend().lower() == "agg", matplotlib.get_backend()
sys.exit(code)
"""


def _run(*args: str | Path, probe: bool = False) -> subprocess.CompletedProcess[str]:
    argv = [str(a) for a in args]
    cmd = [sys.executable, "-c", _PROBE.format(script=str(SCRIPT), args=argv)] if probe else [
        sys.executable, str(SCRIPT), *argv]
    env = {"PATH": "/usr/bin:/bin", "MPLBACKEND": "TkAgg", "HOME": str(Path.home())}  # a GUI backend asked for
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)


def _load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("analyze_bag_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@dataclass
class Result:
    """Exit status and output of one in-process run of the script's main()."""

    returncode: int
    stdout: str
    stderr: str


@pytest.fixture()
def main(capsys: pytest.CaptureFixture[str]) -> Callable[..., Result]:
    """Run ``analyze_bag.main(argv)`` in this process (argparse exits become exit codes)."""
    script = _load_script()

    def run(*args: str | Path) -> Result:
        capsys.readouterr()
        try:
            code = script.main([str(a) for a in args])
        except SystemExit as exit_:
            code = int(exit_.code or 0)
        out = capsys.readouterr()
        return Result(code, out.out, out.err)

    return run


@pytest.fixture(scope="module")
def experiment_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run directory as run_experiment.py writes it: DIR/bag and DIR/summary.json."""
    run_dir = tmp_path_factory.mktemp("exp") / "smfc_default"
    bag = write_bag(run_dir / "bag", custom_data={"law": "smfc"})
    (run_dir / "summary.json").write_text(json.dumps({"law": "smfc", "metrics": metrics_from_bag(bag)}, indent=2))
    return run_dir


@pytest.mark.stack
def test_one_bag_end_to_end_without_rclpy(experiment_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = _run(experiment_dir / "bag", "--out", out, probe=True)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["figures", "metrics.json", "report.md"]
    metrics = json.loads((out / "metrics.json").read_text())
    check_figures(metrics, expected(Run()))
    # summary.json (written from metrics_from_bag during the run) is reproduced exactly
    summary = json.loads((experiment_dir / "summary.json").read_text())["metrics"]
    for key in ("E_p", "E_o", "tracking", "torque", "steps", "streams", "ik", "timing", "controller"):
        assert metrics[key] == summary[key], key
    assert "numbers compared with the analysis, all equal" in res.stdout
    report = (out / "report.md").read_text()
    assert "numbers shared with this analysis are equal" in report and report.startswith("# Run `smfc`")
    # the summary opens the report; the diagnostics are in its appendix
    assert report.index("## Summary") < report.index("## Tracking") < report.index("## Appendix")
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert figures == ["cartesian_xyz.png", "joints.png", "orientation.png", "torques.png", "tracking_error.png",
                       "xy_plane.png"]
    for name in figures:
        assert f"](figures/{name})" in report
        assert_real_png(out / "figures" / name)


def test_check_summary_detects_a_difference(experiment_dir: Path, tmp_path: Path, main: Callable[..., Result]) -> None:
    run_dir = tmp_path / "edited"
    shutil.copytree(experiment_dir, run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    summary["metrics"]["E_o"] = float(np.nextafter(summary["metrics"]["E_o"], 1.0))
    (run_dir / "summary.json").write_text(json.dumps(summary))
    res = main(run_dir / "bag", "--out", tmp_path / "out", "--no-figures", "--check-summary")
    assert res.returncode == 3, res.stderr
    assert "E_o: summary" in res.stderr and "differs" in res.stderr
    assert not (tmp_path / "out" / "figures").exists()
    # without --check-summary the difference is reported, not fatal
    res = main(run_dir / "bag", "--out", tmp_path / "out2", "--no-figures")
    assert res.returncode == 0 and "numbers compared with the analysis, 1 differ" in res.stdout
    report = (tmp_path / "out2" / "report.md").read_text()
    assert "shared with this analysis differ from it" in report and "**1 of 118 numbers differ**" in report


def test_truncated_bag_strict_error_or_partial_analysis(tmp_path: Path, main: Callable[..., Result]) -> None:
    full = write_bag(tmp_path / "src" / "cut", chunk_size_bytes=4096)
    (tmp_path / "damaged").mkdir()
    cut = _truncated_copy(full, tmp_path / "damaged", 0.5)
    res = main(cut, "--out", tmp_path / "strict", "--strict", "--no-figures")
    assert res.returncode == 1
    assert str(cut / "cut.mcap") in res.stderr and "ends without its footer" in res.stderr
    assert "without --strict" in res.stderr
    res = main(cut, "--out", tmp_path / "partial", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert "warning" in res.stderr and "read through recovery" in res.stderr
    metrics = json.loads((tmp_path / "partial" / "metrics.json").read_text())
    n = metrics["steps"]["samples"]
    assert 0 < n < 500 and metrics["recovery"]["source"] == str(cut / "cut.mcap")
    check_figures(metrics, expected(Run(), np.arange(n)))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"garbage, not a bag")
    res = main(bad, "--out", tmp_path / "bad")
    assert res.returncode == 1 and str(bad) in res.stderr and "bad magic" in res.stderr


def test_three_laws_give_the_table3_comparison(tmp_path: Path, main: Callable[..., Result]) -> None:
    runs = {
        "pd": Run(offset_m=np.array([0.0, 6e-3, 8e-3]), angle_rad=0.02),
        "smc": Run(offset_m=np.array([3e-3, 0.0, 4e-3]), angle_rad=0.014),
        "smfc": Run(offset_m=np.array([6e-5, 8e-5, 0.0]), angle_rad=4e-4),
    }
    bags = [write_bag(tmp_path / f"{law}_run" / "bag", run, law=law) for law, run in runs.items()]
    out = tmp_path / "cmp"
    res = main(*bags, "--out", out, "--labels", "PD controller", "SMC method", "SMFC", "--figures", "comparison")
    assert res.returncode == 0, res.stderr
    table = json.loads((out / "comparison.json").read_text())
    assert [r["label"] for r in table["rows"]] == ["PD controller", "SMC method", "SMFC"]
    for row, run in zip(table["rows"], runs.values()):
        assert row["E_p_m"] == pytest.approx(np.linalg.norm(run.offset_m), rel=1e-9)
        assert row["E_o"] == pytest.approx(2 * np.sin(run.angle_rad / 4), rel=1e-7)
    assert not (out / "comparison.md").exists()  # the comparison is the README's report.md
    md = (out / "report.md").read_text()
    # mode, law and the paper's row of that law beside each run; the hardware's timing per run
    assert "| PD controller | lockstep | pd | 0.01 | 0.01 | 0.0104 | 0.0049 |" in md
    assert "| SMFC | lockstep | smfc | 0.0001 | 0.0002 | 8.255e-05 | 0.0002086 |" in md
    assert "These runs differ in their laws" in md
    assert "| run | mode | periods | late | missing | of which overrun |" in md and "| SMFC | lockstep | 499 |" in md
    assert {r["mode"] for r in table["rows"]} == {"lockstep"}
    assert "[SMC method](SMC_method/report.md)" in md
    for label in ("PD_controller", "SMC_method", "SMFC"):
        assert (out / label / "metrics.json").is_file() and (out / label / "report.md").is_file()
        assert not (out / label / "figures").exists()  # --figures comparison
    figures = sorted((out / "figures").iterdir())
    assert [p.name for p in figures] == [
        "compare_joints.png", "compare_metrics.png", "compare_torques.png", "compare_tracking_error.png",
        "compare_xy_plane.png",
    ]
    for p in figures:
        assert_real_png(p)
        assert f"](figures/{p.name})" in md
    # labels from the directory names when none are given
    res = main(*bags[:2], "--out", tmp_path / "cmp2", "--no-figures")
    assert res.returncode == 0, res.stderr
    rows = json.loads((tmp_path / "cmp2" / "comparison.json").read_text())["rows"]
    assert [r["label"] for r in rows] == ["pd_run", "smc_run"]


def test_command_line_errors(tmp_path: Path, experiment_dir: Path, main: Callable[..., Result]) -> None:
    res = main(experiment_dir / "bag", "--out", tmp_path / "x", "--labels", "a", "b")
    assert res.returncode == 2 and "--labels gives 2 names for 1 bags" in res.stderr
    res = main(experiment_dir / "bag", "--out", tmp_path / "x", "--tcp-pose-topic", "tcp_pose")
    assert res.returncode == 2 and "fully qualified" in res.stderr
    res = main(experiment_dir / "bag", "--out", tmp_path / "x", "--joint-states-topic", "/other", "--no-figures")
    assert res.returncode == 1 and "/other is not in the bag" in res.stderr
    res = main("--help")
    assert res.returncode == 0 and "comparison.json" in res.stdout


def test_batched_reference_bag_and_the_path_topic_option(tmp_path: Path, main: Callable[..., Result]) -> None:
    steps = range(N_STEPS)
    bag = write_batched_bag(tmp_path / "batched_run" / "bag", joint_messages=batches(MIXED, steps),
                            path_messages=batches((10,), steps), path_topic="/desired_path")
    res = main(bag, "--out", tmp_path / "default", "--no-figures")
    assert res.returncode == 0, res.stderr
    assert "need /cartesian_reference or /cartesian_path" in res.stderr  # /desired_path is not looked at
    assert json.loads((tmp_path / "default" / "metrics.json").read_text())["E_p"] is None
    res = main(bag, "--out", tmp_path / "out", "--no-figures", "--cartesian-path-topic", "/desired_path")
    assert res.returncode == 0 and res.stderr == "", res.stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    check_figures(metrics, expected(Run()))
    assert metrics["streams"]["/desired_path"] == {"samples": N_STEPS, "duplicates": 0, "dropped": 0}
    assert "`/desired_path`" in (tmp_path / "out" / "report.md").read_text()
    res = main(bag, "--out", tmp_path / "x", "--cartesian-path-topic", "/cartesian_reference")
    assert res.returncode == 2 and "must differ" in res.stderr
    assert "--cartesian-path-topic" in main("--help").stdout
