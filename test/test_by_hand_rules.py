"""The rules behind driving the stack by hand (issue 15), without processes: the real-time
gains of the controller section (``controller.realtime.<law>``, :func:`select_law`), their
validation and where the log says the gains come from; goals without joint names refused;
a goal taken over from the position the controller holds for want of one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from ur5_smfc.core.control import PdLaw, SmcLaw, SmfcLaw, control_parameters_from_config, select_law
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.joint_controller import ControllerConfig, JointController
from ur5_smfc.core.joint_reference import InvalidGoalError, LookupKind, goal_from_points
from ur5_smfc.core.model import NominalModel, Ur5Model
from ur5_smfc.core.robot import robot_parameters

ROOT = Path(__file__).resolve().parents[1]
SECTION: dict[str, Any] = yaml.safe_load((ROOT / "config" / "ur5_smfc.yaml").read_text())["/**"]["ros__parameters"][
    "controller"]
MS = 1_000_000


# -- the real-time gains -----------------------------------------------------------------------------
def test_the_shipped_section_validates_with_its_real_time_blocks() -> None:
    law, params = control_parameters_from_config(SECTION)
    assert law is SmfcLaw
    np.testing.assert_allclose(params.theta0_nm_s_rad, SECTION["theta0_nm_s_rad"], rtol=0, atol=0)
    for name, cls in (("smfc", SmfcLaw), ("smc", SmcLaw), ("pd", PdLaw)):
        assert control_parameters_from_config(select_law(SECTION, name, realtime=True))[0] is cls


@pytest.mark.parametrize(("law", "keys"), [
    ("smfc", ("theta0_nm_s_rad", "theta_max_nm_s_rad")), ("smc", ("linear_gain_nm_s_rad",)),
    ("pd", ("kp_nm_rad", "kd_nm_s_rad")),
])
def test_real_time_takes_a_quarter_of_each_law_s_linear_gain_and_lockstep_the_full(law: str, keys: tuple) -> None:
    """Identity between the blocks of the file: in real time the linear gains are a quarter
    of the lockstep ones (lambda = kp / kd unchanged for PD); every other key is the same."""
    lockstep = select_law(SECTION, law)
    realtime = select_law(SECTION, law, realtime=True)
    assert set(lockstep) == set(realtime) and "realtime" not in lockstep
    for key in lockstep:
        if key in keys:
            np.testing.assert_allclose(realtime[key], 0.25 * np.asarray(lockstep[key]), rtol=1e-15)
        else:
            assert realtime[key] == lockstep[key], key
    if law == "pd":
        np.testing.assert_allclose(np.divide(realtime["kp_nm_rad"], realtime["kd_nm_s_rad"]), 50.0, rtol=1e-12)


def test_a_law_without_a_real_time_block_keeps_its_gains_in_real_time() -> None:
    section = {"law": "smfc", "lambda": 40.0, "realtime": {"smc": {"linear_gain_nm_s_rad": [1.0] * 6}}}
    assert select_law(section, None, realtime=True) == select_law(section, None) == {"law": "smfc", "lambda": 40.0}


@pytest.mark.parametrize(("realtime", "key", "words"), [
    ([1, 2], "controller.realtime", "a mapping of law names to gain mappings"),
    ({"lqr": {"k": 1.0}}, "controller.realtime", "a mapping of law names"),
    ({"smfc": 3.0}, "controller.realtime", "a mapping of law names"),
    ({"smfc": {"theta0": [1.0] * 6}}, "controller.realtime.smfc.theta0", "no such key for law 'smfc'"),
    ({"pd": {"kd_nm_s_rad": [-1.0] * 6}}, "controller.realtime.pd.kd_nm_s_rad", ""),
])
def test_bad_real_time_blocks_are_refused_naming_the_key(realtime: object, key: str, words: str) -> None:
    section = {**SECTION, "realtime": realtime}
    with pytest.raises(ConfigurationError) as err:
        control_parameters_from_config(section)
    assert err.value.key == key and words in str(err.value)


@pytest.mark.parametrize(("law", "realtime", "words"), [
    ("smfc", False, "controller.*"),
    ("smfc", True, "controller.*, real time: controller.realtime.smfc.{theta0_nm_s_rad, theta_max_nm_s_rad}"),
    ("pd", False, "controller.pd.* (law:=pd overrides controller.law=smfc)"),
    ("smc", True, "controller.smc.*, real time: controller.realtime.smc.{linear_gain_nm_s_rad} "
                  "(law:=smc overrides controller.law=smfc)"),
])
def test_the_log_names_where_the_gains_come_from(law: str, realtime: bool, words: str) -> None:
    from ur5_smfc.nodes.controller import gain_sources

    assert gain_sources(SECTION, law, realtime) == words


def test_the_log_says_so_when_a_law_runs_on_its_defaults() -> None:
    from ur5_smfc.nodes.controller import gain_sources

    assert gain_sources({"law": "smfc"}, "pd", False) == "the pd defaults (law:=pd overrides controller.law=smfc)"
    assert gain_sources({}, "smfc", True) == (
        "the smfc defaults (no controller.realtime.smfc block: the same gains as in lockstep)")


# -- goals ------------------------------------------------------------------------------------------
def test_a_goal_without_joint_names_is_refused() -> None:
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from ur5_smfc.nodes.conversions import goal_from_message

    msg = JointTrajectory(points=[JointTrajectoryPoint(positions=[0.0] * 6)])
    with pytest.raises(InvalidGoalError, match="joint_names is empty: name each of the 6 joints"):
        goal_from_message(msg)


def test_a_goal_takes_over_from_the_held_position_not_the_drifted_measurement() -> None:
    """Lockstep, no goal: after the wait the law holds the first measured position q0; the
    arm then sags a little; a goal stamped 0 starts from q0 (the reference never jumps),
    linear to its one point: the reference half way is (q0 + p) / 2."""
    model = Ur5Model(robot_parameters("paper"))
    nominal = NominalModel(model, seed=0)
    box = JointController(SmfcLaw(nominal), nominal, ControllerConfig(mode="lockstep", reference_timeout_s=0.01))
    q0 = np.array([0.2, -1.3, 0.6, -1.4, 0.4, 0.1])
    zero = np.zeros(6)
    assert box.on_state(0, q0, zero, now_ns=0) is None  # waits for a reference
    assert len(box.tick(now_ns=20 * MS)) == 1  # then holds q0
    sagged = q0 - 1e-4
    assert box.on_state(MS, sagged, zero, now_ns=21 * MS) is not None  # held at once
    p = q0 + 0.1
    box.on_goal(goal_from_points(0, [100 * MS], [p], limits=model.params.limits), now_ns=22 * MS)
    found = box.buffer.lookup(MS + 50 * MS)
    assert found.kind is LookupKind.INTERPOLATED
    np.testing.assert_allclose(found.reference.q, 0.5 * (q0 + p), rtol=0, atol=1e-15)
    assert box.buffer.newest_start_ns == MS and box.buffer.newest_end_ns == 101 * MS


def test_a_partial_goal_fills_the_joints_it_does_not_name_at_rest() -> None:
    """allow_partial_joints_goal: the named joints in any order, the others at ``held`` of the
    goal's stamp with zero velocity and acceleration, at every point; off, refused."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from ur5_smfc.nodes.conversions import goal_from_message

    msg = JointTrajectory(joint_names=["wrist_2_joint", "shoulder_pan_joint"])
    msg.header.stamp.sec = 3
    msg.points = [JointTrajectoryPoint(positions=[0.5, 0.1], velocities=[0.2, 0.3], time_from_start=Duration(sec=1)),
                  JointTrajectoryPoint(positions=[0.6, 0.2], velocities=[0.0, 0.0], time_from_start=Duration(sec=2))]
    asked: list[int] = []
    held = np.array([9.0, -1.0, 1.1, -1.2, 9.0, 0.3])
    goal = goal_from_message(msg, held=lambda stamp: asked.append(stamp) or held)
    assert asked == [3_000_000_000]
    np.testing.assert_array_equal(goal.q, [[0.1, -1.0, 1.1, -1.2, 0.5, 0.3], [0.2, -1.0, 1.1, -1.2, 0.6, 0.3]])
    np.testing.assert_array_equal(goal.qd, [[0.3, 0, 0, 0, 0.2, 0], [0, 0, 0, 0, 0, 0]])
    with pytest.raises(InvalidGoalError, match="must name each of the 6 joints once"):
        goal_from_message(msg)
    msg.points[0].positions = [0.5]
    with pytest.raises(InvalidGoalError, match="point 0: positions has 1 values for 2 joints"):
        goal_from_message(msg, held=lambda stamp: held)


def test_a_partial_goal_holds_the_current_reference() -> None:
    """held_position: the reference at the goal's stamp (0: now), else the measured position."""
    from ur5_smfc.core.control import SmfcLaw
    from ur5_smfc.core.joint_controller import ControllerConfig, JointController
    from ur5_smfc.core.joint_reference import goal_from_points
    from ur5_smfc.core.model import NominalModel, Ur5Model
    from ur5_smfc.core.robot import robot_parameters

    model = Ur5Model(robot_parameters("paper"))
    nominal = NominalModel(model, seed=0)
    box = JointController(SmfcLaw(nominal), nominal, ControllerConfig(mode="realtime"))
    q = np.array([0.2, -1.3, 0.6, -1.4, 0.4, 0.1])
    box.on_state(1_000_000, q + 0.001, np.zeros(6), 1_000_000)
    np.testing.assert_array_equal(box.held_position(0), q + 0.001)  # no goal: the measured position
    box.on_goal(goal_from_points(0, [0, 1_000_000_000], np.stack([q, q + 0.2])), 1_000_000)
    np.testing.assert_allclose(box.held_position(501_000_000), q + 0.1)  # halfway along the goal
