"""Fault injection on ur5_hardware alone: bad commands, clipping, watchdog, ~/stop, ~/reset,
position hard stops and the speed protective stop, in lockstep and in real time.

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
import os
import signal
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

pytestmark = [pytest.mark.ros, pytest.mark.slow]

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
        self.states.append(StateSample(time.monotonic(), stamp, q, qd, np.array(msg.effort, dtype=float)))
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


    def test_lockstep_stale_commands_are_ignored(self, lockstep_hw: Harness) -> None:
        hw = lockstep_hw
        hw.fresh_start()
        before = hw.status()
        held = hw.states[-1]
        from ur5_smfc.nodes.conversions import effort_command_message

        # answer each state with a command for the previous stamp, then a good one
        def stale_then_good(stamp: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
            hw.pub.publish(effort_command_message(stamp - DT_NS, np.full(6, 100.0)))
            return hold(stamp, q, qd)

        got = hw.steps(30, stale_then_good)
        assert_safe(got)
        status = hw.wait_status(lambda s: int(s["stale_commands"]) >= int(before["stale_commands"]) + 29, "stale counted")
        assert status["protective_stop"] == "false"
        assert np.all(np.abs(np.array([s.effort for s in got[1:]])) < 50.0)  # the 100 N m stale commands never applied
        assert np.max(np.abs(got[-1].q - held.q)) < 1e-3


    def test_lockstep_torques_are_clipped_and_overspeed_is_a_protective_stop(self, lockstep_hw: Harness) -> None:
        hw = lockstep_hw
        hw.fresh_start()
        # far beyond the limits, pushing wrist 3 away from its nearby upper limit
        huge = np.array([1e4, -1e4, 1e4, 1e3, -1e3, -1e6])
        got = hw.steps(60, lambda stamp, q, qd: huge)
        assert_safe(got)
        moving = [s for s in got if np.any(s.qd != 0.0)]
        assert moving, "the arm never moved"
        np.testing.assert_array_equal(moving[-1].effort, np.sign(huge) * TORQUE_LIMIT)
        status = hw.wait_status(lambda s: s["protective_stop"] == "true", "protective stop")
        assert status["message"].startswith("joint speed limit exceeded")
        assert int(status["saturated_steps"]) > 0
        # braked: zero velocity and zero applied torque, position held, from the stop on
        stopped = [i for i, s in enumerate(got) if np.all(s.qd == 0.0) and i > 0 and np.any(got[i - 1].qd != 0.0)]
        assert stopped, "no braked state after the overspeed"
        after = got[stopped[0]:]
        assert all(np.all(s.qd == 0.0) and np.all(s.effort == 0.0) for s in after[1:])
        assert all(np.array_equal(s.q, after[0].q) for s in after)
        # no state ever showed a joint above its speed limit
        assert np.max(np.abs(np.array([s.qd for s in got]))) <= LIMITS.speed_rad_s[0]


    def test_lockstep_watchdog_stops_the_arm_after_40_ms_of_simulated_time(self, lockstep_hw: Harness) -> None:
        hw = lockstep_hw
        hw.fresh_start()
        last_valid = max(hw.sent)  # stamp of the state the last valid command answered
        t_last_s = hw.last_sent_wall_s
        n_before = len(hw.states)
        hw.policy = silent
        t_event_s, status = hw.wait_report(lambda s: s["protective_stop"] == "true", "watchdog protective stop")
        wall_s = t_event_s - t_last_s

        def braked_states() -> list[StateSample]:
            return [s for s in hw.states[n_before:] if np.all(s.qd == 0.0) and np.all(s.effort == 0.0)]

        hw.spin_until(lambda: bool(braked_states()), "a braked state")
        got = hw.states[n_before:]
        assert_safe(got)
        assert status["message"] == "no valid command for 0.040 s"
        # simulated time: the arm moved on the held command for 40 periods, then the brakes
        first_braked = braked_states()[0].stamp_ns
        assert (first_braked - last_valid) * 1e-9 == pytest.approx(0.040 + DT_S, abs=1e-12)
        assert int(status["protective_stop_stamp_ns"]) - last_valid == 40 * DT_NS
        # wall time: one lockstep wait (2 s by default) then 40 periods in real time
        print(f"\nlockstep watchdog: last valid command answered t = {last_valid * 1e-9:.3f} s, brakes from "
              f"t = {first_braked * 1e-9:.3f} s (simulated); {wall_s:.3f} s of wall time")
        assert wall_s < 2.0 + 2.0
        # while stopped, good commands are taken but not applied; ~/reset releases the arm
        hw.answer_latest()
        got = hw.steps(10, hold)
        assert all(np.all(s.qd == 0.0) and np.all(s.effort == 0.0) for s in got[1:])
        assert hw.call("reset").success
        got = hw.steps(10, lambda stamp, q, qd: MODEL.gravity(q) + np.array([0, 0, 0, 0, 0, -1.0]))
        assert np.any(got[-1].qd != 0.0) and got[-1].effort[5] != 0.0


    def test_lockstep_silence_with_the_brakes_on_only_waits(self, lockstep_hw: Harness) -> None:
        """After a reset nothing is held (brakes on): a silent controller costs
        ``lockstep_wait_s`` a period, with no run-on and no protective stop (a stack whose
        nodes come up late gets going once they do)."""
        hw = lockstep_hw
        hw.fresh_start()
        hw.policy = silent
        hw.probe.spin_for(0.1)  # the answers in flight are taken; the newest state waits
        waiting = hw.states[-1]
        assert hw.call("reset").success  # brakes on until a valid command
        hw.spin_until(lambda: hw.states[-1].stamp_ns > waiting.stamp_ns, "a braked step after the wait")
        braked = hw.states[-1]
        waited_s = braked.wall_s - waiting.wall_s
        assert braked.stamp_ns == waiting.stamp_ns + DT_NS
        assert np.all(braked.qd == 0.0) and np.all(braked.effort == 0.0) and np.array_equal(braked.q, waiting.q)
        status = hw.wait_status(lambda s: int(s["stamp_ns"]) >= braked.stamp_ns, "a report")
        assert status["protective_stop"] == "false" and status["brakes_on"] == "true"
        assert waited_s >= 1.9  # a whole lockstep_wait_s (2 s) for one braked period, no run-on
        hw.probe.spin_for(0.3)
        assert hw.states[-1].stamp_ns == braked.stamp_ns  # and the next period waits again
        hw.answer_latest()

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


    def test_lockstep_position_limit_is_a_hard_stop(self, lockstep_hw: Harness) -> None:
        hw = lockstep_hw
        hw.fresh_start()
        before = hw.status()
        push = np.array([0, 0, 0, 0, 0, 3.0])  # wrist 3 towards its upper limit, below the speed limit
        got = hw.steps(300, lambda stamp, q, qd: MODEL.gravity(q) - 2.0 * qd + push)
        assert_safe(got)
        q5 = np.array([s.q[5] for s in got])
        assert np.max(q5) == WRIST_3_UPPER  # reached, never passed
        at = np.flatnonzero(q5 == WRIST_3_UPPER)
        assert all(got[i].qd[5] == 0.0 for i in at)
        assert np.all(np.abs(np.array([s.qd for s in got])) <= LIMITS.speed_rad_s[0])
        status = hw.wait_status(lambda s: int(s["position_limit_events"]) > int(before["position_limit_events"]), "event")
        assert int(status["position_limit_events"]) == int(before["position_limit_events"]) + 1  # one contact, one event
        assert status["protective_stop"] == "false"
        events = [d[3]["last_event"] for d in hw.diagnostics]
        assert any("joint position limit reached at joints [5]: hard stop" in e for e in events)
        # pulled back: the joint leaves the limit
        got = hw.steps(100, lambda stamp, q, qd: MODEL.gravity(q) - 2.0 * qd - push)
        assert got[-1].q[5] < WRIST_3_UPPER


# ---------------------------------------------------------------------- real time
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
        lag_ms = np.array([s.wall_s for s in got]) * 1e3
        # nominal stamps keep pace with the wall clock: the span of stamps is the span of arrival
        span_stamps_ms = (stamps[-1] - stamps[0]) * 1e-6
        span_wall_ms = lag_ms[-1] - lag_ms[0]
        print(f"\nreal time: {len(got)} states over {span_wall_ms:.0f} ms of wall time, stamps spanning "
              f"{span_stamps_ms:.0f} ms; skipped periods {int(np.sum(np.diff(stamps) // DT_NS - 1))}")
        assert abs(span_stamps_ms - span_wall_ms) < 100.0


    def test_realtime_bad_commands_are_rejected_and_the_watchdog_stops_the_arm(self, realtime_hw: Harness) -> None:
        hw = realtime_hw
        hw.fresh_start()
        before = hw.status()
        valid = MODEL.gravity(hw.states[-1].q)
        hw.steps(20, lambda stamp, q, qd: valid)
        n_before = len(hw.states)
        bad = [m for _, m, _ in _bad_commands()]
        count = iter(range(10**9))
        hw.policy = lambda stamp, q, qd: bad[next(count) % len(bad)]
        status = hw.wait_status(lambda s: s["protective_stop"] == "true", "protective stop under bad commands")
        got = hw.states[n_before:]
        assert_safe(got)
        assert status["message"] == "no valid command for 0.040 s"
        assert int(status["rejected_commands"]) > int(before["rejected_commands"])
        # only the last valid command (held) or the brakes were ever applied
        for s in got[1:]:
            assert np.array_equal(s.effort, valid) or np.all(s.effort == 0.0), s.effort
        hw.steps(20, silent)


    def test_realtime_watchdog_stops_a_silent_controller_within_40_ms(self, realtime_hw: Harness) -> None:
        hw = realtime_hw
        hw.fresh_start()
        t_last_s = hw.last_sent_wall_s
        last_valid = max(hw.sent)
        n_before = len(hw.states)
        hw.policy = silent
        t_event_s, status = hw.wait_report(lambda s: s["protective_stop"] == "true", "watchdog protective stop")
        hw.steps(20, silent)
        got = hw.states[n_before:]
        assert_safe(got)
        assert status["message"] == "no valid command for 0.040 s"
        braked = [s for s in got if np.all(s.qd == 0.0) and np.all(s.effort == 0.0)]
        assert braked and all(np.array_equal(s.q, braked[0].q) for s in braked)
        stop_stamp = int(status["protective_stop_stamp_ns"])
        print(f"\nreal-time watchdog: stop {(stop_stamp - last_valid) * 1e-6:.0f} ms (state stamps) after the state "
              f"the last command answered; protective-stop event {1e3 * (t_event_s - t_last_s):.0f} ms of wall "
              f"time after that command was sent")
        # 40 periods held in node time, plus the periods the last command was late for
        assert 40 * DT_NS <= stop_stamp - last_valid <= 60 * DT_NS
        assert t_event_s - t_last_s < 0.5

    def test_realtime_a_stall_of_the_hardware_itself_does_not_trip_the_watchdog(self, realtime_hw: Harness) -> None:
        """SIGSTOP the hardware for 0.15 s while the controller (the test) keeps answering:
        the late tick integrates the missed periods with the command held (overrun), but
        the controller had no state to answer then, so the watchdog does not count them."""
        hw = realtime_hw
        for _ in range(5):  # on a busy machine the test's own answers can trip the watchdog
            hw.fresh_start()
            hw.steps(50, hold)
            last = hw.states[-1].stamp_ns
            before = hw.wait_status(lambda s: int(s["stamp_ns"]) >= last, "a report before the stall")
            if before["protective_stop"] == "false":
                break
        else:
            pytest.fail(f"the arm does not stay released before the stall: {before['last_event']}")
        os.kill(hw.process.pid, signal.SIGSTOP)
        try:
            time.sleep(0.15)
        finally:
            os.kill(hw.process.pid, signal.SIGCONT)
        got = hw.steps(200, hold)
        assert_safe(got)
        last = got[-1].stamp_ns
        status = hw.wait_status(lambda s: int(s["stamp_ns"]) >= last, "a report after the stall")
        overrun = int(status["overrun_periods"]) - int(before["overrun_periods"])
        jumps = np.diff([s.stamp_ns for s in hw.states[-400:]]) // DT_NS
        print(f"\nhardware stalled 150 ms: {overrun} overrun periods, largest stamp jump {int(jumps.max())} periods, "
              f"protective stop: {status['protective_stop']}")
        assert overrun >= 100 and jumps.max() >= 100
        assert status["protective_stop"] == "false", status["last_event"]

