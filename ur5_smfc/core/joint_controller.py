"""The controller box as a pure state machine: which reference answers which state, when to
wait and when to hold, and the control law's step; time is passed in.

:class:`JointController` takes measured states (``on_state``) and trajectory goals
(``on_goal``) and returns the effort commands to send, each stamped with the state it
answers; ``tick(now_ns)`` lets waiting time out. References come from a
:class:`~ur5_smfc.core.joint_reference.ReferenceBuffer` (goals interpolated as
ros2_controllers' joint_trajectory_controller does, the last point held after a goal ends).
Lockstep: a state no goal covers waits, in stamp order, up to ``reference_timeout_s`` of the
caller's clock, then the last point (or the measured position) is held by the law. Real
time: each state is answered at once, but one ahead of its instant waits for it, and one
older than ``max_state_age_s`` gets the safe hold tau = G_n(q) - d qd.

The hardware's protective stop (:meth:`JointController.on_arm_status`, as its status
reports it) aborts the goal in progress, as joint_trajectory_controller drops its goal when
the hardware stops: the arm is held where it stopped, goals are refused while it is stopped,
and after the reset it stays held there until a new goal arrives (a goal from before is
never played out). One rule for every source of goals: the ``joint_reference`` topic and the
FollowJointTrajectory action.

See ``docs/controller.md`` (each rule and its reason).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ur5_smfc.core.arm import TimeMode
from ur5_smfc.core.control import ControlLaw, NominalDynamics, hold_torque
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.events import Event
from ur5_smfc.core.finite import finite6
from ur5_smfc.core.joint_reference import JointReference, LookupKind, ReferenceBuffer, TrajectoryGoal, goal_from_points
from ur5_smfc.core.robot import N_JOINTS
from ur5_smfc.core.timing import check_period_s

__all__ = ["ControllerConfig", "Command", "Answer", "JointController", "CONTROLLER_COUNT_NAMES", "STOPPED_HOLD",
           "AFTER_STOP_HOLD"]

#: The counters of :attr:`JointController.counts`.
CONTROLLER_COUNT_NAMES: tuple[str, ...] = (
    "states", "commands", "goals", "rejected_inputs", "rejected_goals", "waited_for_reference",
    "reference_timeouts", "holds", "safe_holds", "interpolated", "goals_aborted",
)

#: Why the law holds while the hardware is in a protective stop, and after its reset.
STOPPED_HOLD = "the arm is in a protective stop: holding where it stopped"
AFTER_STOP_HOLD = "after a protective stop: holding where the arm stopped until a new goal"


@dataclass(frozen=True)
class ControllerConfig:
    """How the controller answers states.

    Attributes:
        mode: ``"lockstep"`` or ``"realtime"``.
        dt_s: control period [s] (the law's adaptation step).
        max_state_age_s: real time: an older state gets the safe hold [s].
        hold_damping_nm_s_rad: damping d of the safe hold [N m s/rad].
        reference_timeout_s: lockstep: how long a state waits for its reference [s].
    """

    mode: TimeMode = "lockstep"
    dt_s: float = 1e-3
    max_state_age_s: float = 0.02
    hold_damping_nm_s_rad: float = 5.0
    reference_timeout_s: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in ("lockstep", "realtime"):
            raise ConfigurationError("mode", self.mode, "'lockstep' or 'realtime'")
        object.__setattr__(self, "dt_s", check_period_s(self.dt_s))
        for key, low, high in (
            ("max_state_age_s", 1e-4, 10.0), ("hold_damping_nm_s_rad", 0.0, 1000.0), ("reference_timeout_s", 1e-3, 60.0)
        ):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
                raise ConfigurationError(key, value, f"a number in [{low:g}, {high:g}]")


class Command(NamedTuple):
    """An effort command [N m] answering the state stamped ``stamp_ns``."""

    stamp_ns: int
    torque_nm: np.ndarray


class Answer(NamedTuple):
    """One answered state, as :meth:`JointController.record_answers` keeps it: the state
    stamped ``stamp_ns`` (q [rad], qd [rad/s]), the reference the law tracked for it and the
    torque sent [N m] (the safe hold of a stale state tracks nothing and is not recorded)."""

    stamp_ns: int
    q: np.ndarray
    qd: np.ndarray
    reference: JointReference
    torque_nm: np.ndarray


class _Waiting(NamedTuple):
    stamp_ns: int
    q: np.ndarray
    qd: np.ndarray
    since_ns: int


class JointController:
    """The controller box (module docstring). Not thread-safe."""

    def __init__(self, law: ControlLaw, nominal: NominalDynamics, config: ControllerConfig) -> None:
        """A controller running ``law`` on the nominal model ``nominal`` (for the safe hold)."""
        self.law = law
        self.nominal = nominal
        self.config = config
        self.buffer = ReferenceBuffer()
        self.law_state: Any = law.initial_state()
        self.counts = dict.fromkeys(CONTROLLER_COUNT_NAMES, 0)
        self.events: list[Event] = []
        self.hold_reason = ""  # why the last answer held instead of tracking ("" while tracking)
        self.last_issue = ""
        self.now_ns: int | None = None  # stamp of the newest state (the controller's "now")
        self._lockstep = config.mode == "lockstep"
        self._max_age_ns = int(round(config.max_state_age_s * 1e9))
        self._timeout_ns = int(round(config.reference_timeout_s * 1e9))
        self._waiting: list[_Waiting] = []
        self._gave_up = False  # lockstep: the wait timed out; hold until a new goal
        self._hold_q: np.ndarray | None = None  # the measured position held without a goal
        self._pending_update: Any = None
        self._last_state: tuple[np.ndarray, np.ndarray] | None = None
        self.answers: deque[Answer] | None = None  # see record_answers
        self.answers_dropped = 0
        self.arm_stop = ""  # the hardware's protective stop reason while it lasts (on_arm_status)
        self.last_goal_end = ""  # how the last goal that did not run to its end ended (an abort and its reason)
        self._stop_hold = ""  # the hold reason a protective stop imposes (STOPPED_HOLD, AFTER_STOP_HOLD or "")

    def record_answers(self, maxlen: int) -> None:
        """Keep the newest ``maxlen`` answers in :attr:`answers` (for a goal's tolerances and
        feedback, taken off the 1 kHz path by whoever reads them); older ones are dropped and
        counted in :attr:`answers_dropped`."""
        if maxlen < 1:
            raise ConfigurationError("maxlen", maxlen, "an integer >= 1")
        self.answers = deque(maxlen=maxlen)

    # -- inputs -----------------------------------------------------------------------------------
    def on_state(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray, now_ns: int) -> Command | None:
        """A measured state (q [rad], qd [rad/s]: contiguous float arrays in joint order)
        stamped ``stamp_ns``, received at ``now_ns`` (the caller's clock, on the stamps' time
        base in real time). Returns its command, or None while it waits for its reference
        (or when the state is not finite: rejected, counted, reported)."""
        self.update()
        if not (finite6(q) and finite6(qd)):
            self.reject_input("joint state", "non-finite values")
            return None
        self.counts["states"] += 1
        self._last_state = (q, qd)
        if self.now_ns is None or stamp_ns > self.now_ns:
            self.now_ns = stamp_ns
        if self._lockstep:
            if self._waiting:
                self._waiting.append(_Waiting(stamp_ns, q, qd, now_ns))
                return None
            command = self._answer(stamp_ns, q, qd, wait=not self._gave_up)
            if command is None:
                self.counts["waited_for_reference"] += 1
                self._waiting.append(_Waiting(stamp_ns, q, qd, now_ns))
            return command
        age_ns = now_ns - stamp_ns
        if age_ns > self._max_age_ns:
            return self._safe_hold(stamp_ns, q, qd, f"stale state ({age_ns * 1e-6:.1f} ms old, bound "
                                                    f"{self.config.max_state_age_s} s)")
        if age_ns < 0 and self.buffer.lookup(stamp_ns).kind is LookupKind.NONE:
            self._waiting = [_Waiting(stamp_ns, q, qd, now_ns)]  # ahead of its instant: wait for its reference
            self.counts["waited_for_reference"] += 1
            return None
        return self._answer(stamp_ns, q, qd, wait=False)

    def on_goal(self, goal: TrajectoryGoal, now_ns: int, hold_at_end: bool = False) -> list[Command]:
        """A validated goal; returns the commands of the states that waited for it. A goal
        stamped 0 starts now: at the oldest state waiting for a reference, else at the
        newest state's stamp (in lockstep before any answer, that is time 0 itself).
        ``hold_at_end``: the states after its end are answered at once, holding its last
        point (an action's goal, as joint_trajectory_controller holds it), instead of
        waiting in lockstep for the next goal of a stream."""
        self.update()
        if self.arm_stop:
            self.reject_input("goal", f"the arm is in a protective stop ({self.arm_stop}): send it after ~/reset")
            return []
        self.counts["goals"] += 1
        self._stop_hold = ""
        present = self._waiting[0].stamp_ns if self._waiting else self.now_ns
        if goal.start_ns == 0 and present:
            goal = TrajectoryGoal(
                present, tuple(t + present for t in goal.times_ns), goal.q, goal.qd, goal.qdd, goal.interpolation
            )
        self.buffer.add(goal, self._reference_at(goal.start_ns))
        self._gave_up = hold_at_end
        return self._release(now_ns, timed_out=False)

    def hold(self, now_ns: int) -> list[Command]:
        """Hold the arm where it is: from just after the newest state on, the reference is
        that state's measured position at rest (joint_trajectory_controller's hold position,
        after a cancel or an abort); nothing waits for a reference until the next goal.
        Returns the commands of states that waited (none with no state yet)."""
        self.update()
        self._gave_up = True
        if self.now_ns is None or self._last_state is None:
            return self._release(now_ns, timed_out=True)
        start = self.now_ns + 1
        held = goal_from_points(start, [0], np.array(self._last_state[0], dtype=float)[None, :])
        self.buffer.add(held, self._reference_at(start))
        return self._release(now_ns, timed_out=True)

    def on_arm_status(self, stopped: bool, reason: str, now_ns: int) -> list[Command]:
        """The hardware's protective stop as its status reports it (``stopped``, its
        ``reason``), received at ``now_ns``; returns the commands of states that waited.

        Entering a stop aborts the goal in progress (counted in ``goals_aborted``, said by an
        event and :attr:`last_goal_end`) and holds the arm where it is (:meth:`hold`); goals
        are refused until the reset. Leaving it holds the arm where it stopped (the newest
        state, braked since) until a new goal. A report that changes nothing does nothing."""
        if stopped == bool(self.arm_stop):
            return []
        self.update()
        if stopped:
            self.arm_stop = reason or "protective stop"
            end, now = self.buffer.newest_end_ns, self.now_ns
            if end is not None and now is not None and end > now and self._stop_hold == "":
                self.counts["goals_aborted"] += 1
                self.last_goal_end = f"aborted by the protective stop ({self.arm_stop}) at {now * 1e-9:.3f} s"
                self.events.append(Event(now, "warn", f"goal aborted: {self.last_goal_end}, {(end - now) * 1e-9:.3f} s "
                                                      "before its end; the arm is held where it stopped"))
            self._stop_hold = STOPPED_HOLD
        else:
            self.events.append(Event(self.now_ns or 0, "info", f"the protective stop ({self.arm_stop}) was reset: "
                                                               "holding where the arm stopped until a new goal"))
            self.arm_stop = ""
            self._stop_hold = AFTER_STOP_HOLD
        commands = self.hold(now_ns)
        if self._last_state is not None and self.hold_reason != self._stop_hold:
            self._hold_changed(self._stop_hold)
        return commands

    def held_position(self, stamp_ns: int) -> np.ndarray:
        """Where the reference is at ``stamp_ns`` (0: now, as :meth:`on_goal` starts a goal
        stamped 0) [rad]: what the joints a partial goal does not name hold
        (joint_trajectory_controller's ``allow_partial_joints_goal``: the current reference,
        else the measured position)."""
        present = self._waiting[0].stamp_ns if self._waiting else self.now_ns
        start = present if stamp_ns == 0 and present else stamp_ns
        return np.array(self._reference_at(start).q, dtype=float)

    def reject_input(self, what: str, reason: str) -> None:
        """Count an unusable input (``what``: "joint state" or "goal"; never used) and report
        a new kind of it."""
        self.counts["rejected_goals" if what == "goal" else "rejected_inputs"] += 1
        issue = f"{what} rejected: {reason}"
        if issue != self.last_issue:
            self.events.append(Event(self.now_ns or 0, "warn", issue))
        self.last_issue = issue

    def tick(self, now_ns: int) -> list[Command]:
        """Let waiting time out (lockstep: after ``reference_timeout_s``; real time: a state
        ahead of its instant once the instant has come)."""
        if not self._waiting:
            return []
        first = self._waiting[0]
        due = first.since_ns + self._timeout_ns if self._lockstep else first.stamp_ns
        if now_ns < due:
            return []
        self.update()
        if self._lockstep:
            self.counts["reference_timeouts"] += 1
            self._gave_up = True
        return self._release(now_ns, timed_out=True)

    @property
    def next_tick_ns(self) -> int | None:
        """When :meth:`tick` has something to do (None: nothing is waiting)."""
        if not self._waiting:
            return None
        first = self._waiting[0]
        return first.since_ns + self._timeout_ns if self._lockstep else first.stamp_ns

    @property
    def waiting(self) -> int:
        """States waiting for their reference."""
        return len(self._waiting)

    def update(self) -> None:
        """Apply the law's update of the last command (the SMFC's adaptation, eq. 44). Called
        by every input; a node calls it right after publishing, to keep it off the next state's path."""
        if self._pending_update is not None:
            pending, self._pending_update = self._pending_update, None
            self.law_state = self.law.update(self.law_state, pending, self.config.dt_s)

    def take_events(self) -> list[Event]:
        """The events since the last call."""
        events, self.events = self.events, []
        return events

    # -- answers --------------------------------------------------------------------------------------
    def _release(self, now_ns: int, timed_out: bool) -> list[Command]:
        out: list[Command] = []
        while self._waiting:
            w = self._waiting[0]
            command = self._answer(w.stamp_ns, w.q, w.qd, wait=not (timed_out or self._gave_up))
            if command is None:
                break
            self._waiting.pop(0)
            out.append(command)
            self.update()
        return out

    def _answer(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray, wait: bool) -> Command | None:
        found = self.buffer.lookup(stamp_ns)
        kind = found.kind
        if kind is LookupKind.POINT or kind is LookupKind.INTERPOLATED:
            ref = found.reference
            if kind is LookupKind.INTERPOLATED:
                self.counts["interpolated"] += 1
            self._hold_q = None
            reason = ""
        elif wait:
            return None
        elif kind is LookupKind.ENDED:
            ref = found.reference
            reason = self._stop_hold or "goal ended: holding its last point"
        else:
            if self._hold_q is None:
                self._hold_q = np.array(q, dtype=float)
            zero = np.zeros(N_JOINTS)
            ref = JointReference(self._hold_q, zero, zero)
            reason = "no reference: holding the measured position"
        assert ref is not None
        tau, self._pending_update = self.law.torque(self.law_state, (q, qd), ref)
        self.counts["commands"] += 1
        if self.answers is not None:
            if len(self.answers) == self.answers.maxlen:
                self.answers_dropped += 1
            self.answers.append(Answer(stamp_ns, q, qd, ref, tau))
        self.buffer.prune(stamp_ns)
        if reason:
            self.counts["holds"] += 1
        if reason != self.hold_reason:
            self._hold_changed(reason)
        return Command(stamp_ns, tau)

    def _safe_hold(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray, issue: str) -> Command:
        tau = hold_torque(self.nominal, q, qd, self.config.hold_damping_nm_s_rad)
        self.counts["safe_holds"] += 1
        self.counts["holds"] += 1
        self.last_issue = issue
        if self.hold_reason != "stale state":
            self._hold_changed("stale state")
        return Command(stamp_ns, np.asarray(tau, dtype=float))

    def _hold_changed(self, reason: str) -> None:
        if reason:
            self.events.append(Event(self.now_ns or 0, "warn", f"holding: {reason}"))
        else:
            self.events.append(Event(self.now_ns or 0, "info", f"tracking again after holding ({self.hold_reason})"))
        self.hold_reason = reason

    def _reference_at(self, stamp_ns: int) -> JointReference:
        """Where a new goal starts from: the current goal's reference at its start, else the
        position held for want of a goal, else the newest measured state (at rest), so the
        reference never jumps."""
        found = self.buffer.lookup(stamp_ns)
        if found.reference is not None:
            return found.reference
        zero = np.zeros(N_JOINTS)
        if self._hold_q is not None:
            return JointReference(self._hold_q, zero, zero)
        if self._last_state is not None:
            return JointReference(np.array(self._last_state[0]), zero, zero)
        return JointReference(zero, zero, zero)
