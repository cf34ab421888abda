"""ur5_hardware as a process: the wiring of its core (core.arm, whose rules are tested in
virtual time in test_arm.py): commands from both topics, their rejection, the services, the
period thread, diagnostics, in lockstep and in real time.

One hardware process per time mode (module fixtures), in a ROS domain of its own; the test
process plays the controller through a probe node (its own rclpy context on that domain)
that answers every ``joint_states`` message with a crafted command and records the states
and the hardware's ``/diagnostics``. The hardware starts by itself (``autostart``) once the
probe's effort publisher and joint_states subscription are matched. Every test starts with
``~/reset`` and a few good steps, so the tests do not depend on each other's leftovers.

What every test checks besides its own behaviour: the applied torque (the effort field of
``joint_states``: the torque applied over the previous period) never exceeds the limits,
and positions, velocities and efforts stay finite, whatever was sent.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ur5_smfc.core.ik import Q_HOME_RAD
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import JOINT_NAMES, robot_parameters
from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess

# Tiers: TestLockstep is a stack test, TestRealtime a realtime one.

DEADLINE_S = 30.0
DT_S = 0.001
DT_NS = 1_000_000
MODEL = Ur5Model(robot_parameters("paper"))  # the hardware's default robot
LIMITS = MODEL.params.limits
TORQUE_LIMIT = np.asarray(LIMITS.torque_nm)
WRIST_3_UPPER = float(LIMITS.position_upper_rad[5])
#: Start at home with wrist 3 just short of its upper limit (gravity does not act on it).
Q0 = np.array(Q_HOME_RAD, dtype=float)
Q0[5] = WRIST_3_UPPER - 0.03

Policy = Callable[[int, np.ndarray, np.ndarray], Any]


def hold(stamp_ns: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """A well-behaved controller: gravity compensation with damping (the arm stays put)."""
    del stamp_ns
    return MODEL.gravity(q) - 2.0 * qd


def silent(stamp_ns: int, q: np.ndarray, qd: np.ndarray) -> None:
    """A controller that stopped answering."""
    return None


@dataclass
class StateSample:
    """One joint_states message as received by the test."""

    wall_s: float
    received_ns: int  # system clock at receipt [ns]
    stamp_ns: int
    q: np.ndarray
    qd: np.ndarray
    effort: np.ndarray


@dataclass
class Harness:
    """The test's side: publishers, recorders and service clients on the probe node."""

    probe: Any
    process: NodeProcess
    lockstep: bool
    policy: Policy = hold
    states: list[StateSample] = field(default_factory=list)
    diagnostics: list[tuple[float, int, str, dict[str, str]]] = field(default_factory=list)
    sent: dict[int, Any] = field(default_factory=dict)
    last_sent_wall_s: float = 0.0

    def __post_init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger

        from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, stream_qos

        qos = stream_qos(self.lockstep)
        node = self.probe.node
        self.pub = node.create_publisher(JointState, "/effort_command", qos)
        self.pub_forward = node.create_publisher(Float64MultiArray, "/forward_effort_controller/commands", qos)
        node.create_subscription(JointState, "/joint_states", self._on_state, qos)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, DIAGNOSTICS_QOS)
        self.clients = {name: node.create_client(Trigger, f"/ur5_hardware/{name}") for name in ("stop", "reset")}

    # -- callbacks --------------------------------------------------------------------
    def _on_state(self, msg: Any) -> None:
        from std_msgs.msg import Float64MultiArray

        from ur5_smfc.nodes.conversions import effort_command_message, joint_state_arrays

        stamp, q, qd = joint_state_arrays(msg)
        self.states.append(StateSample(time.monotonic(), time.time_ns(), stamp, q, qd, np.array(msg.effort, dtype=float)))
        command = self.policy(stamp, q, qd)
        if command is None:
            return
        if isinstance(command, Float64MultiArray):
            self.pub_forward.publish(command)
        elif isinstance(command, np.ndarray):
            self.pub.publish(effort_command_message(stamp, command))
        else:
            command.header.stamp = msg.header.stamp
            self.pub.publish(command)
        self.sent[stamp] = command
        self.last_sent_wall_s = time.monotonic()

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name == "ur5_hardware: state":
                values = {"message": status.message, **{kv.key: kv.value for kv in status.values}}
                self.diagnostics.append((time.monotonic(), int.from_bytes(status.level, "little"), status.message, values))

    # -- driving ----------------------------------------------------------------------
    def spin_until(self, condition: Callable[[], bool], what: str, timeout_s: float = DEADLINE_S) -> float:
        return self.probe.spin_until(condition, timeout_s=timeout_s, what=what, watch=[self.process])

    def steps(self, n: int, policy: Policy | None = None) -> list[StateSample]:
        """Answer with ``policy`` until ``n`` more states came; return them."""
        if policy is not None:
            self.policy = policy
        start = len(self.states)
        self.spin_until(lambda: len(self.states) >= start + n, f"{n} states")
        return self.states[start:]

    def call(self, service: str) -> Any:
        from std_srvs.srv import Trigger

        client = self.clients[service]
        self.spin_until(client.service_is_ready, f"service ~/{service}")
        future = client.call_async(Trigger.Request())
        self.spin_until(future.done, f"answer of ~/{service}")
        return future.result()

    def status(self) -> dict[str, str]:
        """The hardware's latest diagnostics values."""
        return self.diagnostics[-1][3] if self.diagnostics else {}

    def wait_status(self, condition: Callable[[dict[str, str]], bool], what: str) -> dict[str, str]:
        """Spin until a diagnostics report (from now on) satisfies ``condition``; return it."""
        return self.wait_report(condition, what)[1]

    def wait_report(self, condition: Callable[[dict[str, str]], bool], what: str) -> tuple[float, dict[str, str]]:
        """Like :meth:`wait_status`, also returning when the report arrived [s, monotonic]."""
        start = len(self.diagnostics)
        self.spin_until(lambda: any(condition(d[3]) for d in self.diagnostics[start:]), what)
        return next((d[0], d[3]) for d in self.diagnostics[start:] if condition(d[3]))

    def answer_latest(self) -> None:
        """Answer the newest state with :func:`hold` and go on holding (in lockstep the
        hardware waits for an answer to the state it sent last, which a silent phase left
        unanswered)."""
        from ur5_smfc.nodes.conversions import effort_command_message

        self.policy = hold
        if self.states:
            last = self.states[-1]
            self.pub.publish(effort_command_message(last.stamp_ns, hold(last.stamp_ns, last.q, last.qd)))

    def fresh_start(self) -> None:
        """~/reset and a few good steps, until a report says: not stopped, brakes off.

        Retried (in real time a busy machine can delay the test's answers past the 0.04 s
        watchdog: the arm then stops, as the real one would)."""
        deadline = time.monotonic() + DEADLINE_S
        while True:
            self.answer_latest()
            assert self.call("reset").success
            self.steps(20, hold)
            since = self.states[-1].stamp_ns
            status = self.wait_status(lambda s: int(s["stamp_ns"]) >= since, "a report after the reset")
            if status["protective_stop"] == "false" and status["brakes_on"] == "false":
                return
            assert time.monotonic() < deadline, f"the arm does not stay released: {status['last_event']}"


