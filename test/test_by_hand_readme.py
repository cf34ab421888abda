"""Every command of the README's by-hand section runs as written (issue 15).

Each code block of "Running the nodes by hand" is one session of a user: its node commands
are started as written, with the venv's executable in place of ``ros2 run ur5_smfc <node>``
(and ``chrt -f 50`` kept), from a directory holding a copy of ``config/``; its ``ros2
service call`` and ``ros2 topic pub --once`` lines are carried out by a plain rclpy client
of the test's own (there is no ros2cli among the PyPI wheels). The test then checks what the
block's words promise: the nodes come up, time runs, and each ``-p`` override takes effect.
"""

from __future__ import annotations

import contextlib
import importlib
import re
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess, stop_all
from ur5_smfc.launch.sleep_loop import SleepLoop

# Tiers: a block is a stack test in lockstep, a realtime test on the wall clock; the README's
# parsing is a unit test.

ROOT = Path(__file__).resolve().parents[1]
DEADLINE_S = 60.0
JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


def by_hand_blocks() -> list[list[str]]:
    """The code blocks (lists of command lines) of the README's by-hand section."""
    text = (ROOT / "README.md").read_text()
    section = text.split("### Running the nodes by hand", 1)[1].split("\n### ", 1)[0]
    blocks, current = [], []
    for line in section.splitlines():
        if line.startswith("    ") and line.strip():
            current.append(line.strip())
        elif current:
            blocks.append(current)
            current = []
    if current:
        blocks.append(current)
    return [b for b in blocks if b]


def test_the_readme_has_the_by_hand_commands() -> None:
    """The section holds the five nodes, the overrides the issue names, and real time."""
    commands = [c for block in by_hand_blocks() for c in block]
    text = " ".join(commands)
    for node in ("bag_recorder", "smfc_controller", "ekf_ik", "trajectory_publisher", "ur5_hardware"):
        assert f"ros2 run ur5_smfc {node}" in text
    for override in ("law:=pd", "max_steps:=", "autostart:=false", "bag_path:=", "use_sim_time:=false"):
        assert override in text, override
    assert all(c.startswith(("ros2 run ur5_smfc ", "chrt -f 50 ros2 run ur5_smfc ", "ros2 service call ",
                             "ros2 topic pub --once ")) for c in commands), commands


