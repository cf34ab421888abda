"""smfc_controller: the joint-space control law at the control rate (SMFC, SMC or PD).

A shell around :class:`ur5_smfc.core.joint_controller.JointController`, which decides which
reference answers which state, when to wait and when to hold (``docs/controller.md``), and
steps the law (:func:`ur5_smfc.core.control.control_law_from_config` on the controller's
nominal model: every element of M, C qd, G scaled by a factor drawn once in [1 - e, 1 + e]).
Subscribes ``joint_states`` and ``joint_reference`` (trajectory_msgs/JointTrajectory goals
with any number of points, as joint_trajectory_controller takes them); publishes
``effort_command`` (sensor_msgs/JointState, effort field [N m], header.stamp = the stamp of
the state it answers) and ``/diagnostics``. The command goes out before the law's update
(the SMFC's adaptation). Unusable states and goals are rejected, counted and reported.

Parameters: ``law`` (smfc | smc | pd; overrides ``controller.law``), ``dt_s``,
``max_state_age_s``, ``hold_damping_nm_s_rad``, ``reference_timeout_s``, and the ``robot.*``,
``uncertainty.*`` and ``controller.*`` sections; in real time (``use_sim_time: false``) the
keys of ``controller.realtime.<law>`` replace the law's own (the log line names the gains).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ur5_smfc.core.control import REALTIME_KEY, control_law_from_config, select_law
from ur5_smfc.core.errors import InvalidCommandError
from ur5_smfc.core.model import nominal_model_from_config
from ur5_smfc.core.robot import robot_from_config
from ur5_smfc.core.joint_controller import Command, ControllerConfig, JointController
from ur5_smfc.core.joint_reference import InvalidGoalError
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.robot import JOINT_NAMES
from ur5_smfc.core.timing import DurationStats, check_period_s
from ur5_smfc.nodes.conversions import effort_command_message, goal_from_message
from ur5_smfc.nodes.diagnostics import (  # noqa: I001
    OK, WARN, CountedPublisher, Status, connection_status, diagnostic_array, final_report, report_events, timing_values,
)
from ur5_smfc.nodes.parameters import node_options, declare_parameters, help_text, node_sections
from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, REFERENCE_QOS, stream_qos, stream_writer_qos
from ur5_smfc.nodes.state_codec import JointStateCodec
from ur5_smfc.nodes.runtime import diagnostics_timer, run_node, wall_timer
from ur5_smfc.nodes.settings import CONTROLLER, LAWS, SUMMARIES
from ur5_smfc.nodes.trajectory_action import TrajectoryActions

__all__ = ["SmfcControllerNode", "gain_sources", "main"]


class SmfcControllerNode(Node):
    """The controller (module docstring)."""

    def __init__(self) -> None:
        """Declare parameters, build the nominal model, the law and the controller box, subscribe."""
        super().__init__("smfc_controller", **node_options())
        v = declare_parameters(self, CONTROLLER)
        self.lockstep = v["use_sim_time"]
        sections = node_sections(self)
        file_section = sections["controller"]
        law = v["law"] or str(file_section.get("law", "smfc"))
        controller_section = select_law(file_section, law, realtime=not self.lockstep)
        config = ControllerConfig(
            mode="lockstep" if self.lockstep else "realtime", dt_s=check_period_s(v["dt_s"]),
            max_state_age_s=v["max_state_age_s"], hold_damping_nm_s_rad=v["hold_damping_nm_s_rad"],
            reference_timeout_s=v["reference_timeout_s"],
        )
        model = Ur5Model(robot_from_config(sections["robot"]))
        self.limits = model.params.limits
        nominal = nominal_model_from_config(sections["uncertainty"], model)
        self.law_name = law
        self.allow_partial = v["allow_partial_joints_goal"]  # JTC's allow_partial_joints_goal
        self.box = JointController(control_law_from_config(controller_section, nominal), nominal, config)
        self.get_logger().info(f"{law} law, gains: {gain_sources(file_section, law, not self.lockstep)}")
        qos = stream_qos(self.lockstep)
        self.pub = CountedPublisher(self.create_publisher(JointState, "effort_command", stream_writer_qos(self.lockstep)))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        # the 1 kHz path as serialized CDR (docs/nodes.md): raw states in, command bytes out
        self.codec = JointStateCodec(JOINT_NAMES)
        self.sub_state = self.create_subscription(JointState, "joint_states", self._on_state, qos, raw=True)
        self.sub_reference = self.create_subscription(JointTrajectory, "joint_reference", self._on_goal, REFERENCE_QOS)
        diagnostics_timer(self, v["diagnostics_period_s"], self._periodic_diagnostics)
        wall_timer(self, 0.05, self._tick)
        self._warned: set[str] = set()
        self._command_msg = JointState(name=list(JOINT_NAMES))  # reused for every command
        # state_delay: real time, arrival minus the state's stamp; answer: arrival to command published
        self.state_delay_stats = DurationStats()
        self.answer_stats = DurationStats()
        self._received_at = 0.0
        # FollowJointTrajectory on the UR driver's names and ~/controller_state (docs/controller.md)
        self.actions = TrajectoryActions(self, self.box, self.limits, v, self._publish_released, self._now_ns)
        self.get_logger().info(f"{law} controller ready ({config.mode})")

    @property
    def finished(self) -> bool:
        """Serves until stopped."""
        return False

    def on_shutdown(self) -> None:
        """Publish the final counts once the readers have every command (1 s at most); log the totals."""
        self.actions.destroy()
        final_report([self.pub], self._publish_diagnostics, self.pub_diag)
        self.get_logger().info(f"{self.box.counts}, published {self.pub.count} commands")

    def _now_ns(self) -> int:
        """The box's clock: wall (steady) time in lockstep (its waits are wall time); the
        stamps' system time in real time (the age of a state)."""
        return time.monotonic_ns() if self.lockstep else self.get_clock().now().nanoseconds

    def _on_state(self, data: bytes) -> None:
        self._received_at = time.perf_counter()
        try:
            stamp, q, qd = self.codec.decode_state(data)
        except InvalidCommandError as err:  # malformed bytes, names, lengths, non-finite values
            self._rejected("joint state", str(err))
            return
        now = self._now_ns()
        if not self.lockstep:
            self.state_delay_stats.add((now - stamp) * 1e-9)
        command = self.box.on_state(stamp, q, qd, now)
        if command is not None:
            self._publish([command])

    def _on_goal(self, msg: JointTrajectory) -> None:
        try:
            goal = goal_from_message(msg, self.limits, held=self.box.held_position if self.allow_partial else None)
        except InvalidGoalError as err:
            self._rejected("goal", str(err))
            return
        self.actions.on_topic_goal()
        commands = self.box.on_goal(goal, self._now_ns())
        if commands:
            self._received_at = time.perf_counter()
            self._publish(commands)

    def _publish_released(self, commands: list[Command]) -> None:
        """Send the commands of states an action's goal (or hold) released."""
        self._received_at = time.perf_counter()
        self._publish(commands)

    def _tick(self) -> None:
        if self.box.waiting:
            self._publish(self.box.tick(self._now_ns()))

    def _rejected(self, what: str, reason: str) -> None:
        self.box.reject_input(what, reason)
        self._report()

    def _publish(self, commands: list[Command]) -> None:
        for command in commands:
            try:
                data: bytes | JointState = self.codec.encode_effort(command.stamp_ns, command.torque_nm)
            except ValueError:  # a non-finite torque: sent as it is, for the hardware to refuse and count
                data = effort_command_message(command.stamp_ns, command.torque_nm, out=self._command_msg)
            self.pub.publish(data)
        if commands:
            self.answer_stats.add(time.perf_counter() - self._received_at)
            self.box.update()  # the adaptation, after the command is out
        self._report()

    def _report(self) -> None:
        if self.box.events and report_events(self, self.box.take_events(), self._warned):
            self._publish_diagnostics()

    def _periodic_diagnostics(self) -> None:
        self._warned.clear()
        self._publish_diagnostics()

    def _publish_diagnostics(self, final: bool = False) -> None:
        box = self.box
        holding = bool(box.hold_reason)
        if holding or box.waiting:
            level = WARN
            message = f"holding: {box.hold_reason}" if holding else f"waiting for a reference ({box.waiting} states)"
        else:
            level, message = OK, "tracking"
        values = {"law": self.law_name, "holding": holding, "hold_reason": box.hold_reason, **box.counts,
                  **self.actions.counts, "action_goal_active": self.actions.active is not None,
                  "arm_stop": box.arm_stop, "last_goal_end": box.last_goal_end,
                  "last_issue": box.last_issue, "pending_states": box.waiting, "goals_held": len(box.buffer),
                  "goal_start_ns": _or_minus_one(box.buffer.newest_start_ns),
                  "goal_end_ns": _or_minus_one(box.buffer.newest_end_ns),
                  "state_stamp_ns": _or_minus_one(box.now_ns)}
        timing = timing_values({"answer": self.answer_stats} if self.lockstep else
                               {"answer": self.answer_stats, "state_delay": self.state_delay_stats})
        self.pub_diag.publish(diagnostic_array(self.get_clock().now().to_msg(), [
            Status("smfc_controller: law", "smfc_controller", level, message, values),
            Status("smfc_controller: timing", "smfc_controller", OK, "statistics in microseconds", timing),
            connection_status("smfc_controller", [self.pub], [self.sub_state, self.sub_reference], final),
        ]))