def plan(commands: list[Any]) -> Policy:
    """Answer the coming states with ``commands`` in turn, then with :func:`hold`."""
    it = iter(commands)

    def policy(stamp_ns: int, q: np.ndarray, qd: np.ndarray) -> Any:
        command = next(it, None)
        return hold(stamp_ns, q, qd) if command is None else command

    return policy


def assert_safe(states: list[StateSample]) -> None:
    """Applied torque within the limits and the state finite, in every sample."""
    assert states, "no states"
    for s in states:
        assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.qd)) and np.all(np.isfinite(s.effort)), s
        assert np.all(np.abs(s.effort) <= TORQUE_LIMIT), s.effort


def _start(mode: str, tmp_path: Path) -> Iterator[Harness]:
    from ur5_smfc.launch.readiness import ReadinessProbe

    lockstep = mode == "lockstep"
    with acquire_domain() as lease:
        hardware = NodeProcess(
            "ur5_hardware", domain=lease, log_dir=tmp_path, node_name="ur5_hardware",
            parameters={
                "use_sim_time": lockstep, "autostart": True, "diagnostics_period_s": 0.2,
                "initial_positions": Q0.tolist(),
            },
        )
        with hardware, ReadinessProbe(lease, node_name="fault_injector") as probe:
            harness = Harness(probe, hardware, lockstep)
            harness.spin_until(lambda: len(harness.states) > 0, "first state (autostart)")
            yield harness
            harness.policy = silent
        assert hardware.returncode == 0, hardware.log_tail()


@pytest.fixture(scope="class")
def lockstep_hw(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Harness]:
    """ur5_hardware in lockstep, driven by the test."""
    yield from _start("lockstep", tmp_path_factory.mktemp("hw_lockstep"))


@pytest.fixture(scope="class")
def realtime_hw(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Harness]:
    """ur5_hardware in real time, driven by the test."""
    yield from _start("realtime", tmp_path_factory.mktemp("hw_realtime"))


