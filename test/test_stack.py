"""The ROS 2 stack end to end: five node processes in lockstep reproduce the in-process run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ur5_smfc.bag.reader import BagReader
from ur5_smfc.core.errors import InfeasibleTrajectoryError
from ur5_smfc.core.experiment import experiment_from_dict
from ur5_smfc.core.simulation import simulate
from ur5_smfc.launch.experiment_run import RunOptions
from ur5_smfc.stack_run import run_and_analyse

# Tiers: the lockstep run's tests are stack tests, the real-time one a realtime test.

SHORT = {"name": "short", "trajectory": {"kind": "paper_2", "radius_m": 0.1, "duration_s": 0.3}}
SHORT_RUN = {"name": "short", "robot": {"parameter_set": "ur5_cb3"},  # the shared run's (conftest)
             "trajectory": {"kind": "paper_2", "radius_m": 0.1, "duration_s": 0.3}}


@pytest.fixture(scope="module")
def lockstep_run(short_lockstep_run: tuple[dict, Path, dict]) -> tuple[Path, dict]:
    """The shared short lockstep run through all five nodes (conftest)."""
    return short_lockstep_run[1], short_lockstep_run[2]


@pytest.mark.stack
def test_lockstep_reproduces_the_in_process_simulation(lockstep_run: tuple[Path, dict]) -> None:
    out, summary = lockstep_run
    reference = simulate(experiment_from_dict(SHORT_RUN))
    with BagReader(out / "bag") as bag:
        states = bag.joint_states()
    assert states.position.shape == reference.q.shape == (301, 6)
    np.testing.assert_array_equal(states.stamp_ns, np.arange(301) * 1_000_000)
    assert np.max(np.abs(states.position - reference.q)) <= 1e-9
    assert np.max(np.abs(states.velocity - reference.qd)) <= 1e-9
    metrics = reference.metrics()
    assert summary["E_p"] == pytest.approx(metrics.position_error_m, abs=1e-9)
    assert summary["E_o"] == pytest.approx(metrics.orientation_error, abs=1e-9)
    assert json.loads((out / "summary.json").read_text())["E_p"] == summary["E_p"]


@pytest.mark.stack
def test_five_separate_processes_exit_cleanly(lockstep_run: tuple[Path, dict]) -> None:
    _, summary = lockstep_run
    assert set(summary["pids"]) == {"bag_recorder", "ur5_hardware", "smfc_controller", "ekf_ik", "trajectory_publisher"}
    assert len(set(summary["pids"].values())) == 5
    assert all(code == 0 for code in summary["exit_codes"].values()), summary["exit_codes"]
    # The nodes on the 1 kHz path (hardware, controller, IK) load numba's cached kernels, and
    # with them LLVM's JIT linker: about 150 MB resident on top of rclpy and Pinocchio.
    assert all(0 < rss < 400 for rss in summary["peak_rss_mb"].values()), summary["peak_rss_mb"]
    assert summary["failure"] is None


@pytest.mark.stack
def test_bag_holds_every_message_and_opens_with_both_readers(lockstep_run: tuple[Path, dict]) -> None:
    out, summary = lockstep_run
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    with AnyReader([out / "bag"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    steps = summary["steps_planned"]
    for topic in ("/joint_states", "/effort_command"):
        assert counts[topic] == steps, (topic, counts)
    # The reference streams come in batches of 10 instants (nav_msgs/Path, JointTrajectory).
    assert counts["/cartesian_path"] == counts["/joint_reference"] == counts["/tcp_path"] == (steps + 9) // 10
    assert counts.get("/cartesian_reference", 0) == 0
    with BagReader(out / "bag") as bag:
        assert len(bag.poses("/cartesian_path").stamp_ns) == steps
        np.testing.assert_array_equal(bag.poses("/tcp_path").stamp_ns, np.arange(steps) * 1_000_000)
        points = bag.joint_trajectory_points("/joint_reference")
        np.testing.assert_array_equal(points.stamp_ns, np.arange(steps) * 1_000_000)
    # /clock every 10 steps; the recorder takes it best effort (the clock QoS): what a busy
    # machine drops there is the QoS's (the account below says how many)
    assert 0 < counts["/clock"] <= (steps + 9) // 10
    assert counts["/diagnostics"] > 0
    mcap_counts: dict[str, int] = {}
    with open(next((out / "bag").glob("*.mcap")), "rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            mcap_counts[channel.topic] = mcap_counts.get(channel.topic, 0) + 1
    assert mcap_counts == {k: v for k, v in counts.items() if v}
    hardware = summary["hardware_final"]
    assert hardware["commands"] == str(steps) and hardware["missing_commands"] == "0"
    # the summary's account: every node's final count against the bag's, exactly
    completeness = summary["bag_completeness"]
    assert completeness["complete"] and completeness["exact"], completeness
    for topic, figures in completeness["topics"].items():
        assert figures["recorded"] == counts[topic] and figures["best_effort"] == (topic == "/clock"), (topic, figures)
        if figures["best_effort"]:
            assert figures["published"] == (steps + 9) // 10 >= figures["recorded"], (topic, figures)
        else:
            assert figures["published"] == figures["recorded"], (topic, figures)
    assert completeness["topics"]["/joint_states"]["published"] == steps
    assert summary["metrics"]["completeness"] == completeness  # the report's table says the same


@pytest.mark.realtime
def test_realtime_run_reports_timing_next_to_a_baseline(tmp_path: Path) -> None:
    config = experiment_from_dict({**SHORT, "trajectory": {**SHORT["trajectory"], "duration_s": 0.5}})
    summary = run_and_analyse(config, tmp_path, RunOptions(mode="realtime"))
    timing = summary["command_timing"]
    hw = {k: int(v) for k, v in summary["hardware_final"].items() if v.lstrip("-").isdigit()}
    assert timing["late_commands"] == hw["late_commands"] and timing["missing_commands"] == hw["missing_commands"]
    assert timing["late_or_missing_fraction"] == (hw["late_commands"] + hw["missing_commands"]) / summary["steps_planned"]
    assert timing["latency_p50_us"] > 0 and timing["latency_p99_us"] >= timing["latency_p50_us"]
    baseline = summary["baseline_sleep_loop"]
    assert baseline["periods"] == 500 and baseline["missed_fraction"] == baseline["missed_periods"] / 500
    assert baseline["max_wake_delay_us"] >= baseline["wake_delay_p99_us"] >= baseline["wake_delay_p50_us"] > 0
    assert summary["metrics"]["steps"]["samples"] > 0  # steps without a command are not joined
    assert timing["controller_answer_p50_us"] > 0 and timing["controller_state_delay_p50_us"] > 0
    assert timing["ratio_to_baseline"] is not None
    # every period is accounted for once: answered in time, late, or missing (held)
    accounted = hw["answered_in_time"] + hw["late_commands"] + hw["missing_commands"]
    assert accounted == hw["steps"], hw
    assert hw["overrun_periods"] <= hw["missing_commands"]
    # the loop's scheduling, and the second baseline scheduled as the hardware
    if summary["scheduling"]["ur5_hardware"]["sched_fifo_priority"] is not None:
        fifo = summary["baseline_sleep_loop_fifo"]
        # in its own windows, before and after the run (the stack's FIFO threads would disturb it beside them)
        assert fifo["before"]["periods"] == fifo["after"]["periods"] == 500 and fifo["periods"] == 1000
        assert fifo["missed_periods"] == fifo["before"]["missed_periods"] + fifo["after"]["missed_periods"]
        assert fifo["missed_fraction"] == fifo["missed_periods"] / 1000
        assert timing["ratio_to_fifo_baseline"] is not None
    assert summary["cpu_latency_request"]["max_latency_us"] == 0
    # the bag's account: the states the hardware published, the commands the controller did
    completeness = summary["bag_completeness"]["topics"]
    for topic in ("/joint_states", "/effort_command"):
        assert completeness[topic]["exact"] and completeness[topic]["missing"] == 0, (topic, completeness[topic])


@pytest.mark.stack
def test_printed_trajectory_2_is_refused_before_anything_starts(tmp_path: Path) -> None:
    config = experiment_from_dict({"trajectory": {"kind": "paper_2", "radius_m": 1.0, "duration_s": 1.0}})
    with pytest.raises(InfeasibleTrajectoryError, match="out of reach"):
        run_and_analyse(config, tmp_path, RunOptions())
    assert not (tmp_path / "bag").exists() and not (tmp_path / "logs").exists()