def _or_minus_one(stamp_ns: int | None) -> int:
    return -1 if stamp_ns is None else stamp_ns


def gain_sources(section: Mapping[str, Any], law: str, realtime: bool) -> str:
    """Where the gains of ``law`` come from in the ``controller`` section (for the log):
    its top-level keys, its ``<law>`` block or the law's defaults, and in real time the
    keys its ``realtime.<law>`` block replaces (:func:`~ur5_smfc.core.control.select_law`)."""
    own = section.get("law", "smfc")
    if law == own:
        source = "controller.*" if set(section) - {"law", REALTIME_KEY, *LAWS} else f"the {law} defaults"
    else:
        source = f"controller.{law}.*" if isinstance(section.get(law), Mapping) else f"the {law} defaults"
    timed = section.get(REALTIME_KEY)
    block = timed.get(law) if realtime and isinstance(timed, Mapping) else None
    if isinstance(block, Mapping) and block:
        source += f", real time: controller.{REALTIME_KEY}.{law}.{{{', '.join(sorted(block))}}}"
    elif realtime:
        source += f" (no controller.{REALTIME_KEY}.{law} block: the same gains as in lockstep)"
    if law != own:
        source += f" (law:={law} overrides controller.law={own})"
    return source


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``smfc_controller``."""
    text = help_text("smfc_controller", SUMMARIES["smfc_controller"], CONTROLLER)
    return run_node(SmfcControllerNode, "smfc_controller", args, text)


if __name__ == "__main__":
    raise SystemExit(main())
