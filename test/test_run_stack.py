"""``scripts/run_stack.py``: a live stack until Ctrl-C, attached from another shell (issue 31,
item 4).

Each mode's test starts the script, takes the attach lines it prints, and runs a user's
plain rclpy client (``test/live_stack_client.py``) in a shell that knows nothing of the
stack but those lines: the client must receive every state at the 1 ms period and the
URDF on ``/robot_description``, and its JointTrajectory goal on ``/joint_reference`` must
be followed. SIGINT to the script's PID then stops every node cleanly (exit 0). Lockstep
also records, and the bag holds the client's goal. The unit tests check the node plan and
the attach lines.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.launch.environment import FASTDDS_PROFILE_VARIABLES, TRANSPORT_VARIABLE, attach_lines
from ur5_smfc.launch.live_stack import LiveStackOptions, live_nodes
from ur5_smfc.launch.process import child_processes

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "run_stack.py"
CLIENT = ROOT / "test" / "live_stack_client.py"
ATTACH_HEADER = "attach from another shell"
START_DEADLINE_S = 90.0
CLIENT_DEADLINE_S = 120.0
STOP_DEADLINE_S = 60.0
# the goal's end, held: lockstep follows exactly; real time with the real-time gains
HELD_BOUND_RAD = {"lockstep": 1e-3, "realtime": 5e-3}
MODES = [pytest.param("lockstep", marks=pytest.mark.stack), pytest.param("realtime", marks=pytest.mark.realtime)]


def test_the_hardware_starts_last_and_each_node_gets_the_modes_overrides(tmp_path: Path) -> None:
    plain = live_nodes(LiveStackOptions())
    assert [n for n, _ in plain] == ["smfc_controller", "ur5_hardware"]
    assert all(p == {"use_sim_time": True} for _, p in plain)
    full = live_nodes(LiveStackOptions(mode="realtime", law="pd", with_reference=True, record=tmp_path / "bag"))
    assert [n for n, _ in full] == ["bag_recorder", "smfc_controller", "ekf_ik", "trajectory_publisher", "ur5_hardware"]
    params = dict(full)
    assert params["bag_recorder"]["bag_path"] == str(tmp_path / "bag")
    assert params["smfc_controller"] == {"use_sim_time": False, "law": "pd"}
    assert params["trajectory_publisher"]["lead_steps"] == 250
    assert all(p["use_sim_time"] is False for p in params.values())


def test_live_stack_options_refuse_what_cannot_run(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    for bad in ({"mode": "virtual"}, {"law": "lqr"}, {"domain_id": 233}, {"record": tmp_path / "bag"},
                {"params_file": tmp_path / "missing.yaml"}):
        with pytest.raises(ConfigurationError):
            LiveStackOptions(**bad)


def test_the_attach_lines_name_the_domain_loopback_discovery_and_the_profile() -> None:
    assert attach_lines(42, "udp") == [
        "export ROS_DOMAIN_ID=42",
        "export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST",
        f"export {TRANSPORT_VARIABLE}=udp",
        'eval "$(python -m ur5_smfc.launch.environment)"',
    ]
    with pytest.raises(ConfigurationError):
        attach_lines(300, "udp")
    with pytest.raises(ConfigurationError):
        attach_lines(1, "shm")


class _Lines:
    """The script's stdout, line by line, read by a thread (every wait has a deadline)."""

    def __init__(self, stream: object) -> None:
        self.queue: queue.Queue[str | None] = queue.Queue()
        self.seen: list[str] = []
        self.thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self.thread.start()

    def _read(self, stream: object) -> None:
        for line in stream:  # type: ignore[attr-defined]
            self.queue.put(line.rstrip("\n"))
        self.queue.put(None)

    def until(self, condition: object, deadline_s: float) -> str:
        """The first line for which ``condition(line)`` holds; fail at the deadline or EOF."""
        deadline = time.monotonic() + deadline_s
        while True:
            left = deadline - time.monotonic()
            assert left > 0, "no such line within the deadline; so far:\n" + "\n".join(self.seen)
            try:
                line = self.queue.get(timeout=left)
            except queue.Empty:
                continue
            assert line is not None, "run_stack.py ended; its output:\n" + "\n".join(self.seen)
            self.seen.append(line)
            if condition(line):  # type: ignore[operator]
                return line


