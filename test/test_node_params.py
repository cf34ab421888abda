"""config/ur5_smfc.yaml: the one parameter file of every node, kept in step with the default experiment."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml
from rclpy.parameter import parameter_dict_from_yaml_file

ROOT = Path(__file__).resolve().parents[1]


def test_config_file_is_the_default_experiment(tmp_path: Path) -> None:
    out = tmp_path / "params.yaml"
    subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "node_params.py"), "--config",
         "config/experiments/default.yaml", "--out", str(out)],
        cwd=ROOT, check=True, capture_output=True, timeout=120,
    )
    assert yaml.safe_load(out.read_text()) == yaml.safe_load((ROOT / "config" / "ur5_smfc.yaml").read_text()), (
        "config/ur5_smfc.yaml is stale: regenerate it with scripts/node_params.py"
    )


def test_rcl_reads_every_node_section() -> None:
    path = str(ROOT / "config" / "ur5_smfc.yaml")
    shared = parameter_dict_from_yaml_file(path, target_nodes=["/**"])
    assert shared["use_sim_time"].value.bool_value is True and shared["dt_s"].value.double_value == 0.001
    for node in ("ur5_hardware", "trajectory_publisher", "ekf_ik", "smfc_controller", "bag_recorder"):
        assert parameter_dict_from_yaml_file(path, target_nodes=[node])
    controller = parameter_dict_from_yaml_file(path, target_nodes=["smfc_controller"])
    assert controller["controller.law"].value.string_value == "smfc"
    assert len(controller["controller.fuzzy_switching.e_centres_rad"].value.double_array_value) == 9


def test_bad_experiment_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("trajectory: {kind: paper_2, radius_m: -1.0}\n")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "node_params.py"), "--config", str(bad), "--out", str(tmp_path / "p.yaml")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2 and "radius_m" in proc.stderr and not (tmp_path / "p.yaml").exists()
