"""Offline bag analysis (ur5_smfc.analysis): metrics of synthetic bags written with rosbags alone.

The synthetic run has closed-form figures: the actual flange position is the desired one
plus a constant offset (E_p = |offset|), the actual orientation is the desired one turned
by a fixed angle a about a fixed axis (E_o = 2 sin(a/4), error angle a), each joint lags
its reference by +-c_j (RMS and max error c_j), and the torque commands saturate on known
steps.
"""

from __future__ import annotations

import json
import shutil
import warnings
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.image import imread

from ur5_smfc.analysis.bag_analysis import (
    METRICS_SCHEMA,
    BagAnalysisError,
    BagAnalysisWarning,
    TopicNames,
    analyze_bag,
    bag_label,
    compare_with_summary,
    comparison_table,
    metrics_from_bag,
)
from ur5_smfc.analysis.bag_figures import joint_tracking_figure, run_figures
from ur5_smfc.analysis.report import comparison_report, run_report
from ur5_smfc.bag.errors import BagReadError, BagRecoveryWarning
from ur5_smfc.bag.writer import BagWriter, jazzy_typestore
from ur5_smfc.core.robot import JOINT_NAMES
from ur5_smfc.core.rotations import matrix_to_quaternion, rotvec_to_matrix

TS = jazzy_typestore()
T = TS.types
DT_NS = 1_000_000
N_STEPS = 500
LIMITS = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
JOINT_LAG = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) * 1e-3  # c_j [rad]
# Messages carry the joints in another order than JOINT_NAMES: the reader must reorder.
MSG_ORDER = [2, 0, 1, 5, 3, 4]
MSG_NAMES = [JOINT_NAMES[i] for i in MSG_ORDER]


@dataclass
class Run:
    """A synthetic run: what is written, and the closed-form figures."""

    offset_m: np.ndarray = field(default_factory=lambda: np.array([3e-4, -4e-4, 0.0]))  # |offset| = 5e-4
    angle_rad: float = 0.01
    axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 2.0, 2.0]) / 3.0)
    steps: int = N_STEPS

    def t(self) -> np.ndarray:
        return np.arange(self.steps) * (DT_NS * 1e-9)

    def p_desired(self) -> np.ndarray:
        t = self.t()
        w = 2 * np.pi / 0.5
        return np.stack([0.4 + 0.1 * np.cos(w * t), 0.1 + 0.1 * np.sin(w * t), 0.3 + 0.01 * t], axis=1)

    def R_desired(self) -> np.ndarray:
        t = self.t()
        rv = np.stack([0.2 + 0 * t, -0.1 + 0.3 * t, 0.5 * t], axis=1)
        return rotvec_to_matrix(rv)

    def R_actual(self) -> np.ndarray:
        # R_d R_a^T = R_err (angle a about axis) <=> R_a = R_err^T R_d
        err = rotvec_to_matrix(self.angle_rad * self.axis)
        return np.einsum("ji,njk->nik", err, self.R_desired())

    def q_ref(self) -> np.ndarray:
        t = self.t()[:, None]
        return 0.3 * np.sin(2.0 * t + np.arange(6)) + np.array([0.0, -1.5, 1.2, -1.2, -1.57, 0.0])

    def q(self) -> np.ndarray:
        sign = np.where(np.arange(self.steps) % 2 == 0, 1.0, -1.0)[:, None]
        return self.q_ref() - sign * JOINT_LAG

    def tau_command(self) -> np.ndarray:
        k = np.arange(self.steps)[:, None]
        tau = 10.0 * np.cos(0.01 * k + np.arange(6)) * np.array([5, 5, 5, 1, 1, 1])
        tau[:50, 0] = 200.0  # clipped to 150
        tau[100:125, 3] = -30.0  # clipped to -28
        return tau


def _time(ns: int) -> Any:
    return T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns: int, frame: str = "") -> Any:
    return T["std_msgs/msg/Header"](stamp=_time(ns), frame_id=frame)


def _js(ns: int, q: np.ndarray | None, qd: np.ndarray | None, effort: np.ndarray | None) -> Any:
    empty = np.array([], dtype=float)
    return T["sensor_msgs/msg/JointState"](
        header=_header(ns),
        name=MSG_NAMES,
        position=empty if q is None else q[MSG_ORDER],
        velocity=empty if qd is None else qd[MSG_ORDER],
        effort=empty if effort is None else effort[MSG_ORDER],
    )


