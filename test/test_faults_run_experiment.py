"""Fault injection on the orchestration: a node killed mid-run, a bad experiment file.

- ``run_experiment`` (in this process): ur5_hardware is killed with SIGKILL by its PID a
  little way into a lockstep run (the PIDs come from the ``on_start`` hook, the moment
  from the progress callback). Expected: :class:`NodeDiedError` naming the node, its PID
  and exit status; the four others stopped cleanly (exit status 0) and gone; the bag
  complete, readable without recovery, and holding every message up to the fault (each
  stream gapless from step 0, the commands answering every state but the last at most);
  ``summary.json`` saying what failed.
- ``scripts/run_experiment.py`` (a subprocess, as a user runs it): smfc_controller is
  killed by a PID found in /proc (a child of the script), once its progress display shows time running. Expected:
  exit status 1, the node and its exit status on stderr, no process left, the bag kept.
- Bad experiment files: exit status 2 naming the key, before anything starts (no output
  directory, no bag, no process).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ur5_smfc.bag.reader import BagReader
from ur5_smfc.core.experiment import experiment_from_dict
from ur5_smfc.launch.experiment_run import NodeDiedError, RunOptions, run_experiment
from ur5_smfc.launch.process import node_children, pid_alive

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "run_experiment.py"
DEADLINE_S = 120.0
STEP_NS = 1_000_000
# 3 s of the default reference: long enough to be killed well before its end.
EXPERIMENT = {"name": "fault", "trajectory": {"kind": "paper_2", "radius_m": 0.1, "duration_s": 8.0}}  # long enough that a kill lands mid-run at 2 x real time
NODE_NAMES = ("bag_recorder", "ur5_hardware", "smfc_controller", "ekf_ik", "trajectory_publisher")




def _children(pid: int) -> dict[str, int]:
    """The node processes started by ``pid``: {executable name: pid}."""
    return node_children(pid, NODE_NAMES)


def _check_bag_up_to_the_fault(bag: Path, steps_planned: int, controller_died: bool = False) -> dict[str, int]:
    """The bag opens strictly and every stream is gapless from step 0 up to where it stopped
    (``controller_died``: the arm went on publishing states after the last command)."""
    with BagReader(bag) as reader:
        counts = {name: t.count for name, t in reader.topics().items()}
        states = reader.joint_states()
        commands = reader.joint_states("/effort_command")
        tcp = reader.poses("/tcp_path")
        refs = reader.joint_trajectory_points("/joint_reference")
        poses = reader.poses("/cartesian_path")
        clock = [m.message.clock for m in reader.messages(["/clock"])]
    n = len(states.stamp_ns)
    assert 0 < n < steps_planned, "the fault was not mid-run"
    m = len(commands.stamp_ns)
    np.testing.assert_array_equal(commands.stamp_ns, np.arange(m) * STEP_NS)
    # every state up to the last command; after it (a dead controller) the arm waits
    # lockstep_wait_s, then runs on in real time to its protective stop, where a period it
    # overran is skipped, not published late: the stamps stay on the period grid
    np.testing.assert_array_equal(states.stamp_ns[: m + 1], np.arange(min(n, m + 1)) * STEP_NS)
    assert np.all(np.diff(states.stamp_ns) > 0) and np.all(states.stamp_ns % STEP_NS == 0)
    np.testing.assert_array_equal(tcp.stamp_ns, states.stamp_ns[: len(tcp.stamp_ns)])
    # FK poses go out in batches of 10, after the states: a hardware that stops flushes its
    # last batch; a killed one takes with it the batches the recorder had not yet received
    # (how many depends on how far behind the machine let the recorder fall)
    assert n - 10 <= len(tcp.stamp_ns) <= n if controller_died else len(tcp.stamp_ns) <= n
    # a command answers a recorded state; how many of the last answers to a killed hardware
    # reach the recorder depends on the machine: the exact rule is the completeness account
    # (every command the controller says it published is in the bag: asserted by the caller)
    assert 0 < m <= n
    assert len(refs.stamp_ns) >= m and len(poses.stamp_ns) >= len(refs.stamp_ns)
    np.testing.assert_array_equal(refs.stamp_ns, np.arange(len(refs.stamp_ns)) * STEP_NS)
    np.testing.assert_array_equal(poses.stamp_ns, np.arange(len(poses.stamp_ns)) * STEP_NS)
    # /clock every 10 steps, in order on that grid (after a dead controller's last command the
    # periods the arm overran are skipped); the recorder takes it best effort (the clock
    # QoS), so which of them a busy machine dropped is the QoS's
    clock_ns = np.array([c.sec * 10**9 + c.nanosec for c in clock], dtype=np.int64)
    assert len(clock_ns) > 0 and np.all(np.diff(clock_ns) > 0) and np.all(clock_ns % (10 * STEP_NS) == 0)
    assert np.all(np.isfinite(states.position)) and np.all(np.isfinite(commands.effort))
    return counts


@pytest.mark.stack
def test_a_node_killed_mid_run_ends_the_run_naming_it_and_keeps_the_bag(tmp_path: Path) -> None:
    config = experiment_from_dict(EXPERIMENT)
    pids: dict[str, int] = {}
    killed: list[float] = []  # (simulated time [s], wall time [s]) of the kill

    def on_start(started: Any) -> None:
        pids.update(started)

    def progress(sim_s: float, total_s: float, note: str) -> None:
        del total_s, note
        if not killed and sim_s >= 0.1:
            os.kill(pids["ur5_hardware"], signal.SIGKILL)
            killed.extend((sim_s, time.monotonic()))

    with pytest.raises(NodeDiedError) as info:
        run_experiment(config, tmp_path, RunOptions(mode="lockstep"), progress=progress, on_start=on_start)
    ended_s = time.monotonic() - killed[1] if killed else float("nan")
    err = info.value
    assert killed, "the run ended before the fault could be injected"
    assert (err.node, err.pid, err.exit_status) == ("ur5_hardware", pids["ur5_hardware"], -signal.SIGKILL)
    assert f"node ur5_hardware (pid {err.pid}) died with exit status -9 (killed by SIGKILL)" in str(err)
    # the others were stopped cleanly, and nothing is left running
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["exit_codes"] == {"trajectory_publisher": 0, "ekf_ik": 0, "smfc_controller": 0,
                                     "ur5_hardware": -9, "bag_recorder": 0}
    assert summary["failed_node"] == {"node": "ur5_hardware", "pid": err.pid, "exit_status": -9}
    assert "died with exit status -9" in summary["failure"]
    assert set(pids) == set(NODE_NAMES) and not any(pid_alive(pid) for pid in pids.values())
    # the bag is kept, complete, and holds every message up to the fault
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    counts = _check_bag_up_to_the_fault(tmp_path / "bag", config.steps)
    # the summary says the killed node's counts are lower bounds, the others' exact
    topics = summary["bag_completeness"]["topics"]
    assert not summary["bag_completeness"]["exact"]
    assert not topics["/joint_states"]["exact"] and topics["/joint_states"]["published"] <= counts["/joint_states"]
    assert topics["/effort_command"]["exact"] and topics["/effort_command"]["missing"] == 0, topics
    print(f"\nkilled ur5_hardware at {killed[0]:.3f} s simulated; the bag holds {counts['/joint_states']} states, "
          f"{counts['/effort_command']} commands of {config.steps} planned; the run ended {ended_s:.2f} s after the "
          f"kill (the others stopped, the bag analysed)")


@pytest.mark.stack
def test_a_node_that_dies_while_starting_is_named_with_its_phase(tmp_path: Path) -> None:
    """An install prefix whose ekf_ik exits at once (status 3, a line on stderr): the run
    ends in the start-up wait with the NodeDiedError that a death mid-run gives, saying
    "during start-up" and quoting its stderr; the other nodes stopped and gone, the summary
    naming the node."""
    prefix = tmp_path / "prefix" / "lib" / "ur5_smfc"
    prefix.mkdir(parents=True)
    for name in NODE_NAMES:
        target = prefix / name
        if name == "ekf_ik":
            target.write_text("#!/bin/sh\necho 'ekf_ik: cannot start' >&2\nexit 3\n")
            target.chmod(0o755)
        else:
            target.symlink_to(Path(sys.executable).parent / name)
    config = experiment_from_dict(EXPERIMENT)
    with pytest.raises(NodeDiedError) as info:
        run_experiment(config, tmp_path / "out", RunOptions(mode="lockstep", prefix=tmp_path / "prefix"))
    err = info.value
    assert (err.node, err.exit_status, err.during) == ("ekf_ik", 3, "start-up")
    assert f"node ekf_ik (pid {err.pid}) died with exit status 3 during start-up" in str(err)
    assert "ekf_ik: cannot start" in str(err)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["failed_node"] == {"node": "ekf_ik", "pid": err.pid, "exit_status": 3}
    # the others were stopped by SIGINT and are gone (0 once up; -2, or 1 from the
    # interpreter's own start-up, when it came while they were still importing)
    assert set(summary["exit_codes"]) == set(NODE_NAMES) and summary["exit_codes"]["ekf_ik"] == 3
    assert None not in summary["exit_codes"].values(), summary["exit_codes"]
    assert not any(pid_alive(pid) for pid in summary["pids"].values())


@pytest.mark.stack
def test_the_script_exits_non_zero_naming_the_dead_node(tmp_path: Path) -> None:
    config_file = tmp_path / "fault.yaml"
    config_file.write_text(json.dumps(EXPERIMENT))  # JSON is YAML
    out = tmp_path / "out"
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    lines: queue.Queue[str] = queue.Queue()
    stdout_path = tmp_path / "stdout.txt"
    with stdout_path.open("w") as stdout_file:
        script = subprocess.Popen(
            [sys.executable, str(SCRIPT), "--config", str(config_file), "--out", str(out)],
            stdin=subprocess.DEVNULL, stdout=stdout_file, stderr=subprocess.PIPE, text=True, env=env,
        )
    assert script.stderr is not None
    reader = threading.Thread(target=lambda: [lines.put(line) for line in script.stderr], daemon=True)  # type: ignore[union-attr]
    reader.start()
    stderr: list[str] = []
    try:
        deadline = time.monotonic() + DEADLINE_S
        # the progress display's first line comes once time has started (not before: the
        # recorder writes some 280 kB of schemas and the robot's description before)
        while not any(line.startswith("fault (lockstep) [") for line in stderr):
            assert script.poll() is None, "".join(stderr)
            assert time.monotonic() < deadline, "the run never got going"
            try:
                stderr.append(lines.get(timeout=0.05))
            except queue.Empty:
                pass
        children = _children(script.pid)
        assert set(children) == set(NODE_NAMES), children
        os.kill(children["smfc_controller"], signal.SIGKILL)
        script.wait(timeout=DEADLINE_S)
    finally:
        if script.poll() is None:
            script.kill()
            script.wait()
    reader.join(timeout=10)
    while not lines.empty():
        stderr.append(lines.get())
    text = "".join(stderr)
    assert script.returncode == 1, (stdout_path.read_text(), text)
    pid = children["smfc_controller"]
    assert f"node smfc_controller (pid {pid}) died with exit status -9 (killed by SIGKILL) during the run" in text
    assert not any(pid_alive(p) for p in children.values())
    summary = json.loads((out / "summary.json").read_text())
    assert summary["failed_node"]["node"] == "smfc_controller"
    assert (out / "bag" / "metadata.yaml").is_file()
    _check_bag_up_to_the_fault(out / "bag", summary["steps_planned"], controller_died=True)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("trajectory: {kind: paper_2, radius_m: 0.1\n", "yaml="),  # unclosed mapping
        ("- just\n- a list\n", "experiment="),
        ("trajectory: {kind: paper_2, radius_m: 0.1}\ncontroler: {law: pd}\n", "controler="),
        ("trajectory: {kind: paper_2, radius_m: 0.1}\ndt_s: 0.5\n", "dt_s=0.5 is invalid: expected a period in [0.0001, 0.01] s"),
        ("trajectory: {kind: paper_2, radius_m: 0.1}\ncontroller: {law: smfc, lambda: -1.0}\n",
         "controller.lambda=-1.0 is invalid"),
        ("trajectory: {kind: paper_2, radius_m: 0.1}\nuncertainty: {max_relative_error: 0.9}\n",
         "uncertainty.max_relative_error=0.9 is invalid"),
        ("trajectory: {kind: paper_2, radius_m: 0.1}\nplant: {friction: glue}\n", "plant.friction='glue' is invalid"),
        ("trajectory: {kind: paper_2, radius_m: 0.1, duration_s: -1.0}\n", "trajectory.duration_s"),
        ("trajectory: {kind: paper_2, radius_m: 1.0, duration_s: 1.0}\n", "out of reach"),
    ],
    ids=["yaml-syntax", "not-a-mapping", "unknown-section", "dt_s", "controller.lambda",
         "uncertainty", "plant.friction", "trajectory.duration_s", "unreachable-trajectory"],
)
def test_a_bad_experiment_file_fails_before_anything_starts(
    text: str, key: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        import run_experiment as script  # scripts/run_experiment.py
    finally:
        sys.path.remove(str(SCRIPT.parent))
    config_file = tmp_path / "bad.yaml"
    config_file.write_text(text)
    out = tmp_path / "out"
    before = set(_children(os.getpid()))
    assert script.main(["--config", str(config_file), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert key in err, err
    assert str(config_file) in err or "out of reach" in err
    assert not (out / "bag").exists() and not (out / "logs").exists()
    assert set(_children(os.getpid())) == before  # no node was started


def test_out_of_range_run_options_are_refused_naming_the_option() -> None:
    from ur5_smfc.core.errors import ConfigurationError

    for name, value in (("diagnostics_period_s", 0.0), ("stop_timeout_s", -1.0), ("ready_timeout_s", float("nan"))):
        with pytest.raises(ConfigurationError, match=f"{name}=.* is invalid: expected a number in"):
            RunOptions(**{name: value})


def test_bad_scheduling_options_are_refused_naming_the_option() -> None:
    from ur5_smfc.core.errors import ConfigurationError

    for name, value in (("realtime_priority", 0), ("realtime_priority", 100), ("realtime_priority", 50.0),
                        ("cpu_latency_us", -1), ("cpu_latency_us", True)):
        with pytest.raises(ConfigurationError, match=f"{name}=.* is invalid: expected None or an integer in"):
            RunOptions(**{name: value})
    assert RunOptions(realtime_priority=None, cpu_latency_us=None).realtime_priority is None


# ------------------------------------------------------------ the stop after a failure, in virtual time
class _FakeClock:
    """Virtual monotonic time [s]: ``sleep`` advances it."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s

    def sleep(self, seconds: float) -> None:
        assert seconds >= 0.0
        self.now_s += max(seconds, 1e-6)


