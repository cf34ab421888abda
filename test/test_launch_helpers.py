"""ur5_smfc.launch: domain leases, child environments, node processes, readiness."""

from __future__ import annotations

import os
import signal
import stat
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.launch.environment import DomainLease, acquire_domain, child_environment
from ur5_smfc.launch.errors import DomainUnavailableError, LaunchError, ProcessStartError, ReadinessTimeoutError
from ur5_smfc.launch.process import (
    NodeProcess,
    format_parameter_value,
    read_peak_rss_mb,
    resolve_executable,
    ros_arguments,
    stop_all,
    write_params_file,
)

# A stand-in "node": reports its environment, allocates memory, reacts to signals as told
# by its first argument (exit | ignore-int | ignore-all), and says when it is ready.
FAKE_NODE = f"""#!{sys.executable}
import json, os, signal, sys, time
mode = sys.argv[1]
if mode in ("ignore-int", "ignore-all"):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
if mode == "ignore-all":
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
if mode == "exit":
    signal.signal(signal.SIGINT, lambda *a: sys.exit(0))
ballast = bytearray(64 * 2**20)  # touch 64 MiB so the peak RSS shows it
for i in range(0, len(ballast), 4096):
    ballast[i] = 1
print(json.dumps({{"argv": sys.argv[1:], "env": dict(os.environ), "fds": sorted(os.listdir("/proc/self/fd"))}}))
sys.stdout.flush()
print("diagnostic on stderr", file=sys.stderr)
open(sys.argv[2], "w").write("ready")
if mode == "crash":
    sys.exit(3)
deadline = time.monotonic() + 30
while time.monotonic() < deadline:
    time.sleep(0.01)
"""


@pytest.fixture()
def lease() -> Iterator[DomainLease]:
    """A domain of this test's own."""
    with acquire_domain() as held:
        yield held


@pytest.fixture()
def fake_node(tmp_path: Path) -> Path:
    """Path of the executable stand-in node."""
    path = tmp_path / "fake_node"
    path.write_text(FAKE_NODE)
    path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return path