def _user_environment() -> dict[str, str]:
    """This process's environment without anything of ROS or the project's DDS set-up: what a
    fresh shell of the user has (with the venv's python first on PATH)."""
    drop = {"ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS",
            TRANSPORT_VARIABLE, *FASTDDS_PROFILE_VARIABLES}
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


@pytest.mark.parametrize("mode", MODES)
def test_run_stack_is_attached_from_another_shell_and_follows_its_goal_until_sigint(mode: str, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    args = [sys.executable, str(SCRIPT), "--mode", mode, "--log-dir", str(tmp_path / "logs"), "--status-period-s", "0"]
    if mode == "lockstep":
        args += ["--record", str(bag)]
    env = {**_user_environment(), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1"}
    # started with SIGINT ignored, as a non-interactive shell starts a background job (and CI
    # may): the script's own handler must still take the SIGINT below
    stack = subprocess.Popen(args, cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        lines = _Lines(stack.stdout)
        lines.until(lambda line: line.startswith(ATTACH_HEADER), START_DEADLINE_S)
        attach = []
        while (line := lines.until(lambda _: True, START_DEADLINE_S)).startswith("    "):
            attach.append(line.strip())
        assert attach[0].startswith("export ROS_DOMAIN_ID=") and "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in attach[1]
        lines.until(lambda line: line.startswith("running:"), START_DEADLINE_S)
        subscribers = 2 if mode == "lockstep" else 1  # the controller, and the recorder
        script = "\n".join([*attach, f"exec python {CLIENT} --timeout-s {CLIENT_DEADLINE_S / 2} "
                                      f"--subscribers {subscribers}"])
        client = subprocess.run(["bash", "-c", script], cwd=tmp_path, env=_user_environment(), capture_output=True,
                                text=True, stdin=subprocess.DEVNULL, timeout=CLIENT_DEADLINE_S)
        assert client.returncode == 0, client.stderr + "\n".join(lines.seen)
        seen = json.loads(client.stdout.strip().splitlines()[-1])
    finally:
        if stack.poll() is None:
            stack.send_signal(signal.SIGINT)
        try:
            code = stack.wait(timeout=STOP_DEADLINE_S)
        except subprocess.TimeoutExpired:
            nodes = list(child_processes(stack.pid))  # ended by their PIDs too, not left running
            stack.kill()
            stack.wait()
            for pid in nodes:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            raise
    stopped = lines.until(lambda line: line.startswith("stopped:"), STOP_DEADLINE_S)
    assert code == 0, "\n".join(lines.seen)
    assert stopped.count("exit status 0") == (3 if mode == "lockstep" else 2), stopped

    print(f"\n{mode}: {seen['states']} states, {seen['one_period_steps']} one period apart; "
          f"held {max(abs(h - t) for h, t in zip(seen['held'], seen['target'])):.2e} rad from the goal's end")
    # the description, and every state at the arm's 1 ms period (no decimation, no repeat)
    assert seen["description_is_urdf"] and seen["description_chars"] > 1000
    assert seen["median_step_ns"] == 1_000_000 and min(seen["stamp_steps_ns"]) >= 1_000_000
    share = 0.99 if mode == "lockstep" else 0.5  # real time: the arm's own overrun periods publish no state
    assert seen["one_period_steps"] >= share * (seen["states"] - 1), seen
    # the goal was followed and its end held
    assert max(abs(t - s) for t, s in zip(seen["target"], seen["start"])) == pytest.approx(0.05)
    error = max(abs(h - t) for h, t in zip(seen["held"], seen["target"]))
    assert error < HELD_BOUND_RAD[mode], f"held {error:.2e} rad from the goal's end"
    if mode == "lockstep":
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
        assert counts["/joint_reference"] == 1 and counts["/joint_states"] >= seen["states"]