class _FakeNode:
    """A process that ends ``shutdown_s`` [s] of virtual time after the first signal its
    shutdown honours (``honours``), with that signal's exit status."""

    def __init__(self, clock: _FakeClock, label: str, shutdown_s: float,
                 honours: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)) -> None:
        self.clock, self.label, self.shutdown_s, self.honours = clock, label, shutdown_s, honours
        self.signals: list[tuple[float, int]] = []
        self.ends_at: float | None = None
        self.code: int | None = None
        self.noted: str | None = None

    @property
    def returncode(self) -> int | None:
        return self.code if not self.is_alive() else None

    def is_alive(self) -> bool:
        return self.ends_at is None or self.clock() < self.ends_at

    def send_signal(self, signum: int) -> None:
        assert self.is_alive(), f"{self.label} signalled after it ended"
        self.signals.append((self.clock(), signum))
        if signum == signal.SIGKILL:
            self.ends_at, self.code = self.clock(), -signal.SIGKILL
        elif signum in self.honours and self.ends_at is None:
            self.ends_at, self.code = self.clock() + self.shutdown_s, 0

    def sample_peak_rss(self) -> float | None:
        return None

    def note_stopped(self, ended_by: str) -> None:
        self.noted = ended_by


def test_a_group_stop_takes_the_slowest_shutdown_not_the_sum() -> None:
    from ur5_smfc.launch.process import GroupStop

    clock = _FakeClock()
    nodes = [_FakeNode(clock, name, s) for name, s in (("a", 1.5), ("b", 1.4), ("c", 0.2))]
    stop = GroupStop(nodes, 10.0, clock=clock, sleep=clock.sleep, poll_s=0.005)
    t0 = clock()
    stop.begin()
    stop.begin()  # idempotent: one signal each
    assert all(n.signals == [(t0, signal.SIGINT)] for n in nodes)
    codes = stop.finish()
    assert codes == {"a": 0, "b": 0, "c": 0}
    assert 1.5 <= clock() - t0 <= 1.5 + 0.006  # the slowest, within a poll period (sequential: 3.1 s)
    assert [n.noted for n in nodes] == ["SIGINT"] * 3 and all(len(n.signals) == 1 for n in nodes)


