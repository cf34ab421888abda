"""scripts/simulate.py and scripts/reproduce_table3.py end to end, on short trajectories.

Each script runs as its own process (as a user would start it); the outputs are checked
against the in-process simulation of the same configuration.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from ur5_smfc.analysis.table3 import PAPER_TABLE3
from ur5_smfc.core.simulation import simulate
from ur5_smfc.experiment_file import load_experiment

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = ROOT / "scripts"
DEFAULT = ROOT / "config" / "experiments" / "default.yaml"
PNG = b"\x89PNG\r\n\x1a\n"


def _run(script: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPTS / script), *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def _short_config(tmp_path: Path, duration_s: float = 0.3, **changes) -> Path:
    raw = yaml.safe_load(DEFAULT.read_text())
    raw["trajectory"]["duration_s"] = duration_s
    for section, values in changes.items():
        raw[section] = {**raw.get(section, {}), **values}
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.stack
def test_simulate_script_writes_summary_arrays_and_figures(tmp_path: Path) -> None:
    config_path = _short_config(tmp_path)
    out = tmp_path / "run"
    proc = _run("simulate.py", "--config", config_path, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "E_p (eq. 48)" in proc.stdout
    assert "s simulated" in proc.stderr  # the progress line

    summary = json.loads((out / "summary.json").read_text())
    reference = simulate(load_experiment(config_path))
    m = reference.metrics().to_dict()
    # The same loop in another process: the same numbers, exactly.
    assert summary["E_p"] == m["position_error_m"] and summary["E_o"] == m["orientation_error"]
    assert summary["tracking"] == m
    assert summary["law"] == "smfc" and summary["mode"] == "in_process"
    assert summary["steps"]["samples"] == summary["steps_planned"] == 301
    assert summary["steps"]["dt_s"] == pytest.approx(1e-3) and summary["steps"]["missing_steps"] == 0
    assert summary["feasibility"]["feasible"] is True
    assert summary["timing"]["wall_time_s"] > 0 and summary["timing"]["steps_per_s"] > 0
    assert summary["torque"]["saturation_fraction_any"] == 0.0
    assert max(summary["torque"]["peak_fraction_of_limit"]) <= 1.0
    assert summary["ik"]["failures"] == 0

    with np.load(out / "result.npz") as arrays:
        for name in ("t", "q", "qd", "tau", "tau_command", "q_ref", "qd_ref", "qdd_ref", "saturated"):
            np.testing.assert_array_equal(arrays[name], getattr(reference, name), err_msg=name)
        assert arrays["pose"].shape == (301, 4, 4)
        assert list(arrays["joint_names"])[0] == "shoulder_pan_joint"

    names = {"joints", "orientation", "cartesian_xyz", "xy_plane", "tracking_error", "torques"}
    assert {Path(p).stem for p in summary["outputs"]["figures"]} == names
    for name in names:
        data = (out / "figures" / f"{name}.png").read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000


@pytest.mark.stack
def test_simulate_script_overrides_law_seed_and_duration(tmp_path: Path) -> None:
    out = tmp_path / "pd"
    proc = _run("simulate.py", "--config", DEFAULT, "--out", out, "--law", "pd", "--seed", "4",
                "--duration", "0.1", "--no-figures", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # --quiet: no progress line
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["law"], summary["uncertainty_seed"], summary["steps"]["samples"]) == ("pd", 4, 101)
    assert summary["outputs"]["figures"] == [] and not (out / "figures").exists()


@pytest.mark.stack
def test_simulate_script_refuses_the_printed_trajectory_2_before_anything_moves(tmp_path: Path) -> None:
    config_path = _short_config(tmp_path, trajectory={"radius_m": 1.0})
    out = tmp_path / "refused"
    proc = _run("simulate.py", "--config", config_path, "--out", out)
    assert proc.returncode == 2
    assert "reach" in proc.stderr
    assert not out.exists()


@pytest.mark.stack
def test_simulate_script_names_a_bad_key(tmp_path: Path) -> None:
    config_path = _short_config(tmp_path, controller={"lambda": "fifty"})
    proc = _run("simulate.py", "--config", config_path, "--out", tmp_path / "bad")
    assert proc.returncode == 2
    assert "controller.lambda" in proc.stderr and str(config_path) in proc.stderr


@pytest.mark.stack
def test_reproduce_table3_script_on_short_trajectories(tmp_path: Path) -> None:
    out = tmp_path / "table3"
    proc = _run("reproduce_table3.py", "--out", out, "--seeds", "2", "--duration", "0.2", "--jobs", "2")
    assert proc.returncode == 0, proc.stderr
    assert "runs" in proc.stderr and "100.0 %" in proc.stderr  # the progress line
    table = json.loads((out / "table3.json").read_text())
    assert table["schema"] == "ur5_smfc.table3/1"
    assert table["conditions"]["seeds"] == [0, 1] and table["conditions"]["friction"] == "kufieta"
    assert set(table["trajectories"]) == {"trajectory_2", "trajectory_1"}
    for tname, tr in table["trajectories"].items():
        assert tr["steps"] == 201 and tr["feasibility"]["feasible"] is True
        assert list(tr["laws"]) == ["pd", "smc", "smfc"]
        for law, entry in tr["laws"].items():
            assert entry["n_seeds"] == 2 and [r["seed"] for r in entry["per_seed"]] == [0, 1]
            values = [r["E_p_m"] for r in entry["per_seed"]]
            assert entry["E_p_m"]["mean"] == pytest.approx(np.mean(values))
            assert entry["E_p_m"]["std"] == pytest.approx(np.std(values, ddof=1))
            assert entry["paper"] == (dict(PAPER_TABLE3[law]) if tname == "trajectory_2" else None)
            assert max(entry["peak_torque_fraction_max"]) <= 1.0
    # A seed of the table is the in-process run of that configuration.
    config = load_experiment(DEFAULT).with_changes(
        trajectory={**load_experiment(DEFAULT).section("trajectory"), "duration_s": 0.2},
        uncertainty={"seed": 1, "max_relative_error": 0.1},
    )
    seed1 = table["trajectories"]["trajectory_2"]["laws"]["smfc"]["per_seed"][1]
    assert seed1["E_p_m"] == simulate(config).metrics().position_error_m
    assert table["checks"]["no_applied_torque_over_limit"]["passed"]
    assert table["checks"]["trajectory_1_smfc_beats_pd_E_p"]["passed"]

    md = (out / "table3.md").read_text()
    assert "| SMFC (proposed) |" in md and "8.255e-05" in md and "±" in md and "## Checks" in md
    figures = table["figures"]
    assert "figures/table3.png" in figures
    for tname in ("trajectory_1", "trajectory_2"):
        for stem in ("smfc_joints", "smfc_orientation", "smfc_cartesian_xyz", "smfc_xy_plane",
                     "compare_xy_plane", "compare_tracking_error"):
            assert f"figures/{tname}_{stem}.png" in figures
    for f in figures:
        assert (out / f).read_bytes().startswith(PNG)
        assert f"]({f})" in md
