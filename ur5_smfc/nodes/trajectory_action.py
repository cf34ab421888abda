"""The controller's FollowJointTrajectory action servers and ``~/controller_state``, as
ros2_controllers' joint_trajectory_controller serves them (``docs/controller.md``).

:class:`TrajectoryActions` is a part of ``smfc_controller``: it serves
``control_msgs/action/FollowJointTrajectory`` on :data:`ACTION_NAMES` (the UR driver's
names; one arm: a goal on either preempts the goal of the other), publishes
``~/controller_state`` (control_msgs/msg/JointTrajectoryControllerState) and listens to the
hardware's ``/diagnostics`` for protective stops. Every rule is the core's
(:mod:`ur5_smfc.core.trajectory_tolerances`: checks and their codes, tolerances, outcomes;
:class:`~ur5_smfc.core.joint_controller.JointController`: the reference, its interpolation
and the hold); this shell converts messages and drives the goal handles.

Off the 1 kHz path: the controller box records each answered state
(:meth:`~ur5_smfc.core.joint_controller.JointController.record_answers`), and a wall timer
every :data:`PROCESS_PERIOD_S` takes them in stamp order: tolerances checked on every
state, feedback and controller states at their rates in the arm's time (stamps).

- An invalid goal is accepted and aborted at once with its code and reason (JTC rejects it,
  and a rejected goal carries no result in ROS 2; this way the client learns both); the
  goal in progress goes on.
- A valid goal aborts the one in progress (INVALID_GOAL, "Current goal preempted by new
  incoming action.", JTC's), which the reference keeps following up to the new goal's stamp.
- Cancel: the goal ends canceled (an empty result, JTC's) and the arm holds where it is.
- An abort (tolerances, protective stop) holds the arm where it is; a success holds the last
  point.
- A protective stop (``ur5_hardware: state`` on /diagnostics with ``protective_stop``) aborts
  the goal in progress with the stop's reason, and a goal accepted during one. The rule is the
  controller box's (:meth:`~ur5_smfc.core.joint_controller.JointController.on_arm_status`),
  for the topic's goals as for the action's: the arm is held where it stopped, through the
  reset, until a new goal.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTrajectoryControllerState
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node
from rclpy.task import Future
from trajectory_msgs.msg import JointTrajectoryPoint

from ur5_smfc.core.joint_controller import Command, JointController
from ur5_smfc.core.joint_reference import InvalidGoalError
from ur5_smfc.core.robot import JOINT_NAMES, JointLimits
from ur5_smfc.core.trajectory_tolerances import (
    PREEMPTED_TEXT, ErrorCode, GoalMonitor, Outcome, RefusedGoalError, SegmentTolerances, ToleranceEntry,
    check_end_velocity, check_joint_names, check_no_multi_dof, check_not_in_the_past, default_tolerances,
    goal_tolerances,
)
from ur5_smfc.nodes.conversions import NS_PER_S, goal_from_message, ns_to_stamp
from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS
from ur5_smfc.nodes.runtime import wall_timer

__all__ = ["ACTION_NAMES", "HARDWARE_STATUS", "PROCESS_PERIOD_S", "ANSWERS_KEPT", "TrajectoryActions"]

#: The UR driver's action names.
ACTION_NAMES = ("/scaled_joint_trajectory_controller/follow_joint_trajectory",
                "/joint_trajectory_controller/follow_joint_trajectory")
#: The hardware's status on /diagnostics that reports a protective stop.
HARDWARE_STATUS = "ur5_hardware: state"
#: Wall period of the processing of answered states [s].
PROCESS_PERIOD_S = 0.01
#: Answered states kept between two processings (30 s at 1 kHz).
ANSWERS_KEPT = 30_000


@dataclass
class _Goal:
    handle: ServerGoalHandle
    done: Future  # its Outcome
    monitor: GoalMonitor | None = None  # None: refused
    next_feedback_ns: int = 0


def _duration_s(d: Duration) -> float:
    return int(d.sec) + int(d.nanosec) * 1e-9


def _entries(tolerances: Sequence[Any]) -> list[ToleranceEntry]:
    return [ToleranceEntry(t.name, t.position, t.velocity, t.acceleration) for t in tolerances]


def _point(out: JointTrajectoryPoint, q: np.ndarray | Sequence[float], qd: np.ndarray | None = None, qdd: np.ndarray | None = None,
           effort: np.ndarray | None = None) -> JointTrajectoryPoint:
    out.positions = np.asarray(q, dtype=float).tolist()
    out.velocities = [] if qd is None else np.asarray(qd, dtype=float).tolist()
    out.accelerations = [] if qdd is None else np.asarray(qdd, dtype=float).tolist()
    out.effort = [] if effort is None else np.asarray(effort, dtype=float).tolist()
    return out


class TrajectoryActions:
    """The action servers and the controller state of ``node`` (module docstring).

    Args:
        node: the controller node.
        box: its controller box (answers recorded from here on).
        limits: the arm's joint limits (goal checks).
        settings: the node's parameter values (``action_monitor_rate_hz``,
            ``state_publish_rate_hz``, the tolerance defaults,
            ``allow_nonzero_velocity_at_trajectory_end``).
        publish: sends commands the box released (the node's own publishing).
        now_ns: the box's clock (as the node passes it).
    """

    def __init__(self, node: Node, box: JointController, limits: JointLimits, settings: dict[str, Any],
                 publish: Callable[[list[Command]], None], now_ns: Callable[[], int]) -> None:
        self.node, self.box, self.limits = node, box, limits
        self._publish_commands, self._now_ns = publish, now_ns
        self.defaults: SegmentTolerances = default_tolerances(
            settings["path_tolerance_rad"], settings["goal_tolerance_rad"],
            settings["stopped_velocity_tolerance_rad_s"], settings["goal_time_tolerance_s"])
        self.allow_moving_end = bool(settings["allow_nonzero_velocity_at_trajectory_end"])
        self.allow_partial = bool(settings["allow_partial_joints_goal"])
        self._feedback_ns = int(round(NS_PER_S / settings["action_monitor_rate_hz"]))
        self._state_ns = int(round(NS_PER_S / settings["state_publish_rate_hz"]))
        self._next_state_ns = 0
        self.active: _Goal | None = None
        self._goals: dict[bytes, _Goal] = {}
        self.counts = {"action_goals": 0, "action_refused": 0, "action_succeeded": 0, "action_aborted": 0,
                       "action_canceled": 0}
        box.record_answers(ANSWERS_KEPT)
        self.servers = [
            ActionServer(node, FollowJointTrajectory, name, execute_callback=self._execute,
                         goal_callback=self._on_goal_request, handle_accepted_callback=self._on_accepted,
                         cancel_callback=self._on_cancel)
            for name in ACTION_NAMES
        ]
        self.pub_state = node.create_publisher(JointTrajectoryControllerState, "~/controller_state", 10)
        self._state_msg = JointTrajectoryControllerState(joint_names=list(JOINT_NAMES))
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, DIAGNOSTICS_QOS)
        wall_timer(node, PROCESS_PERIOD_S, self.process)

    # -- goals ----------------------------------------------------------------------------------
    def _on_goal_request(self, request: FollowJointTrajectory.Goal) -> GoalResponse:
        del request
        self.node.get_logger().info("Received new action goal")
        return GoalResponse.ACCEPT

    def _prepare(self, request: FollowJointTrajectory.Goal) -> tuple[Any, SegmentTolerances, str]:
        trajectory = request.trajectory
        check_joint_names(trajectory.joint_names, allow_partial=self.allow_partial)
        check_no_multi_dof(request.multi_dof_trajectory.joint_names)
        if len(trajectory.points) == 0:
            raise RefusedGoalError(ErrorCode.INVALID_GOAL, "the trajectory holds no point")
        try:
            goal = goal_from_message(trajectory, self.limits,
                                     held=self.box.held_position if self.allow_partial else None)
        except RefusedGoalError:
            raise
        except InvalidGoalError as err:
            raise RefusedGoalError(ErrorCode.INVALID_GOAL, str(err)) from err
        check_end_velocity(goal, self.allow_moving_end)
        check_not_in_the_past(goal.start_ns, goal, self.box.now_ns)
        tolerances, warning = goal_tolerances(self.defaults, _entries(request.path_tolerance),
                                              _entries(request.goal_tolerance), _duration_s(request.goal_time_tolerance))
        return goal, tolerances, warning

    def _on_accepted(self, handle: ServerGoalHandle) -> None:
        self.counts["action_goals"] += 1
        entry = _Goal(handle, Future())
        self._goals[bytes(handle.goal_id.uuid)] = entry
        try:
            goal, tolerances, warning = self._prepare(handle.request)
        except RefusedGoalError as err:
            self.counts["action_refused"] += 1
            self.node.get_logger().warning(f"action goal refused ({err.code.name}): {err.reason}")
            self.box.reject_input("goal", err.reason)
            entry.done.set_result(Outcome("aborted", err.code, err.reason))
            handle.execute()
            return
        if warning:
            self.node.get_logger().warning(warning)
        if self.box.arm_stop:  # refused by the box: aborted at once with the stop's reason
            outcome = GoalMonitor(0, 1, tolerances).protective_stop(self.box.arm_stop)
            self.box.reject_input("goal", outcome.error_string)
            self.node.get_logger().warning(f"action goal aborted ({outcome.error_code.name}): {outcome.error_string}")
            entry.done.set_result(outcome)
            handle.execute()
            return
        self._end_active(Outcome("aborted", ErrorCode.INVALID_GOAL, PREEMPTED_TEXT), hold=False)
        commands = self.box.on_goal(goal, self._now_ns(), hold_at_end=True)
        start, end = self.box.buffer.newest_start_ns, self.box.buffer.newest_end_ns
        assert start is not None and end is not None
        entry.monitor = GoalMonitor(start, end, tolerances)
        entry.next_feedback_ns = start
        self.active = entry
        self.node.get_logger().info(f"Accepted new action goal: {end * 1e-9 - start * 1e-9:.3f} s from "
                                    f"{start * 1e-9:.3f} s")
        if commands:
            self._publish_commands(commands)
        handle.execute()

    async def _execute(self, handle: ServerGoalHandle) -> FollowJointTrajectory.Result:
        entry = self._goals[bytes(handle.goal_id.uuid)]
        outcome: Outcome = await entry.done
        del self._goals[bytes(handle.goal_id.uuid)]
        if outcome.status == "canceled" and handle.is_cancel_requested:
            handle.canceled()
        elif outcome.status == "succeeded":
            handle.succeed()
        else:
            handle.abort()
        self.counts[f"action_{outcome.status}"] += 1
        return FollowJointTrajectory.Result(error_code=int(outcome.error_code), error_string=outcome.error_string)

    def _on_cancel(self, handle: ServerGoalHandle) -> CancelResponse:
        self.node.get_logger().info("Got request to cancel goal")
        if self.active is not None and self.active.handle is handle:
            self.node.get_logger().info("Canceling active action goal because cancel callback received.")
            self.process()  # the states answered so far belong to the goal
            if self.active is not None and self.active.handle is handle:
                self._end_active(Outcome("canceled", ErrorCode.SUCCESSFUL, ""), hold=True)
        return CancelResponse.ACCEPT

    def on_topic_goal(self) -> None:
        """A goal on ``joint_reference`` replaced the reference: the action's goal is preempted."""
        self._end_active(Outcome("aborted", ErrorCode.INVALID_GOAL,
                                 "Current goal preempted by a new trajectory on joint_reference."), hold=False)

    def _end_active(self, outcome: Outcome, hold: bool) -> None:
        entry, self.active = self.active, None
        if entry is None:
            return
        if hold:
            commands = self.box.hold(self._now_ns())
            if commands:
                self._publish_commands(commands)
        text = f"action goal {outcome.status} ({outcome.error_code.name}): {outcome.error_string or '(canceled)'}"
        if outcome.status == "succeeded":  # rclpy: one severity a call site
            self.node.get_logger().info(text)
        else:
            self.node.get_logger().warning(text)
        if not entry.done.done():
            entry.done.set_result(outcome)

    # -- states ---------------------------------------------------------------------------------
    def process(self) -> None:
        """Take the answered states since the last call: the active goal's tolerances and
        outcome, its feedback and the controller state at their rates (in stamps)."""
        answers = self.box.answers
        if answers is None:
            return
        while answers:
            answer = answers.popleft()
            entry = self.active
            if entry is not None and entry.monitor is not None:
                outcome = entry.monitor.observe(answer.stamp_ns, answer.q, answer.qd, answer.reference)
                if answer.stamp_ns >= entry.next_feedback_ns and entry.monitor.latest is not None:
                    self._feedback(entry)
                    entry.next_feedback_ns = answer.stamp_ns + self._feedback_ns
                if outcome is not None:
                    self._end_active(outcome, hold=outcome.status == "aborted")
            if answer.stamp_ns >= self._next_state_ns:
                self._controller_state(answer)
                self._next_state_ns = answer.stamp_ns + self._state_ns

    def _feedback(self, entry: _Goal) -> None:
        sample = entry.monitor.latest if entry.monitor is not None else None
        if sample is None:
            return
        msg = FollowJointTrajectory.Feedback(joint_names=list(JOINT_NAMES))
        msg.header.stamp = ns_to_stamp(sample.stamp_ns)
        _point(msg.desired, sample.desired.q, sample.desired.qd, sample.desired.qdd)
        _point(msg.actual, sample.q, sample.qd)
        _point(msg.error, sample.error_q, sample.error_qd)
        entry.handle.publish_feedback(msg)

    def _controller_state(self, answer: Any) -> None:
        msg = self._state_msg
        msg.header.stamp = ns_to_stamp(answer.stamp_ns)
        ref = answer.reference
        _point(msg.reference, ref.q, ref.qd, ref.qdd)
        _point(msg.feedback, answer.q, answer.qd)
        _point(msg.error, np.asarray(ref.q) - answer.q, np.asarray(ref.qd) - answer.qd)
        _point(msg.output, [], effort=answer.torque_nm)  # the law's output: joint torques [N m]
        msg.speed_scaling_factor = 1.0
        self.pub_state.publish(msg)

    # -- the arm --------------------------------------------------------------------------------
    @property
    def arm_stop(self) -> str:
        """The hardware's protective stop reason ("" while it runs), as the box knows it."""
        return self.box.arm_stop

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """The hardware's state: a protective stop begins or is reset
        (:meth:`~ur5_smfc.core.joint_controller.JointController.on_arm_status` holds the
        arm; the action's goal in progress is aborted with the stop's reason)."""
        for status in msg.status:
            if status.name != HARDWARE_STATUS:
                continue
            values = {kv.key: kv.value for kv in status.values}
            stopped = values.get("protective_stop") == "true"
            if stopped == bool(self.box.arm_stop):
                continue
            reason = status.message or "protective stop"
            if stopped:
                self.node.get_logger().warning(f"the hardware reports a protective stop: {reason}")
                self.process()  # the states answered so far belong to the goal
            else:
                self.node.get_logger().info("the hardware's protective stop was reset: holding until a new goal")
            commands = self.box.on_arm_status(stopped, reason, self._now_ns())
            entry = self.active
            if stopped and entry is not None and entry.monitor is not None:
                self._end_active(entry.monitor.protective_stop(reason), hold=False)
            self._publish_commands(commands)  # and the box's events, reported at once

    def destroy(self) -> None:
        """End the goal in progress (aborted: the controller stops) and the servers."""
        self._end_active(Outcome("aborted", ErrorCode.INVALID_GOAL, "the controller is shutting down"), hold=False)
        for server in self.servers:
            server.destroy()
