"""smfc_controller as a process: the wiring of its core (whose rules are tested in virtual
time in test_joint_controller.py), and bad parameters at start-up.

The test process plays the hardware and the IK node through a probe node (its own rclpy
context on the test's ROS domain): it publishes ``joint_states`` and ``joint_reference``
with crafted stamps and records ``effort_command`` and the controller's ``/diagnostics``.
The controller runs in real time (``use_sim_time: false``), where a state's stamp is
compared with the node's clock: a state older than ``max_state_age_s`` gets the safe hold,
tau = G_n(q) - d qd with the controller's own nominal model (computed here from the same
configuration), reported at once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ur5_smfc.core.experiment import nominal_model_from_config, robot_from_config
from ur5_smfc.core.ik import Q_HOME_RAD
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import JOINT_NAMES
from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess

# Tiers: the real-time controller's wiring is a realtime test, the start-up refusals stack tests.

DEADLINE_S = 30.0
# max_state_age_s (default 0.02 s) for these tests: fifty times the default, so that a busy
# machine's scheduling delays (hundreds of ms at a load of 5 on 2 cores) never make fresh
# inputs stale; the stale ones are five bounds old.
MAX_AGE_S = 1.0
DAMPING = 5.0  # its default hold_damping_nm_s_rad
NOMINAL = nominal_model_from_config({}, Ur5Model(robot_from_config({})))  # its default nominal model
Q = np.asarray(Q_HOME_RAD) + np.array([0.2, 0.3, -0.6, 0.2, 0.4, 0.1])
QD = np.array([0.1, -0.2, 0.3, -0.1, 0.2, -0.3])


def safe_hold(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """What the controller must answer when it cannot track."""
    return NOMINAL.gravity(q) - DAMPING * qd


class Rig:
    """Publishers of states and references, recorders of commands and diagnostics."""

    def __init__(self, probe: Any, process: NodeProcess) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, REFERENCE_QOS, stream_qos

        self.probe, self.process = probe, process
        self.commands: dict[int, np.ndarray] = {}
        self.diagnostics: list[dict[str, str]] = []
        node = probe.node
        self.pub_state = node.create_publisher(JointState, "/joint_states", stream_qos(False))
        self.pub_ref = node.create_publisher(JointTrajectory, "/joint_reference", REFERENCE_QOS)
        self.sub_cmd = node.create_subscription(JointState, "/effort_command", self._on_command, stream_qos(False))
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, DIAGNOSTICS_QOS)
        for pub in (self.pub_state, self.pub_ref):
            probe.wait_for_subscribers(pub, 1, timeout_s=DEADLINE_S, watch=[process])
        probe.wait_for_publishers(self.sub_cmd, 1, timeout_s=DEADLINE_S, watch=[process])
        # Matched on our side is not yet matched on the controller's: send fresh inputs until
        # it says it tracks one (it holds the measured position, with the law, while states come
        # without references: a torque other than the safe hold is not yet tracking).
        deadline = time.monotonic() + DEADLINE_S
        while not any(d["holding"] == "false" for d in self.diagnostics):
            assert time.monotonic() < deadline, f"the controller never tracked: {self.diagnostics[-1:]}"
            process.check_running()
            now = time.time_ns()
            self.reference(now)
            self.state(now)
            probe.spin_for(0.01)

    def _on_command(self, msg: Any) -> None:
        from ur5_smfc.nodes.conversions import effort_from_message

        stamp, tau = effort_from_message(msg)
        self.commands[stamp] = tau

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name == "smfc_controller: law":
                self.diagnostics.append({"message": status.message, **{kv.key: kv.value for kv in status.values}})

    def state(self, stamp_ns: int, q: np.ndarray = Q, qd: np.ndarray = QD, names: list[str] | None = None) -> None:
        from ur5_smfc.nodes.conversions import joint_state_message

        self.pub_state.publish(joint_state_message(stamp_ns, q, qd, np.zeros(6), names or list(JOINT_NAMES)))

    def reference(self, stamp_ns: int, q_d: np.ndarray = Q + 0.05) -> None:
        from ur5_smfc.nodes.conversions import joint_reference_message

        self.pub_ref.publish(joint_reference_message(stamp_ns, q_d, np.zeros(6), np.zeros(6)))

    def goal(self, duration_s: float = 10.0, q_d: np.ndarray = Q + 0.05) -> None:
        """A goal holding ``q_d`` from now for ``duration_s``, taken by the controller before
        this returns (its count of goals went up): the states sent in its window are tracked
        whatever order the machine delivers the two topics in."""
        from ur5_smfc.nodes.conversions import joint_trajectory_message

        goals = int(self.diagnostics[-1]["goals"]) if self.diagnostics else 0
        now = time.time_ns()
        zero = np.zeros(6)
        self.pub_ref.publish(joint_trajectory_message([now, now + int(duration_s * 1e9)], [(q_d, zero, zero)] * 2))
        self.probe.spin_until(lambda: bool(self.diagnostics) and int(self.diagnostics[-1]["goals"]) > goals,
                              timeout_s=DEADLINE_S, what="the goal taken", watch=[self.process])

    def answered(self, stamps: list[int]) -> list[np.ndarray]:
        """Spin until the last stamp got its command; return the commands of the stamps
        answered, in order. In real time the controller answers the newest state it holds
        (its reader keeps the last 5): which earlier ones a burst skips is the machine's."""
        self.probe.spin_until(lambda: stamps[-1] in self.commands, timeout_s=DEADLINE_S,
                              what="commands", watch=[self.process],
                              missing=lambda: [f"{sum(s not in self.commands for s in stamps)} of {len(stamps)}",
                                               f"{len(self.commands)} commands received"])
        return [self.commands[s] for s in stamps if s in self.commands]

    def report(self, condition: Any, what: str) -> dict[str, str]:
        start = len(self.diagnostics)
        self.probe.spin_until(lambda: any(condition(d) for d in self.diagnostics[start:]), timeout_s=DEADLINE_S,
                              what=what, watch=[self.process])
        return next(d for d in self.diagnostics[start:] if condition(d))

    def run(self, n: int, make: Any) -> list[np.ndarray]:
        """``n`` steps 2 ms apart: ``make(now_ns)`` publishes and returns the stamp to wait for."""
        stamps = []
        for _ in range(n):
            stamps.append(make(time.time_ns()))  # the controller's clock: ROS time = system time
            self.probe.spin_for(0.002)
        return self.answered(stamps)


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    """One real-time smfc_controller process with the test around it."""
    from ur5_smfc.launch.readiness import ReadinessProbe

    tmp = tmp_path_factory.mktemp("controller")
    with acquire_domain() as lease:
        node = NodeProcess("smfc_controller", domain=lease, log_dir=tmp, node_name="smfc_controller",
                           parameters={"use_sim_time": False, "diagnostics_period_s": 0.2,
                                       "max_state_age_s": MAX_AGE_S})
        with node, ReadinessProbe(lease, node_name="input_injector") as probe:
            yield Rig(probe, node)
            node.check_running()
        assert node.returncode == 0, node.log_tail()


