"""The models against a real UR5 (CB3): skipped where ../shared/data/ur5_recorded is absent."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ur5_smfc.analysis.ur5_logs import RecordedDataError, load_movement, movement_dirs
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import robot_parameters

ROOT = Path(__file__).resolve().parents[1]


def test_fk_of_ur5_cb3_matches_recorded_tcp(recorded_data_dir: Path) -> None:
    model = Ur5Model(robot_parameters("ur5_cb3"))
    dirs = movement_dirs(recorded_data_dir)
    assert len(dirs) == 2
    for directory in dirs:
        mv = load_movement(directory, ("q_actual", "tool_vector"))
        assert len(mv.t_s) > 2000
        err = [np.linalg.norm(model.forward_kinematics(q)[:3, 3] - tv[:3]) for q, tv in zip(mv["q_actual"], mv["tool_vector"])]
        assert max(err) < 2e-5, f"{directory.name}: max FK error {max(err):.2e} m"


def test_paper_set_is_about_a_fifth_of_a_millimetre_off(recorded_data_dir: Path) -> None:
    model = Ur5Model(robot_parameters("paper"))
    mv = load_movement(movement_dirs(recorded_data_dir)[0], ("q_actual", "tool_vector"))
    err = [np.linalg.norm(model.forward_kinematics(q)[:3, 3] - tv[:3]) for q, tv in zip(mv["q_actual"], mv["tool_vector"])]
    assert 1e-4 < float(np.mean(err)) < 5e-4


@pytest.mark.stack
def test_dynamics_comparison_script_reports_rms(recorded_data_dir: Path) -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "compare_recorded_dynamics.py"), "--data", str(recorded_data_dir)],
        capture_output=True, text=True, timeout=120, check=True,
    )
    report = json.loads(out.stdout)
    for movement in report.values():
        recorded = np.array(movement["dynamics"]["rms_recorded_torque_nm"])
        for name in ("ur5_cb3, no rotor inertia", "ur5_cb3, 0.1 kg m^2 rotor inertia", "ur5_identified"):
            rms = np.array(movement["dynamics"][name]["rms_error_nm"])
            assert rms.shape == (6,) and np.all(np.isfinite(rms))
            # The shoulder-lift joint carries the most gravity torque; the model explains most of it.
            assert rms[1] < 0.2 * recorded[1]
        # The identified rotor inertia explains what the others miss; friction is not in m_target.
        identified = movement["dynamics"]["ur5_identified"]
        assert np.all(np.array(identified["rms_error_nm"]) < np.array(movement["dynamics"]["ur5_cb3, 0.1 kg m^2 rotor inertia"]["rms_error_nm"]))
        assert np.all(np.array(identified["rms_error_with_friction_nm"]) > np.array(identified["rms_error_nm"]))


def test_missing_or_malformed_logs_are_named(tmp_path: Path) -> None:
    with pytest.raises(RecordedDataError, match="log_q_actual.csv: missing"):
        load_movement(tmp_path)
    (tmp_path / "log_q_actual.csv").write_text("0.0, 1, 2\n")
    with pytest.raises(RecordedDataError, match="expected 7 columns"):
        load_movement(tmp_path, ("q_actual",))


def test_alignment_drops_unmatched_rows(tmp_path: Path) -> None:
    rows = "\n".join(f"{0.008 * k:.6f}" + ", 0.1" * 6 for k in range(10))
    (tmp_path / "log_q_actual.csv").write_text(rows + "\n")
    (tmp_path / "log_tool_vector.csv").write_text("\n".join(rows.splitlines()[:7]) + "\n")
    mv = load_movement(tmp_path, ("q_actual", "tool_vector"))
    assert len(mv.t_s) == 7 and mv["tool_vector"].shape == (7, 6)
