"""The simulated UR controller box as a pure state machine, its clock passed in.

:class:`SimulatedArm` holds the plant and every rule of the box (``ur5_hardware`` is a thin
shell around it): torque validation and saturation, the effort mode, the command watchdog,
protective stops, brakes, joint position and speed limits, the zero-order hold, the late,
missing and overrun accounting, and the two time policies (:class:`ArmConfig`). Nothing in it
reads a clock: every call takes ``now_ns`` (the node's steady clock, or virtual time)::

    arm = SimulatedArm(plant, ArmConfig(mode="realtime"), q0)
    state0 = arm.start(now_ns)                  # the state to publish first
    arm.on_command(stamp_ns, tau, now_ns)       # -> PublishedState | None
    arm.tick(now_ns)                            # -> PublishedState | None; due: arm.next_tick_ns

``stop``, ``reset`` and ``take_events`` serve ~/stop, ~/reset and the reports. See ``docs/arm.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
import pinocchio as pin

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.events import Event, Level
from ur5_smfc.core.finite import finite6
from ur5_smfc.core.jit import I8, MAT, VEC, VEC_IN, kernel, unchecked
from ur5_smfc.core.plant import Ur5Plant, saturate_into
from ur5_smfc.core.robot import N_JOINTS
from ur5_smfc.core.timing import DurationStats, check_period_s

__all__ = [
    "TimeMode",
    "EffortMode",
    "ArmConfig",
    "PublishedState",
    "SimulatedArm",
    "COUNT_NAMES",
]

TimeMode = Literal["lockstep", "realtime"]
EffortMode = Literal["full", "gravity_compensated"]

#: The counters of :attr:`SimulatedArm.counts` (published on /diagnostics under these names).
COUNT_NAMES: tuple[str, ...] = (
    "steps", "published_states", "commands", "rejected_commands", "stale_commands", "future_commands",
    "duplicate_commands", "answered_in_time", "answered_after_due_time", "late_commands", "missing_commands",
    "held_steps", "braked_steps", "saturated_steps", "position_limit_hits", "position_limit_events",
    "protective_stops", "overrun_periods", "stopped_periods",
)


@dataclass(frozen=True)
class ArmConfig:
    """How the box behaves (validated at construction).

    Attributes:
        mode: ``"lockstep"`` (the box waits for the answer to each state) or ``"realtime"``
            (periods on the clock, zero-order hold).
        dt_s: control period [s].
        command_timeout_s: no valid command for this long: protective stop [s] (the UR
            driver's 0.04 s), counted in served periods.
        lockstep_wait_s: lockstep: wall time to wait for an answer before holding [s].
        realtime_start_lead_s: real time: state 0 goes out this long before the periods
            begin [s] (rounded to whole periods).
        max_steps: steps after which time stops (0: never).
        effort_mode: ``"full"``: the command is the joint torque (the paper's); or
            ``"gravity_compensated"``: the box adds its own G(q), as UR's direct torque
            control (PolyScope 5.23 and later) does.
        stopped_publish_period_s: real time, in a protective stop: a state goes out this
            often (the brakes hold the arm; time still passes; answers do not make it more
            often) [s], so that a stopped node costs next to nothing (5 states a second:
            0.8 to 1 % of a core here, all of the node's work included; 2.2 % at 20).
    """

    mode: TimeMode = "lockstep"
    dt_s: float = 1e-3
    command_timeout_s: float = 0.04
    lockstep_wait_s: float = 2.0
    realtime_start_lead_s: float = 0.2
    max_steps: int = 0
    effort_mode: EffortMode = "full"
    stopped_publish_period_s: float = 0.2

    def __post_init__(self) -> None:
        if self.mode not in ("lockstep", "realtime"):
            raise ConfigurationError("mode", self.mode, "'lockstep' or 'realtime'")
        object.__setattr__(self, "dt_s", check_period_s(self.dt_s))
        for key, low, high in (
            ("command_timeout_s", 1e-3, 10.0), ("lockstep_wait_s", 1e-3, 60.0), ("realtime_start_lead_s", 0.0, 10.0),
            ("stopped_publish_period_s", 1e-3, 10.0),
        ):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
                raise ConfigurationError(key, value, f"a number in [{low:g}, {high:g}] s")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or not 0 <= self.max_steps <= 10**9:
            raise ConfigurationError("max_steps", self.max_steps, "an integer in [0, 1e9] (0: never stop)")
        if self.effort_mode not in ("full", "gravity_compensated"):
            raise ConfigurationError("effort_mode", self.effort_mode, "'full' or 'gravity_compensated'")

    @property
    def dt_ns(self) -> int:
        """The period in integer nanoseconds."""
        return int(round(self.dt_s * 1e9))


class PublishedState(NamedTuple):
    """A state to publish: the arm at step ``step``, stamped ``stamp_ns``.

    Attributes:
        step: k.
        stamp_ns: t0 + k dt [ns] (t0: 0 in lockstep, the stamp origin in real time).
        q: joint positions [rad]; ``qd``: velocities [rad/s].
        effort_nm: the torque the motors applied over the period before [N m].
    """

    step: int
    stamp_ns: int
    q: np.ndarray
    qd: np.ndarray
    effort_nm: np.ndarray


@kernel(I8(VEC, VEC, VEC_IN, VEC_IN, VEC_IN, MAT))
def _apply_limits(q: np.ndarray, qd: np.ndarray, low: np.ndarray, high: np.ndarray, vmax: np.ndarray,
                  contact: np.ndarray) -> int:  # pragma: no cover - compiled
    """Position limits as hard stops (clip q, zero that joint's qd) and the speed check, in
    place. Row 0 of ``contact`` holds the joints in contact (1.0): it is updated, and row 1
    receives its previous value. Returns bits: 1 a joint was clipped, 2 a new contact, 4
    overspeed."""
    flags = 0
    for i in range(6):
        if q[i] < low[i]:
            q[i] = low[i]
            qd[i] = 0.0
            flags |= 1
        elif q[i] > high[i]:
            q[i] = high[i]
            qd[i] = 0.0
            flags |= 1
        now = 1.0 if (q[i] <= low[i] or q[i] >= high[i]) else 0.0
        if now == 1.0 and contact[0, i] == 0.0:
            flags |= 2
        contact[1, i] = contact[0, i]
        contact[0, i] = now
        if abs(qd[i]) > vmax[i]:
            flags |= 4
    return flags


# the 1 kHz path: every argument is one of the arm's own validated float arrays of 6
_new_tuple = tuple.__new__  # a NamedTuple from a tuple of every field
_finite6, _saturate_into, _apply_limits_unchecked = unchecked(finite6), unchecked(saturate_into), unchecked(_apply_limits)


@dataclass
class _Period:
    """Real-time bookkeeping of the period in progress."""

    published_k: int = 0  # the step of the state published last
    published_ns: int = 0  # when it was published (now_ns of that call)
    advanced: bool = False  # its answer came in time and is integrated already
    pending: tuple[int, np.ndarray] | None = None  # newest late answer kept for the next tick
    last_applied_stamp_ns: int = -1
    last_tick_ns: int = 0
    catchup_origin: tuple[int, int] | None = None  # lockstep running on: (now_ns, step) it began


@dataclass
class _Stats:
    latency: DurationStats = field(default_factory=DurationStats)
    period: DurationStats = field(default_factory=DurationStats)
    wake: DurationStats = field(default_factory=DurationStats)


class SimulatedArm:
    """The simulated UR controller box (module docstring). Not thread-safe: the node calls
    it under one lock."""

    def __init__(self, plant: Ur5Plant, config: ArmConfig, q0: np.ndarray) -> None:
        """A box around ``plant`` with the arm at rest at ``q0`` [rad], brakes on."""
        self.plant = plant
        self.config = config
        q = np.array(q0, dtype=float)
        if q.shape != (N_JOINTS,) or not np.all(np.isfinite(q)):
            raise ConfigurationError("initial_positions", np.asarray(q0).tolist(), "6 finite joint angles [rad]")
        lim = plant.model.params.limits
        if np.any(q < lim.position_lower_rad) or np.any(q > lim.position_upper_rad):
            raise ConfigurationError("initial_positions", q.tolist(), "joint angles within the position limits")
        self.q, self.qd = q, np.zeros(N_JOINTS)
        self.effort = np.zeros(N_JOINTS)  # applied over the last period [N m]
        self.saturation_bits = 0  # joints whose command was clipped in the last period (bit i: joint i)
        self._limits = tuple(np.ascontiguousarray(x, dtype=float) for x in (
            lim.position_lower_rad, lim.position_upper_rad, lim.speed_rad_s, lim.torque_nm))
        self._contact = np.zeros((2, N_JOINTS))
        self._dt_ns = config.dt_ns
        self._timeout_periods = max(1, math.ceil(config.command_timeout_s / config.dt_s - 1e-9))
        self._wait_ns = int(round(config.lockstep_wait_s * 1e9))
        self._lockstep = config.mode == "lockstep"
        self._stopped_stride = max(1, round(config.stopped_publish_period_s / config.dt_s))
        self._gravity = config.effort_mode == "gravity_compensated"
        self.k = 0
        self.t0_ns = 0  # the schedule's origin on the caller's clock (state k due at t0 + k dt)
        self.stamp0_ns = 0  # the stamps' origin (state k stamped stamp0 + k dt)
        self.running = False
        self.done = False
        self.protective_stop = ""  # the reason, while in a protective stop
        self.stop_stamp_ns = -1  # stamp of the step in which the last protective stop began
        self.last_valid_command: np.ndarray | None = None  # None: brakes on until a valid command
        self._command_k = -1  # the step the last valid command was applied in (-1: none)
        self.periods_without_command = 0
        self.last_rejection = ""
        self.last_event = ""
        self.events: list[Event] = []
        self.counts = dict.fromkeys(COUNT_NAMES, 0)
        self.stats = _Stats()
        self._p = _Period()

    # -- properties ------------------------------------------------------------------------
    @property
    def command_stamp_ns(self) -> int:
        """Stamp of the step the last valid command was applied in (-1 with none): the
        watchdog counts its served periods from there."""
        return self.stamp0_ns + self._command_k * self._dt_ns if self._command_k >= 0 else -1

    @property
    def current_stamp_ns(self) -> int:
        """Stamp of the state published last (-1 before the start)."""
        return self.stamp0_ns + self._p.published_k * self._dt_ns if self.running or self.done else -1

    @property
    def brakes_on(self) -> bool:
        """Brakes hold the arm: a protective stop, or no valid command since the start or a reset."""
        return bool(self.protective_stop) or self.last_valid_command is None

    @property
    def joints_at_position_limit(self) -> list[int]:
        """Joints resting against a position limit."""
        return np.flatnonzero(self._contact[0]).tolist()

    @property
    def time_without_command_s(self) -> float:
        """Served periods without a valid command, in seconds."""
        return self.periods_without_command * self.config.dt_s

    @property
    def catching_up(self) -> bool:
        """Lockstep: running on in real time with the held command (the controller is lost)."""
        return self._p.catchup_origin is not None

    @property
    def next_tick_ns(self) -> int | None:
        """When :meth:`tick` has something to do next (None: nothing until a command or a
        service call): the next period's due time in real time; the end of the answer wait,
        or the next period when running on, in lockstep."""
        if not self.running:
            return None
        p = self._p
        if not self._lockstep:
            stride = self._stopped_stride if self.protective_stop else 1
            return self.t0_ns + (p.published_k + stride) * self._dt_ns
        if p.catchup_origin is not None:
            start_ns, start_k = p.catchup_origin
            return start_ns + (self.k - start_k + 1) * self._dt_ns
        return p.published_ns + self._wait_ns

    def take_events(self) -> list[Event]:
        """The events since the last call (and forget them)."""
        events, self.events = self.events, []
        return events

    def status(self) -> tuple[Level | Literal["ok"], str, dict[str, object]]:
        """(level, message, values) describing the present: ``error`` in a protective stop,
        ``warn`` while the brakes hold a running arm or lockstep runs on without its
        controller, else ``ok``; past events are in the counters and ``last_event``."""
        if self.protective_stop:
            level, message = "error", self.protective_stop
        elif self.running and (self.brakes_on or self.catching_up):
            level = "warn"
            message = "brakes on: no valid command yet" if self.brakes_on else "running on: the controller is late"
        else:
            level, message = "ok", "running" if self.running else ("finished" if self.done else "waiting")
        values: dict[str, object] = {
            "step": self.k, "stamp_ns": self.current_stamp_ns, "finished": self.done, "mode": self.config.mode,
            "effort_mode": self.config.effort_mode, "protective_stop": bool(self.protective_stop),
            "protective_stop_stamp_ns": self.stop_stamp_ns, "last_command_stamp_ns": self.command_stamp_ns,
            "brakes_on": self.brakes_on,
            "time_without_command_s": round(self.time_without_command_s, 9),
            "joints_at_position_limit": self.joints_at_position_limit, "last_rejection": self.last_rejection,
            "last_event": self.last_event, **self.counts,
        }
        return level, message, values

    # -- life cycle -----------------------------------------------------------------------------
    def start(self, now_ns: int, stamp_origin_ns: int = 0) -> PublishedState | None:
        """Start time; return state 0 to publish (None when already started or finished).

        Lockstep: stamps are k dt. Real time: state 0 goes out now, stamped
        ``stamp_origin_ns`` + lead (the system time of the first period), and the periods
        begin a lead later (``realtime_start_lead_s``): the reference pipeline, which takes
        t0 from state 0, is then ahead of the arm before the first period."""
        if self.running or self.done:
            return None
        lead_ns = 0 if self._lockstep else int(round(self.config.realtime_start_lead_s / self.config.dt_s)) * self._dt_ns
        self.t0_ns = now_ns + lead_ns
        self.stamp0_ns = 0 if self._lockstep else stamp_origin_ns + lead_ns
        self.running = True
        self._p.last_tick_ns = self.t0_ns
        return self._publish(now_ns)

    def stop(self, now_ns: int, reason: str = "stop requested on ~/stop") -> None:
        """Protective stop (brakes on), left only through :meth:`reset`."""
        del now_ns
        self._enter_protective_stop(reason)

    def reset(self, now_ns: int) -> str:
        """Leave a protective stop; the brakes stay on until a fresh valid command (none
        from before, late or held, is applied). Returns what was reset."""
        del now_ns
        was = self.protective_stop
        self.protective_stop = ""
        self.periods_without_command = 0
        self.last_valid_command = None
        self._p.pending = None
        message = f"reset from protective stop ({was})" if was else "nothing to reset"
        self._event("info", message)
        return message

    # -- commands in ----------------------------------------------------------------------------
    def reject(self, stamp_ns: int | None, reason: str, now_ns: int) -> PublishedState | None:
        """Count a command that could not be read (names, lengths): never applied. In
        lockstep, an unusable answer to the current state is replaced at once by the last
        valid command (zero-order hold), and the next state returned."""
        self.counts["rejected_commands"] += 1
        out = None
        stamp = self.current_stamp_ns if stamp_ns is None else stamp_ns
        if self._lockstep and self.running and stamp == self.current_stamp_ns:
            self._p.pending = None
            self._integrate(None, True)
            out = self._after_step(now_ns)
        if reason != self.last_rejection:
            self.last_rejection = reason
            self._event("warn", f"effort command rejected: {reason}")
        return out

    def on_command(self, stamp_ns: int | None, torque_nm: object, now_ns: int) -> PublishedState | None:
        """An effort command [N m] answering the state stamped ``stamp_ns`` (None: the
        newest state, as a ros2_control forward command), received at ``now_ns``.

        Lockstep: the answer to the current state is integrated at once and the next state
        returned. Real time: integrated at once if it comes before the next tick (which
        then only publishes), else kept as the newest late command for that tick."""
        tau = torque_nm if type(torque_nm) is np.ndarray and torque_nm.dtype == np.float64 else None
        if torque_nm is None:
            return self.reject(stamp_ns, "torque command is not numeric: None", now_ns)
        if tau is None or tau.shape != (N_JOINTS,) or not tau.flags.c_contiguous:
            try:
                tau = np.ascontiguousarray(torque_nm, dtype=float)
            except (TypeError, ValueError):
                return self.reject(stamp_ns, f"torque command is not numeric: {torque_nm!r}", now_ns)
            if tau.shape != (N_JOINTS,):
                return self.reject(stamp_ns, f"torque command must have {N_JOINTS} values, got shape {tau.shape}", now_ns)
        if not _finite6(tau):  # a float array of 6, checked above
            bad = np.flatnonzero(~np.isfinite(tau)).tolist()
            return self.reject(stamp_ns, f"torque command has non-finite values at joints {bad}", now_ns)
        self.counts["commands"] += 1
        if not self.running:
            return None
        p = self._p
        current = self.current_stamp_ns
        stamp = current if stamp_ns is None else stamp_ns
        if stamp != current:
            if stamp < current:
                self.counts["stale_commands"] += 1
                if not self._lockstep and not p.advanced and stamp > p.last_applied_stamp_ns and (
                    p.pending is None or stamp > p.pending[0]
                ):
                    p.pending = (stamp, tau)  # the newest late answer, for the next tick
            else:
                self.counts["future_commands"] += 1
            return None
        if p.advanced:
            self.counts["duplicate_commands"] += 1  # this state was answered already
            return None
        self.stats.latency.add((now_ns - p.published_ns) * 1e-9)
        if self._lockstep:
            p.pending = None
            if p.catchup_origin is not None:
                p.catchup_origin = None
                self._event("info", "an answer to the current state arrived: lockstep resumes")
            self._integrate(tau, True)
            return self._after_step(now_ns)
        if self.protective_stop:  # braked: no command is due while stopped, none is in time or late
            outcome = "stopped_periods"
        else:
            outcome = "answered_in_time"
            if now_ns >= self.t0_ns + (p.published_k + 1) * self._dt_ns:
                # The next tick is due but has not run (late by less than a period, as a
                # baseline sleep loop's wake-up may be without counting as missed): the answer
                # still serves its period; counted for the stricter reading.
                self.counts["answered_after_due_time"] += 1
        p.pending = None
        p.last_applied_stamp_ns = stamp
        self._integrate(tau, True)
        p.advanced = True
        self.counts[outcome] += 1
        return None

    # -- time ------------------------------------------------------------------------------------
    def tick(self, now_ns: int) -> PublishedState | None:
        """Let time act (call it at :attr:`next_tick_ns` or later; earlier calls do nothing).

        Real time: the period's state is published; if its answer did not come, the period
        is integrated with the newest late command or the held one (zero-order hold), and a
        tick more than a period late integrates the periods it missed (overrun, not counted
        against the controller by the watchdog). Lockstep: after ``lockstep_wait_s`` without
        an answer the period is integrated with the held command (missing), and, if the arm
        is moving, it runs on in real time until an answer to the current state arrives."""
        due = self.next_tick_ns
        if due is None or now_ns < due:
            return None
        return self._lockstep_tick(now_ns) if self._lockstep else self._realtime_tick(now_ns)

    def _realtime_tick(self, now_ns: int) -> PublishedState | None:
        p = self._p
        max_steps = self.config.max_steps
        if self.protective_stop:  # the brakes hold the arm: states every stride
            p.advanced = False  # an answer to the state published last was integrated (braked) already
            target = (now_ns - self.t0_ns) // self._dt_ns
            self._braked_periods(min(target, max_steps) - self.k if max_steps else target - self.k)
            p.pending = None
            return self._after_step(now_ns)
        self.stats.period.add((now_ns - p.last_tick_ns) * 1e-9)
        p.last_tick_ns = now_ns
        self.stats.wake.add((now_ns - (self.t0_ns + (p.published_k + 1) * self._dt_ns)) * 1e-9)
        if p.advanced:
            p.advanced = False  # the answer came in time: its period is integrated
            p.pending = None
        else:
            pending, p.pending = p.pending, None
            if pending is None:
                self.counts["missing_commands"] += 1
                self._integrate(None, True)
            else:  # the newest command answers an older state: late, but newer than nothing
                self.counts["late_commands"] += 1
                p.last_applied_stamp_ns = pending[0]
                self._integrate(pending[1], True)
        target = (now_ns - self.t0_ns) // self._dt_ns
        while self.k < target and not (max_steps and self.k >= max_steps) and self.running:
            self.counts["missing_commands"] += 1
            self.counts["overrun_periods"] += 1
            self._integrate(None, False)
        return self._after_step(now_ns)

    def _lockstep_tick(self, now_ns: int) -> PublishedState | None:
        p = self._p
        if p.catchup_origin is None:
            self.counts["stopped_periods" if self.protective_stop else "missing_commands"] += 1
            self._integrate(None, True)
            out = self._after_step(now_ns)
            if self.running and not self.brakes_on:
                self._event(
                    "warn",
                    f"no command within lockstep_wait_s = {self.config.lockstep_wait_s} s: running on in "
                    "real time with the last valid command held",
                )
                p.catchup_origin = (now_ns, self.k)
            return out
        start_ns, start_k = p.catchup_origin
        target = start_k + (now_ns - start_ns) // self._dt_ns
        max_steps = self.config.max_steps
        while self.running and not self.protective_stop:
            self.counts["missing_commands"] += 1
            self._integrate(None, True)
            if self.k >= target or (max_steps and self.k >= max_steps):
                break
        out = self._after_step(now_ns)
        if not self.running or self.protective_stop:
            p.catchup_origin = None
        return out

    # -- stepping --------------------------------------------------------------------------------
    def _integrate(self, tau: np.ndarray | None, served: bool) -> None:
        """One period with ``tau`` (None: hold the last valid command), watchdog and limits.

        ``served``: False for a period a late real-time tick integrates after the fact
        (overrun): no state was published for the controller to answer, so the watchdog does
        not count it. Brakes (position held, zero velocity, zero applied torque) in a
        protective stop and while there is no valid command to hold."""
        counts = self.counts
        if tau is None:
            counts["held_steps"] += 1
            if served:
                self.periods_without_command += 1
            tau = self.last_valid_command
        else:
            self.last_valid_command = tau
            self._command_k = self.k
            self.periods_without_command = 0
        if not self.protective_stop and self.periods_without_command >= self._timeout_periods:
            self._enter_protective_stop(f"no valid command for {self.time_without_command_s:.3f} s")
        if self.protective_stop or tau is None:
            counts["braked_steps"] += 1
            self.effort = np.zeros(N_JOINTS)
            self.qd = np.zeros(N_JOINTS)
            self.saturation_bits = 0
        else:
            low, high, vmax, tmax = self._limits
            if self._gravity:
                m = self.plant.model
                tau = tau + pin.computeGeneralizedGravity(m.model, m.data, self.q)
            applied = np.empty(N_JOINTS)
            self.saturation_bits = _saturate_into(tau, tmax, applied)
            if self.saturation_bits:
                counts["saturated_steps"] += 1
            q, qd = self.plant.advance_unchecked(self.q, self.qd, applied)
            flags = _apply_limits_unchecked(q, qd, low, high, vmax, self._contact)
            self.q, self.qd, self.effort = q, qd, applied
            if flags:
                self._limit_events(flags)
        self.k += 1
        counts["steps"] += 1

    def _braked_periods(self, n: int) -> None:
        """``n`` periods in a protective stop at once, each as :meth:`_integrate` counts a
        period without a command with the brakes on (nothing moves): held, braked, and
        stopped (not missing: no command is due while the arm is stopped)."""
        if n <= 0:
            return
        counts = self.counts
        for key in ("stopped_periods", "held_steps", "braked_steps", "steps"):
            counts[key] += n
        self.periods_without_command += n
        self.k += n
        self.effort = np.zeros(N_JOINTS)
        self.qd = np.zeros(N_JOINTS)
        self.saturation_bits = 0

    def _limit_events(self, flags: int) -> None:
        contact = self._contact
        if flags & 1:
            self.counts["position_limit_hits"] += 1
        if flags & 2:
            self.counts["position_limit_events"] += 1
            new = np.flatnonzero((contact[0] == 1.0) & (contact[1] == 0.0)).tolist()
            self._event("warn", f"joint position limit reached at joints {new}: hard stop")
        if flags & 4:
            fast = np.flatnonzero(np.abs(self.qd) > self._limits[2]).tolist()
            self._enter_protective_stop(f"joint speed limit exceeded at joints {fast}")
            self.qd = np.zeros(N_JOINTS)

    def _after_step(self, now_ns: int) -> PublishedState | None:
        max_steps = self.config.max_steps
        if max_steps and self.k >= max_steps:
            self.running = False
            self.done = True
            self._p.catchup_origin = None
            self._event("info", f"reached max_steps = {max_steps}: time stops")
            return None
        return self._publish(now_ns)

    def _publish(self, now_ns: int) -> PublishedState:
        p = self._p
        p.published_k = self.k
        p.published_ns = now_ns
        self.counts["published_states"] += 1
        return _new_tuple(PublishedState, (self.k, self.stamp0_ns + self.k * self._dt_ns, self.q, self.qd, self.effort))

    def _enter_protective_stop(self, reason: str) -> None:
        self.protective_stop = reason
        self.stop_stamp_ns = self.stamp0_ns + self.k * self._dt_ns
        self.counts["protective_stops"] += 1
        self._p.catchup_origin = None
        self._event("error", f"protective stop: {reason}")

    def _event(self, level: Level, text: str) -> None:
        self.last_event = f"step {self.k}: {text}"
        self.events.append(Event(self.k, level, text))
