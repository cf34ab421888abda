"""Killed and stuck peers (issue 18): the DDS transport every spawned process gets, a stuck
subscriber in a short run, and the issue's bad parameters as a user writes them.

- The environment: :func:`child_environment` names the project's Fast DDS profile (user data
  on UDP loopback only) in both profile variables, for every node process; ``default``
  leaves Fast DDS's own choice; a bad choice is refused naming the variable. A process
  started with it maps no shared-memory port of Fast DDS, one started without maps one
  (the profile is read and takes effect under loopback discovery).
- A SIGSTOPped reliable subscriber (``scripts/fault_clients.py``) on the loop's stream and on
  the reference stream, through a short lockstep run (whose writers a stuck reader could
  block) and a short real-time one: the run ends, every node's memory stays loosely bounded,
  the bag is complete. The long measurements are ``scripts/fault_stuck.py``.
- The issue's examples, from a parameter file: an unknown top-level hardware parameter and a
  misspelt one (with the nearest name), the recorder's ``flush_period_s: -0.5`` and
  ``chunk_size_bytes: big``: exit status 2, one line, no traceback.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import pytest
import yaml

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.launch.environment import (
    FASTDDS_PROFILE_VARIABLES,
    FASTDDS_UDP_PROFILE_XML,
    TRANSPORT_VARIABLE,
    WRITER_HEARTBEAT_PERIOD_S,
    acquire_domain,
    apply_transport,
    child_environment,
    dds_transport,
    fastdds_profile_path,
    transport_variables,
)
from ur5_smfc.launch.process import NodeProcess

ROOT = Path(__file__).resolve().parents[1]
CLIENTS = ROOT / "scripts" / "fault_clients.py"
DEADLINE_S = 60.0


def test_every_node_process_gets_the_udp_profile(tmp_path: Path) -> None:
    env = child_environment(7, base={"PATH": "/bin", "FASTRTPS_DEFAULT_PROFILES_FILE": "/elsewhere.xml"})
    paths = {env[name] for name in FASTDDS_PROFILE_VARIABLES}
    assert len(paths) == 1  # both variables, one file: the base's own profile is replaced
    assert Path(paths.pop()).read_text() == FASTDDS_UDP_PROFILE_XML
    with acquire_domain(lock_dir=tmp_path / "locks") as lease:
        node = NodeProcess("ur5_hardware", domain=lease, log_dir=tmp_path)  # not started
    assert {node.env[name] for name in FASTDDS_PROFILE_VARIABLES} == {str(fastdds_profile_path())}
    with acquire_domain(lock_dir=tmp_path / "locks") as lease:  # a lockstep run's nodes: shared memory
        default = NodeProcess("ur5_hardware", domain=lease, log_dir=tmp_path, transport="default")
    assert {default.env[name] for name in FASTDDS_PROFILE_VARIABLES} == {str(fastdds_profile_path(transport="default"))}
    assert node.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_the_default_transport_keeps_a_profile_of_the_users_and_bad_choices_are_refused() -> None:
    base = {"PATH": "/bin", TRANSPORT_VARIABLE: "default", "FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"}
    env = child_environment(7, base=base)
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/mine.xml" and "FASTDDS_DEFAULT_PROFILES_FILE" not in env
    # the udp profile, taken from an earlier call or a shell's exports, gives way to the default one
    default_profile = str(fastdds_profile_path(transport="default"))
    ours = child_environment(7, base={"PATH": "/bin"})
    env = child_environment(7, base={**ours, TRANSPORT_VARIABLE: "default"})
    assert {env[name] for name in FASTDDS_PROFILE_VARIABLES} == {default_profile}
    here = {**ours, TRANSPORT_VARIABLE: "default"}
    assert apply_transport(here) == "default" and {here[name] for name in FASTDDS_PROFILE_VARIABLES} == {default_profile}
    assert apply_transport(here | {TRANSPORT_VARIABLE: "udp"}) == "udp"
    assert transport_variables("default") == {name: default_profile for name in FASTDDS_PROFILE_VARIABLES}
    with pytest.raises(ConfigurationError, match="transport='shm'"):
        fastdds_profile_path(transport="shm")
    assert dds_transport({}) == dds_transport({TRANSPORT_VARIABLE: ""}) == "udp"
    with pytest.raises(ConfigurationError, match=f"{TRANSPORT_VARIABLE}='shm' is invalid: expected udp or default"):
        child_environment(7, base={TRANSPORT_VARIABLE: "shm"})
    with pytest.raises(ConfigurationError, match="transport='tcp'"):
        transport_variables("tcp")


@pytest.mark.parametrize("transport", ["udp", "default"])
def test_both_profiles_set_the_writers_heartbeat_period(tmp_path: Path, transport: str) -> None:
    root = ElementTree.fromstring(fastdds_profile_path(tmp_path, transport).read_bytes())
    ns = {"dds": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    writers = root.findall("dds:profiles/dds:data_writer", ns)
    assert [w.get("is_default_profile") for w in writers] == ["true"]
    period = writers[0].find("dds:times/dds:heartbeatPeriod", ns)
    seconds = int(period.find("dds:sec", ns).text) + int(period.find("dds:nanosec", ns).text) * 1e-9
    assert seconds == pytest.approx(WRITER_HEARTBEAT_PERIOD_S) and 0.0 < seconds < 1.0  # within the shutdown flush's 1 s
    participants = root.findall("dds:profiles/dds:participant", ns)
    assert len(participants) == (1 if transport == "udp" else 0)  # default: rmw_fastrtps's own transports


def test_the_profile_file_is_rewritten_when_it_differs(tmp_path: Path) -> None:
    path = fastdds_profile_path(tmp_path)
    path.write_text("<dds/>")
    assert fastdds_profile_path(tmp_path) == path and path.read_text() == FASTDDS_UDP_PROFILE_XML
    assert oct(path.stat().st_mode & 0o777) == "0o644"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left


@pytest.mark.stack
def test_the_printed_exports_name_the_profile() -> None:
    env = {**os.environ, TRANSPORT_VARIABLE: "udp"}
    out = subprocess.run([sys.executable, "-m", "ur5_smfc.launch.environment"], env=env, capture_output=True,
                         text=True, timeout=60, check=True).stdout.splitlines()
    assert out == [f"export {name}={fastdds_profile_path()}" for name in FASTDDS_PROFILE_VARIABLES]


_MAPS_PROBE = (
    "import os, time, rclpy\n"
    "from std_msgs.msg import String\n"
    "rclpy.init(); node = rclpy.create_node('maps_probe')\n"
    "pub = node.create_publisher(String, 'probe', 10)\n"
    "sub = node.create_subscription(String, 'probe', lambda m: None, 10)\n"
    "time.sleep(0.5)\n"
    "maps = open(f'/proc/{os.getpid()}/maps').read()\n"
    "print(sorted({l.split()[-1] for l in maps.splitlines() if 'fastrtps_port' in l}))\n"
)


@pytest.mark.stack
def test_with_the_profile_no_shared_memory_port_is_opened_for_user_data() -> None:
    """The ports a participant listens on are what peers write into: none under the profile."""
    ports = {}
    with acquire_domain() as lease:
        for transport in ("udp", "default"):
            env = lease.environment(base={**os.environ, TRANSPORT_VARIABLE: transport})
            out = subprocess.run([sys.executable, "-c", _MAPS_PROBE], env=env, capture_output=True, text=True,
                                 timeout=DEADLINE_S, check=True)
            ports[transport] = yaml.safe_load(out.stdout.strip().splitlines()[-1])
    assert ports["udp"] == [], ports
    assert any(p.startswith("/dev/shm/fastrtps_port") for p in ports["default"]), ports


# ----------------------------------------------------------------------------- stuck subscribers
def test_no_writer_of_the_stack_is_keep_all() -> None:
    """A keep-all writer's publish fails once a stuck reader holds 5,000 samples
    (scripts/fault_keepall.py): every writer keeps the last N; lockstep's deep enough for
    any lag, real time's no deeper than 1 s (a stuck peer's expiry frees what its writers
    held for it inside one publish: 40 to 49 ms at 5,000) and no shallower than 0.5 s (a
    recorder lagging under load); the readers of the loop and the recorder keep all."""
    from rclpy.qos import HistoryPolicy, ReliabilityPolicy

    from ur5_smfc.nodes import qos

    writers = {"lockstep": qos.stream_writer_qos(True), "realtime": qos.stream_writer_qos(False),
               "reference": qos.REFERENCE_QOS, "tcp": qos.TCP_POSE_QOS, "diagnostics": qos.DIAGNOSTICS_QOS}
    for name, profile in writers.items():
        assert profile.history == HistoryPolicy.KEEP_LAST and profile.reliability == ReliabilityPolicy.RELIABLE, name
    assert 500 <= qos.stream_writer_qos(False).depth <= 1000 and qos.stream_writer_qos(True).depth >= 3000
    assert qos.REFERENCE_QOS.depth <= 1000 and qos.TCP_POSE_QOS.depth <= 1000
    assert qos.stream_qos(True).history == HistoryPolicy.KEEP_ALL  # lockstep readers: every message, in order
    # and no node gives a writer the keep-all reader profile (the hardware's /clock had it)
    for module in (ROOT / "ur5_smfc" / "nodes").glob("*.py"):
        for line in module.read_text().splitlines():
            assert not ("create_publisher(" in line and "LOCKSTEP_QOS" in line), f"{module.name}: {line.strip()}"


def _stuck_run(tmp_path: Path, mode: str, topics: list[str], duration_s: float) -> dict[str, Any]:
    """A short run with a reliable subscriber on each of ``topics``, SIGSTOPped once matched."""
    from ur5_smfc.core.experiment import experiment_from_dict
    from ur5_smfc.launch.experiment_run import RunOptions, run_experiment

    config = experiment_from_dict({"name": "stuck", "trajectory": {"kind": "paper_2", "radius_m": 0.1,
                                                                    "duration_s": duration_s}})
    clients: list[subprocess.Popen[bytes]] = []
    rss: dict[str, list[float]] = {}
    done = threading.Event()

    def sample(pids: dict[str, int]) -> None:
        while not done.wait(0.5):
            for name, pid in pids.items():
                try:
                    status = Path(f"/proc/{pid}/status").read_text()
                except OSError:
                    continue
                line = next((x for x in status.splitlines() if x.startswith("VmRSS:")), None)
                if line is not None:  # none once the process has exited (a zombie has no memory)
                    rss.setdefault(name, []).append(int(line.split()[1]) / 1024.0)

    def on_start(pids: Any) -> None:
        domain = int(Path(f"/proc/{pids['ur5_hardware']}/environ").read_bytes().split(b"ROS_DOMAIN_ID=")[1].split(b"\0")[0])
        env = child_environment(domain)
        for topic in topics:
            clients.append(subprocess.Popen([sys.executable, str(CLIENTS), "subscribe", topic], env=env,
                                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, start_new_session=True))
        threading.Thread(target=sample, args=(dict(pids),), daemon=True).start()

    try:
        summary = run_experiment(config, tmp_path / mode, RunOptions(mode=mode), on_start=_stopping(clients, on_start))
    finally:
        done.set()
        for client in clients:
            for signum in (signal.SIGCONT, signal.SIGKILL):
                if client.poll() is None:
                    os.kill(client.pid, signum)
            client.wait(timeout=10)
    summary["rss_mb"] = rss
    return summary


def _stopping(clients: list[subprocess.Popen[bytes]], start: Any) -> Any:
    """``on_start`` that starts the clients, then (in a thread) SIGSTOPs each once it has matched."""

    def stop_when_ready() -> None:
        for client in clients:
            assert client.stdout is not None
            if client.stdout.readline().strip() == b"ready":
                os.kill(client.pid, signal.SIGSTOP)

    def on_start(pids: Any) -> None:
        start(pids)
        threading.Thread(target=stop_when_ready, daemon=True).start()

    return on_start


@pytest.mark.realtime  # a lease on the wall clock
def test_a_stuck_readers_participant_is_dropped_after_its_lease(tmp_path: Path) -> None:
    """scripts/fault_expiry.py with a 2 s lease: its writer stops counting the SIGSTOPped
    keep-all reader once the lease ran out (the moment its writers free what they held for
    it, docs/faults.md), while the live reader kept receiving; the figures are the script's
    (timing on a shared machine), not asserted here."""
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "fault_expiry.py"), "--out", str(tmp_path),
                          "--depths", "300", "--runs", "1", "--lease_s", "2", "--seconds", "5"],
                         env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    [run] = json.loads((tmp_path / "expiry.json").read_text())["runs"]
    # the lease (2 s) counts from its last announcement (every 1 s) before the SIGSTOP: not
    # before then; after, within the run's 5 s (how long after is the machine's, printed)
    assert run["expired_at_s"] is not None and run["expired_at_s"] >= 0.5, run
    assert run["published"] == 5000 and run["received_live"] > 0 and run["worst_publish_ms"] > 0, run
    assert "stuck keep-all reader, lease 2 s" in out.stdout
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "fault_expiry.py"), "--out", str(tmp_path),
                          "--depths", "many"], env=env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--depths='many' is invalid" in bad.stderr


@pytest.mark.parametrize("mode", [pytest.param("lockstep", marks=pytest.mark.stack),
                                  pytest.param("realtime", marks=pytest.mark.realtime)])
def test_a_stuck_subscriber_neither_stalls_the_run_nor_grows_memory(tmp_path: Path, mode: str) -> None:
    # lockstep: 6,000 steps, more than a lockstep writer keeps for a stuck reader (5,000);
    # real time: 2 s, 2,000 periods, twice what a real-time writer keeps (1,000)
    duration_s = 6.0 if mode == "lockstep" else 2.0
    summary = _stuck_run(tmp_path, mode, ["/joint_states", "/joint_reference"], duration_s)
    assert summary["failure"] is None, summary["failure"]
    hardware = summary["hardware_final"]
    assert hardware["finished"] == "true"
    assert int(hardware["step"]) == int(round(duration_s * 1000)) + 1
    # (lockstep would stop for good once a writer blocks: finished at its last step says it did not)
    completeness = summary["bag_completeness"]
    assert completeness["complete"] and completeness["exact"], completeness
    for node, values in summary["rss_mb"].items():  # loosely: the run's own growth included
        assert values and max(values) - values[min(1, len(values) - 1)] < 60.0, (node, values)
    if hardware["protective_stop"] == "true" and mode == "realtime":
        _skip_if_the_machine_stalled(summary)
    assert hardware["protective_stop"] == "false", hardware


def _skip_if_the_machine_stalled(summary: dict[str, Any]) -> None:
    """Real time: skip (inconclusive) when the plain sleep loop the run measures beside the
    stack (same machine, same window, no DDS) itself once woke later than the arm's command
    timeout: a protective stop is then the machine's, not a blocked writer's (a writer
    blocked by the stuck reader leaves that baseline untouched)."""
    from ur5_smfc.core.arm import ArmConfig

    baseline = summary["baseline_sleep_loop"]
    timeout_us = ArmConfig().command_timeout_s * 1e6
    if baseline["max_wake_delay_us"] >= timeout_us:
        pytest.skip(f"inconclusive: a sleep loop beside the run missed {baseline['missed_fraction']:.0%} of its "
                    f"periods, longest wake delay {baseline['max_wake_delay_us'] / 1e3:.0f} ms (the command timeout is "
                    f"{timeout_us / 1e3:.0f} ms; load average {os.getloadavg()[0]:.1f}), and the arm made a "
                    f"protective stop")


# ----------------------------------------------------------------------------- the issue's parameters
@pytest.mark.stack
@pytest.mark.parametrize(
    ("node", "parameters", "message"),
    [
        ("ur5_hardware", {"torque_limit_nm": 0.0},
         "torque_limit_nm=0.0 is not a parameter of ur5_hardware (`ur5_hardware --help` lists them)"),
        ("ur5_hardware", {"command_timeout": 0.04}, "did you mean command_timeout_s?"),
        ("bag_recorder", {"flush_period_s": -0.5}, "flush_period_s=-0.5 is invalid: expected a value in [0.01, 60.0]"),
        ("bag_recorder", {"chunk_size_bytes": "big"}, "chunk_size_bytes='big' is invalid: expected an integer"),
    ],
    ids=["unknown", "misspelt", "flush_period_s", "chunk_size_bytes"],
)
def test_the_issues_bad_parameters_exit_2_with_one_line(tmp_path: Path, node: str, parameters: dict[str, Any],
                                                        message: str) -> None:
    if node == "bag_recorder":
        parameters = {"bag_path": str(tmp_path / "never"), **parameters}
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({node: {"ros__parameters": parameters}}))
    with acquire_domain() as lease:
        process = NodeProcess(node, domain=lease, log_dir=tmp_path, params_files=[params])
        with process:
            assert process.wait(timeout_s=DEADLINE_S) == 2
    lines = (process.stderr_path.read_text() + process.stdout_path.read_text()).strip().splitlines()
    assert len(lines) == 1 and "invalid configuration: " in lines[0] and message in lines[0], lines
    assert not (tmp_path / "never").exists()