def _pose(ns: int, p: np.ndarray, R: np.ndarray) -> Any:
    w, x, y, z = matrix_to_quaternion(R)
    return T["geometry_msgs/msg/PoseStamped"](
        header=_header(ns, "base"),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        ),
    )


def _traj(ns: int, q: np.ndarray) -> Any:
    point = T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=q[MSG_ORDER],
        velocities=np.zeros(6),
        accelerations=np.zeros(6),
        effort=np.array([], dtype=float),
        time_from_start=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
    )
    return T["trajectory_msgs/msg/JointTrajectory"](header=_header(ns), joint_names=MSG_NAMES, points=[point])


DIAG_EVERY = 100


def diagnostic_values(k: int, law: str = "smfc") -> dict[str, dict[str, str]]:
    """The diagnostic statuses published at step k (every DIAG_EVERY steps)."""
    return {
        "ur5_hardware: state": {"step": str(k), "steps": str(k), "saturated_steps": str(min(k, 75)),
                                "protective_stop": "false", "mode": "lockstep"},
        "ur5_hardware: timing": {"period_p50_us": repr(1000.0 + k), "period_p99_us": repr(1500.5 + k),
                                 "latency_p50_us": "120.25"},
        "ekf_ik: solver": {"poses_solved": str(k + 1), "failures": str(k // 200), "iterations_mean": repr(2.5),
                           "iterations_max": str(7 + k // 100)},
        "smfc_controller: law": {"commands": str(k + 1), "stale_inputs": "0", "law": law},
    }


def _diag(ns: int, k: int, law: str) -> Any:
    kv, status = T["diagnostic_msgs/msg/KeyValue"], T["diagnostic_msgs/msg/DiagnosticStatus"]
    return T["diagnostic_msgs/msg/DiagnosticArray"](
        header=_header(ns),
        status=[
            status(level=0, name=name, message="ok", hardware_id=name.split(":")[0],
                   values=[kv(key=a, value=b) for a, b in values.items()])
            for name, values in diagnostic_values(k, law).items()
        ],
    )


def write_bag(
    path: Path,
    run: Run | None = None,
    *,
    skip: Mapping[str, Collection[int]] | None = None,
    omit: Collection[str] = (),
    shift_ns: Mapping[str, Collection[int]] | None = None,
    duplicate: Mapping[str, Collection[int]] | None = None,
    custom_data: Mapping[str, str] | None = None,
    chunk_size_bytes: int = 64 * 1024,
    law: str = "smfc",
) -> Path:
    """Write the synthetic run as a rosbag2 MCAP bag with rosbags' Jazzy typestore.

    Args:
        skip: topic -> steps whose message is not written.
        omit: topics not written at all.
        shift_ns: topic -> steps whose stamp is moved by 1 ns (misaligned).
        duplicate: topic -> steps written twice (the second copy with other values).
        law: the controller's ``law`` diagnostic value.
    """
    run = run or Run()
    skip, shift_ns, duplicate = skip or {}, shift_ns or {}, duplicate or {}
    pd, Rd, Ra, qr, q, tc = run.p_desired(), run.R_desired(), run.R_actual(), run.q_ref(), run.q(), run.tau_command()
    applied = np.clip(tc, -LIMITS, LIMITS)
    types = {
        "/clock": "rosgraph_msgs/msg/Clock",
        "/cartesian_reference": "geometry_msgs/msg/PoseStamped",
        "/joint_reference": "trajectory_msgs/msg/JointTrajectory",
        "/joint_states": "sensor_msgs/msg/JointState",
        "/tcp_pose": "geometry_msgs/msg/PoseStamped",
        "/effort_command": "sensor_msgs/msg/JointState",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    }
    with BagWriter(path, chunk_size_bytes=chunk_size_bytes, custom_data=custom_data) as bag:
        conns = {t: bag.add_connection(t, m) for t, m in types.items() if t not in omit}
        for k in range(run.steps):
            ns = k * DT_NS
            prev = applied[k - 1] if k else np.zeros(6)
            msgs = {
                "/clock": lambda s: T["rosgraph_msgs/msg/Clock"](clock=_time(s)),
                "/cartesian_reference": lambda s: _pose(s, pd[k], Rd[k]),
                "/joint_reference": lambda s: _traj(s, qr[k]),
                "/joint_states": lambda s: _js(s, q[k], np.full(6, 0.1), prev),
                "/tcp_pose": lambda s: _pose(s, pd[k] + run.offset_m, Ra[k]),
                "/effort_command": lambda s: _js(s, None, None, tc[k]),
            }
            if k % DIAG_EVERY == DIAG_EVERY - 1 or k == run.steps - 1:
                msgs["/diagnostics"] = lambda s: _diag(s, k, law)
            for i, (topic, make) in enumerate(msgs.items()):
                if topic in omit or k in skip.get(topic, ()):
                    continue
                stamp = ns + (1 if k in shift_ns.get(topic, ()) else 0)
                log = 10_000_000_000 + ns + 1000 * i
                bag.write(conns[topic], log, bytes(TS.serialize_cdr(make(stamp), types[topic])))
                if k in duplicate.get(topic, ()):
                    other = {"/joint_states": _js(stamp, q[k] + 1.0, np.zeros(6), prev)}.get(topic) or make(stamp)
                    bag.write(conns[topic], log + 1, bytes(TS.serialize_cdr(other, types[topic])))
    return path


def expected(run: Run, keep: np.ndarray | None = None) -> dict[str, Any]:
    """The closed-form (and directly computed torque) figures of ``run`` over the steps ``keep``."""
    keep = np.arange(run.steps) if keep is None else keep
    applied = np.clip(run.tau_command(), -LIMITS, LIMITS)[keep]
    sat = np.abs(applied) >= LIMITS
    return {
        "E_p": float(np.linalg.norm(run.offset_m)),
        "E_o": 2.0 * np.sin(run.angle_rad / 4.0),
        "angle": run.angle_rad,
        "joint_error": JOINT_LAG,
        "torque_rms": np.sqrt(np.mean(applied**2, axis=0)),
        "saturation_fraction": sat.mean(axis=0),
        "saturation_any": float(np.any(sat, axis=1).mean()),
        "clipped_steps": int(np.any(sat, axis=1).sum()),
        "samples": int(keep.size),
    }


def check_figures(m: dict[str, Any], exp: dict[str, Any]) -> None:
    """Assert the metrics against the expected figures (round-off tolerance only)."""
    tr = m["tracking"]
    assert m["steps"]["samples"] == tr["n_samples"] == exp["samples"]
    assert m["E_p"] == pytest.approx(exp["E_p"], rel=1e-9) and m["E_p"] == tr["position_error_m"]
    assert tr["position_error_max_m"] == pytest.approx(exp["E_p"], rel=1e-9)
    assert m["E_o"] == pytest.approx(exp["E_o"], rel=1e-7) and m["E_o"] == tr["orientation_error"]
    assert tr["orientation_error_max"] == pytest.approx(exp["E_o"], rel=1e-7)
    assert tr["rotation_angle_mean_rad"] == pytest.approx(exp["angle"], rel=1e-7)
    assert tr["rotation_angle_max_rad"] == pytest.approx(exp["angle"], rel=1e-7)
    np.testing.assert_allclose(tr["joint_error_rms_rad"], exp["joint_error"], rtol=1e-9)
    np.testing.assert_allclose(tr["joint_error_max_rad"], exp["joint_error"], rtol=1e-9)
    np.testing.assert_allclose(tr["torque_rms_nm"], exp["torque_rms"], rtol=1e-12)
    np.testing.assert_allclose(tr["saturation_fraction"], exp["saturation_fraction"], rtol=0, atol=0)
    assert tr["saturation_fraction_any"] == exp["saturation_any"]
    assert m["torque"]["clipped_steps"] == exp["clipped_steps"]


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The synthetic run, complete, in the run_experiment.py layout DIR/bag."""
    return write_bag(tmp_path_factory.mktemp("run") / "smfc_run" / "bag", custom_data={"law": "smfc"})


# ---------------------------------------------------------------------- metrics
def test_metrics_of_a_complete_bag_match_the_closed_form(bag: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete, aligned bag gives no warning
        analysis = analyze_bag(bag)
    m = analysis.metrics
    check_figures(m, expected(Run()))
    assert m["schema"] == METRICS_SCHEMA and m["label"] == "smfc" and m["joint_names"] == list(JOINT_NAMES)
    assert m["cartesian"] == {"available": True, "reason": None}
    assert m["warnings"] == [] and m["recovery"] is None
    steps = m["steps"]
    assert steps["dt_s"] == pytest.approx(1e-3, rel=1e-12) and steps["missing_steps"] == 0
    assert steps["first_stamp_ns"] == 0 and steps["last_stamp_ns"] == (N_STEPS - 1) * DT_NS
    assert steps["duration_s"] == pytest.approx(0.499)
    assert all(s["dropped"] == 0 and s["duplicates"] == 0 for s in m["streams"].values())
    assert set(m["streams"]) == {"/joint_states", "/joint_reference", "/cartesian_reference", "/tcp_pose",
                                 "/effort_command"}
    # torque section: applied = clipped command
    tq = m["torque"]
    np.testing.assert_array_equal(tq["limits_nm"], LIMITS)
    assert tq["max_abs_nm"][0] == 150.0 and tq["max_abs_nm"][3] == 28.0
    assert tq["command_max_abs_nm"][0] == 200.0 and tq["command_max_abs_nm"][3] == 30.0
    assert tq["clipped_steps_per_joint"] == [50, 0, 0, 25, 0, 0]
    assert tq["peak_fraction_of_limit"][0] == 1.0
    np.testing.assert_array_equal(analysis.run.tau, np.clip(Run().tau_command(), -LIMITS, LIMITS))
    # metrics.json is plain JSON (no NaN) and reads back to the same numbers
    assert json.loads(json.dumps(m, allow_nan=False)) == m
    # the same dictionary from metrics_from_bag (what the orchestrator writes to summary.json)
    assert metrics_from_bag(bag) == m


def test_diagnostics_are_parsed_generically(bag: Path) -> None:
    m = metrics_from_bag(bag)
    last = diagnostic_values(N_STEPS - 1)
    diag = m["diagnostics"]
    assert set(diag) == set(last)
    for name, values in last.items():
        numeric = {k: v for k, v in values.items() if k not in ("mode", "law")}
        assert {k: diag[name]["values"][k]["last"] for k in numeric} == {
            k: (0.0 if v == "false" else float(v)) for k, v in numeric.items()
        }
        assert diag[name]["messages"] == N_STEPS // DIAG_EVERY
    assert diag["ur5_hardware: state"]["text"] == {"mode": "lockstep"}
    assert diag["ur5_hardware: timing"]["values"]["period_p50_us"]["min"] == 1000.0 + DIAG_EVERY - 1
    assert m["ik"] == {"statuses": ["ekf_ik: solver"], "poses_solved": 500.0, "failures": 2.0,
                       "iterations_mean": 2.5, "iterations_max": 11.0}
    assert m["timing"]["statuses"] == ["ur5_hardware: state", "ur5_hardware: timing"]
    assert m["timing"]["saturated_steps"] == 75.0 and m["timing"]["period_p99_us"] == 1500.5 + N_STEPS - 1
    assert m["timing"]["protective_stop"] == 0.0
    assert m["controller"]["commands"] == 500.0 and m["controller"]["law"] == "smfc"
    assert m["timing"]["mode"] == "lockstep"
    series = analyze_bag(bag).diagnostics["ekf_ik: solver"]
    np.testing.assert_array_equal(series.numeric["poses_solved"], [100, 200, 300, 400, 500])
    np.testing.assert_allclose(series.stamp_s, [0.099, 0.199, 0.299, 0.399, 0.499])


def test_misaligned_missing_and_repeated_stamps_are_dropped_and_reported(tmp_path: Path) -> None:
    skip = {"/tcp_pose": {10, 11, 12}, "/joint_reference": {200}, "/cartesian_reference": {12, 499}}
    shift = {"/effort_command": {300, 301}}
    dup = {"/joint_states": {42}}
    bag = write_bag(tmp_path / "gaps", skip=skip, shift_ns=shift, duplicate=dup)
    with pytest.warns(BagAnalysisWarning) as record:
        m = metrics_from_bag(bag)
    gone = {10, 11, 12, 200, 499, 300, 301}
    keep = np.array([k for k in range(N_STEPS) if k not in gone])
    check_figures(m, expected(Run(), keep))  # the repeated /joint_states (q + 1 rad) was ignored
    assert m["streams"]["/tcp_pose"] == {"samples": 497, "duplicates": 0, "dropped": 497 - keep.size}
    assert m["streams"]["/joint_states"] == {"samples": 501, "duplicates": 1, "dropped": 501 - keep.size}
    assert m["streams"]["/effort_command"]["dropped"] == N_STEPS - keep.size
    assert m["steps"]["missing_steps"] == 6  # 10-12, 200, 300-301 inside the span; 499 ends it
    assert m["steps"]["last_stamp_ns"] == 498 * DT_NS
    assert any("/joint_states" in str(w.message) and "repeat an earlier stamp" in str(w.message) for w in record)
    assert len(m["warnings"]) == 5


def test_bag_without_tcp_pose_gives_joint_space_figures_only(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "no_tcp", omit={"/tcp_pose"})
    with pytest.warns(BagAnalysisWarning, match="need /tcp_pose"):
        analysis = analyze_bag(bag)
    m = analysis.metrics
    assert m["E_p"] is None and m["E_o"] is None
    assert m["cartesian"]["available"] is False and "/tcp_pose" in m["cartesian"]["reason"]
    assert all(m["tracking"][k] is None for k in ("position_error_m", "orientation_error", "rotation_angle_max_rad"))
    exp = expected(Run())
    np.testing.assert_allclose(m["tracking"]["joint_error_rms_rad"], exp["joint_error"], rtol=1e-9)
    np.testing.assert_allclose(m["tracking"]["torque_rms_nm"], exp["torque_rms"], rtol=1e-12)
    assert "/cartesian_reference" not in m["streams"]
    paths = run_figures(analysis, tmp_path / "fig")
    assert sorted(p.name for p in paths) == ["joints.png", "torques.png", "tracking_error.png"]
    assert "Cartesian figures unavailable" in run_report(m)


def test_bag_of_another_recorder_without_effort_command_or_diagnostics(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "foreign", omit={"/effort_command", "/diagnostics", "/clock"})
    with pytest.warns(BagAnalysisWarning) as record:
        m = metrics_from_bag(bag)
    assert sorted(str(w.message).split(" ")[0] for w in record) == ["/diagnostics", "/effort_command"]
    assert "is not in the bag" in str(record[0].message)
    # torque = the recorded /joint_states effort (applied torque of the previous step)
    applied = np.clip(Run().tau_command(), -LIMITS, LIMITS)
    effort = np.vstack([np.zeros(6), applied[:-1]])
    np.testing.assert_allclose(m["tracking"]["torque_rms_nm"], np.sqrt(np.mean(effort**2, axis=0)), rtol=1e-12)
    assert m["torque"]["source"].startswith("/joint_states effort")
    assert m["ik"] is None and m["timing"] is None and m["diagnostics"] == {}
    assert m["E_p"] == pytest.approx(5e-4, rel=1e-9)


def test_custom_topic_names_and_limits(tmp_path: Path, bag: Path) -> None:
    with pytest.raises(BagAnalysisError, match="/js is not in the bag"):
        analyze_bag(bag, topics=TopicNames(joint_states="/js"))
    with pytest.raises(ValueError, match="fully qualified"):
        TopicNames(tcp_pose="tcp_pose")
    m = metrics_from_bag(bag, torque_limits_nm=[250.0] * 6)
    assert m["torque"]["clipped_steps_per_joint"] == [0, 0, 0, 0, 0, 0]
    with pytest.raises(ValueError, match="six|6 positive"):
        metrics_from_bag(bag, torque_limits_nm=[1.0, 2.0])


def test_bags_that_cannot_be_analysed(tmp_path: Path) -> None:
    only_states = write_bag(tmp_path / "only_states", omit={"/joint_reference", "/tcp_pose", "/cartesian_reference"})
    with pytest.warns(BagAnalysisWarning), pytest.raises(BagAnalysisError, match="nothing to compare") as err:
        analyze_bag(only_states)
    assert err.value.path == only_states
    disjoint = write_bag(tmp_path / "disjoint", shift_ns={"/tcp_pose": set(range(N_STEPS))})
    with pytest.raises(BagAnalysisError, match="share no header stamp"):
        analyze_bag(disjoint)
    with pytest.raises(BagReadError, match="no such file"):
        analyze_bag(tmp_path / "nowhere")


# ---------------------------------------------------------------------- damage
@pytest.fixture(scope="module")
def small_chunk_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The synthetic run in many small chunks, so a cut lands mid-run."""
    return write_bag(tmp_path_factory.mktemp("chunks") / "cut", chunk_size_bytes=4096)


def _truncated_copy(src: Path, dst_root: Path, fraction: float) -> Path:
    dst = dst_root / src.name
    dst.mkdir()
    data = (src / f"{src.name}.mcap").read_bytes()
    (dst / f"{src.name}.mcap").write_bytes(data[: int(len(data) * fraction)])
    shutil.copy(src / "metadata.yaml", dst)
    return dst


def test_truncated_bag_is_an_error_naming_the_file_or_analysed_with_a_warning(
    small_chunk_bag: Path, tmp_path: Path
) -> None:
    cut = _truncated_copy(small_chunk_bag, tmp_path, 0.6)
    with pytest.raises(BagReadError, match="ends without its footer") as err:
        metrics_from_bag(cut)
    assert err.value.path == cut / "cut.mcap" and "cut.mcap" in str(err.value)

    with pytest.warns(Warning) as record:
        m = metrics_from_bag(cut, recover=True)
    recovery = [w for w in record if w.category is BagRecoveryWarning]
    assert len(recovery) == 1 and "cut.mcap" in str(recovery[0].message)
    assert "ends without its footer" in str(recovery[0].message)
    # the streams end at different steps in the lost chunk: the tails are dropped, with warnings
    assert all(w.category in (BagRecoveryWarning, BagAnalysisWarning) for w in record)
    n = m["steps"]["samples"]
    assert 0.4 * N_STEPS < n < 0.65 * N_STEPS
    check_figures(m, expected(Run(), np.arange(n)))  # exactly the leading steps, none invented
    rec = m["recovery"]
    assert rec["source"] == str(cut / "cut.mcap") and rec["intact_bytes"] <= rec["file_bytes"]
    assert m["warnings"][0].startswith("damaged bag read through recovery")
    assert "Warning: damaged bag" in run_report(m)


def test_corrupt_bag_is_an_error_even_with_recovery(small_chunk_bag: Path, tmp_path: Path) -> None:
    bad = tmp_path / "cut"
    bad.mkdir()
    data = bytearray((small_chunk_bag / "cut.mcap").read_bytes())
    data[:8] = b"NOT MCAP"
    (bad / "cut.mcap").write_bytes(bytes(data))
    shutil.copy(small_chunk_bag / "metadata.yaml", bad)
    for recover in (False, True):
        with pytest.raises(BagReadError, match="bad magic") as err:
            metrics_from_bag(bad, recover=recover)
        assert err.value.path == bad / "cut.mcap"
    # a cut so early that no /joint_states message survives
    early = tmp_path / "early"
    early.mkdir()
    _truncated_copy(small_chunk_bag, early, 0.001)
    nothing_left = pytest.raises(BagAnalysisError, match="/joint_states .*none survived the damage")
    with pytest.warns(BagRecoveryWarning), nothing_left:
        metrics_from_bag(early / "cut", recover=True)


# ---------------------------------------------------------------------- summary.json and comparison
def test_summary_comparison_is_exact(bag: Path) -> None:
    m = metrics_from_bag(bag)
    nested = {"law": "smfc", "wall_time_s": 1.25, "metrics": json.loads(json.dumps(m))}
    check = compare_with_summary(m, nested)
    assert check.agrees and check.prefix == "metrics" and check.compared > 50
    flat = json.loads(json.dumps(m))
    assert compare_with_summary(m, flat).agrees and compare_with_summary(m, flat).prefix == ""
    flat["tracking"]["joint_error_rms_rad"][2] = np.nextafter(flat["tracking"]["joint_error_rms_rad"][2], 1.0)
    flat["E_p"] *= 1.0 + 1e-15
    check = compare_with_summary(m, flat)
    assert not check.agrees and len(check.mismatches) == 2
    assert any(s.startswith("tracking.joint_error_rms_rad[2]:") for s in check.mismatches)
    assert compare_with_summary(m, {"unrelated": 1}).compared == 0


def test_comparison_of_three_runs(tmp_path: Path) -> None:
    runs = {
        "pd": Run(offset_m=np.array([0.0, 6e-3, 8e-3]), angle_rad=0.02),
        "smc": Run(offset_m=np.array([3e-3, 0.0, 4e-3]), angle_rad=0.014),
        "smfc": Run(offset_m=np.array([6e-5, 8e-5, 0.0]), angle_rad=4e-4),
    }
    bags = [write_bag(tmp_path / law / "bag", run, custom_data={"law": law}, law=law) for law, run in runs.items()]
    assert [bag_label(b) for b in bags] == ["pd", "smc", "smfc"]
    analyses = [analyze_bag(b) for b in bags]
    table = comparison_table([a.metrics for a in analyses])
    assert [r["label"] for r in table["rows"]] == ["pd", "smc", "smfc"]
    for row, run in zip(table["rows"], runs.values()):
        assert row["E_p_m"] == pytest.approx(np.linalg.norm(run.offset_m), rel=1e-9)
        assert row["E_o"] == pytest.approx(2 * np.sin(run.angle_rad / 4), rel=1e-7)
        assert row["position_error_max_m"] == pytest.approx(np.linalg.norm(run.offset_m), rel=1e-9)
        exp = expected(run)
        assert row["torque_rms_total_nm"] == pytest.approx(np.linalg.norm(exp["torque_rms"]), rel=1e-12)
        assert row["saturation_fraction_any"] == exp["saturation_any"] and row["ik_failures"] == 2.0
        assert row["law"] == row["label"]
    md = comparison_report(table)
    assert "| Method | mode | law | E_p (m) | E_o (-) | paper E_p (m) | paper E_o (-) |" in md
    assert "| smfc | lockstep | smfc | 0.0001 | 0.0002 | 8.255e-05 | 0.0002086 |" in md
    assert all(row["mode"] == "lockstep" and row["protective_stops"] is None for row in table["rows"])
    with pytest.raises(ValueError, match="2 summaries for 3 runs"):
        comparison_table([a.metrics for a in analyses], [{}, {}])
    with pytest.raises(ValueError, match="distinct labels"):
        comparison_table([analyses[0].metrics, analyses[0].metrics])
    # the overlaid figures are drawn and checked in test_scripts_analyze.py


def test_labels_from_directory_names(tmp_path: Path, bag: Path) -> None:
    assert bag_label(tmp_path / "runs" / "pd_run" / "bag") == "pd_run"
    assert bag_label(tmp_path / "rosbag2_2024") == "rosbag2_2024"
    assert bag_label(bag / "bag.mcap") == "smfc"  # metadata beside the .mcap file


# ---------------------------------------------------------------------- figures
def assert_real_png(path: Path) -> None:
    """A PNG of a real figure: signature, size, and far more than a few colours."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, f"{path}: {len(data)} bytes"
    img = imread(path)
    assert img.shape[0] >= 400 and img.shape[1] >= 600
    rgb = (img[..., :3] * 255).astype(np.uint32)
    colours = np.unique(rgb[..., 0] << 16 | rgb[..., 1] << 8 | rgb[..., 2])
    assert len(colours) > 50, f"{path}: {len(colours)} colours, nearly blank"


def test_figures_of_one_run(bag: Path, tmp_path: Path) -> None:
    analysis = analyze_bag(bag)
    paths = run_figures(analysis, tmp_path / "figures")
    assert sorted(p.name for p in paths) == [
        "cartesian_xyz.png", "joints.png", "orientation.png", "torques.png", "tracking_error.png", "xy_plane.png",
    ]
    for p in paths:
        assert_real_png(p)
    report = run_report(analysis.metrics, [f"figures/{p.name}" for p in paths])
    assert "![figures/xy_plane.png](figures/xy_plane.png)" in report
    assert "| E_p, mean position error [m] | 0.0005 |" in report


def test_figures_draw_on_agg_with_units_and_legends() -> None:
    t = np.linspace(0.0, 1.0, 50)
    q = np.outer(t, np.ones(6))
    fig = joint_tracking_figure(t, q, {"run": q + 0.01}, JOINT_NAMES)
    assert isinstance(fig.canvas, FigureCanvasAgg)
    axes = fig.axes
    assert len(axes) == 6
    assert all(ax.get_ylabel() == "angle [rad]" for ax in axes)
    assert all(ax.get_xlabel() == "time [s]" for ax in axes[-2:])
    legend = axes[0].get_legend()
    assert legend is not None and [t.get_text() for t in legend.get_texts()] == ["desired $q_d$", "actual $q$"]
    desired, actual = axes[0].get_lines()
    assert desired.get_linestyle() == "--" and actual.get_linestyle() == "-"
    assert desired.get_color() != actual.get_color()