def _wait_file(path: Path, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{path} not written within {timeout_s} s")
        time.sleep(0.01)


# ---------------------------------------------------------------------- environment
def test_domain_leases_are_exclusive_and_released(tmp_path: Path) -> None:
    with acquire_domain(candidates=[7, 8], lock_dir=tmp_path) as a, acquire_domain(
        candidates=[7, 8], lock_dir=tmp_path
    ) as b:
        assert {a.domain_id, b.domain_id} == {7, 8}
        with pytest.raises(DomainUnavailableError, match="all 2 candidate"):
            acquire_domain(candidates=[7, 8], lock_dir=tmp_path)
    assert not a.held and not b.held
    with pytest.raises(DomainUnavailableError, match="released"):
        a.fileno()
    again = acquire_domain(candidates=[7], lock_dir=tmp_path)
    assert again.domain_id == 7
    again.release()
    again.release()  # idempotent


def test_domain_lease_arguments_are_checked(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="0..232"):
        acquire_domain(candidates=[233], lock_dir=tmp_path)
    with pytest.raises(ConfigurationError, match="at least one"):
        acquire_domain(candidates=[], lock_dir=tmp_path)


def test_default_leases_stay_in_the_documented_range() -> None:
    with acquire_domain() as a:
        assert 1 <= a.domain_id <= 100
        assert a.lock_path.name == f"{a.domain_id}.lock"


def test_child_environment_isolates_the_run() -> None:
    base = {"PATH": "/bin", "ROS_DOMAIN_ID": "0", "ROS_STATIC_PEERS": "10.0.0.2", "ROS_LOCALHOST_ONLY": "0",
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
    env = child_environment(42, base=base, extra={"FOO": "bar"})
    assert env["ROS_DOMAIN_ID"] == "42"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_STATIC_PEERS" not in env and "ROS_LOCALHOST_ONLY" not in env
    assert env["FOO"] == "bar" and env["PATH"] == "/bin" and env["PYTHONUNBUFFERED"] == "1"
    assert base["ROS_DOMAIN_ID"] == "0"  # the base is not modified
    with pytest.raises(ConfigurationError, match="isolation"):
        child_environment(42, base=base, extra={"ROS_DOMAIN_ID": "3"})
    with pytest.raises(ConfigurationError, match="domain_id"):
        child_environment(-1)


# ---------------------------------------------------------------------- arguments
def test_ros_arguments_and_parameter_rendering(tmp_path: Path) -> None:
    params = write_params_file(tmp_path / "p.yaml", {"recorder": {"bag_path": "/x", "topics": ["/a:b/msg/C"]}})
    assert yaml.safe_load(params.read_text()) == {
        "recorder": {"ros__parameters": {"bag_path": "/x", "topics": ["/a:b/msg/C"]}}
    }
    args = ros_arguments(
        node_name="rec",
        namespace="/ur5",
        params_files=[params],
        parameters={"rate": 2.5, "flag": True, "name": "true", "list": ["a", "b"], "n": 3},
        remappings={"/in": "/out"},
    )
    assert args == [
        "--ros-args", "-r", "__node:=rec", "-r", "__ns:=/ur5", "--params-file", str(params),
        "-p", "rate:=2.5", "-p", "flag:=true", "-p", "name:='true'", "-p", "list:=[a, b]", "-p", "n:=3",
        "-r", "/in:=/out",
    ]
    assert ros_arguments() == []
    assert format_parameter_value("plain") == "plain"
    with pytest.raises(ConfigurationError, match="node_name"):
        ros_arguments(node_name="bad name")
    with pytest.raises(ConfigurationError, match="namespace"):
        ros_arguments(namespace="ur5")
    with pytest.raises(ConfigurationError, match="params_files"):
        ros_arguments(params_files=[tmp_path / "missing.yaml"])
    with pytest.raises(ConfigurationError, match="finite"):
        format_parameter_value(float("nan"))
    with pytest.raises(ConfigurationError, match="list of"):
        format_parameter_value([{"a": 1}])


def test_resolve_executable(tmp_path: Path) -> None:
    assert resolve_executable("bag_recorder") == Path(sys.executable).parent / "bag_recorder"
    node = tmp_path / "lib" / "ur5_smfc" / "my_node"
    node.parent.mkdir(parents=True)
    node.write_text("#!/bin/sh\n")
    with pytest.raises(ProcessStartError, match="not found"):  # not executable yet
        resolve_executable("my_node", prefix=tmp_path)
    node.chmod(0o755)
    assert resolve_executable("my_node", prefix=tmp_path) == node
    with pytest.raises(ProcessStartError, match="'no_such_node' not found"):
        resolve_executable("no_such_node")


# ---------------------------------------------------------------------- processes
@pytest.mark.stack  # a process (a fake node, no DDS)
def test_node_process_environment_logs_rss_and_clean_stop(
    fake_node: Path, lease: DomainLease, tmp_path: Path
) -> None:
    ready = tmp_path / "ready"
    proc = NodeProcess(str(fake_node), domain=lease, log_dir=tmp_path / "logs", label="fake",
                       args=["exit", str(ready)], node_name="fake_node", extra_env={"EXTRA": "1"})
    with proc:
        _wait_file(ready)
        assert proc.is_alive() and proc.returncode is None
        assert proc.sample_peak_rss() is not None and proc.peak_rss_mb >= 64  # type: ignore[operator]
        proc.check_running()
        # SIGINT ends it (its handler exits 0): the deadline before SIGTERM only bounds a
        # starved machine's delay (5 s was once too short beside three workers' stacks)
        code = proc.stop(timeout_s=30.0)
    assert code == 0 and proc.ended_by == "SIGINT" and not proc.is_alive()
    assert proc.stop() == 0  # idempotent
    report = yaml.safe_load(proc.stdout_path.read_text().splitlines()[0])
    assert report["argv"] == ["exit", str(ready), "--ros-args", "-r", "__node:=fake_node"]
    env = report["env"]
    assert env["ROS_DOMAIN_ID"] == str(lease.domain_id)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["EXTRA"] == "1"
    assert str(lease.fileno()) in report["fds"]  # the child holds the domain lock too
    assert "diagnostic on stderr" in proc.stderr_path.read_text()
    assert read_peak_rss_mb(proc.pid) is None  # gone


@pytest.mark.stack  # a process (a fake node, no DDS)
@pytest.mark.parametrize(("mode", "ended_by", "code"), [("ignore-int", "SIGTERM", -signal.SIGTERM),
                                                        ("ignore-all", "SIGKILL", -signal.SIGKILL)])
def test_stop_escalates_with_deadlines(
    fake_node: Path, lease: DomainLease, tmp_path: Path, mode: str, ended_by: str, code: int
) -> None:
    ready = tmp_path / "ready"
    proc = NodeProcess(str(fake_node), domain=lease, log_dir=tmp_path, label=mode, args=[mode, str(ready)])
    proc.start()
    try:
        _wait_file(ready)
        assert proc.stop(timeout_s=0.3) == code  # each signal given its deadline: ended_by says which ended it
    finally:
        proc.stop(timeout_s=0.3)
    assert proc.ended_by == ended_by


@pytest.mark.stack  # a process (a fake node, no DDS)
def test_children_keep_the_domain_reserved(fake_node: Path, tmp_path: Path) -> None:
    lease = acquire_domain(candidates=[9], lock_dir=tmp_path)
    ready = tmp_path / "ready"
    proc = NodeProcess(str(fake_node), domain=lease, log_dir=tmp_path, label="holder", args=["exit", str(ready)])
    try:
        proc.start()
        _wait_file(ready)
        lease.release()  # the orchestrator lets go (or dies) ...
        with pytest.raises(DomainUnavailableError):  # ... the node still holds the domain
            acquire_domain(candidates=[9], lock_dir=tmp_path)
    finally:
        proc.stop(timeout_s=2.0)
    acquire_domain(candidates=[9], lock_dir=tmp_path).release()


@pytest.mark.stack  # a process (a fake node, no DDS)
def test_dead_process_is_reported_with_its_log(fake_node: Path, lease: DomainLease, tmp_path: Path) -> None:
    ready = tmp_path / "ready"
    proc = NodeProcess(str(fake_node), domain=lease, log_dir=tmp_path, label="crasher", args=["crash", str(ready)])
    with proc:
        assert proc.wait(timeout_s=10.0) == 3
        pattern = r"(?s)crasher \(pid \d+\) exited with code 3.*diagnostic on stderr"
        with pytest.raises(ProcessStartError, match=pattern):
            proc.check_running()
        assert proc.stop() == 3 and proc.ended_by == "exited"
    with pytest.raises(ProcessStartError, match="started twice"):
        proc.start()


@pytest.mark.stack  # a process (a fake node, no DDS)
def test_context_manager_stops_on_exceptions(fake_node: Path, lease: DomainLease, tmp_path: Path) -> None:
    ready = tmp_path / "ready"
    procs = [
        NodeProcess(str(fake_node), domain=lease, log_dir=tmp_path, label=f"n{i}", args=["exit", str(ready)])
        for i in range(2)
    ]
    with pytest.raises(RuntimeError, match="orchestrator failed"):
        with procs[0], procs[1]:
            raise RuntimeError("orchestrator failed")
    assert not any(p.is_alive() for p in procs)
    assert stop_all(procs) == {"n0": procs[0].returncode, "n1": procs[1].returncode}


@pytest.mark.stack  # a process (a fake node, no DDS)
def test_wait_has_a_deadline(fake_node: Path, lease: DomainLease, tmp_path: Path) -> None:
    proc = NodeProcess(str(fake_node), domain=lease, log_dir=tmp_path, label="slow",
                       args=["exit", str(tmp_path / "r")])
    assert proc.stop() is None  # never started
    with pytest.raises(LaunchError, match="not started"):
        _ = proc.pid
    with proc:
        with pytest.raises(LaunchError, match="still running after 0.2 s"):
            proc.wait(timeout_s=0.2)


# ---------------------------------------------------------------------- readiness (rclpy)
@pytest.mark.stack
def test_readiness_probe_discovers_nodes_and_topics(lease: DomainLease, tmp_path: Path) -> None:
    from ur5_smfc.launch.readiness import ReadinessProbe

    recorder = NodeProcess(
        "bag_recorder", domain=lease, log_dir=tmp_path, node_name="probe_target",
        parameters={"bag_path": str(tmp_path / "bag"), "topics": ["/probe_topic:std_msgs/msg/String"]},
    )
    with ReadinessProbe(lease) as probe, recorder:
        waited = probe.wait_for_nodes(["probe_target"], timeout_s=15.0, watch=[recorder])
        assert waited < 15.0 and "/probe_target" in probe.node_names()
        probe.wait_for_topics({"/probe_topic": (0, 1)}, timeout_s=15.0, watch=[recorder])
        assert probe.endpoint_counts("/probe_topic") == (0, 1)
        from std_msgs.msg import String

        pub = probe.node.create_publisher(String, "/probe_topic", 10)
        probe.wait_for_subscribers(pub, 1, timeout_s=15.0)
        with pytest.raises(ReadinessTimeoutError, match=r"nodes not discovered: still missing after 0.3 s: /absent"):
            probe.wait_for_nodes(["/absent"], timeout_s=0.3)
        with pytest.raises(ReadinessTimeoutError, match=r"/probe_topic \(1/2 publishers"):
            probe.wait_for_topics({"/probe_topic": (2, 0)}, timeout_s=0.3)
        assert recorder.stop(timeout_s=5.0) == 0
    assert (tmp_path / "bag" / "metadata.yaml").exists()


@pytest.mark.stack
def test_readiness_fails_fast_when_the_node_dies(lease: DomainLease, tmp_path: Path) -> None:
    from ur5_smfc.launch.readiness import ReadinessProbe

    broken = NodeProcess("bag_recorder", domain=lease, log_dir=tmp_path, node_name="broken",
                         parameters={"topics": ["no_type_here"], "bag_path": str(tmp_path / "b")})
    with ReadinessProbe(lease) as probe, broken:
        # the death is the error (its exit code and stderr), not the 15 s deadline's time-out. The
        # wait is for the subscription the recorder would make: its node itself may be seen in the
        # graph for a moment before it refuses the parameter and exits
        with pytest.raises(ProcessStartError, match=r"(?s)exited with code 2.*topics='no_type_here' is invalid"):
            probe.wait_for_topics({"/no_type_here": (0, 1)}, timeout_s=15.0, watch=[broken])


def test_probe_refuses_non_loopback_discovery(monkeypatch: pytest.MonkeyPatch) -> None:
    from ur5_smfc.launch.readiness import ReadinessProbe

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    with pytest.raises(ConfigurationError, match="LOCALHOST"):
        ReadinessProbe(5)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


NODE_WITH_A_FAILED_THREAD = """
import sys, threading
from rclpy.node import Node
from ur5_smfc.nodes.runtime import run_node

class Failing(Node):
    def __init__(self):
        super().__init__("failing_node")
        self.fatal_error = None
        def work():
            try:
                raise RuntimeError("period thread broke")
            except RuntimeError as exc:
                self.fatal_error = exc
        threading.Thread(target=work).start()

    @property
    def finished(self):
        return self.fatal_error is not None

    def on_shutdown(self):
        print("on_shutdown ran", flush=True)

sys.exit(run_node(Failing, "failing_node", []))
"""


@pytest.mark.stack
def test_a_node_whose_own_thread_failed_exits_with_status_1(lease: DomainLease) -> None:
    """run_node ends the spin when the node says it is finished because its thread failed
    (``fatal_error``), runs ``on_shutdown`` and returns 1, not 0."""
    import subprocess

    done = subprocess.run(
        [sys.executable, "-c", NODE_WITH_A_FAILED_THREAD], env=child_environment(lease.domain_id),
        capture_output=True, text=True, timeout=60,
    )
    assert done.returncode == 1, done.stderr
    assert "on_shutdown ran" in done.stdout


def test_child_processes_and_pid_alive_read_proc() -> None:
    from ur5_smfc.launch.process import child_processes, pid_alive

    children = child_processes(os.getppid())
    assert os.getpid() in children and children[os.getpid()][0].endswith(("python", "python3", "python3.11"))
    assert pid_alive(os.getpid()) and not pid_alive(2**22 + 12345)  # above the kernel's pid range
    assert child_processes(2**22 + 12345) == {}


def test_node_children_names_the_children_by_program() -> None:
    from ur5_smfc.launch.process import child_processes, node_children

    me = os.path.basename(child_processes(os.getppid())[os.getpid()][0])
    assert node_children(os.getppid(), [me]).get(me) is not None
    assert node_children(os.getppid(), ["no_such_node"]) == {}


def test_the_domain_id_argument_is_an_integer_in_range() -> None:
    import argparse

    from ur5_smfc.launch.environment import MAX_DOMAIN_ID, domain_id_argument

    assert domain_id_argument("0") == 0 and domain_id_argument(str(MAX_DOMAIN_ID)) == MAX_DOMAIN_ID
    for bad, why in (("x", "not an integer"), ("-1", "not a ROS domain id"), (str(MAX_DOMAIN_ID + 1), "0..232")):
        with pytest.raises(argparse.ArgumentTypeError, match=why):
            domain_id_argument(bad)
