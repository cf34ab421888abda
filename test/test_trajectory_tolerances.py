"""FollowJointTrajectory's rules in the core (ur5_smfc.core.trajectory_tolerances) and the
controller box's part in them (record_answers, hold, hold_at_end), in virtual time."""

from __future__ import annotations

import numpy as np
import pytest

from ur5_smfc.core.control import SmfcLaw
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.joint_controller import ControllerConfig, JointController
from ur5_smfc.core.model import NominalModel, Ur5Model
from ur5_smfc.core.robot import robot_parameters
from ur5_smfc.core.joint_reference import JointReference, goal_from_points
from ur5_smfc.core.robot import JOINT_NAMES
from ur5_smfc.core.trajectory_tolerances import (
    PREEMPTED_TEXT, SUCCESS_TEXT, ErrorCode, GoalMonitor, RefusedGoalError, ToleranceEntry, check_end_velocity,
    check_joint_names, check_no_multi_dof, check_not_in_the_past, default_tolerances, goal_tolerances,
    resolve_tolerance, tolerance_violations,
)

MS = 1_000_000
ZERO = np.zeros(6)


def _ref(q: float | np.ndarray, qd: float | np.ndarray = 0.0) -> JointReference:
    return JointReference(np.full(6, q, dtype=float), np.full(6, qd, dtype=float), ZERO)


def test_codes_are_control_msgs_constants() -> None:
    """The codes equal FollowJointTrajectory.Result's constants."""
    assert [int(c) for c in ErrorCode] == [0, -1, -2, -3, -4, -5]
    assert PREEMPTED_TEXT == "Current goal preempted by new incoming action."


@pytest.mark.parametrize(("names", "text"), [
    ((), "joint_names is empty"),
    ((*JOINT_NAMES[:5], "gripper_joint"), "unknown joint names ['gripper_joint']"),
    (JOINT_NAMES[:5], "missing ['wrist_3_joint']"),
    ((*JOINT_NAMES[:5], JOINT_NAMES[0]), "must name each of the 6 joints once"),
])
def test_joint_names_are_invalid_joints(names: tuple[str, ...], text: str) -> None:
    """Empty, unknown, missing, repeated names: INVALID_JOINTS with the reason."""
    with pytest.raises(RefusedGoalError) as info:
        check_joint_names(names)
    assert info.value.code is ErrorCode.INVALID_JOINTS and text in str(info.value)


def test_names_in_any_order_pass() -> None:
    """A permutation of the six names is accepted."""
    check_joint_names(tuple(reversed(JOINT_NAMES)))
    check_no_multi_dof([])
    with pytest.raises(RefusedGoalError) as info:
        check_no_multi_dof(["base_planar"])
    assert info.value.code is ErrorCode.INVALID_JOINTS


def test_a_goal_ending_in_the_past_and_a_moving_end() -> None:
    """OLD_HEADER_TIMESTAMP for a stamped goal ending before now (never for stamp 0); INVALID_GOAL
    for a last point that moves unless allowed."""
    goal = goal_from_points(1000 * MS, [500 * MS], np.zeros((1, 6)))
    check_not_in_the_past(1000 * MS, goal, 1400 * MS)
    check_not_in_the_past(0, goal, 5000 * MS)
    with pytest.raises(RefusedGoalError) as info:
        check_not_in_the_past(1000 * MS, goal, 1600 * MS)
    assert info.value.code is ErrorCode.OLD_HEADER_TIMESTAMP
    moving = goal_from_points(0, [500 * MS], np.zeros((1, 6)), np.full((1, 6), 0.1))
    check_end_velocity(moving, allow_nonzero=True)
    with pytest.raises(RefusedGoalError) as info:
        check_end_velocity(moving, allow_nonzero=False)
    assert info.value.code is ErrorCode.INVALID_GOAL and "shoulder_pan_joint" in str(info.value)


def test_resolution_of_a_tolerance_as_jtc() -> None:
    """> 0 replaces, 0 keeps the default, -1 lifts it, other negatives are illegal."""
    assert resolve_tolerance(0.1, 0.2) == 0.2
    assert resolve_tolerance(0.1, 0.0) == 0.1
    assert resolve_tolerance(0.1, -1.0) == 0.0
    for bad in (-0.5, float("nan")):
        with pytest.raises(ValueError):
            resolve_tolerance(0.1, bad)


