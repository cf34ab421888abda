"""The interface packages built at set-up (interfaces/, scripts/build_interfaces.sh) carry
upstream's type hashes (issue 25): tf2_msgs (ros2/geometry2, Jazzy) and control_msgs (5.x,
Jazzy: the FollowJointTrajectory goal with the component tolerances). The hashes are the ones
rosidl generated from our definitions and compiled into the libraries (``share/<pkg>/...json``
of the environment), and rclpy's message classes are the ones built."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

UPSTREAM = {
    "control_msgs/action/FollowJointTrajectory":
        "RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6",
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
}


@pytest.mark.parametrize("type_name", sorted(UPSTREAM))
def test_the_built_type_hash_is_upstreams(type_name: str) -> None:
    """The hash rosidl computed for the built type equals upstream's."""
    package, kind, name = type_name.split("/")
    path = Path(sys.prefix) / "share" / package / kind / f"{name}.json"
    hashes = {h["type_name"]: h["hash_string"] for h in json.loads(path.read_text())["type_hashes"]}
    assert hashes[type_name] == UPSTREAM[type_name]


def test_the_python_types_are_the_built_ones() -> None:
    """rclpy imports the built classes, with Jazzy 5.x's fields."""
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointComponentTolerance, JointTrajectoryControllerState
    from tf2_msgs.msg import TFMessage

    goal = FollowJointTrajectory.Goal()
    assert {"component_path_tolerance", "component_goal_tolerance", "goal_time_tolerance"} <= set(
        goal.get_fields_and_field_types())
    assert FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED == -4
    assert JointComponentTolerance.ROTATION == 5
    assert "output" in JointTrajectoryControllerState.get_fields_and_field_types()
    assert TFMessage.get_fields_and_field_types() == {"transforms": "sequence<geometry_msgs/TransformStamped>"}


def test_the_bags_tf_is_the_built_type() -> None:
    """The bags' /tf: the typestore's TFMessage is the built definition (same hash), and the
    recorder's fast serializer writes bytes that rclpy reads as the built tf2_msgs/TFMessage."""
    import numpy as np
    from rclpy.serialization import deserialize_message
    from tf2_msgs.msg import TFMessage

    from ur5_smfc.bag.visualization import TF_TYPE, TfSerializer
    from ur5_smfc.bag.writer import jazzy_typestore

    assert jazzy_typestore().hash_rihs01(TF_TYPE) == UPSTREAM[TF_TYPE]
    pose = np.eye(4)
    pose[:3, 3] = (0.1, -0.2, 0.3)
    data = TfSerializer([("base", "shoulder_link")]).serialize(np.array([1_500_000_000]), pose[None, None])[0]
    msg = deserialize_message(data, TFMessage)
    t = msg.transforms[0]
    assert (t.header.frame_id, t.child_frame_id, t.header.stamp.sec, t.header.stamp.nanosec) == (
        "base", "shoulder_link", 1, 500_000_000)
    assert (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z) == (0.1, -0.2, 0.3)
    assert t.transform.rotation.w == 1.0