class Client:
    """The user's plain rclpy node: graph, joint states, diagnostics, CLI calls."""

    def __init__(self, domain_id: int, processes: list[NodeProcess]) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState

        self.processes = processes
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("readme_user", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states: list[tuple[int, list[float]]] = []
        self.hardware: list[dict[str, str]] = []
        self.recorded_states = 0  # the recorder's own count (bag_recorder: recording)
        self.controller_goals = 0  # the controller's count of the references it took (smfc_controller: law)
        self.node.create_subscription(JointState, "/joint_states", self._on_state, 1000)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 1000)

    def _on_state(self, msg: Any) -> None:
        order = [list(msg.name).index(n) for n in JOINTS]
        self.states.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                            [msg.position[i] for i in order]))

    def _on_diagnostics(self, msg: Any) -> None:
        for st in msg.status:
            if st.name == "ur5_hardware: state":
                self.hardware.append({kv.key: kv.value for kv in st.values})
            elif st.name == "bag_recorder: recording":
                values = {kv.key: kv.value for kv in st.values}
                self.recorded_states = int(values.get("recorded /joint_states", 0))
            elif st.name == "smfc_controller: law":
                self.controller_goals = int({kv.key: kv.value for kv in st.values}["goals"])

    def close(self) -> None:
        """Destroy the node, shut its context down."""
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def spin_until(self, condition: Callable[[], bool], what: str, timeout_s: float = DEADLINE_S) -> None:
        """Spin until ``condition()``; fail at the deadline or when a node process ended."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            for p in self.processes:
                p.check_running()
            assert time.monotonic() < deadline, f"no {what} within {timeout_s} s"
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, duration_s: float) -> None:
        """Spin for ``duration_s``."""
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def node_names(self) -> set[str]:
        """Names of the nodes on the domain now."""
        return set(self.node.get_node_names())

    def service_call(self, service: str, type_name: str) -> Any:
        """``ros2 service call SERVICE TYPE`` with an empty request."""
        srv = _interface(type_name)
        client = self.node.create_client(srv, service)
        self.spin_until(client.service_is_ready, f"service {service}")
        future = client.call_async(srv.Request())
        self.spin_until(future.done, f"answer of {service}")
        return future.result()

    def topic_pub_once(self, topic: str, type_name: str, values: dict[str, Any]) -> None:
        """``ros2 topic pub --once TOPIC TYPE VALUES``: publish once a subscriber is matched."""
        msg_type = _interface(type_name)
        publisher = self.node.create_publisher(msg_type, topic, 10)
        self.spin_until(lambda: publisher.get_subscription_count() > 0, f"subscriber of {topic}")
        publisher.publish(_fill(msg_type(), values))


def _interface(type_name: str) -> Any:
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _fill(msg: Any, values: dict[str, Any]) -> Any:
    """Set the fields of ``msg`` from the mapping ``values`` (nested messages and sequences
    of messages as nested mappings), as ``ros2 topic pub`` reads its YAML argument."""
    types = msg.get_fields_and_field_types()
    for key, value in values.items():
        field_type = types[key]
        if isinstance(value, dict):
            _fill(getattr(msg, key), value)
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            element = _interface(field_type.removeprefix("sequence<").removesuffix(">").replace("/", "/msg/"))
            setattr(msg, key, [_fill(element(), v) for v in value])
        elif field_type.startswith("sequence<double") or field_type == "double":
            setattr(msg, key, [float(v) for v in value] if isinstance(value, list) else float(value))
        else:
            setattr(msg, key, value)
    return msg


def _node_process(words: list[str], lease: Any, log_dir: Path, index: int) -> NodeProcess:
    """The process of a README node command: ``[chrt -f N] ros2 run ur5_smfc NODE ARGS``."""
    prefix: list[str] = []
    if words[0] == "chrt":
        prefix, words = words[:3], words[3:]
    assert words[:3] == ["ros2", "run", "ur5_smfc"], words
    executable = str(Path(sys.executable).parent / words[3])
    label = f"{index}_{words[3]}"
    if prefix:
        return NodeProcess(shutil.which("chrt") or "chrt", domain=lease, log_dir=log_dir, label=label,
                           args=[*prefix[1:], executable, *words[4:]])
    return NodeProcess(executable, domain=lease, log_dir=log_dir, label=label, args=words[4:])


def _override(words: list[str], name: str) -> str | None:
    for a, b in zip(words, words[1:]):
        if a == "-p" and b.startswith(name + ":="):
            return b.split(":=", 1)[1]
    return None


@pytest.fixture()
def user_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A working directory with the repository's config/, as a user's checkout."""
    shutil.copytree(ROOT / "config", tmp_path / "config")
    monkeypatch.chdir(tmp_path)
    yield tmp_path


def _block_params() -> list[Any]:
    """One case a block, in the tier of its time mode."""
    return [pytest.param(i, id=f"block{i}", marks=pytest.mark.realtime if any(
        "use_sim_time:=false" in c for c in block) else pytest.mark.stack) for i, block in enumerate(by_hand_blocks())]


@pytest.mark.parametrize("block", _block_params())
def test_a_by_hand_block_runs_as_written(block: int, user_dir: Path) -> None:
    commands = [shlex.split(c) for c in by_hand_blocks()[block]]
    nodes = [w for w in commands if "run" in w[:5]]
    cli = [w for w in commands if w not in nodes]
    names = [w[w.index("ur5_smfc") + 1] for w in nodes]
    logs = user_dir / "logs"
    realtime = any(_override(w, "use_sim_time") == "false" for w in nodes)
    # real time: a bare sleep loop beside the block, scheduled as the README's chrt -f 50 loop
    with acquire_domain() as lease, (SleepLoop(priority=50) if realtime else contextlib.nullcontext()) as baseline:
        processes = [_node_process(w, lease, logs, i) for i, w in enumerate(nodes)]
        # the recorder last to stop, so it takes everything; the hardware first
        order = sorted(processes, key=lambda p: {"ur5_hardware": 0, "bag_recorder": 2}.get(p.label.split("_", 1)[1], 1))
        try:
            for p in processes:
                p.start()
            client = Client(lease.domain_id, processes)
            try:
                _check_block(client, nodes, cli, names, processes, baseline)
            finally:
                client.close()
        finally:
            codes = stop_all(order)
    assert all(code == 0 for code in codes.values()), codes
    logs_text = {p.label.split("_", 1)[1]: p.stderr_path.read_text() + p.stdout_path.read_text() for p in processes}
    for words, name in zip(nodes, names, strict=True):
        law = _override(words, "law")
        if law is not None:
            assert f"{law} law, gains: controller.{law}.*" in logs_text[name]
        if name == "smfc_controller" and _override(words, "use_sim_time") == "false":
            assert "real time: controller.realtime.smfc.{theta0_nm_s_rad, theta_max_nm_s_rad}" in logs_text[name]
        if name == "bag_recorder":
            path = _override(words, "bag_path")
            bags = [user_dir / path] if path else sorted(user_dir.glob("rosbag2_*"))
            assert len(bags) == 1 and (bags[0] / "metadata.yaml").is_file(), bags
            counts = {t["topic_metadata"]["name"]: t["message_count"]
                      for t in yaml.safe_load((bags[0] / "metadata.yaml").read_text())["rosbag2_bagfile_information"][
                          "topics_with_message_count"]}
            assert counts.get("/joint_states", 0) > 100, counts