def test_goal_tolerances_merge_into_the_defaults() -> None:
    """A goal's entries replace the defaults joint by joint; an illegal one or an unknown
    joint: the defaults, with a warning."""
    defaults = default_tolerances([0.1] * 6, [0.01] * 6, 0.05, 2.0)
    merged, warning = goal_tolerances(defaults, [ToleranceEntry("elbow_joint", 0.3, 0.0, 0.0)],
                                      [ToleranceEntry("wrist_3_joint", -1.0, 0.2, 0.0)], 0.0)
    assert warning == ""
    assert merged.path.position_rad.tolist() == [0.1, 0.1, 0.3, 0.1, 0.1, 0.1]
    assert merged.goal.position_rad.tolist() == [0.01] * 5 + [0.0]
    assert merged.goal.velocity_rad_s.tolist() == [0.05] * 5 + [0.2]
    assert merged.goal_time_s == 2.0
    for path, goal_time, text in (([ToleranceEntry("gripper", 0.1, 0, 0)], 0.0, "'gripper'"),
                                  ([ToleranceEntry("elbow_joint", -2.0, 0, 0)], 0.0, "illegal"),
                                  ([], -3.0, "goal_time_tolerance")):
        same, warning = goal_tolerances(defaults, path, [], goal_time)
        assert same is defaults and text in warning


def test_defaults_are_checked() -> None:
    """Negative, non-finite or wrongly sized defaults are configuration errors naming the parameter."""
    with pytest.raises(ConfigurationError, match="path_tolerance_rad"):
        default_tolerances([0.1] * 5, [0.0] * 6, 0.01, 0.0)
    with pytest.raises(ConfigurationError, match="goal_tolerance_rad"):
        default_tolerances([0.0] * 6, [-0.1] * 6, 0.01, 0.0)
    with pytest.raises(ConfigurationError, match="goal_time_tolerance_s"):
        default_tolerances([0.0] * 6, [0.0] * 6, 0.01, -1.0)


def test_violations_name_the_joint_and_the_amount() -> None:
    """Only checked bounds (> 0) break; the message names joint, quantity, error and bound."""
    tol = default_tolerances([0.0, 0.05, 0, 0, 0, 0], [0.0] * 6, 0.0, 0.0).path
    err = np.array([1.0, 0.06, 0, 0, 0, 0])
    assert tolerance_violations(err, ZERO, tol) == ["shoulder_lift_joint position error 0.06 beyond 0.05"]
    assert tolerance_violations(np.array([1.0, 0.04, 0, 0, 0, 0]), ZERO, tol) == []


def _monitor(path: float = 0.0, goal: float = 0.0, goal_time_s: float = 0.0, stopped: float = 0.0) -> GoalMonitor:
    return GoalMonitor(1000 * MS, 3000 * MS, default_tolerances([path] * 6, [goal] * 6, stopped, goal_time_s))


def test_path_tolerance_aborts_before_the_end_only() -> None:
    """Before the last point's time an error beyond the path tolerance aborts the goal
    (PATH_TOLERANCE_VIOLATED, naming the joint); states before the goal's start are not its own."""
    m = _monitor(path=0.05)
    assert m.observe(900 * MS, np.full(6, 1.0), ZERO, _ref(0.0)) is None  # before its start
    assert m.observe(1000 * MS, ZERO, ZERO, _ref(0.04)) is None
    q = np.zeros(6)
    q[2] = 0.1
    out = m.observe(1500 * MS, q, ZERO, _ref(0.0))
    assert out is not None and out.status == "aborted" and out.error_code is ErrorCode.PATH_TOLERANCE_VIOLATED
    assert "elbow_joint position error -0.1 beyond 0.05" in out.error_string and "0.500 s" in out.error_string
    assert m.observe(1600 * MS, ZERO, ZERO, _ref(0.0)) is out  # the outcome stays


def test_goal_tolerance_succeeds_on_the_first_state_within() -> None:
    """From the end on, the first state within the goal tolerance succeeds; no limit in time
    with goal_time_s 0; the path tolerance no longer applies after the end."""
    m = _monitor(path=0.01, goal=0.02)
    assert m.observe(2000 * MS, ZERO, ZERO, _ref(0.005)) is None
    assert m.observe(3000 * MS, ZERO, ZERO, _ref(0.05)) is None  # outside goal, past end: path not checked
    assert m.observe(60_000 * MS, ZERO, ZERO, _ref(0.05)) is None  # no time limit
    out = m.observe(60_001 * MS, ZERO, ZERO, _ref(0.015))
    assert out is not None and out.status == "succeeded" and out.error_code is ErrorCode.SUCCESSFUL
    assert out.error_string == SUCCESS_TEXT
    latest = m.latest
    assert latest is not None and latest.stamp_ns == 60_001 * MS and np.allclose(latest.error_q, 0.015)


def test_goal_time_tolerance_aborts_after_it() -> None:
    """Outside the goal tolerance beyond end + goal_time_s: GOAL_TOLERANCE_VIOLATED, not before.
    A stopped-velocity bound counts too."""
    m = _monitor(goal=0.01, goal_time_s=0.2, stopped=0.05)
    assert m.observe(3200 * MS, ZERO, ZERO, _ref(0.0, 0.1)) is None  # moving, still within the goal time
    out = m.observe(3201 * MS, ZERO, ZERO, _ref(0.0, 0.1))
    assert out is not None and out.error_code is ErrorCode.GOAL_TOLERANCE_VIOLATED
    assert "velocity error 0.1 beyond 0.05" in out.error_string and "0.201 s" in out.error_string