def test_a_group_stop_escalates_per_stage_from_the_first_signal() -> None:
    from ur5_smfc.launch.process import GroupStop

    clock = _FakeClock()
    deaf = _FakeNode(clock, "deaf", 0.1, honours=(signal.SIGKILL,))
    term = _FakeNode(clock, "term", 0.5, honours=(signal.SIGTERM,))
    gone = _FakeNode(clock, "gone", 0.0)
    gone.ends_at, gone.code = clock(), 3  # had ended on its own: never signalled
    stop = GroupStop([deaf, term, gone], 2.0, kill_wait_s=1.0, clock=clock, sleep=clock.sleep)
    t0 = clock()
    stop.begin()
    clock.sleep(0.7)  # the caller's own work between begin and finish counts against the stage
    codes = stop.finish()
    assert codes == {"deaf": -signal.SIGKILL, "term": 0, "gone": 3}
    assert [s for _, s in term.signals] == [signal.SIGINT, signal.SIGTERM]
    assert [s for _, s in deaf.signals] == [signal.SIGINT, signal.SIGTERM, signal.SIGKILL]
    assert term.signals[1][0] - t0 == pytest.approx(2.0, abs=0.01)  # SIGTERM one deadline after SIGINT
    assert deaf.signals[2][0] - term.signals[1][0] == pytest.approx(2.0, abs=0.01)
    assert gone.signals == [] and (deaf.noted, term.noted, gone.noted) == ("SIGKILL", "SIGTERM", "exited")


