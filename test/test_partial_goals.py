"""Goals naming some of the joints (issue 31), as joint_trajectory_controller takes them with
``allow_partial_joints_goal: true``: on ``joint_reference`` and through FollowJointTrajectory,
the joints named follow the goal, the others hold their reference. Lockstep, as a user drives
``ur5_hardware`` and ``smfc_controller`` from the shipped file (off by default, as in JTC:
``test_by_hand`` and ``test_trajectory_action`` refuse such goals)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from test_trajectory_action import JOINTS, PARAMS, SUCCEEDED, SUCCESSFUL, ActionUser, Knot

from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess

pytestmark = pytest.mark.stack

FOLLOWED_RAD = 2e-3  # the named joints at their goal, once it ended (0.4 s later)
HELD_RAD = 1e-3  # the others, where their reference was


@pytest.fixture(scope="module")
def user(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ActionUser]:
    """Lockstep hardware and controller (``allow_partial_joints_goal: true``), the user's client."""
    tmp = tmp_path_factory.mktemp("partial")
    with acquire_domain() as lease:
        overrides = {"use_sim_time": True, "diagnostics_period_s": 0.1}
        hardware = NodeProcess("ur5_hardware", domain=lease, log_dir=tmp, params_files=[PARAMS], parameters=overrides)
        controller = NodeProcess("smfc_controller", domain=lease, log_dir=tmp, params_files=[PARAMS],
                                 parameters={**overrides, "allow_partial_joints_goal": True})
        with hardware, controller:
            client = ActionUser(lease.domain_id, [hardware, controller])
            try:
                client.spin_until(lambda: len(client.stamps) > 100, "running arm")
                yield client
                hardware.check_running()
                controller.check_running()
            finally:
                client.close()
        assert hardware.returncode == 0 and controller.returncode == 0, hardware.log_tail() + controller.log_tail()


def _publish_topic_goal(user: ActionUser, names: list[str], q: list[float], after_s: float) -> None:
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    publisher = user.node.create_publisher(JointTrajectory, "/joint_reference", 10)
    user.spin_until(lambda: publisher.get_subscription_count() > 0, "subscriber of /joint_reference")
    sec, nanosec = divmod(int(after_s * 1e9), 1_000_000_000)
    publisher.publish(JointTrajectory(joint_names=names, points=[
        JointTrajectoryPoint(positions=q, time_from_start=Duration(sec=sec, nanosec=nanosec))]))


def _check(user: ActionUser, held: np.ndarray, named: dict[str, float], since: int) -> None:
    """Every state from ``since``: the joints not named within HELD_RAD of ``held``; the last
    state: the named ones within FOLLOWED_RAD of their goal."""
    stamps = np.array(user.stamps)
    q = np.array(user.positions)[stamps >= since]
    others = [i for i, n in enumerate(JOINTS) if n not in named]
    drift = float(np.max(np.abs(q[:, others] - held[others])))
    reached = max(abs(q[-1][JOINTS.index(n)] - v) for n, v in named.items())
    print(f"partial goal {sorted(named)}: others held within {drift * 1e3:.3f} mrad over {len(q)} states, named at "
          f"{reached * 1e3:.3f} mrad of their goal")
    assert len(q) > 500 and drift < HELD_RAD and reached < FOLLOWED_RAD


def test_a_topic_goal_naming_two_joints_moves_them_and_holds_the_others(user: ActionUser) -> None:
    held = user.held_reference()
    since = user.stamps[-1]
    named = {"wrist_2_joint": float(held[4] - 0.1), "elbow_joint": float(held[2] + 0.1)}  # any order
    _publish_topic_goal(user, list(named), list(named.values()), after_s=1.0)
    user.wait_for_stamp(since + 1_400_000_000)
    _check(user, held, named, since)


def test_an_action_goal_naming_one_joint_succeeds_and_the_others_hold(user: ActionUser) -> None:
    held = user.held_reference()
    since = user.stamps[-1]
    target = float(held[0] + 0.15)
    run = user.send([Knot(1.0, np.array([target]))], names=["shoulder_pan_joint"], goal_tolerance_rad=FOLLOWED_RAD,
                    goal_time_s=1.0)
    user.wait_result(run)
    assert run.status == SUCCEEDED and run.result.error_code == SUCCESSFUL, run.result.error_string
    user.wait_for_stamp(since + 1_400_000_000)
    _check(user, held, {"shoulder_pan_joint": target}, since)
    assert all(len(desired) == 6 for _, desired, _ in run.feedback)  # the feedback names every joint