def _bad_commands() -> list[tuple[str, Any, str]]:
    """(label, message, words of the rejection reason) of every kind of bad command."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    def js(effort: list[float], names: list[str] | None = None) -> JointState:
        return JointState(name=list(JOINT_NAMES) if names is None else names, effort=effort)

    good = [1.0, 2.0, 3.0, 0.5, 0.5, 0.5]
    return [
        ("nan", js([math.nan] + good[1:]), "non-finite values at joints [0]"),
        ("inf", js(good[:4] + [math.inf, 0.5]), "non-finite values at joints [4]"),
        ("-inf", js(good[:5] + [-math.inf]), "non-finite values at joints [5]"),
        ("too short", js(good[:5], list(JOINT_NAMES[:5])), "must name each of the 6 joints"),
        ("too long, no names", js(good + [0.0], []), "effort has 7 values, expected 6"),
        ("values for fewer names", js(good[:4]), "effort has 4 values for 6 joints"),
        ("unknown joint name", js(good, list(JOINT_NAMES[:5]) + ["gripper_joint"]), "unknown joint names ['gripper_joint']"),
        ("duplicate joint name", js(good, list(JOINT_NAMES[:5]) + [JOINT_NAMES[0]]), "must name each of the 6 joints once"),
        ("forward nan", Float64MultiArray(data=[math.nan] + good[1:]), "non-finite values at joints [0]"),
        ("forward short", Float64MultiArray(data=good[:3]), "must have 6 values"),
    ]


# ---------------------------------------------------------------------- lockstep
@pytest.mark.stack
class TestLockstep:
    """One lockstep hardware process for these tests."""

    def test_lockstep_bad_commands_are_rejected_counted_and_never_applied(self, lockstep_hw: Harness) -> None:
        hw = lockstep_hw
        hw.fresh_start()
        before = hw.status()
        valid = np.array([5.0, -4.0, 3.0, 0.2, -0.2, 0.1]) + MODEL.gravity(hw.states[-1].q)
        bad = _bad_commands()
        commands: list[Any] = []
        for _, message, _ in bad:
            commands += [valid, message]  # each bad answer follows a good one
        k_start = hw.states[-1].stamp_ns // DT_NS + 1  # the first state the plan answers
        got = hw.steps(len(commands) + 1, plan(commands))
        assert_safe(got)
        status = hw.wait_status(
            lambda s: int(s["rejected_commands"]) >= int(before["rejected_commands"]) + len(bad)
            and int(s["held_steps"]) >= int(before["held_steps"]) + len(bad),
            "rejections reported",
        )
        # every bad answer was rejected and counted, lockstep went on at once (no wait)
        assert int(status["rejected_commands"]) - int(before["rejected_commands"]) == len(bad)
        assert int(status["held_steps"]) - int(before["held_steps"]) == len(bad)
        assert status["missing_commands"] == before["missing_commands"]
        assert status["protective_stop"] == "false"
        # the torque applied over each step answered badly is the last valid one, exactly
        by_stamp = {s.stamp_ns: s for s in got}
        for i in range(len(commands)):
            k = k_start + i
            applied = by_stamp[(k + 1) * DT_NS].effort
            np.testing.assert_array_equal(applied, valid, err_msg=f"step {k} ({'valid' if i % 2 == 0 else bad[i // 2][0]})")
        # each reason was reported on /diagnostics (last_rejection, as it changed)
        reasons = {d[3].get("last_rejection", "") for d in hw.diagnostics}
        for label, _, words in bad:
            assert any(words in r for r in reasons), (label, words, reasons)
        assert "rejected" in (hw.process.stderr_path.read_text() + hw.process.stdout_path.read_text())


    def test_lockstep_stop_and_reset_services(self, lockstep_hw: Harness) -> None:
        hw = lockstep_hw
        hw.fresh_start()
        push = np.array([0, 0, 0, 0, 0, -1.0])
        hw.steps(5, lambda stamp, q, qd: MODEL.gravity(q) + push)
        response = hw.call("stop")
        assert response.success
        status = hw.wait_status(lambda s: s["protective_stop"] == "true", "stop reported")
        assert status["message"] == "stop requested on ~/stop"
        got = hw.steps(10)
        assert_safe(got)
        assert all(np.all(s.qd == 0.0) and np.all(s.effort == 0.0) for s in got[1:])
        assert all(np.array_equal(s.q, got[0].q) for s in got)
        response = hw.call("reset")
        assert response.success and "stop requested on ~/stop" in response.message
        got = hw.steps(10, lambda stamp, q, qd: MODEL.gravity(q) + push)
        assert np.any(got[-1].qd != 0.0)
        status = hw.wait_status(lambda s: s["brakes_on"] == "false", "brakes released")
        assert status["protective_stop"] == "false"
        assert hw.call("reset").message == "nothing to reset"


    def test_lockstep_robot_description_and_live_tcp_markers(self, lockstep_hw: Harness) -> None:
        """What a viewer plugs in: the URDF of the arm's parameter set on /robot_description
        (transient local: a late subscriber gets it) and the actual TCP path on /tcp_markers."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray

        from ur5_smfc.core.urdf import urdf_from_parameters

        hw = lockstep_hw
        got: dict[str, list] = {"urdf": [], "markers": []}
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        hw.probe.node.create_subscription(String, "/robot_description", lambda m: got["urdf"].append(m.data), latched)
        hw.probe.node.create_subscription(MarkerArray, "/tcp_markers", lambda m: got["markers"].append(m), 10)
        hw.fresh_start()
        hw.spin_until(lambda: got["urdf"] and got["markers"], "the URDF and a TCP marker")
        assert got["urdf"][0] == urdf_from_parameters(MODEL.params)
        namespaces = {m.ns for m in got["markers"][-1].markers}
        assert namespaces == {"actual_tcp_path", "actual_tcp"}
        path = next(m for m in got["markers"][-1].markers if m.ns == "actual_tcp_path")
        last = np.array([path.points[-1].x, path.points[-1].y, path.points[-1].z])
        assert len(path.points) >= 2 and np.linalg.norm(last - MODEL.forward_kinematics(hw.states[-1].q)[:3, 3]) < 0.05


