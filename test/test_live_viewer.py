"""What a live viewer (RViz, Foxglove) gets from ``ur5_hardware`` (issue 31): the URDF on
``/robot_description`` for a plain rclpy subscriber that joins after it was published
(transient local, as robot_state_publisher offers it), and with ``tf_rate_hz`` the measured
joints on ``/tf`` and the fixed ones on ``/tf_static``."""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess

pytestmark = pytest.mark.stack

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "config" / "ur5_smfc.yaml"
Q0 = np.array(yaml.safe_load(PARAMS.read_text())["/**"]["ros__parameters"]["initial_positions"])
JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
DEADLINE_S = 60.0


def test_a_late_viewer_gets_the_urdf_and_the_arm_s_transforms(tmp_path: Path) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from tf2_msgs.msg import TFMessage

    from ur5_smfc.core.urdf import kinematic_tree_from_urdf

    with acquire_domain() as lease:
        hardware = NodeProcess("ur5_hardware", domain=lease, log_dir=tmp_path, params_files=[PARAMS],
                               parameters={"tf_rate_hz": 20.0, "autostart": False})
        with hardware:
            deadline = time.monotonic() + DEADLINE_S
            while "hardware ready" not in hardware.stderr_path.read_text():  # published before this
                hardware.check_running()
                assert time.monotonic() < deadline, "no ready line"
                time.sleep(0.05)
            context = rclpy.Context()
            rclpy.init(context=context, domain_id=lease.domain_id, signal_handler_options=SignalHandlerOptions.NO)
            try:
                node = rclpy.create_node("late_viewer", context=context)
                executor = SingleThreadedExecutor(context=context)
                executor.add_node(node)
                got: dict[str, list[Any]] = {"urdf": [], "tf": [], "static": []}
                latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
                node.create_subscription(String, "/robot_description", lambda m: got["urdf"].append(m.data), latched)
                node.create_subscription(TFMessage, "/tf_static", lambda m: got["static"].append(m), latched)
                node.create_subscription(TFMessage, "/tf", lambda m: got["tf"].append(m), 100)
                start = node.create_client(Trigger, "/ur5_hardware/start")

                def spin_until(condition: Any, what: str) -> None:
                    end = time.monotonic() + DEADLINE_S
                    while not condition():
                        hardware.check_running()
                        assert time.monotonic() < end, f"no {what} within {DEADLINE_S} s"
                        executor.spin_once(timeout_sec=0.05)

                spin_until(lambda: got["urdf"] and got["static"], "URDF and /tf_static for the late subscriber")
                assert not got["tf"]  # time has not started: nothing moves, nothing is sent
                spin_until(start.service_is_ready, "start service")
                future = start.call_async(Trigger.Request())
                spin_until(lambda: future.done() and got["tf"], "/tf after the start")
                node.destroy_node()
            finally:
                rclpy.try_shutdown(context=context)
    urdf = got["urdf"][0]
    robot = ET.fromstring(urdf)
    movable = {j.get("name"): (j.find("parent").get("link"), j.find("child").get("link"))
               for j in robot.iter("joint") if j.get("type") != "fixed"}
    fixed = {(j.find("parent").get("link"), j.find("child").get("link"))
             for j in robot.iter("joint") if j.get("type") == "fixed"}
    assert set(movable) == set(JOINTS)
    tf = got["tf"][0].transforms
    assert {(t.header.frame_id, t.child_frame_id) for t in tf} == set(movable.values())
    assert all(t.header.stamp.sec == 0 and t.header.stamp.nanosec == 0 for t in tf)  # state 0, lockstep
    assert {(t.header.frame_id, t.child_frame_id) for t in got["static"][-1].transforms} == fixed
    tree = kinematic_tree_from_urdf(urdf)
    expected = tree.joint_transforms(Q0[tree.columns(JOINTS)])[0]
    for t, pose in zip(tf, expected, strict=True):
        v = t.transform.translation
        assert np.allclose([v.x, v.y, v.z], pose[:3, 3], atol=1e-12)
        r = t.transform.rotation
        w, x, y, z = r.w, r.x, r.y, r.z  # the rotation of the quaternion against the pose's
        rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                             [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                             [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        assert np.allclose(rotation, pose[:3, :3], atol=1e-9)
