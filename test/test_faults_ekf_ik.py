"""Fault injection on ekf_ik alone: unreachable and malformed poses in the reference stream.

The test process publishes ``cartesian_reference`` poses through a probe node (its own
rclpy context on the test's ROS domain) and records ``joint_reference`` and the node's
``/diagnostics``. The stream: an unreachable first pose (nothing to hold), a smooth
reachable path, poses out of reach, malformed poses (NaN or infinite position, a zero
quaternion), and the path again. What must hold: one joint reference for every pose
after the first, in order and stamped as its pose; never a NaN; while poses fail, the
last valid position at rest (zero velocity and acceleration); the failures counted and
reported at once; after them the reference back on the path with no derivative spike;
and the node alive throughout.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from ur5_smfc.core.ik import Q_HOME_RAD
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import robot_parameters
from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess

pytestmark = pytest.mark.stack

DEADLINE_S = 30.0
DT_S = 0.001
DT_NS = 1_000_000
MODEL = Ur5Model(robot_parameters("paper"))  # the node's default robot
AMPLITUDE_RAD = 0.05
OMEGA_RAD_S = 2 * math.pi  # 1 Hz: joint speeds up to 0.31 rad/s, accelerations up to 2 rad/s^2
N_PATH, N_UNREACHABLE, N_BACK = 60, 20, 60


def path_q(k: int) -> np.ndarray:
    """Joint path through which the poses are made (a gentle sinusoid around a bent pose)."""
    q0 = np.asarray(Q_HOME_RAD) + np.array([0.3, 0.4, -0.8, 0.3, 0.5, 0.2])
    return q0 + AMPLITUDE_RAD * math.sin(OMEGA_RAD_S * k * DT_S) * np.array([1.0, 0.7, -0.5, 0.9, 0.6, 1.0])


def pose_msg(stamp_ns: int, position: np.ndarray, quaternion_wxyz: np.ndarray) -> Any:
    from geometry_msgs.msg import PoseStamped

    from ur5_smfc.nodes.conversions import ns_to_stamp

    msg = PoseStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = "base"
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in quaternion_wxyz)
    return msg


def fk_msg(k: int, offset_m: np.ndarray | None = None) -> Any:
    from ur5_smfc.nodes.conversions import pose_message

    pose = MODEL.forward_kinematics(path_q(k))
    if offset_m is not None:
        pose[:3, 3] += offset_m
    return pose_message(k * DT_NS, pose)


@pytest.fixture(scope="module")
def stream(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """Run the faulty pose stream through one ekf_ik process; return what came back."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from trajectory_msgs.msg import JointTrajectory

    from ur5_smfc.launch.readiness import ReadinessProbe
    from ur5_smfc.nodes.conversions import joint_reference_from_message
    from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, REFERENCE_QOS

    tmp = tmp_path_factory.mktemp("ekf_ik")
    far = np.array([2.0, 0.0, 0.0])  # 2 m off the path: out of the UR5's reach
    unit = np.array([1.0, 0.0, 0.0, 0.0])
    poses: list[tuple[str, Any]] = [("first unreachable", fk_msg(0, far))]
    k = 1
    for _ in range(N_PATH):
        poses.append(("path", fk_msg(k)))
        k += 1
    for _ in range(N_UNREACHABLE):
        poses.append(("unreachable", fk_msg(k, far)))
        k += 1
    for position, quaternion in (
        (np.array([math.nan, 0.1, 0.5]), unit),
        (np.array([0.3, math.inf, 0.5]), unit),
        (np.array([0.3, 0.1, 0.5]), np.zeros(4)),
        (np.array([0.3, 0.1, 0.5]), np.array([math.nan, 0.0, 0.0, 1.0])),
    ):
        poses.append(("malformed", pose_msg(k * DT_NS, position, quaternion)))
        k += 1
    first_back = k
    for _ in range(N_BACK):
        poses.append(("path", fk_msg(k)))
        k += 1

    with acquire_domain() as lease:
        node = NodeProcess("ekf_ik", domain=lease, log_dir=tmp, node_name="ekf_ik",
                           parameters={"diagnostics_period_s": 0.2})
        with node, ReadinessProbe(lease, node_name="pose_injector") as probe:
            refs: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
            diags: list[dict[str, str]] = []

            def on_ref(msg: Any) -> None:
                refs.append(joint_reference_from_message(msg))

            def on_diag(msg: Any) -> None:
                for status in msg.status:
                    if status.name == "ekf_ik: solver":
                        diags.append({"level": str(int.from_bytes(status.level, "little")), "message": status.message,
                                      **{kv.key: kv.value for kv in status.values}})

            pub = probe.node.create_publisher(PoseStamped, "/cartesian_reference", REFERENCE_QOS)
            sub = probe.node.create_subscription(JointTrajectory, "/joint_reference", on_ref, REFERENCE_QOS)
            probe.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, DIAGNOSTICS_QOS)
            probe.wait_for_subscribers(pub, 1, timeout_s=DEADLINE_S, watch=[node])
            probe.wait_for_publishers(sub, 1, timeout_s=DEADLINE_S, watch=[node])
            for _, msg in poses:
                pub.publish(msg)
            expected = len(poses) - 1
            probe.spin_until(lambda: len(refs) >= expected, timeout_s=DEADLINE_S, what="joint references", watch=[node])
            n_diag = len(diags)
            probe.spin_until(lambda: len(diags) > n_diag, timeout_s=DEADLINE_S, what="diagnostics", watch=[node])
            probe.spin_for(0.1)
            node.check_running()  # malformed poses did not kill it
        log = node.stderr_path.read_text() + node.stdout_path.read_text()
        yield {"poses": poses, "refs": refs, "diags": diags, "first_back": first_back, "log": log,
               "exit": node.returncode}


