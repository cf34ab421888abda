"""Every node's settings, one table a node (:class:`Param`): what the nodes declare
(``nodes.parameters``), what ``--help`` prints (:func:`help_text`, :data:`SUMMARIES`), and the
names a parameter file may use anywhere in the stack (:data:`STACK_NAMES`). The experiment
sections each node reads are :data:`ur5_smfc.core.sections.NODE_SECTIONS`. Plain data: this
module loads no rclpy, so ``--help`` answers at once (``nodes.executables``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.sections import NODE_SECTIONS

__all__ = [
    "Param", "help_text", "LAWS", "HARDWARE", "CONTROLLER", "EKF_IK", "TRAJECTORY_PUBLISHER", "BAG_RECORDER",
    "RECORDED_TOPICS", "ROBOT_DESCRIPTION_SOURCES", "COMPRESSIONS", "SUMMARIES", "TABLES", "STACK_NAMES",
]

_TYPE_WORDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string", list: "a list"}


@dataclass(frozen=True)
class Param:
    """One node setting.

    Attributes:
        name: parameter name.
        default: default value; its type is the parameter's type.
        description: what it does, with its unit.
        low, high: range of a number (inclusive).
        choices: accepted strings (besides the default).
    """

    name: str
    default: bool | int | float | str | list[Any]
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()

    @property
    def allowed(self) -> str:
        """What is accepted, for people."""
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.low is not None and self.high is not None:
            return f"a value in [{self.low}, {self.high}]"
        return _TYPE_WORDS.get(type(self.default), f"a {type(self.default).__name__}")

    def check(self, value: Any) -> Any:
        """``value`` of the right type and within range or choices, or ConfigurationError."""
        if isinstance(self.default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(self.default, list) and isinstance(value, (list, tuple)):
            return list(value)
        if type(value) is not type(self.default):
            raise ConfigurationError(self.name, value, _TYPE_WORDS.get(type(self.default), type(self.default).__name__))
        if self.choices and value not in self.choices and value != self.default:
            raise ConfigurationError(self.name, value, self.allowed)
        if self.low is not None and self.high is not None and not isinstance(value, (bool, str)):
            if not self.low <= value <= self.high:
                raise ConfigurationError(self.name, value, self.allowed)
        return value



#: Control laws of the controller node.
LAWS = ("smfc", "smc", "pd")

_Q_HOME = [0.0, -1.5707963267948966, 0.0, -1.5707963267948966, 0.0, 0.0]  # core.ik.Q_HOME_RAD

#: ur5_hardware (sections robot.*, plant.*).
HARDWARE = (
    Param("use_sim_time", False, "lockstep (true: the hardware owns time, publishes /clock) or real time (false)"),
    Param("dt_s", 0.001, "control period [s]", 1e-4, 0.01),
    Param("initial_positions", _Q_HOME, "joint positions at start [rad], 6 in joint order"),
    Param("command_timeout_s", 0.04, "no valid command for this long: protective stop [s]", 1e-3, 10.0),
    Param("lockstep_wait_s", 2.0, "lockstep: wall time to wait for a command before holding it [s]", 1e-3, 60.0),
    Param("realtime_start_lead_s", 0.2, "real time: state 0 goes out this long before the periods [s]", 0.0, 10.0),
    Param("max_steps", 0, "steps after which time stops (0: never)", 0, 10**9),
    Param("effort_mode", "full", "full: the command is the joint torque; gravity_compensated: the arm adds its "
          "own G(q), as UR's direct torque control", choices=("full", "gravity_compensated")),
    Param("clock_period_steps", 10, "lockstep: /clock every this many steps", 1, 1000),
    Param("autostart", True, "start once a controller is connected (false: wait for ~/start)"),
    Param("publish_tcp_pose", True, "publish the FK of the measured joints"),
    Param("tcp_batch_size", 10, "FK poses a message (1: PoseStamped on tcp_pose; more: nav_msgs/Path on "
          "tcp_path)", 1, 1000),
    Param("diagnostics_period_s", 1.0, "wall period of /diagnostics [s]", 0.01, 60.0),
    Param("tf_rate_hz", 0.0, "publish /tf (the measured joints, as robot_state_publisher does) this often, on the "
          "wall clock, and /tf_static once, for a live viewer [Hz] (0: off)", 0.0, 1000.0),
)

#: smfc_controller (sections robot.*, uncertainty.*, controller.*).
CONTROLLER = (
    Param("use_sim_time", False, "lockstep (true) or real time (false), as the hardware"),
    Param("dt_s", 0.001, "control period [s]", 1e-4, 0.01),
    Param("law", "", "control law, overriding controller.law ('': controller.law, smfc by default)", choices=LAWS),
    Param("max_state_age_s", 0.02, "real time: an older state gets the safe hold G_n(q) - d qd [s]", 1e-4, 10.0),
    Param("hold_damping_nm_s_rad", 5.0, "damping d of the safe hold [N m s/rad]", 0.0, 1000.0),
    Param("reference_timeout_s", 1.0, "lockstep: a state waits this long for its reference, then the last point "
          "is held [s]", 1e-3, 60.0),
    Param("diagnostics_period_s", 1.0, "wall period of /diagnostics [s]", 0.01, 60.0),
    # the FollowJointTrajectory action (docs/controller.md): joint_trajectory_controller's parameters
    Param("action_monitor_rate_hz", 20.0, "FollowJointTrajectory feedback per second of the arm's time (JTC's "
          "action_monitor_rate) [Hz]", 0.1, 1000.0),
    Param("state_publish_rate_hz", 50.0, "~/controller_state messages per second of the arm's time [Hz]",
          0.1, 1000.0),
    Param("path_tolerance_rad", [0.0] * 6, "default path tolerance of each joint's position while a goal runs "
          "(JTC's constraints.<joint>.trajectory; 0: not checked) [rad], 6 in joint order"),
    Param("goal_tolerance_rad", [0.0] * 6, "default goal tolerance of each joint's position (JTC's "
          "constraints.<joint>.goal; 0: not checked) [rad], 6 in joint order"),
    # JTC's default is 0.01; the SMFC holding a point chatters up to 0.016 rad/s in lockstep (docs/controller.md)
    Param("stopped_velocity_tolerance_rad_s", 0.05, "default goal tolerance of every joint's velocity (JTC's "
          "constraints.stopped_velocity_tolerance; 0: not checked) [rad/s]", 0.0, 100.0),
    Param("goal_time_tolerance_s", 0.0, "default time after a goal's last point within which its goal tolerance "
          "must be met (JTC's constraints.goal_time; 0: no limit) [s]", 0.0, 3600.0),
    Param("allow_nonzero_velocity_at_trajectory_end", False, "accept action goals whose last point moves (JTC's "
          "parameter of that name)"),
    Param("allow_partial_joints_goal", False, "accept goals (joint_reference and the action) naming some of the "
          "joints; the others hold their current reference at rest (JTC's parameter of that name)"),
)

#: ekf_ik (sections robot.*, ik.*).
EKF_IK = (
    Param("use_sim_time", False, "lockstep (true) or real time (false), as the hardware"),
    Param("dt_s", 0.001, "control period [s]: the spacing of the poses it differentiates", 1e-4, 0.01),
    Param("diagnostics_period_s", 1.0, "wall period of /diagnostics [s]", 0.01, 60.0),
)

#: trajectory_publisher (section trajectory.*).
TRAJECTORY_PUBLISHER = (
    Param("use_sim_time", False, "lockstep (true: follows /clock) or real time (false: the wall clock)"),
    Param("dt_s", 0.001, "control period [s]: poses stamped k dt", 1e-4, 0.01),
    Param("lead_steps", 50, "poses published ahead of the arm's time (>= batch_size)", 1, 100000),
    Param("frame_id", "base", "frame of the poses (the DH base frame)"),
    Param("batch_size", 10, "poses a message (1: PoseStamped on cartesian_reference; more: nav_msgs/Path on "
          "cartesian_path)", 1, 1000),
    Param("diagnostics_period_s", 1.0, "wall period of /diagnostics [s]", 0.01, 60.0),
)

#: Every topic of the stack (see docs DESIGN.md), as ``name:package/msg/Type``: what
#: bag_recorder records by default.
RECORDED_TOPICS: tuple[str, ...] = (
    "/clock:rosgraph_msgs/msg/Clock",
    "/joint_states:sensor_msgs/msg/JointState",
    "/effort_command:sensor_msgs/msg/JointState",
    "/forward_effort_controller/commands:std_msgs/msg/Float64MultiArray",
    "/cartesian_reference:geometry_msgs/msg/PoseStamped",
    "/cartesian_path:nav_msgs/msg/Path",
    "/joint_reference:trajectory_msgs/msg/JointTrajectory",
    "/tcp_pose:geometry_msgs/msg/PoseStamped",
    "/tcp_path:nav_msgs/msg/Path",
    "/diagnostics:diagnostic_msgs/msg/DiagnosticArray",
)

#: ``robot_description_source`` of bag_recorder: write the URDF of the ``robot.*`` parameters
#: at the start, record the published ``/robot_description`` (transient local), or neither.
ROBOT_DESCRIPTION_SOURCES = ("parameters", "topic", "none")

#: MCAP chunk compressions of bag_recorder.
COMPRESSIONS = ("none", "lz4", "zstd")

#: bag_recorder (section robot.*); chunk_size_bytes defaults to ur5_smfc.bag.writer's
#: DEFAULT_CHUNK_SIZE_BYTES (a test keeps them equal; the writer is not loaded for --help).
BAG_RECORDER = (
    Param("use_sim_time", False, "receive times from /clock (lockstep) or from the wall clock"),
    Param("bag_path", "", "bag directory to create (empty: rosbag2_<date-time> here)"),
    Param("topics", list(RECORDED_TOPICS), "topics to record, 'name:package/msg/Type'"),
    Param("best_effort_topics", ["/clock"], "topics subscribed best effort"),
    Param("transient_local_topics", ["/robot_description", "/tf_static"],
          "topics subscribed transient local (latched: their last message is received on joining)"),
    Param("chunk_size_bytes", 64 * 1024, "MCAP chunk size [bytes]; at most one chunk is lost on SIGKILL",
          1024, 64 * 2**20),
    Param("compression", "none", "MCAP chunk compression", choices=COMPRESSIONS),
    Param("flush_period_s", 0.5, "longest time [s] a message waits in memory before its chunk is written", 0.01, 60.0),
    Param("drain_timeout_s", 2.0, "longest time [s] spent taking pending messages after SIGINT/SIGTERM", 0.0, 60.0),
    Param("drain_quiet_s", 0.2, "the drain ends once no message came for this long [s]", 0.01, 10.0),
    Param("robot_description_source", "parameters",
          "/robot_description: the URDF of the robot.* parameters, the recorded topic, or none",
          choices=ROBOT_DESCRIPTION_SOURCES),
    Param("visualization", True, "derive /tf, /tf_static and /tcp_markers from the bag when it is finalized"),
    Param("diagnostics_period_s", 1.0, "wall period of its /diagnostics (messages recorded and lost per topic) [s]",
          0.01, 60.0),
)

#: node name -> its table.
TABLES: dict[str, tuple[Param, ...]] = {
    "ur5_hardware": HARDWARE,
    "smfc_controller": CONTROLLER,
    "ekf_ik": EKF_IK,
    "trajectory_publisher": TRAJECTORY_PUBLISHER,
    "bag_recorder": BAG_RECORDER,
}

#: node name -> what it does, the first line of its ``--help``.
SUMMARIES: dict[str, str] = {
    "ur5_hardware": "the simulated UR5 arm (joint_states out, effort commands in, 1 kHz)",
    "smfc_controller": "the joint-space control law (SMFC, SMC or PD) at the control rate",
    "ekf_ik": "EKF inverse kinematics as a stream: Cartesian reference in, joint reference out",
    "trajectory_publisher": "the Cartesian reference poses, stamped on the arm's time",
    "bag_recorder": "record the stack's topics into a rosbag2 MCAP bag, with what a viewer needs (docs/urdf.md)",
}

#: Every setting name of the stack's nodes (a shared ``/**`` entry of a parameter file may
#: hold any of them).
STACK_NAMES: frozenset[str] = frozenset(p.name for table in TABLES.values() for p in table)


def help_text(node_name: str, summary: str, table: Sequence[Param]) -> str:
    """``--help`` of a node executable: what it does, its parameters and its sections."""
    lines = [f"{node_name}: {summary}", "",
             f"usage: ros2 run ur5_smfc {node_name} [--ros-args --params-file FILE -p NAME:=VALUE ...]", "",
             "parameters (read at start-up; name, type, default, accepted, description):"]
    for p in table:
        lines.append(f"  {p.name:<24} {type(p.default).__name__:<6} {p.default!r:<14} {p.allowed}")
        lines.append(f"  {'':<24} {p.description}")
    sections = NODE_SECTIONS.get(node_name, ())
    if sections:
        lines += ["", "experiment sections, as nested parameters (e.g. robot.parameter_set:=ur5_cb3; "
                  "keys and ranges in docs/experiments.md): " + ", ".join(f"{s}.*" for s in sections)]
    return "\n".join(lines)