# ---------------------------------------------------------------------- real time
@pytest.mark.realtime
class TestRealtime:
    """One real-time hardware process for these tests."""

    def test_realtime_states_are_stamped_on_the_period_grid(self, realtime_hw: Harness) -> None:
        hw = realtime_hw
        hw.fresh_start()
        got = hw.steps(300, hold)
        assert_safe(got)
        stamps = np.array([s.stamp_ns for s in got], dtype=np.int64)
        assert np.all(np.diff(stamps) > 0)
        assert np.all((stamps - stamps[0]) % DT_NS == 0)  # t0 + k dt
        # stamped on the system clock at the period it describes, so never after the state
        # arrived (state 0 excepted: it goes out realtime_start_lead_s before its period); how
        # long before is the machine's delivery delay, printed; the arm's rule that the stamps
        # keep pace with the clock is tested in virtual time in test_arm.py
        arrived_ns = np.array([s.received_ns for s in got], dtype=np.int64)
        assert np.all(stamps[1:] <= arrived_ns[1:])
        delay_ms = (arrived_ns - stamps) * 1e-6
        print(f"\nreal time: {len(got)} states, stamps spanning {(stamps[-1] - stamps[0]) * 1e-6:.0f} ms, delivered "
              f"{np.median(delay_ms):.2f} ms after their stamp at the median, {delay_ms.max():.1f} ms at most; "
              f"skipped periods {int(np.sum(np.diff(stamps) // DT_NS - 1))}")


    def test_realtime_watchdog_stops_a_silent_controller_within_40_ms(self, realtime_hw: Harness) -> None:
        hw = realtime_hw
        hw.fresh_start()
        t_last_s = hw.last_sent_wall_s
        last_valid = max(hw.sent)
        n_before = len(hw.states)
        before = hw.status()
        hw.policy = silent
        t_event_s, status = hw.wait_report(lambda s: s["protective_stop"] == "true", "watchdog protective stop")
        hw.steps(20, silent)
        got = hw.states[n_before:]
        assert_safe(got)
        assert status["message"] == "no valid command for 0.040 s"
        braked = [s for s in got if np.all(s.qd == 0.0) and np.all(s.effort == 0.0)]
        assert braked and all(np.array_equal(s.q, braked[0].q) for s in braked)
        stop_stamp = int(status["protective_stop_stamp_ns"])
        applied = int(status["last_command_stamp_ns"])  # the step the last command was applied in
        overrun = int(status["overrun_periods"]) - int(before.get("overrun_periods", 0))
        print(f"\nreal-time watchdog: stop {(stop_stamp - applied) * 1e-6:.0f} ms (state stamps) after the step "
              f"the last command was applied in, {(applied - last_valid) * 1e-6:.0f} ms after the state it answered; "
              f"protective-stop event {1e3 * (t_event_s - t_last_s):.0f} ms of wall time after that command was "
              f"sent; {overrun} overrun periods meanwhile")
        assert last_valid <= applied
        # 40 periods held, plus the periods a stall of the hardware itself integrated late
        # (overrun: no state went out for the controller to answer, the watchdog does not count them)
        assert 40 * DT_NS <= stop_stamp - applied <= (40 + overrun) * DT_NS