def test_a_process_that_survives_sigkill_is_named() -> None:
    from ur5_smfc.launch.errors import LaunchError
    from ur5_smfc.launch.process import GroupStop

    clock = _FakeClock()
    ghost = _FakeNode(clock, "ghost", 0.0, honours=())
    ghost.send_signal = lambda signum: ghost.signals.append((clock(), signum))  # type: ignore[method-assign]
    with pytest.raises(LaunchError, match="ghost survived SIGKILL for 1.0 s"):
        GroupStop([ghost], 0.5, kill_wait_s=1.0, clock=clock, sleep=clock.sleep).finish()


def test_bad_group_stop_deadlines_are_refused() -> None:
    from ur5_smfc.core.errors import ConfigurationError
    from ur5_smfc.launch.process import GroupStop

    for kwargs in ({"timeout_s": 0.0}, {"timeout_s": float("inf")}, {"timeout_s": 1.0, "poll_s": -1.0},
                   {"timeout_s": 1.0, "kill_wait_s": True}):
        with pytest.raises(ConfigurationError, match="is invalid: expected a positive, finite number of seconds"):
            GroupStop([], **kwargs)  # type: ignore[arg-type]


def test_the_recorders_close_deadline_follows_what_it_recorded_not_the_runs_length() -> None:
    from ur5_smfc.core.errors import ConfigurationError
    from ur5_smfc.launch.experiment_run import (
        RECORDER_CLOSE_S_PER_MIB,
        RECORDER_DRAIN_TIMEOUT_S,
        recorder_close_timeout_s,
    )

    mib = 2**20
    empty = recorder_close_timeout_s(0, 10.0)
    assert empty == pytest.approx(10.0 + RECORDER_DRAIN_TIMEOUT_S + RECORDER_CLOSE_S_PER_MIB / 16)
    # linear in the bytes recorded: 2 MiB (a second of the stack's traffic, whatever the run's
    # planned length) cost the same wherever they come from
    assert recorder_close_timeout_s(2 * mib, 10.0) - empty == pytest.approx(2 * RECORDER_CLOSE_S_PER_MIB)
    assert recorder_close_timeout_s(600 * mib, 10.0) - recorder_close_timeout_s(598 * mib, 10.0) == pytest.approx(
        2 * RECORDER_CLOSE_S_PER_MIB)
    assert recorder_close_timeout_s(mib, 1.0, drain_timeout_s=0.5, pending_chunk_bytes=0) == pytest.approx(
        1.5 + RECORDER_CLOSE_S_PER_MIB)
    for args in ((-1, 10.0), (1.5, 10.0), (0, -1.0), (0, float("nan"))):
        with pytest.raises(ConfigurationError, match="is invalid"):
            recorder_close_timeout_s(*args)  # type: ignore[arg-type]
