"""Conversions between the stack's standard messages and numpy arrays (no maths here).

Times: a step k of period dt is stamped k * dt exactly, in integer nanoseconds, so the
stamps of every node agree bit for bit. Poses travel as position + unit quaternion
(geometry_msgs/Pose); :func:`ur5_smfc.core.rotations` does the conversions, and the
in-process simulation applies the same round trip (see ``core.simulation``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from ur5_smfc.core.errors import InvalidCommandError
from ur5_smfc.core.joint_reference import InvalidGoalError, TrajectoryGoal, goal_from_points
from ur5_smfc.core.markers import MarkerSpec
from ur5_smfc.core.robot import JOINT_NAMES, N_JOINTS, JointLimits
from ur5_smfc.core.rotations import quaternion_to_matrix
from ur5_smfc.core.trajectory_kernels import pose_quaternion

__all__ = [
    "NS_PER_S",
    "stamp_to_ns",
    "ns_to_stamp",
    "tf_message",
    "joint_state_message",
    "joint_state_arrays",
    "effort_command_message",
    "effort_from_message",
    "pose_message",
    "pose_from_message",
    "path_message",
    "poses_from_path",
    "joint_reference_message",
    "joint_trajectory_message",
    "joint_reference_from_message",
    "joint_reference_points",
    "goal_from_message",
    "marker_array_message",
]

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def _set_stamp(stamp: Time, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(ns, NS_PER_S)


def joint_state_message(
    stamp_ns: int, q: np.ndarray, qd: np.ndarray, effort: np.ndarray, names: Sequence[str] = JOINT_NAMES,
    out: JointState | None = None,
) -> JointState:
    """sensor_msgs/JointState with position [rad], velocity [rad/s], effort [N m]; written
    into ``out`` when given (a publisher's message reused each period: publish serializes it
    at once), whose names must already be ``names``."""
    msg = out if out is not None else JointState(name=list(names))
    _set_stamp(msg.header.stamp, stamp_ns)
    msg.position = q.tolist()
    msg.velocity = qd.tolist()
    msg.effort = effort.tolist()
    return msg


def _ordered(msg_names: Sequence[str], values: Sequence[float], field: str, names: Sequence[str]) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if len(msg_names) == 0:
        if arr.shape != (len(names),):
            raise InvalidCommandError(f"{field} has {arr.size} values, expected {len(names)} (no joint names given)")
        return arr
    if list(msg_names) == list(names):
        if arr.shape != (len(names),):
            raise InvalidCommandError(f"{field} has {arr.size} values for {len(msg_names)} joints")
        return arr
    unknown = sorted(set(msg_names) - set(names))
    if unknown:
        raise InvalidCommandError(f"unknown joint names {unknown}")
    if len(msg_names) != len(set(msg_names)) or len(msg_names) != len(names):
        raise InvalidCommandError(f"joint names {list(msg_names)} must name each of the {len(names)} joints once")
    if arr.shape != (len(msg_names),):
        raise InvalidCommandError(f"{field} has {arr.size} values for {len(msg_names)} joints")
    index = {n: i for i, n in enumerate(msg_names)}
    return arr[[index[n] for n in names]]


def joint_state_arrays(msg: JointState, names: Sequence[str] = JOINT_NAMES) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp [ns], q [rad], qd [rad/s]) of a JointState, reordered to ``names``.

    Raises:
        InvalidCommandError: unknown or missing joint names, or wrong lengths.
    """
    q = _ordered(msg.name, msg.position, "position", names)
    qd = _ordered(msg.name, msg.velocity, "velocity", names)
    return stamp_to_ns(msg.header.stamp), q, qd


def effort_command_message(
    stamp_ns: int, tau: np.ndarray, names: Sequence[str] = JOINT_NAMES, out: JointState | None = None
) -> JointState:
    """The controller's command: a JointState with only the effort field [N m], stamped with
    the stamp of the state it answers (written into ``out`` when given, as above)."""
    msg = out if out is not None else JointState(name=list(names))
    _set_stamp(msg.header.stamp, stamp_ns)
    msg.effort = tau.tolist()
    return msg


def effort_from_message(msg: JointState, names: Sequence[str] = JOINT_NAMES) -> tuple[int, np.ndarray]:
    """(stamp [ns], tau [N m]) of an effort command, reordered to ``names``.

    Raises:
        InvalidCommandError: unknown joint names or a wrong number of values. Finite values
        are not checked here (the plant does it).
    """
    return stamp_to_ns(msg.header.stamp), _ordered(msg.name, msg.effort, "effort", names)