def test_every_pose_after_the_first_is_answered_in_order_and_finite(stream: dict[str, Any]) -> None:
    refs, poses = stream["refs"], stream["poses"]
    assert len(refs) == len(poses) - 1  # the unreachable first pose had nothing to hold
    assert [r[0] for r in refs] == list(range(DT_NS, len(poses) * DT_NS, DT_NS))
    for _, q, qd, qdd in refs:
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(qdd))
    assert stream["exit"] == 0


def test_failures_hold_the_last_valid_reference_at_rest(stream: dict[str, Any]) -> None:
    refs, poses = stream["refs"], stream["poses"]
    kinds = [kind for kind, _ in poses[1:]]
    failing = [i for i, kind in enumerate(kinds) if kind in ("unreachable", "malformed")]
    assert len(failing) == N_UNREACHABLE + 4
    last_valid = refs[failing[0] - 1][1]
    pose = MODEL.forward_kinematics(last_valid)
    assert np.linalg.norm(pose[:3, 3] - MODEL.forward_kinematics(path_q(N_PATH))[:3, 3]) < 1e-6
    for i in failing:
        _, q, qd, qdd = refs[i]
        np.testing.assert_array_equal(q, last_valid)
        assert np.all(qd == 0.0) and np.all(qdd == 0.0), (i, qd, qdd)


def test_the_reference_recovers_without_a_spike(stream: dict[str, Any]) -> None:
    refs, first_back = stream["refs"], stream["first_back"]
    back = [r for r in refs if r[0] >= first_back * DT_NS]
    assert len(back) == N_BACK
    for stamp, q, _, _ in back:  # on the path again
        target = MODEL.forward_kinematics(path_q(stamp // DT_NS))
        assert np.linalg.norm(MODEL.forward_kinematics(q)[:3, 3] - target[:3, 3]) < 1e-6
    # the differences restart at the recovered solution
    assert np.all(back[0][2] == 0.0) and np.all(back[0][3] == 0.0)
    np.testing.assert_allclose(back[1][2], (back[1][1] - back[0][1]) / DT_S, rtol=1e-12)
    # no derivative anywhere beyond the path's own (0.31 rad/s, 2 rad/s^2, with margin)
    qd_max = AMPLITUDE_RAD * OMEGA_RAD_S
    qdd_max = AMPLITUDE_RAD * OMEGA_RAD_S**2
    assert max(np.max(np.abs(r[2])) for r in refs) <= 1.1 * qd_max
    assert max(np.max(np.abs(r[3])) for r in refs) <= 1.5 * qdd_max + 0.1
    # the only position step is the path's own motion while it was out of reach
    q_all = np.array([r[1] for r in refs])
    steps = np.max(np.abs(np.diff(q_all, axis=0)), axis=1)
    outage = N_UNREACHABLE + 4 + 1
    assert np.max(steps) <= qd_max * outage * DT_S * 1.1


def test_failures_and_recovery_are_reported(stream: dict[str, Any]) -> None:
    diags, log = stream["diags"], stream["log"]
    final = diags[-1]
    assert int(final["failures"]) == N_UNREACHABLE + 4 + 1
    assert int(final["first_pose_failures"]) == 1
    assert int(final["consecutive_failures"]) == 0 and int(final["recoveries"]) == 1
    assert int(final["level"]) == 0  # OK: the level describes the present; the failures stay in the counters
    # while failing, the node said so at once
    failing = [d for d in diags if int(d["consecutive_failures"]) > 0]
    assert failing and failing[0]["message"] == "holding last valid reference"
    assert "first pose not reached" in log and "nothing published" in log
    assert "not reached (residual" in log and "holding the last valid reference" in log
    assert "reference recovered" in log
    assert any("malformed pose" in d["last_error"] for d in diags)
