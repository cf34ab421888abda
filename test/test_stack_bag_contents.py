"""A run's bag through all five nodes: viewer topics, Foxglove's decoder, tf against FK, QoS metadata."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from ur5_smfc.bag.qos import ROBOT_DESCRIPTION_QOS, TF_QOS, TF_STATIC_QOS
from ur5_smfc.bag.reader import BagReader
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import robot_parameters
from ur5_smfc.core.rotations import quaternion_to_matrix
from ur5_smfc.core.urdf import BASE_FRAME, BASE_LINK, TOOL0_LINK, urdf_from_parameters

pytestmark = pytest.mark.stack

# The shared run's parameter set (conftest.SHORT_RUN): another than the default's, so that the
# URDF is seen to follow the experiment.
SET = "ur5_cb3"


@pytest.fixture(scope="module")
def run(short_lockstep_run: tuple[dict, Path, dict]) -> dict[str, Any]:
    """The shared short lockstep run through the five nodes (conftest), its bag decoded by
    Foxglove's decoder."""
    config, out, summary = short_lockstep_run
    assert config["robot"]["parameter_set"] == SET
    decoded: dict[str, list[tuple[Any, Any]]] = {}
    with open(next((out / "bag").glob("*.mcap")), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        total = reader.get_summary().statistics.message_count
        for _, channel, message, ros_msg in reader.iter_decoded_messages(log_time_order=True):
            decoded.setdefault(channel.topic, []).append((message, ros_msg))
    return {"out": out, "bag": out / "bag", "summary": summary, "decoded": decoded, "total": total}


def _matrix(transform: Any) -> np.ndarray:
    t, r = transform.translation, transform.rotation
    out = np.eye(4)
    out[:3, :3] = quaternion_to_matrix([r.w, r.x, r.y, r.z])
    out[:3, 3] = (t.x, t.y, t.z)
    return out


def _in_root(frames: dict[str, tuple[str, np.ndarray]], child: str) -> np.ndarray:
    pose = np.eye(4)
    while child != BASE_LINK:
        parent, local = frames[child]
        pose = local @ pose
        child = parent
    return pose


def test_the_bag_holds_every_viewer_topic_and_foxglove_decodes_all_of_it(run: dict[str, Any]) -> None:
    decoded, steps = run["decoded"], run["summary"]["steps_planned"]
    assert sum(len(v) for v in decoded.values()) == run["total"]  # 0 decoding errors
    counts = {t: len(v) for t, v in decoded.items()}
    assert counts["/tf"] == counts["/joint_states"] == steps
    assert counts["/tf_static"] == 1 and counts["/robot_description"] == 1
    assert counts["/tcp_markers"] == 4  # 0, 0.1, 0.2 s and the last stamp, 0.3 s
    assert decoded["/robot_description"][0][1].data == urdf_from_parameters(robot_parameters(SET))
    print(f"\nmcap-ros2-support decoded {run['total']} messages, 0 errors: {counts}")


def test_the_tf_chain_to_tool0_is_the_fk_of_the_recorded_joints(run: dict[str, Any]) -> None:
    decoded = run["decoded"]
    model = Ur5Model(robot_parameters(SET))
    with BagReader(run["bag"]) as bag:
        states = bag.joint_states()
        tcp = bag.poses("/tcp_path")
    static = {t.child_frame_id: (t.header.frame_id, _matrix(t.transform)) for t in decoded["/tf_static"][0][1].transforms}
    by_stamp = {int(s): k for k, s in enumerate(states.stamp_ns)}
    worst_fk = worst_tcp = 0.0
    for message, tf in decoded["/tf"]:
        frames = dict(static)
        stamps = set()
        for t in tf.transforms:
            stamps.add(t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec)
            frames[t.child_frame_id] = (t.header.frame_id, _matrix(t.transform))
        (stamp,) = stamps
        k = by_stamp[stamp]
        assert message.log_time == states.log_time_ns[k]
        pose = np.linalg.inv(_in_root(frames, BASE_FRAME)) @ _in_root(frames, TOOL0_LINK)
        worst_fk = max(worst_fk, float(np.abs(pose - model.forward_kinematics(states.position[k])).max()))
        worst_tcp = max(worst_tcp, float(np.abs(pose[:3, 3] - tcp.position[k]).max()))
    assert len(decoded["/tf"]) == len(states.stamp_ns)
    assert worst_fk <= 1e-9 and worst_tcp <= 1e-9, (worst_fk, worst_tcp)
    print(f"\ntf tool0 vs FK over {len(states.stamp_ns)} states: {worst_fk:.1e}; vs /tcp_path: {worst_tcp:.1e} m")


def test_the_metadata_carries_the_profiles_the_nodes_offered(run: dict[str, Any]) -> None:
    from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, LOCKSTEP_QOS

    info = yaml.safe_load((run["bag"] / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "jazzy" and info["version"] == 9
    with BagReader(run["bag"]) as bag:
        topics = bag.topics()
        assert bag.ros_distro == "jazzy"
    # the streams the nodes publish: one profile a publisher, as discovery reports it
    for topic in ("/joint_states", "/effort_command", "/cartesian_path", "/joint_reference", "/tcp_path"):
        (profile,) = topics[topic].offered_qos_profiles
        assert profile.reliability.value == int(LOCKSTEP_QOS.reliability), topic
        assert profile.durability.value == int(LOCKSTEP_QOS.durability), topic
        assert profile.history.name == "UNKNOWN" and profile.depth == 0  # DDS does not propagate them
        assert profile.deadline == (9223372036, 854775807)
    # the publishers discovered when the topic was: 1 to 4 of hardware, controller, IK, trajectory
    diagnostics = topics["/diagnostics"].offered_qos_profiles
    assert 1 <= len(diagnostics) <= 4
    assert {p.reliability.value for p in diagnostics} == {int(DIAGNOSTICS_QOS.reliability)}
    assert topics["/tf"].offered_qos_profiles == (TF_QOS,)
    assert topics["/tf_static"].offered_qos_profiles == (TF_STATIC_QOS,)
    assert topics["/robot_description"].offered_qos_profiles == (ROBOT_DESCRIPTION_QOS,)
    assert topics["/forward_effort_controller/commands"].offered_qos_profiles == ()  # nobody published


def test_the_analysis_draws_the_arm_from_the_bag(run: dict[str, Any], tmp_path: Path) -> None:
    from ur5_smfc.analysis.bag_analysis import analyze_bag
    from ur5_smfc.analysis.bag_figures import run_figures

    analysis = analyze_bag(run["bag"])
    assert analysis.robot_description == urdf_from_parameters(robot_parameters(SET))
    paths = run_figures(analysis, tmp_path)
    assert tmp_path / "arm_3d.png" in paths


def test_check_bag_viewer_prints_the_same_figures(run: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util
    import json

    script = Path(__file__).resolve().parents[1] / "scripts" / "check_bag_viewer.py"
    spec = importlib.util.spec_from_file_location("check_bag_viewer", script)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main([str(run["bag"])]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["decoded_by_mcap_ros2"]["errors"] == 0 and figures["ros_distro"] == "jazzy"
    assert figures["decoded_by_mcap_ros2"]["messages"] == run["total"]
    assert figures["tf"]["tf_messages"] == figures["tf"]["joint_states"] == run["summary"]["steps_planned"]
    assert figures["tf"]["tool0_vs_fk_max_position_m"] <= 1e-9
    assert figures["topics"]["/tf_static"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert figures["tf"]["parameter_set"] == SET  # named by the URDF
    assert module.main([str(run["bag"]), "--parameter-set", "paper"]) == 1  # other lengths: FK differs