def pose_message(stamp_ns: int, pose: np.ndarray, frame_id: str = "base") -> PoseStamped:
    """geometry_msgs/PoseStamped of a 4x4 pose [m]."""
    msg = PoseStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    quat = np.empty(4)
    pose_quaternion(np.ascontiguousarray(pose, dtype=float), quat)
    w, x, y, z = quat.tolist()
    p = msg.pose.position
    p.x, p.y, p.z = pose[0, 3].item(), pose[1, 3].item(), pose[2, 3].item()
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = w, x, y, z
    return msg


def tf_message(stamp_ns: int, frames: Sequence[tuple[str, str]], poses: np.ndarray) -> Any:
    """tf2_msgs/TFMessage: transform i from ``frames[i]`` = (parent, child) with the 4x4
    pose ``poses[i]`` of the child in the parent [m], stamped ``stamp_ns``."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    out = TFMessage()
    stamp = ns_to_stamp(stamp_ns)
    quat = np.empty(4)
    for (parent, child), pose in zip(frames, poses, strict=True):
        t = TransformStamped()
        t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, child
        pose_quaternion(np.ascontiguousarray(pose, dtype=float), quat)
        r, v = t.transform.rotation, t.transform.translation
        r.w, r.x, r.y, r.z = quat.tolist()
        v.x, v.y, v.z = pose[0, 3].item(), pose[1, 3].item(), pose[2, 3].item()
        out.transforms.append(t)
    return out


def pose_from_message(msg: PoseStamped) -> tuple[int, np.ndarray]:
    """(stamp [ns], 4x4 pose) of a PoseStamped; the quaternion is normalized."""
    o, p = msg.pose.orientation, msg.pose.position
    pose = np.eye(4)
    pose[:3, :3] = quaternion_to_matrix(np.array([o.w, o.x, o.y, o.z]))
    pose[:3, 3] = (p.x, p.y, p.z)
    return stamp_to_ns(msg.header.stamp), pose


def path_message(stamps_ns: Sequence[int], poses: Sequence[np.ndarray], frame_id: str = "base") -> Path:
    """nav_msgs/Path of several reference poses, each PoseStamped with its own stamp."""
    msg = Path()
    msg.header.stamp = ns_to_stamp(stamps_ns[0])
    msg.header.frame_id = frame_id
    msg.poses = [pose_message(t, p, frame_id) for t, p in zip(stamps_ns, poses, strict=True)]
    return msg


def poses_from_path(msg: Path) -> list[tuple[int, np.ndarray]]:
    """[(stamp [ns], 4x4 pose)] of a Path; a pose whose quaternion is not a rotation comes
    back as NaN (the IK then treats it as malformed)."""
    out = []
    for item in msg.poses:
        try:
            out.append(pose_from_message(item))
        except ValueError:
            out.append((stamp_to_ns(item.header.stamp), np.full((4, 4), np.nan)))
    return out


def joint_trajectory_message(
    stamps_ns: Sequence[int], references: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
    names: Sequence[str] = JOINT_NAMES,
) -> JointTrajectory:
    """trajectory_msgs/JointTrajectory of one or more reference instants: header.stamp is the
    first instant, point i holds positions [rad], velocities [rad/s] and accelerations
    [rad/s^2] for header.stamp + time_from_start."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_stamp(stamps_ns[0])
    msg.joint_names = list(names)
    for stamp, (q, qd, qdd) in zip(stamps_ns, references, strict=True):
        point = JointTrajectoryPoint()
        point.positions = q.tolist()
        point.velocities = qd.tolist()
        point.accelerations = qdd.tolist()
        offset = int(stamp) - int(stamps_ns[0])
        point.time_from_start = Duration(sec=offset // NS_PER_S, nanosec=offset % NS_PER_S)
        msg.points.append(point)
    return msg


def joint_reference_message(
    stamp_ns: int, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, names: Sequence[str] = JOINT_NAMES
) -> JointTrajectory:
    """A one-point :func:`joint_trajectory_message` for the instant ``stamp_ns``."""
    return joint_trajectory_message([stamp_ns], [(q, qd, qdd)], names)


def joint_reference_points(
    msg: JointTrajectory, names: Sequence[str] = JOINT_NAMES
) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
    """[(stamp [ns], q_d, qd_d, qdd_d)] of every point (stamp = header + time_from_start);
    missing velocities or accelerations are zero.

    Raises:
        InvalidCommandError: no point, or names/lengths that do not match.
    """
    if len(msg.points) == 0:
        raise InvalidCommandError("joint reference holds no point")
    base = stamp_to_ns(msg.header.stamp)
    zeros = [0.0] * N_JOINTS
    out = []
    for point in msg.points:
        q = _ordered(msg.joint_names, point.positions, "positions", names)
        qd = _ordered(msg.joint_names, point.velocities if len(point.velocities) else zeros, "velocities", names)
        qdd = _ordered(msg.joint_names, point.accelerations if len(point.accelerations) else zeros, "accelerations", names)
        offset = int(point.time_from_start.sec) * NS_PER_S + int(point.time_from_start.nanosec)
        out.append((base + offset, q, qd, qdd))
    return out


def joint_reference_from_message(
    msg: JointTrajectory, names: Sequence[str] = JOINT_NAMES
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """(stamp [ns], q_d, qd_d, qdd_d) of a one-point JointTrajectory.

    Raises:
        InvalidCommandError: not exactly one point, or names/lengths that do not match.
    """
    if len(msg.points) != 1:
        raise InvalidCommandError(f"joint reference must hold exactly one point, got {len(msg.points)}")
    return joint_reference_points(msg, names)[0]


def goal_from_message(
    msg: JointTrajectory, limits: JointLimits | None = None, names: Sequence[str] = JOINT_NAMES,
    held: Callable[[int], np.ndarray] | None = None,
) -> TrajectoryGoal:
    """The :class:`~ur5_smfc.core.joint_reference.TrajectoryGoal` of a JointTrajectory:
    joints matched by name in any order, start = header.stamp (0: now), points at
    start + time_from_start.

    ``held`` (joint_trajectory_controller's ``allow_partial_joints_goal``): a goal may name
    some of the joints, each once; the others hold ``held(stamp)`` [rad] (the controller's
    reference at the goal's start, :meth:`~ur5_smfc.core.joint_controller.JointController.held_position`)
    at rest, at every point. None: every joint must be named.

    Raises:
        InvalidGoalError: no names (joint_trajectory_controller refuses them too), unknown,
            missing (without ``held``) or duplicate names, wrong lengths, times not
            increasing, NaN, positions beyond ``limits``.
    """
    given = list(msg.joint_names)
    if len(given) == 0:
        raise InvalidGoalError(f"joint_names is empty: name each of the {len(names)} joints")
    fill: np.ndarray | None = None
    if given != list(names):
        unknown = sorted(set(given) - set(names))
        if unknown:
            raise InvalidGoalError(f"unknown joint names {unknown}")
        if len(given) != len(set(given)) or (len(given) != len(names) and held is None):
            raise InvalidGoalError(f"joint names {given} must name each of the {len(names)} joints once")
        order: list[int] | None = [given.index(n) if n in given else -1 for n in names]
        if len(given) != len(names):
            assert held is not None
            fill = np.asarray(held(stamp_to_ns(msg.header.stamp)), dtype=float)
    else:
        order = None
    width = len(given)
    rows: tuple[list, list, list] = ([], [], [])
    offsets = []
    for i, point in enumerate(msg.points):
        for field, values in zip(("positions", "velocities", "accelerations"), rows):
            data = getattr(point, field)
            if len(data) == 0:
                continue
            if len(data) != width:
                raise InvalidGoalError(f"point {i}: {field} has {len(data)} values for {width} joints")
            if order is None:
                values.append(data)
            else:
                other = fill if field == "positions" and fill is not None else np.zeros(len(names))
                values.append([data[j] if j >= 0 else float(other[k]) for k, j in enumerate(order)])
        offsets.append(int(point.time_from_start.sec) * NS_PER_S + int(point.time_from_start.nanosec))
    n = len(offsets)
    for field, values in zip(("positions", "velocities", "accelerations"), rows):
        if values and len(values) != n:
            raise InvalidGoalError(f"{field} given for {len(values)} of the {n} points (all or none)")
    return goal_from_points(stamp_to_ns(msg.header.stamp), offsets, rows[0], rows[1] or None, rows[2] or None, limits)


def marker_array_message(specs: Sequence[MarkerSpec]) -> MarkerArray:
    """visualization_msgs/MarkerArray of marker specs (ADD, id 0, never expiring)."""
    from geometry_msgs.msg import Point

    out = MarkerArray()
    for spec in specs:
        m = Marker()
        m.header.stamp = ns_to_stamp(spec.stamp_ns)
        m.header.frame_id = spec.frame_id
        m.ns, m.id, m.type, m.action = spec.ns, 0, spec.kind, Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = float(spec.scale_m)
        m.color.r, m.color.g, m.color.b, m.color.a = (float(c) for c in spec.colour)
        if spec.kind == Marker.SPHERE:
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in spec.points[-1])
        else:
            m.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in spec.points.tolist()]
        out.markers.append(m)
    return out
