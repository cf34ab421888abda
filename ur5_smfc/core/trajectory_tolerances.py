"""FollowJointTrajectory's rules as joint_trajectory_controller (ros2_controllers, Jazzy) has
them: goal checks with their error codes, tolerances, and the outcome of a goal; time is
passed in (state stamps [ns]), no message types.

- :class:`ErrorCode`: control_msgs' ``FollowJointTrajectory.Result`` codes.
  :class:`RefusedGoalError` carries one with its reason; :func:`check_joint_names`,
  :func:`check_no_multi_dof`, :func:`check_not_in_the_past`, :func:`check_end_velocity`
  raise it (the rest of a goal's checks are ``joint_reference.goal_from_points``'s, code
  INVALID_GOAL).
- :class:`StateTolerance`, :class:`SegmentTolerances`: per joint bounds on the error
  (reference - measured) of position, velocity and acceleration, 0 meaning "not checked";
  :func:`goal_tolerances` merges a goal's ``path_tolerance``, ``goal_tolerance`` and
  ``goal_time_tolerance`` into the defaults as JTC does (a value > 0 replaces the default,
  0 keeps it, -1 lifts it; anything else, or a joint the arm does not have, and the goal
  runs on the defaults, with a warning).
- :class:`GoalMonitor`: one goal from its start to its outcome, fed every answered state:
  before the last point's time every state must be within the path tolerance (else
  PATH_TOLERANCE_VIOLATED); from that time on the goal succeeds on the first state within
  the goal tolerance, and aborts as GOAL_TOLERANCE_VIOLATED once ``goal_time_s`` has passed
  without one (``goal_time_s`` = 0: it waits for ever, as JTC does). A protective stop of
  the arm aborts it at once (:meth:`GoalMonitor.protective_stop`).

See ``docs/controller.md``, "The FollowJointTrajectory action".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal, NamedTuple

import numpy as np

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.joint_reference import InvalidGoalError, JointReference, TrajectoryGoal
from ur5_smfc.core.robot import JOINT_NAMES, N_JOINTS

__all__ = [
    "ErrorCode",
    "RefusedGoalError",
    "check_joint_names",
    "check_no_multi_dof",
    "check_not_in_the_past",
    "check_end_velocity",
    "StateTolerance",
    "SegmentTolerances",
    "ToleranceEntry",
    "default_tolerances",
    "resolve_tolerance",
    "goal_tolerances",
    "tolerance_violations",
    "Outcome",
    "Sample",
    "GoalMonitor",
    "SUCCESS_TEXT",
    "PREEMPTED_TEXT",
]

SUCCESS_TEXT = "Goal successfully reached!"  # JTC's words
PREEMPTED_TEXT = "Current goal preempted by new incoming action."  # JTC's words
_ERASE = -1.0
_ERASE_EPS = float(np.finfo(np.float32).eps)  # JTC compares -1 to float precision


class ErrorCode(IntEnum):
    """``control_msgs/action/FollowJointTrajectory`` result codes."""

    SUCCESSFUL = 0
    INVALID_GOAL = -1
    INVALID_JOINTS = -2
    OLD_HEADER_TIMESTAMP = -3
    PATH_TOLERANCE_VIOLATED = -4
    GOAL_TOLERANCE_VIOLATED = -5


class RefusedGoalError(InvalidGoalError):
    """A goal is refused with ``code`` (:class:`ErrorCode`); the message says why."""

    def __init__(self, code: ErrorCode, reason: str) -> None:
        self.code = ErrorCode(code)
        self.reason = reason
        super().__init__(reason)


def check_joint_names(names: Sequence[str], expected: Sequence[str] = JOINT_NAMES, allow_partial: bool = False) -> None:
    """Names in any order, each of ``expected`` once (JTC without partial goals); with
    ``allow_partial`` (JTC's ``allow_partial_joints_goal``) some of them, each once.

    Raises:
        RefusedGoalError: INVALID_JOINTS: no names, unknown, missing (unless allowed) or
            repeated ones.
    """
    names = list(names)
    if not names:
        raise RefusedGoalError(ErrorCode.INVALID_JOINTS,
                               f"joint_names is empty: name each of the {len(expected)} joints")
    unknown = sorted(set(names) - set(expected))
    if unknown:
        raise RefusedGoalError(ErrorCode.INVALID_JOINTS, f"unknown joint names {unknown}: the arm has "
                                                         f"{list(expected)}")
    if allow_partial and len(names) == len(set(names)):
        return
    if len(names) != len(set(names)) or len(names) != len(expected):
        missing = [n for n in expected if n not in names]
        raise RefusedGoalError(ErrorCode.INVALID_JOINTS, f"joint names {names} must name each of the "
                                                         f"{len(expected)} joints once (missing {missing})")


def check_no_multi_dof(names: Sequence[str]) -> None:
    """The arm has no planar or floating joint.

    Raises:
        RefusedGoalError: INVALID_JOINTS when ``multi_dof_trajectory`` names a joint.
    """
    if len(names):
        raise RefusedGoalError(ErrorCode.INVALID_JOINTS, f"multi_dof_trajectory names {list(names)}: "
                                                         "the arm has no multi-DOF joint")


def check_not_in_the_past(stamp_ns: int, goal: TrajectoryGoal, now_ns: int | None) -> None:
    """A goal stamped (``stamp_ns`` != 0) must not end before ``now_ns`` (the controller's
    newest state; None: no state yet, nothing is in the past).

    Raises:
        RefusedGoalError: OLD_HEADER_TIMESTAMP.
    """
    if stamp_ns != 0 and now_ns is not None and goal.end_ns < now_ns:
        raise RefusedGoalError(ErrorCode.OLD_HEADER_TIMESTAMP,
                               f"the goal stamped {stamp_ns * 1e-9:.3f} s ends at {goal.end_ns * 1e-9:.3f} s, "
                               f"before the arm's time {now_ns * 1e-9:.3f} s")


def check_end_velocity(goal: TrajectoryGoal, allow_nonzero: bool) -> None:
    """The last point at rest (JTC's ``allow_nonzero_velocity_at_trajectory_end`` false).

    Raises:
        RefusedGoalError: INVALID_GOAL, naming the first moving joint.
    """
    if allow_nonzero:
        return
    moving = np.flatnonzero(np.abs(goal.qd[-1]) > _ERASE_EPS)
    if moving.size:
        j = int(moving[0])
        raise RefusedGoalError(ErrorCode.INVALID_GOAL, f"velocity of the last point of joint {JOINT_NAMES[j]} is not "
                                                       f"zero ({goal.qd[-1, j]:g} rad/s)")


def _six(values: Sequence[float] | np.ndarray, what: str) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(-1)
    if arr.shape != (N_JOINTS,) or not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise ConfigurationError(what, list(np.ravel(values)), f"{N_JOINTS} finite values >= 0 (0: not checked)")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class StateTolerance:
    """Bounds on |reference - measured| per joint, in joint order; 0: not checked.

    Attributes:
        position_rad, velocity_rad_s, acceleration_rad_s2: (6,) arrays.
    """

    position_rad: np.ndarray
    velocity_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray

    def __post_init__(self) -> None:
        for key in ("position_rad", "velocity_rad_s", "acceleration_rad_s2"):
            object.__setattr__(self, key, _six(getattr(self, key), key))


@dataclass(frozen=True, eq=False)
class SegmentTolerances:
    """The tolerances of a goal.

    Attributes:
        path: while the trajectory runs (before its last point's time).
        goal: on the last point.
        goal_time_s: how long after the last point's time the goal tolerance may be met [s]
            (0: no limit).
    """

    path: StateTolerance
    goal: StateTolerance
    goal_time_s: float

    def __post_init__(self) -> None:
        t = self.goal_time_s
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not (np.isfinite(t) and t >= 0.0):
            raise ConfigurationError("goal_time_s", t, "a finite number >= 0 (0: no limit)")


class ToleranceEntry(NamedTuple):
    """One ``control_msgs/JointTolerance``: joint name, position [rad], velocity [rad/s],
    acceleration [rad/s^2] (0: the default, -1: not checked)."""

    name: str
    position: float
    velocity: float
    acceleration: float


def default_tolerances(
    path_position_rad: Sequence[float], goal_position_rad: Sequence[float], stopped_velocity_rad_s: float,
    goal_time_s: float,
) -> SegmentTolerances:
    """JTC's defaults from its ``constraints`` parameters: per joint ``trajectory`` (path
    position) and ``goal`` (goal position), ``stopped_velocity_tolerance`` (goal velocity of
    every joint) and ``goal_time``."""
    zero = np.zeros(N_JOINTS)
    path = _six(path_position_rad, "path_tolerance_rad")
    goal = _six(goal_position_rad, "goal_tolerance_rad")
    stopped = _six(np.full(N_JOINTS, float(stopped_velocity_rad_s)), "stopped_velocity_tolerance_rad_s")
    if isinstance(goal_time_s, bool) or not isinstance(goal_time_s, (int, float)) or not goal_time_s >= 0.0:
        raise ConfigurationError("goal_time_tolerance_s", goal_time_s, "a number >= 0 (0: no limit)")
    return SegmentTolerances(StateTolerance(path, zero, zero), StateTolerance(goal, stopped, zero), float(goal_time_s))


def resolve_tolerance(default: float, given: float) -> float:
    """A goal's tolerance against the default: > 0 replaces it, 0 keeps it, -1 lifts it (0).

    Raises:
        ValueError: any other negative value (or NaN).
    """
    given = float(given)
    if given > 0.0:
        return given
    if abs(given - _ERASE) < _ERASE_EPS:
        return 0.0
    if given == 0.0:
        return float(default)
    raise ValueError(f"illegal tolerance {given!r} (> 0, 0 for the default, or -1 for none)")


def _merged(default: StateTolerance, entries: Sequence[ToleranceEntry], names: Sequence[str],
            what: str) -> StateTolerance:
    arrays = [default.position_rad.copy(), default.velocity_rad_s.copy(), default.acceleration_rad_s2.copy()]
    for entry in entries:
        if entry.name not in names:
            raise ValueError(f"joint {entry.name!r} of {what} is not a joint of the arm")
        j = list(names).index(entry.name)
        for arr, given, field in zip(arrays, entry[1:], ("position", "velocity", "acceleration"), strict=True):
            try:
                arr[j] = resolve_tolerance(arr[j], given)
            except ValueError as exc:
                raise ValueError(f"{what} of joint {entry.name}: {field}: {exc}") from exc
    return StateTolerance(*arrays)


def goal_tolerances(
    defaults: SegmentTolerances, path: Sequence[ToleranceEntry], goal: Sequence[ToleranceEntry],
    goal_time_s: float, names: Sequence[str] = JOINT_NAMES,
) -> tuple[SegmentTolerances, str]:
    """The tolerances of a goal (module docstring) and a warning ("" when none): with an
    illegal value or an unknown joint, JTC runs the goal on the defaults and says so."""
    try:
        goal_time = resolve_tolerance(defaults.goal_time_s, goal_time_s)
    except ValueError as exc:
        return defaults, f"goal_time_tolerance: {exc}: the default tolerances apply"
    try:
        return SegmentTolerances(_merged(defaults.path, path, names, "path_tolerance"),
                                 _merged(defaults.goal, goal, names, "goal_tolerance"), goal_time), ""
    except ValueError as exc:
        return defaults, f"{exc}: the default tolerances apply"


def tolerance_violations(
    error_q: np.ndarray, error_qd: np.ndarray, tol: StateTolerance, names: Sequence[str] = JOINT_NAMES,
    error_qdd: np.ndarray | None = None,
) -> list[str]:
    """What breaks ``tol`` ("elbow_joint position error 0.0612 beyond 0.05"), one entry per
    joint and quantity; empty when within (an unchecked bound, 0, never breaks; without a
    measured acceleration, ``error_qdd`` None, the acceleration is not checked, as JTC)."""
    out = []
    rows: list[tuple[str, np.ndarray, np.ndarray]] = [("position", error_q, tol.position_rad),
                                                      ("velocity", error_qd, tol.velocity_rad_s)]
    if error_qdd is not None:
        rows.append(("acceleration", error_qdd, tol.acceleration_rad_s2))
    for what, err, bound in rows:
        for j in np.flatnonzero((bound > 0.0) & (np.abs(err) > bound)):
            out.append(f"{names[j]} {what} error {err[j]:.4g} beyond {bound[j]:g}")
    return out


class Outcome(NamedTuple):
    """How a goal ended: ``status`` (succeeded, aborted or canceled, the action's terminal
    states), its ``error_code`` (:class:`ErrorCode`) and ``error_string``."""

    status: Literal["succeeded", "aborted", "canceled"]
    error_code: ErrorCode
    error_string: str


class Sample(NamedTuple):
    """One answered state of a goal, for feedback: its stamp [ns], the reference (desired),
    the measurement (q [rad], qd [rad/s]) and the error reference - measurement."""

    stamp_ns: int
    desired: JointReference
    q: np.ndarray
    qd: np.ndarray
    error_q: np.ndarray
    error_qd: np.ndarray


class GoalMonitor:
    """One goal's tolerances from its start to its outcome (module docstring). Not thread-safe.

    Args:
        start_ns: the goal's start (its stamp, or the instant a goal stamped 0 took over) [ns].
        end_ns: its last point's time [ns].
        tolerances: :func:`goal_tolerances`.
        names: joint names, for the messages.
    """

    def __init__(self, start_ns: int, end_ns: int, tolerances: SegmentTolerances,
                 names: Sequence[str] = JOINT_NAMES) -> None:
        if end_ns < start_ns:
            raise InvalidGoalError(f"a goal ends ({end_ns} ns) before it starts ({start_ns} ns)")
        self.start_ns, self.end_ns, self.tolerances, self.names = int(start_ns), int(end_ns), tolerances, tuple(names)
        self.latest: Sample | None = None  # the newest state of the goal
        self.outcome: Outcome | None = None
        self.samples = 0

    def observe(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray, reference: JointReference) -> Outcome | None:
        """An answered state (q [rad], qd [rad/s]) and the reference it tracked; returns the
        goal's outcome once it has one (then always that one). States before the goal's
        start are not the goal's and are ignored."""
        if self.outcome is not None or stamp_ns < self.start_ns:
            return self.outcome
        error_q = np.asarray(reference.q) - q
        error_qd = np.asarray(reference.qd) - qd
        self.latest = Sample(stamp_ns, reference, q, qd, error_q, error_qd)
        first = self.samples == 0
        self.samples += 1
        t_s = (stamp_ns - self.start_ns) * 1e-9
        if stamp_ns < self.end_ns or first:
            broken = tolerance_violations(error_q, error_qd, self.tolerances.path, self.names)
            if broken:
                self.outcome = Outcome("aborted", ErrorCode.PATH_TOLERANCE_VIOLATED,
                                       f"Aborted due to path tolerance violation at {t_s:.3f} s of the goal: "
                                       + "; ".join(broken))
                return self.outcome
        if stamp_ns < self.end_ns:
            return None
        outside = tolerance_violations(error_q, error_qd, self.tolerances.goal, self.names)
        if not outside:
            self.outcome = Outcome("succeeded", ErrorCode.SUCCESSFUL, SUCCESS_TEXT)
            return self.outcome
        late_s = (stamp_ns - self.end_ns) * 1e-9
        if self.tolerances.goal_time_s > 0.0 and late_s > self.tolerances.goal_time_s:
            self.outcome = Outcome("aborted", ErrorCode.GOAL_TOLERANCE_VIOLATED,
                                   f"Aborted due to goal_time_tolerance exceeding by {late_s:.3f} s "
                                   f"(goal_time_tolerance {self.tolerances.goal_time_s:g} s): " + "; ".join(outside))
        return self.outcome

    def protective_stop(self, reason: str) -> Outcome:
        """The arm stopped (a protective stop: brakes on): it can no longer follow the path;
        the goal aborts as PATH_TOLERANCE_VIOLATED with the stop's reason (unless it has an
        outcome already)."""
        if self.outcome is None:
            self.outcome = Outcome("aborted", ErrorCode.PATH_TOLERANCE_VIOLATED,
                                   f"Aborted: the arm is in a protective stop ({reason}); it no longer follows the path")
        return self.outcome