def _fresh(rig: Rig) -> Any:
    """Fresh states, inside the goal :meth:`Rig.goal` gave."""
    def make(now: int) -> int:
        rig.state(now)
        return now

    return make


@pytest.mark.realtime
def test_the_node_tracks_holds_a_stale_state_and_rejects_bad_inputs(rig: Rig) -> None:
    """The wiring of the controller box (its rules are tested in virtual time in
    test_joint_controller.py): fresh inputs give the law; a stale state by the node's clock
    the safe hold, reported; unusable states and goals are rejected, counted and logged."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    rig.goal()
    before = int(rig.diagnostics[-1]["commands"])
    taus = rig.run(20, _fresh(rig))
    assert all(np.all(np.isfinite(t)) and not np.allclose(t, safe_hold(Q, QD)) for t in taus)
    status = rig.report(lambda d: int(d["commands"]) >= before + len(taus) and d["holding"] == "false", "tracking")
    assert status["message"] == "tracking"

    def stale(now: int) -> int:
        stamp = now - int(5 * MAX_AGE_S * 1e9)
        rig.reference(stamp)  # the reference is there: only the state's age is wrong
        rig.state(stamp)
        return stamp

    for tau in rig.run(5, stale):
        np.testing.assert_allclose(tau, safe_hold(Q, QD), rtol=1e-12, atol=1e-12)
    status = rig.report(lambda d: d["hold_reason"] == "stale state", "stale state report")
    assert f"ms old, bound {MAX_AGE_S} s" in status["last_issue"] and status["message"].startswith("holding")
    rig.goal()
    rig.run(5, _fresh(rig))
    rig.report(lambda d: d["holding"] == "false", "tracking again")

    n0 = int(rig.diagnostics[-1]["rejected_inputs"])
    g0 = int(rig.diagnostics[-1]["rejected_goals"])
    now = time.time_ns()
    bad_stamps = [now + i for i in range(2)]
    rig.state(bad_stamps[0], q=np.array([math.nan, 0, 0, 0, 0, 0]))
    rig.state(bad_stamps[1], names=list(JOINT_NAMES[:5]) + ["gripper_joint"])
    bad_ref = JointTrajectory(joint_names=list(JOINT_NAMES), points=[JointTrajectoryPoint(positions=[math.inf] * 6)])
    bad_ref.header.stamp.sec, bad_ref.header.stamp.nanosec = divmod(now, 10**9)
    rig.pub_ref.publish(bad_ref)
    status = rig.report(
        lambda d: int(d["rejected_inputs"]) >= n0 + 2 and int(d["rejected_goals"]) >= g0 + 1, "rejections reported"
    )
    assert int(status["rejected_inputs"]) == n0 + 2 and int(status["rejected_goals"]) == g0 + 1
    rig.probe.spin_for(0.1)
    assert not any(s in rig.commands for s in bad_stamps)
    log = rig.process.stderr_path.read_text()
    assert "joint state rejected: position has non-finite values at joints [0]" in log
    assert "joint state rejected: unknown joint names ['gripper_joint']" in log
    assert "goal rejected: positions of points [0] are not finite" in log


@pytest.mark.stack
@pytest.mark.parametrize(
    ("parameters", "message"),
    [
        ({"reference_timeout_s": -1.0}, "reference_timeout_s=-1.0 is invalid: expected a value in [0.001, 60.0]"),
        ({"max_state_age_s": 60.0}, "max_state_age_s=60.0 is invalid: expected a value in [0.0001, 10.0]"),
        ({"max_state_age_s": "soon"}, "max_state_age_s='soon' is invalid: expected a number"),
        ({"hold_damping_nm_s_rad": 2000.0}, "hold_damping_nm_s_rad=2000.0 is invalid: expected a value in [0.0, 1000.0]"),
        ({"dt_s": 0.5}, "dt_s=0.5 is invalid: expected a value in [0.0001, 0.01]"),
        ({"law": "lqr"}, "law='lqr' is invalid: expected one of smfc, smc, pd"),
        ({"controller.lambda": -3.0}, "controller.lambda=-3.0 is invalid: expected a number in (0, 10000]"),
        ({"uncertainty.max_relative_error": 0.9}, "uncertainty.max_relative_error=0.9 is invalid: expected a number in [0, 0.5]"),
        ({"controller.eta": 1.0}, "controller.eta=1.0 is not a key of smfc_controller's controller section; did you "
                                 "mean controller.delta? (for law 'smfc'; accepted: boundary_layer_rad_s, delta,"),
    ],
    ids=lambda v: next(iter(v)) if isinstance(v, dict) else None,
)
def test_bad_parameters_stop_the_node_at_start_up_naming_the_parameter(
    parameters: dict[str, Any], message: str, tmp_path: Path
) -> None:
    with acquire_domain() as lease:
        node = NodeProcess("smfc_controller", domain=lease, log_dir=tmp_path, node_name="smfc_controller",
                           parameters=parameters)
        with node:
            assert node.wait(timeout_s=DEADLINE_S) == 2  # EXIT_CONFIGURATION
    log = node.stderr_path.read_text() + node.stdout_path.read_text()
    assert f"invalid configuration: {message}" in log, log
    assert "ready" not in log  # nothing was started
