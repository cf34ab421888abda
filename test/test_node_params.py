"""config/ur5_smfc.yaml: the one parameter file of every node, kept in step with the default experiment."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess, stop_all
from ur5_smfc.launch.readiness import ReadinessProbe

ROOT = Path(__file__).resolve().parents[1]


def _same(a: object, b: object, path: str = "") -> list[str]:
    """Where two parsed YAML documents differ; computed floats (the IK's initial positions)
    may differ in their last bits between CPUs, so floats compare to 1e-12 relative."""
    if isinstance(a, dict) and isinstance(b, dict):
        keys = sorted(set(a) | set(b), key=str)
        return [d for k in keys for d in _same(a.get(k), b.get(k), f"{path}/{k}")]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _same(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float):
        return [] if a == pytest.approx(b, rel=1e-12, abs=1e-15) else [f"{path}: {a!r} != {b!r}"]
    return [] if a == b and type(a) is type(b) else [f"{path}: {a!r} != {b!r}"]


def test_float_comparison_of_parameter_files() -> None:
    assert _same({"a": [0.360572812154974]}, {"a": [0.36057281215497394]}) == []
    assert _same({"a": [0.36]}, {"a": [0.37]}) == ["/a[0]: 0.36 != 0.37"]
    assert _same({"a": 1}, {"a": 1.0}) and _same({"a": 1}, {"b": 1})


@pytest.mark.stack
def test_config_file_is_the_default_experiment(tmp_path: Path) -> None:
    out = tmp_path / "params.yaml"
    subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "node_params.py"), "--config",
         "config/experiments/default.yaml", "--out", str(out)],
        cwd=ROOT, check=True, capture_output=True, timeout=120,
    )
    differences = _same(yaml.safe_load(out.read_text()), yaml.safe_load((ROOT / "config" / "ur5_smfc.yaml").read_text()))
    assert not differences, f"config/ur5_smfc.yaml is stale (regenerate it with scripts/node_params.py): {differences}"


@pytest.mark.stack
def test_bad_experiment_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("trajectory: {kind: paper_2, radius_m: -1.0}\n")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "node_params.py"), "--config", str(bad), "--out", str(tmp_path / "p.yaml")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2 and "radius_m" in proc.stderr and not (tmp_path / "p.yaml").exists()


@pytest.mark.stack
def test_every_parameter_is_described_and_read_only_however_it_was_set(tmp_path: Path) -> None:
    """ros2 param describe / set, as a user would (the node's own parameter services)."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import DescribeParameters, ListParameters, SetParameters

    params = ROOT / "config" / "ur5_smfc.yaml"
    with acquire_domain() as domain:
        node = NodeProcess("smfc_controller", domain=domain, log_dir=tmp_path, params_files=[params],
                           parameters={"controller.lambda": 40.0})
        try:
            node.start()
            with ReadinessProbe(domain) as probe:
                probe.wait_for_nodes(["smfc_controller"], timeout_s=60, watch=[node])

                def call(srv_type: type, name: str, request: object) -> object:
                    client = probe.node.create_client(srv_type, f"/smfc_controller/{name}")
                    probe.spin_until(client.service_is_ready, timeout_s=30, what=f"{name} service", watch=[node])
                    future = client.call_async(request)
                    probe.spin_until(future.done, timeout_s=30, what=f"{name} answer", watch=[node])
                    return future.result()

                names = call(ListParameters, "list_parameters", ListParameters.Request()).result.names
                described = call(DescribeParameters, "describe_parameters",
                                 DescribeParameters.Request(names=list(names))).descriptors
                refused = call(SetParameters, "set_parameters", SetParameters.Request(parameters=[Parameter(
                    name="controller.lambda",
                    value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=10.0))])).results
        finally:
            stop_all([node])
    by_name = {d.name: d for d in described}
    ours = [n for n in names if n.split(".")[0] in ("controller", "robot", "uncertainty") or n in ("law", "dt_s")]
    assert "controller.lambda" in ours and "controller.fuzzy_switching.e_centres_rad" in ours
    for name in ours:  # from the file, from -p, or the table's default
        d = by_name[name]
        assert d.description and d.read_only, name
        assert d.additional_constraints or d.floating_point_range or d.integer_range, name
    assert "eq. 20" in by_name["controller.lambda"].description
    assert not refused[0].successful and "read-only" in refused[0].reason