def _check_block(client: Client, nodes: list[list[str]], cli: list[list[str]], names: list[str],
                 processes: list[NodeProcess], baseline: SleepLoop | None) -> None:
    client.spin_until(lambda: set(names) <= client.node_names(), f"nodes {names}")
    hardware = next(w for w, n in zip(nodes, names, strict=True) if n == "ur5_hardware")
    if _override(hardware, "autostart") == "false":
        client.spin_for(1.0)  # every node is up and connected: the hardware still waits
        assert not client.states, "the hardware started time with autostart:=false"
    goal = None
    for words in cli:
        if words[:3] == ["ros2", "service", "call"]:
            answer = client.service_call(words[3], words[4])
            assert answer.success, answer.message
        else:
            assert words[:3] == ["ros2", "topic", "pub"] and words[3] == "--once", words
            client.spin_until(lambda: len(client.states) > 200, "running arm")  # the goal comes by hand, later
            goal = yaml.safe_load(words[6])
            client.topic_pub_once(words[4], words[5], goal)
    client.spin_until(lambda: len(client.states) > 500, "running arm")
    stamps = [s for s, _ in client.states]
    if baseline is None:  # lockstep: step k stamped k dt
        assert all(b == a + 1_000_000 for a, b in zip(stamps[:100], stamps[1:100]))
    else:  # real time: stamped on the system clock, after the block started and before now
        assert baseline.t0_ns - time.monotonic_ns() + time.time_ns() < stamps[-1] <= time.time_ns()
    max_steps = _override(hardware, "max_steps")
    if max_steps is not None:
        client.spin_until(lambda: any(h["finished"] == "true" for h in client.hardware), "time stopping at max_steps")
        finished = next(h for h in client.hardware if h["finished"] == "true")
        assert int(finished["step"]) == int(max_steps)
    if goal is not None:
        point = goal["points"][-1]
        duration_ns = int(point["time_from_start"].get("sec", 0) * 1e9 + point["time_from_start"].get("nanosec", 0))
        first = client.states[-1][0]
        client.spin_until(lambda: client.states[-1][0] > first + duration_ns + 1_000_000_000, "the goal's end")
        q = np.array(client.states[-1][1])
        target = np.array([point["positions"][goal["joint_names"].index(n)] for n in JOINTS])
        status = client.hardware[-1]
        if status["protective_stop"] == "true" and baseline is not None:
            machine = baseline.window(baseline.t0_ns)  # the block's whole time
            if machine.max_wake_delay_ms > 40.0 or machine.missed_fraction > 0.10:  # the command timeout
                pytest.skip(f"inconclusive: the arm stopped on the way ({status['last_event']}); {machine.describe()}")
        assert status["protective_stop"] == "false", status["last_event"]
        # held there by the law: 1 mrad (real time: 5 mrad, how the machine schedules the loop)
        assert np.max(np.abs(q - target)) < (1e-3 if baseline is None else 5e-3), (q, target)
    elif "trajectory_publisher" in names:  # the stack follows the experiment's trajectory
        # The controller's count of the reference batches it took (cumulative, so it does not
        # matter when this client matched: a lockstep run can be through its 5 s before then)
        client.spin_until(lambda: client.controller_goals > 0, "the controller taking the IK's references")
    if "bag_recorder" in names:
        # The hardware starts time once the controller is connected; the recorder's own
        # subscription may match later (a lockstep run is at 500 states in a quarter
        # second, and a graph count is not a match): the bag holds what came after it
        # matched, so wait for the recorder to say it has recorded some.
        client.spin_until(lambda: client.recorded_states > 100 or any(h["finished"] == "true" for h in client.hardware),
                          "the recorder's count of /joint_states (or time stopped at max_steps)")
    del processes


def test_the_blocks_are_parsed_as_the_readme_shows() -> None:
    """The parser sees the three blocks: the stack, the overrides, real time by hand."""
    blocks = by_hand_blocks()
    assert [len(b) for b in blocks] == [5, 6, 3], blocks
    assert re.search(r"-p law:=pd", " ".join(blocks[1]))
