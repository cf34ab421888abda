"""ur5_hardware: the simulated UR5 arm as a ROS 2 "hardware" node.

Publishes ``joint_states`` (position, velocity, and as effort the torque applied over the
last period), ``tcp_pose`` (FK of the measured joints), ``/clock`` in lockstep and
``/diagnostics``; takes torque commands on ``effort_command`` (sensor_msgs/JointState,
effort field, stamped with the state they answer) or, ros2_control style, on
``forward_effort_controller/commands`` (std_msgs/Float64MultiArray, six efforts in joint
order). Services ``~/start``, ``~/stop``, ``~/reset`` (std_srvs/Trigger).

Time modes (``use_sim_time``):

- **lockstep** (``use_sim_time: true``): this node owns time. For step k it publishes
  ``/clock`` = k dt and the state stamped k dt, waits for the command stamped k dt, then
  integrates one period and publishes step k+1. A rejected answer to step k is replaced at
  once by the last valid command (zero-order hold). A command that does not come within
  ``lockstep_wait_s`` of wall time is counted missing and held likewise. If the arm is
  then moving under a held command, the controller is not keeping up, so the arm runs on
  in real time (one period per ``dt_s`` of wall time, the command held, each period
  counted missing) until an answer to the current state arrives, which resumes lockstep,
  or the watchdog stops the arm; without that, a silent controller would cost
  ``lockstep_wait_s`` of wall time per simulated period and the 0.04 s watchdog would take
  40 x 2 s to act. With the brakes on (no valid command since the start or a reset, or a
  protective stop) nothing moves, so time waits ``lockstep_wait_s`` a period as before: a
  stack whose nodes come up late (the first ``/clock`` missed, say) gets going once they do.
- **real time** (``use_sim_time: false``): a period thread, sleeping to each due time on the
  steady clock, publishes state k at t0 + k dt, stamped with that nominal time so that
  references and commands can be matched to it. t0 is ``realtime_start_lead_s`` (0.2 s) after the start: state 0, the
  arm at rest with the brakes on, is known exactly and goes out at the start, so that the
  reference pipeline is ahead before the first period. The answer to state k, if it comes
  before the next tick, is integrated over period k at once, and the tick only publishes
  the result (the whole period is the controller's); otherwise the tick integrates period
  k with the newest valid command (zero-order hold): a command that answers an older
  state (late) or the last one held (missing). A tick more than a period late integrates
  the periods it missed too (overrun, counted missing). An answer that comes after the
  next period's due time but before that (late) tick still serves its period and is
  counted in ``answered_after_due_time``. Period, wake-up, latency and plant-step
  statistics go to ``/diagnostics``.

Safety, as on the real controller: a command with NaN/inf, the wrong length or unknown
joint names is rejected (counted, never applied); torques are clipped to the limits (150,
150, 150, 28, 28, 28 N m); with no valid command for ``command_timeout_s`` (0.04 s as the
UR driver's robot_receive_timeout, measured in the node's time: simulated time in
lockstep, wall time in real time), on ``~/stop``, or with a joint faster than its speed
limit, the arm goes to a protective stop (in real time the watchdog counts the periods the
hardware served: those a late tick of its own integrates after the fact do not count, since
no state was published for the controller to answer): brakes on (zero velocity, position held, zero
applied torque), left only through ``~/reset``. After a reset, and before the first
command, the brakes stay on until a valid command arrives (a command from before the stop
is never replayed). Joint position limits are hard stops (the joint is clipped to the
limit and its velocity zeroed). Every such event (protective stop, reset, a joint reaching
a position limit, a new kind of rejected command) is logged and published on
``/diagnostics`` at once, besides the periodic report. Time starts on ``~/start`` (or at
once with ``autostart``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from ur5_smfc.core.errors import ConfigurationError, InvalidCommandError
from ur5_smfc.core.experiment import dt_from_config, plant_from_config, robot_from_config
from ur5_smfc.core.ik import Q_HOME_RAD
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.plant import PlantState, validate_torque
from ur5_smfc.core.robot import JOINT_NAMES, N_JOINTS
from ur5_smfc.core.timing import DurationStats
from ur5_smfc.nodes.conversions import (
    effort_from_message,
    joint_state_message,
    ns_to_stamp,
    pose_message,
    stamp_to_ns,
    path_message,
)
from ur5_smfc.nodes.diagnostics import ERROR, OK, WARN, Status, connection_status, diagnostic_array
from ur5_smfc.nodes.parameters import NODE_OPTIONS, declare, section
from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, LOCKSTEP_QOS, TCP_POSE_QOS, stream_qos
from ur5_smfc.nodes.runtime import run_node, wall_timer

__all__ = ["Ur5Hardware", "main"]


class Ur5Hardware(Node):
    """The simulated arm (module docstring)."""

    def __init__(self) -> None:
        """Declare parameters, build the plant, create publishers, subscriptions, services."""
        super().__init__("ur5_hardware", **NODE_OPTIONS)
        # Real time: the period thread and the executor's callbacks take turns under this lock.
        self._lock = threading.RLock()
        self._tick_thread: threading.Thread | None = None
        self._ticks_stop = threading.Event()
        self.fatal_error: BaseException | None = None  # an error of the period thread
        self.lockstep = bool(declare(self, "use_sim_time", False, "lockstep (true) or real time (false)"))
        self.dt_s = dt_from_config(declare(self, "dt_s", 0.001, "control period [s]", 1e-4, 0.01))
        self.dt_ns = int(round(self.dt_s * 1e9))
        q0 = declare(self, "initial_positions", Q_HOME_RAD.tolist(), "joint positions at start [rad]")
        self.max_steps = declare(self, "max_steps", 0, "steps after which time stops (0: never)", 0, 10**9)
        self.command_timeout_s = declare(
            self, "command_timeout_s", 0.04, "no valid command for this long: protective stop [s]", 1e-3, 10.0
        )
        self.lockstep_wait_s = declare(
            self, "lockstep_wait_s", 2.0, "lockstep: wall time to wait for a command before holding [s]", 1e-3, 60.0
        )
        self.clock_every = declare(
            self, "clock_period_steps", 10, "lockstep: publish /clock every this many steps", 1, 1000
        )
        self.autostart = declare(
            self, "autostart", True, "start time once a controller is connected, without waiting for ~/start"
        )
        self.start_lead_s = declare(
            self, "realtime_start_lead_s", 0.2,
            "real time: state 0 goes out this long before the periods begin (0: at once) [s]", 0.0, 10.0,
        )
        self.publish_tcp = declare(self, "publish_tcp_pose", True, "publish the FK of the measured joints")
        self.tcp_batch = declare(
            self, "tcp_batch_size", 10,
            "FK poses a message: 1 publishes PoseStamped on tcp_pose, more nav_msgs/Path on tcp_path", 1, 1000,
        )
        diag_period = declare(self, "diagnostics_period_s", 1.0, "wall period of /diagnostics [s]", 0.01, 60.0)
        self.model = Ur5Model(robot_from_config(section(self, "robot")))
        self.plant = plant_from_config(section(self, "plant"), self.model, self.dt_s)
        self.limits = self.model.params.limits
        try:
            self.state = PlantState.at_rest(np.array(q0, dtype=float))
        except ValueError as exc:
            raise ConfigurationError("initial_positions", q0, "6 finite joint angles [rad]") from exc

        qos = stream_qos(self.lockstep)
        self.pub_state = self.create_publisher(JointState, "joint_states", qos)
        if self.tcp_batch == 1:
            self.pub_tcp = self.create_publisher(PoseStamped, "tcp_pose", TCP_POSE_QOS)
        else:
            self.pub_tcp = self.create_publisher(Path, "tcp_path", TCP_POSE_QOS)
        self._tcp_stamps: list[int] = []
        self._tcp_poses: list[np.ndarray] = []
        self.pub_clock = self.create_publisher(Clock, "/clock", LOCKSTEP_QOS) if self.lockstep else None
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.sub_effort = self.create_subscription(JointState, "effort_command", self._locked(self._on_effort_command), qos)
        self.sub_forward = self.create_subscription(
            Float64MultiArray, "forward_effort_controller/commands", self._locked(self._on_forward_command), qos
        )
        self.create_service(Trigger, "~/start", self._locked(self._srv_start))
        self.create_service(Trigger, "~/stop", self._locked(self._srv_stop))
        self.create_service(Trigger, "~/reset", self._locked(self._srv_reset))
        wall_timer(self, diag_period, self._locked(self._periodic_diagnostics))

        self.k = 0
        self.t0_ns = 0  # time of step 0 for the stamps (real time: the system clock)
        self.t0_steady_ns = 0  # real time: the same instant on the steady clock, for the schedule
        self.running = False
        self.done = False
        self.protective_stop = ""
        self.applied = np.zeros(N_JOINTS)
        self.last_valid_command: np.ndarray | None = None  # None: brakes on until a valid command
        self.time_without_command_s = 0.0
        self.at_position_limit = np.zeros(N_JOINTS, dtype=bool)
        self.last_event = ""
        self._warned: set[str] = set()  # warnings published since the last periodic report
        self.current_stamp_ns = -1
        self.stop_stamp_ns = -1  # stamp of the step in which the last protective stop began
        self.pending: tuple[int, np.ndarray] | None = None
        # real time: the answer to the current state came and was integrated already; the
        # next tick publishes the result
        self.advanced = False
        self.last_applied_stamp_ns = -1  # real time: stamp of the newest command applied
        self.counts = {
            "steps": 0, "commands": 0, "rejected_commands": 0, "stale_commands": 0, "duplicate_commands": 0, "answered_in_time": 0, "answered_after_due_time": 0, "late_commands": 0,
            "missing_commands": 0, "held_steps": 0, "braked_steps": 0, "saturated_steps": 0, "position_limit_hits": 0,
            "position_limit_events": 0, "protective_stops": 0, "overrun_periods": 0,
        }
        self.last_rejection = ""
        self.period_stats = DurationStats()
        self.latency_stats = DurationStats()
        self.step_stats = DurationStats()
        # real time: tick wake-up after the nominal instant t0 + k dt; tick to state published
        self.wake_stats = DurationStats()
        self.tick_stats = DurationStats()
        self._published_at = 0.0
        self._last_tick = 0.0
        self._catchup_timer = None  # lockstep: running on in real time after a missing command
        self._catchup_origin = (0.0, 0)  # (wall time [s], step) where running on began
        self._autostart_timer = wall_timer(self, 0.2, self._locked(self._autostart_once)) if self.autostart else None
        if self.lockstep:
            wall_timer(self, min(0.05, self.lockstep_wait_s / 4), self._locked(self._check_lockstep_wait))
        self.get_logger().info(
            f"{'lockstep' if self.lockstep else 'real-time'} hardware ready: dt {self.dt_s} s, "
            f"robot {self.model.params.name}, friction {self.plant.params.friction.model}"
        )

    # -- life cycle ----------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        """Never ends by itself (after ``max_steps`` time stops and the node keeps serving),
        but for an error in the period thread (``fatal_error``): the process then exits 1."""
        return self.fatal_error is not None

    def _locked(self, callback: Callable[..., Any]) -> Callable[..., Any]:
        """``callback`` run under the node's lock (it shares the state with the period thread)."""

        def run(*args: Any) -> Any:
            with self._lock:
                return callback(*args)

        return run

    def on_shutdown(self) -> None:
        """Stop the period thread, publish the FK poses still batched, log the final counts."""
        self._ticks_stop.set()
        if self._tick_thread is not None:
            self._tick_thread.join(timeout=1.0)
        with self._lock:
            self.running = False
            self._flush_tcp()
            self.get_logger().info(f"stopped at step {self.k}: {self.counts}")

    def _flush_tcp(self) -> None:
        """Publish the batched FK poses (nav_msgs/Path on tcp_path), if any."""
        if self._tcp_stamps:
            self.pub_tcp.publish(path_message(self._tcp_stamps, self._tcp_poses))
            self._tcp_stamps, self._tcp_poses = [], []

    def _autostart_once(self) -> None:
        """Start once a controller is connected: a joint_states reader and an effort writer."""
        if self.running or self.done:
            if self._autostart_timer is not None:
                self._autostart_timer.cancel()
            return
        connected = self.pub_state.get_subscription_count() > 0 and (
            self.count_publishers("effort_command") + self.count_publishers("forward_effort_controller/commands") > 0
        )
        if connected:
            if self._autostart_timer is not None:
                self._autostart_timer.cancel()
            self._start()

    def _start(self) -> None:
        self.running = True
        if self.lockstep:
            self.t0_ns = 0
            self._publish_state()
            return
        # State 0 (the arm at rest, brakes on: known exactly ahead of time) goes out now,
        # stamped with its instant t0, realtime_start_lead_s from now, when the periods
        # begin: the reference pipeline fills its lead before the first period instead of
        # racing it. The schedule runs on the steady clock (the stamps' system clock may be
        # slewed against it by a time service): the period thread wakes at t0 + k dt, and a
        # tick counts as overrun only when it is a whole period late, the criterion of the
        # sleep-loop baselines.
        lead_ns = int(round(self.start_lead_s / self.dt_s)) * self.dt_ns
        self.t0_steady_ns = time.monotonic_ns() + lead_ns
        self.t0_ns = self.get_clock().now().nanoseconds + lead_ns
        self._last_tick = time.perf_counter()
        self._publish_state()
        self._tick_thread = threading.Thread(target=self._tick_loop, name="ur5_hw_period", daemon=True)
        self._tick_thread.start()

    def _tick_loop(self) -> None:
        """Real time: the period thread. It sleeps to each tick's due time t0 + k dt on the
        steady clock and ticks under the lock; after a late tick, the next is the next due
        time still ahead. (An rclpy timer was measured here to wake 0.13 ms later than a
        thread's sleep: 0.19 ms against 0.06 ms at the median.) The thread inherits the
        process' scheduling (SCHED_FIFO where the orchestrator gives it)."""
        k = 1
        try:
            while not self._ticks_stop.is_set():
                wait_s = (self.t0_steady_ns + k * self.dt_ns - time.monotonic_ns()) * 1e-9
                if wait_s > 0.05:  # the start lead: wake at once on shutdown
                    self._ticks_stop.wait(wait_s - 0.01)
                    continue
                if wait_s > 0.0:
                    time.sleep(wait_s)
                with self._lock:
                    if not self.running or self._ticks_stop.is_set():
                        return
                    self._realtime_tick()
                k = max(k + 1, (time.monotonic_ns() - self.t0_steady_ns) // self.dt_ns + 1)
        except Exception as exc:  # noqa: BLE001 - reported, and the node exits with status 1
            self.fatal_error = exc
            self.get_logger().fatal(f"period thread failed at step {self.k}: {exc!r}; the node stops")

    # -- state out -----------------------------------------------------------------------
    def _stamp_ns(self) -> int:
        """Step k's stamp: k dt in lockstep; t0 + k dt in real time (t0: the wall time of the
        start), the nominal time of the simulated state, so that states, references and
        commands of one step share one stamp in both modes."""
        return self.t0_ns + self.k * self.dt_ns

    def _publish_state(self) -> None:
        stamp_ns = self._stamp_ns()
        self.current_stamp_ns = stamp_ns
        self.pub_state.publish(joint_state_message(stamp_ns, self.state.q, self.state.qd, self.applied))
        self._published_at = time.perf_counter()  # the command latency counts from here
        if self.pub_clock is not None and self.k % self.clock_every == 0:
            self.pub_clock.publish(Clock(clock=ns_to_stamp(stamp_ns)))
        if self.publish_tcp:
            pose = self.model.forward_kinematics(self.state.q)
            if self.tcp_batch == 1:
                self.pub_tcp.publish(pose_message(stamp_ns, pose))
            else:
                self._tcp_stamps.append(stamp_ns)
                self._tcp_poses.append(pose)
                if len(self._tcp_stamps) >= self.tcp_batch:
                    self._flush_tcp()

    # -- commands in -----------------------------------------------------------------------
    def _reject(self, stamp_ns: int, reason: str) -> None:
        """Count a rejected command (never applied); in lockstep an unusable answer to the
        current step is replaced at once by the last valid command (zero-order hold)."""
        self.counts["rejected_commands"] += 1
        if self.lockstep and self.running and stamp_ns == self.current_stamp_ns:
            self.pending = None
            self._integrate(None)
            self._after_step()
        if reason != self.last_rejection:
            self.last_rejection = reason
            self._event(f"effort command rejected: {reason}")

    def _on_effort_command(self, msg: JointState) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        try:
            _, tau = effort_from_message(msg, JOINT_NAMES)
            tau = validate_torque(tau)
        except InvalidCommandError as err:
            self._reject(stamp_ns, str(err))
            return
        self._accept(stamp_ns, tau)

    def _on_forward_command(self, msg: Float64MultiArray) -> None:
        # An unstamped ros2_control command answers the newest state.
        try:
            tau = validate_torque(np.asarray(msg.data, dtype=float))
        except InvalidCommandError as err:
            self._reject(self.current_stamp_ns, str(err))
            return
        self._accept(self.current_stamp_ns, tau)

    def _accept(self, stamp_ns: int, tau: np.ndarray) -> None:
        self.counts["commands"] += 1
        if not self.running:
            return
        current = self.current_stamp_ns
        if stamp_ns != current:
            if stamp_ns < current:
                self.counts["stale_commands"] += 1
                if not self.lockstep and not self.advanced:
                    self._keep_late(stamp_ns, tau)
            return
        if self.advanced:
            self.counts["duplicate_commands"] += 1  # this state was answered already
            return
        self.latency_stats.add(time.perf_counter() - self._published_at)
        if self.lockstep:
            self.pending = (stamp_ns, tau)
            self._end_catchup("an answer to the current state arrived: lockstep resumes")
            self._lockstep_advance()
            return
        published = (current - self.t0_ns) // self.dt_ns
        if time.monotonic_ns() >= self.t0_steady_ns + (published + 1) * self.dt_ns:
            # The next tick is due but has not run (it is late by less than a period, as
            # the sleep-loop baselines' wake-ups may be without counting as missed): the
            # answer still serves its period; counted, for the stricter reading.
            self.counts["answered_after_due_time"] += 1
        # On time: integrate now, publish at the next tick (the state of its instant). The
        # tick then only publishes, which leaves the controller the whole period.
        self.pending = None
        self.last_applied_stamp_ns = stamp_ns
        self._integrate(tau)
        self.advanced = True
        self.counts["answered_in_time"] += 1

    def _keep_late(self, stamp_ns: int, tau: np.ndarray) -> None:
        """Real time: keep a late answer for the next tick (zero-order hold of the newest
        command), unless a newer one is kept or was applied already (a reordered one)."""
        if stamp_ns > self.last_applied_stamp_ns and (self.pending is None or stamp_ns > self.pending[0]):
            self.pending = (stamp_ns, tau)

    # -- stepping --------------------------------------------------------------------------
    def _integrate(self, tau: np.ndarray | None, served: bool = True) -> None:
        """One period with ``tau`` (None: hold the last valid command), watchdog and limits.

        ``served``: False for a period a late real-time tick integrates after the fact
        (overrun): the hardware itself was not running then, so the controller had no state
        to answer, and the watchdog does not count it against the controller. Brakes
        (position held, zero velocity, zero applied torque) in a protective stop and while
        there is no valid command to hold (before the first one, after a reset)."""
        if tau is None:
            self.counts["held_steps"] += 1
            if served:
                self.time_without_command_s += self.dt_s
            tau = self.last_valid_command
        else:
            self.last_valid_command = tau
            self.time_without_command_s = 0.0
        if not self.protective_stop and self.time_without_command_s >= self.command_timeout_s - 1e-12:
            self._enter_protective_stop(f"no valid command for {self.time_without_command_s:.3f} s")
        t0 = time.perf_counter()
        if self.protective_stop or tau is None:
            self.counts["braked_steps"] += 1
            self.applied = np.zeros(N_JOINTS)
            self.state = PlantState(q=self.state.q, qd=np.zeros(N_JOINTS), t_s=self.state.t_s + self.dt_s)
        else:
            result = self.plant.step(self.state, tau)
            self.applied = result.applied_torque_nm
            if np.any(result.saturated):
                self.counts["saturated_steps"] += 1
            self.state = self._apply_limits(result.state)
        self.step_stats.add(time.perf_counter() - t0)
        self.k += 1
        self.counts["steps"] += 1

    def _apply_limits(self, state: PlantState) -> PlantState:
        """Position limits as hard stops (clip, zero that joint's velocity); a joint faster
        than its speed limit: protective stop. A joint coming into contact with a limit is
        an event; resting against it is counted (``position_limit_hits``, steps)."""
        q, qd = np.array(state.q), np.array(state.qd)
        low, high = self.limits.position_lower_rad, self.limits.position_upper_rad
        hit = (q < low) | (q > high)
        if np.any(hit):
            self.counts["position_limit_hits"] += 1
            q = np.clip(q, low, high)
            qd[hit] = 0.0
        contact = (q <= low) | (q >= high)
        new = contact & ~self.at_position_limit
        self.at_position_limit = contact
        if np.any(new):
            self.counts["position_limit_events"] += 1
            self._event(f"joint position limit reached at joints {np.flatnonzero(new).tolist()}: hard stop")
        fast = np.abs(qd) > self.limits.speed_rad_s
        if np.any(fast):
            self._enter_protective_stop(f"joint speed limit exceeded at joints {np.flatnonzero(fast).tolist()}")
            qd = np.zeros(N_JOINTS)
        return PlantState(q=q, qd=qd, t_s=state.t_s)

    def _event(self, text: str, level: bytes = WARN) -> None:
        """Log ``text`` and publish it on /diagnostics at once (``last_event``).

        Warnings (rejections, limit contacts) that can repeat every period are logged and
        published once a diagnostics period each; their counters count every one."""
        self.last_event = f"step {self.k}: {text}"
        if level == WARN:
            if text in self._warned:
                return
            self._warned.add(text)
            self.get_logger().warn(text)
        elif level == ERROR:
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)
        self._publish_diagnostics()

    def _enter_protective_stop(self, reason: str) -> None:
        self.protective_stop = reason
        self.stop_stamp_ns = self._stamp_ns()
        self.counts["protective_stops"] += 1
        self._end_catchup("")
        self._event(f"protective stop: {reason}", ERROR)

    def _lockstep_advance(self) -> None:
        pending, self.pending = self.pending, None
        self._integrate(None if pending is None else pending[1])
        self._after_step()

    def _check_lockstep_wait(self) -> None:
        if not self.running or self._catchup_timer is not None:
            return
        if time.perf_counter() - self._published_at < self.lockstep_wait_s:
            return
        self.counts["missing_commands"] += 1
        self._integrate(None)
        self._after_step()
        if self.running and not self.protective_stop and self.last_valid_command is not None:
            self._event(
                f"no command within lockstep_wait_s = {self.lockstep_wait_s} s: running on in real time "
                "with the last valid command held"
            )
            self._catchup_origin = (time.perf_counter(), self.k)
            self._catchup_timer = wall_timer(self, self.dt_s, self._locked(self._lockstep_catchup))

    def _lockstep_catchup(self) -> None:
        """Lockstep with the controller lost: the held command, one period per dt of wall
        time (the periods a late tick missed are integrated too, as in real time)."""
        start_s, start_k = self._catchup_origin
        target = start_k + int((time.perf_counter() - start_s) / self.dt_s)
        while self.running and not self.protective_stop:
            self.counts["missing_commands"] += 1
            self._integrate(None)
            if self.k >= target or (self.max_steps and self.k >= self.max_steps):
                break
        self._after_step()
        if not self.running or self.protective_stop:
            self._end_catchup("")

    def _end_catchup(self, why: str) -> None:
        if self._catchup_timer is None:
            return
        self._catchup_timer.cancel()
        self.destroy_timer(self._catchup_timer)
        self._catchup_timer = None
        if why:
            self._event(why, OK)

    def _after_step(self) -> None:
        if self.max_steps and self.k >= self.max_steps:
            self.running = False
            self.done = True
            self._flush_tcp()
            self.get_logger().info(f"reached max_steps = {self.max_steps}: time stops")
            self._publish_diagnostics()
            return
        self._publish_state()

    def _realtime_tick(self) -> None:
        """Advance to the step the wall clock has reached: time passes whether or not the
        computer keeps up, so after a late tick the missed periods are integrated too, with
        the command held (each counted as missing), and state stamps stay within a period
        of the wall clock."""
        if not self.running:
            return
        since_t0_ns = time.monotonic_ns() - self.t0_steady_ns  # on the steady clock
        now = time.perf_counter()
        self.period_stats.add(now - self._last_tick)
        self._last_tick = now
        published = (self.current_stamp_ns - self.t0_ns) // self.dt_ns  # the step published last
        self.wake_stats.add((since_t0_ns - (published + 1) * self.dt_ns) * 1e-9)  # this tick is due one period on
        target = since_t0_ns // self.dt_ns
        if self.advanced:
            self.advanced = False  # the answer came in time: its period is integrated
            self.pending = None
        else:
            pending, self.pending = self.pending, None
            if pending is None:
                self.counts["missing_commands"] += 1
                self._integrate(None)
            else:  # the newest command answers an older state: late, but newer than nothing
                self.counts["late_commands"] += 1
                self.last_applied_stamp_ns = pending[0]
                self._integrate(pending[1])
        while self.k < target and not (self.max_steps and self.k >= self.max_steps):
            self.counts["missing_commands"] += 1
            self.counts["overrun_periods"] += 1
            self._integrate(None, served=False)
        self._after_step()
        self.tick_stats.add(self._published_at - now)

    # -- services --------------------------------------------------------------------------
    def _srv_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        if self.running or self.done:
            response.success, response.message = False, "already started"
        else:
            self._start()
            response.success, response.message = True, "time started"
        return response

    def _srv_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        self._enter_protective_stop("stop requested on ~/stop")
        response.success, response.message = True, "protective stop"
        return response

    def _srv_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        was = self.protective_stop
        self.protective_stop = ""
        self.time_without_command_s = 0.0
        self.last_valid_command = None  # brakes stay on until a fresh valid command
        self.pending = None  # nor is a late answer kept from before the reset applied
        response.success = True
        response.message = f"reset from protective stop ({was})" if was else "nothing to reset"
        self._event(response.message, OK)
        return response

    # -- diagnostics -----------------------------------------------------------------------
    def _periodic_diagnostics(self) -> None:
        self._warned.clear()
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        level = ERROR if self.protective_stop else (WARN if self.counts["rejected_commands"] else OK)
        timing = {**{f"period_{k}": v for k, v in self.period_stats.summary_us().items()}}
        timing.update({f"latency_{k}": v for k, v in self.latency_stats.summary_us().items()})
        timing.update({f"plant_step_{k}": v for k, v in self.step_stats.summary_us().items()})
        if not self.lockstep:
            timing.update({f"wake_delay_{k}": v for k, v in self.wake_stats.summary_us().items()})
            timing.update({f"tick_to_publish_{k}": v for k, v in self.tick_stats.summary_us().items()})
        msg = diagnostic_array(
            self.get_clock().now().to_msg(),
            [
                Status(
                    "ur5_hardware: state",
                    "ur5_sim",
                    level,
                    self.protective_stop or ("running" if self.running else ("finished" if self.done else "waiting")),
                    {
                        "step": self.k,
                        "stamp_ns": self.current_stamp_ns,
                        "finished": self.done,
                        "mode": "lockstep" if self.lockstep else "realtime",
                        "protective_stop": bool(self.protective_stop),
                        "protective_stop_stamp_ns": self.stop_stamp_ns,
                        "brakes_on": bool(self.protective_stop) or self.last_valid_command is None,
                        "time_without_command_s": round(self.time_without_command_s, 9),
                        "joints_at_position_limit": np.flatnonzero(self.at_position_limit).tolist(),
                        "last_rejection": self.last_rejection,
                        "last_event": self.last_event,
                        **self.counts,
                    },
                ),
                Status("ur5_hardware: timing", "ur5_sim", OK, "statistics in microseconds", timing),
                connection_status(
                    "ur5_hardware",
                    [p for p in (self.pub_state, self.pub_tcp, self.pub_clock) if p is not None],
                    [self.sub_effort, self.sub_forward],
                ),
            ],
        )
        self.pub_diag.publish(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``ur5_hardware``."""
    return run_node(Ur5Hardware, "ur5_hardware", args)


if __name__ == "__main__":
    raise SystemExit(main())