def test_the_first_sample_is_path_checked_even_past_the_end() -> None:
    """A goal whose first state comes after its end still has its path tolerance checked once."""
    m = _monitor(path=0.01, goal=1.0)
    out = m.observe(3500 * MS, ZERO, ZERO, _ref(0.5))
    assert out is not None and out.error_code is ErrorCode.PATH_TOLERANCE_VIOLATED


def test_a_protective_stop_aborts_with_its_reason() -> None:
    """A protective stop aborts as PATH_TOLERANCE_VIOLATED with its reason; an outcome stays."""
    m = _monitor()
    out = m.protective_stop("no valid command for 0.040 s")
    assert out.error_code is ErrorCode.PATH_TOLERANCE_VIOLATED and "no valid command for 0.040 s" in out.error_string
    done = _monitor(goal=1.0)
    first = done.observe(3000 * MS, ZERO, ZERO, _ref(0.0))
    assert first is not None and done.protective_stop("late") is first


# --------------------------------------------------------------------------------------------
# the controller box's part


def _box(mode: str = "lockstep") -> JointController:
    nominal = NominalModel(Ur5Model(robot_parameters("paper")), seed=0)
    return JointController(SmfcLaw(nominal), nominal, ControllerConfig(mode=mode))  # type: ignore[arg-type]


Q = np.array([0.1, -1.2, 1.0, -1.4, -1.6, 0.2])


def test_record_answers_keeps_each_answer_with_its_reference() -> None:
    """Each answered state is recorded with the reference it tracked; the oldest dropped and counted."""
    box = _box()
    box.record_answers(2)
    box.on_goal(goal_from_points(0, [10 * MS], (Q + 0.1)[None, :]), 0, hold_at_end=True)
    for k in range(3):
        assert box.on_state(k * MS, Q.copy(), ZERO.copy(), 0) is not None
    assert box.answers is not None and [a.stamp_ns for a in box.answers] == [MS, 2 * MS]
    assert box.answers_dropped == 1
    expected = box.buffer.lookup(2 * MS).reference
    assert expected is not None and np.array_equal(box.answers[-1].reference.q, expected.q)
    with pytest.raises(ConfigurationError):
        box.record_answers(0)


def test_hold_at_end_answers_at_once_in_lockstep() -> None:
    """Lockstep: after an action's goal ends (hold_at_end) a state is answered at once with
    its last point; a stream's goal would make it wait."""
    for hold_at_end, answered in ((True, True), (False, False)):
        box = _box()
        box.on_goal(goal_from_points(0, [2 * MS], (Q + 0.1)[None, :]), 0, hold_at_end=hold_at_end)
        assert box.on_state(0, Q.copy(), ZERO.copy(), 0) is not None
        assert (box.on_state(5 * MS, Q.copy(), ZERO.copy(), 0) is not None) is answered


def test_hold_holds_the_newest_measured_position() -> None:
    """hold(): from just after the newest state on, the reference is its measured position at rest."""
    box = _box()
    assert box.hold(0) == []  # no state yet: nothing to hold
    box.on_goal(goal_from_points(0, [1000 * MS], (Q + 0.3)[None, :]), 0, hold_at_end=True)
    box.on_state(0, Q.copy(), ZERO.copy(), 0)
    q_now = Q + 0.01
    box.on_state(MS, q_now.copy(), np.full(6, 0.2), 0)
    box.hold(0)
    found = box.buffer.lookup(2 * MS)
    assert found.reference is not None and np.array_equal(found.reference.q, q_now)
    assert np.array_equal(found.reference.qd, ZERO)
    earlier = box.buffer.lookup(MS).reference  # the goal still serves the stamps before
    assert earlier is not None and not np.array_equal(earlier.q, q_now)
    assert box.on_state(2 * MS, q_now.copy(), ZERO.copy(), 0) is not None  # answered at once


def test_partial_names_pass_only_when_allowed() -> None:
    """JTC's allow_partial_joints_goal: some of the joints, each once; never unknown or repeated ones."""
    check_joint_names(JOINT_NAMES[2:4], allow_partial=True)
    with pytest.raises(RefusedGoalError, match=r"missing \['wrist_3_joint'\]"):
        check_joint_names(JOINT_NAMES[:5])  # off by default
    for names, text in (((), "joint_names is empty"), ((JOINT_NAMES[0], JOINT_NAMES[0]), "must name each"),
                        (("gripper_joint",), "unknown")):
        with pytest.raises(RefusedGoalError, match=text):
            check_joint_names(names, allow_partial=True)
