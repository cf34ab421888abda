"""smfc_controller: the joint-space control law at the control rate (SMFC, SMC or PD).

Subscribes ``joint_states`` and ``joint_reference``; publishes ``effort_command``
(sensor_msgs/JointState, effort field [N m], header.stamp = the stamp of the state it
answers). The law is :func:`ur5_smfc.core.control.control_law_from_config` on the
controller's nominal model (``uncertainty.*``: every element of M, C qd, G scaled by a
factor drawn once in [1 - e, 1 + e] from a seed), one pure step per state.

- lockstep: the command for state k is computed once both the state and the reference
  stamped k are held (whichever comes last triggers it); states and references are
  consumed in stamp order.
- real time: each state is answered at once, with the reference of its own stamp when it
  came already, else the newest older one (counted as a late reference); a state ahead of
  its instant (the hardware's start lead) whose reference has not come yet is answered
  when that reference comes. If that
  reference is older than ``max_reference_age_s`` (or none came yet), or the state itself
  is older than ``max_state_age_s`` by the node clock, the controller holds safely instead:
  tau = G_n(q) - ``hold_damping_nm_s_rad`` qd (gravity compensation with damping, no
  tracking, adaptation frozen), and reports it: a log line and a ``/diagnostics`` report
  at once when holding begins (and when its cause changes) and when tracking resumes;
  ``holding``, ``hold_reason``, ``holds`` in every report. In lockstep nothing can be
  stale (time moves only when the controller answers); a reference that never comes
  leaves the state unanswered, and the hardware's watchdog stops the arm.

Inputs that are not usable (unknown joint names, wrong lengths, NaN or infinite values)
are rejected, counted (``rejected_inputs``) and reported, never used. A bad parameter
stops the node at start-up (exit status 2) with a message naming the parameter and the
allowed range.

Parameters: ``law`` (smfc | smc | pd; overrides ``controller.law``), ``dt_s``, the
``robot.*``, ``uncertainty.*`` and ``controller.*`` sections.
"""

from __future__ import annotations

from collections.abc import Sequence

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ur5_smfc.core.control import control_law_from_config, hold_torque
from ur5_smfc.core.errors import ConfigurationError, InvalidCommandError
from ur5_smfc.core.experiment import dt_from_config, nominal_model_from_config, robot_from_config
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.timing import DurationStats
from ur5_smfc.nodes.conversions import (
    effort_command_message,
    joint_reference_points,
    joint_state_arrays,
)
from ur5_smfc.nodes.diagnostics import OK, WARN, Status, connection_status, diagnostic_array
from ur5_smfc.nodes.parameters import NODE_OPTIONS, declare, section
from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, REFERENCE_QOS, stream_qos
from ur5_smfc.nodes.runtime import run_node, wall_timer

__all__ = ["LAWS", "SmfcController", "main"]

LAWS = ("smfc", "smc", "pd")


class SmfcController(Node):
    """The controller (module docstring)."""

    def __init__(self) -> None:
        """Declare parameters, build the nominal model and the law, subscribe."""
        super().__init__("smfc_controller", **NODE_OPTIONS)
        self.lockstep = bool(declare(self, "use_sim_time", False, "lockstep (true) or real time (false)"))
        self.dt_s = dt_from_config(declare(self, "dt_s", 0.001, "control period [s]", 1e-4, 0.01))
        config = section(self, "controller")
        law = declare(self, "law", str(config.get("law", "smfc")), "control law: smfc, smc or pd")
        if law not in LAWS:
            raise ConfigurationError("law", law, "one of smfc, smc, pd")
        if config.get("law", law) != law:
            self.get_logger().info(f"law:={law} overrides controller.law={config['law']}: {law} with its defaults")
            config = {}
        config = {**config, "law": law}
        self.max_reference_age_s = declare(
            self, "max_reference_age_s", 0.02, "real time: older references are stale [s]", 1e-4, 10.0
        )
        self.max_reference_age_ns = int(round(self.max_reference_age_s * 1e9))
        self.max_state_age_s = declare(self, "max_state_age_s", 0.02, "real time: older states are stale [s]", 1e-4, 10.0)
        self.hold_damping = declare(
            self, "hold_damping_nm_s_rad", 5.0, "damping of the safe hold [N m s/rad]", 0.0, 1000.0
        )
        diag_period = declare(self, "diagnostics_period_s", 1.0, "wall period of /diagnostics [s]", 0.01, 60.0)
        model = Ur5Model(robot_from_config(section(self, "robot")))
        self.nominal = nominal_model_from_config(section(self, "uncertainty"), model)
        self.law_name = law
        self.law = control_law_from_config(config, self.nominal)
        self.law_state = self.law.initial_state()
        qos = stream_qos(self.lockstep)
        self.pub = self.create_publisher(JointState, "effort_command", qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.sub_state = self.create_subscription(JointState, "joint_states", self._on_state, qos)
        self.sub_reference = self.create_subscription(JointTrajectory, "joint_reference", self._on_reference, REFERENCE_QOS)
        wall_timer(self, diag_period, self._publish_diagnostics)
        self.states: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.references: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.counts = {"commands": 0, "holds": 0, "rejected_inputs": 0, "waited_for_reference": 0, "late_references": 0}
        self.last_issue = ""
        self.hold_reason = ""  # why the last state was answered with the safe hold ("" while tracking)
        self._last_rejection = ""
        self.newest_reference_ns: int | None = None
        # state_delay: real time, wall time at the state's arrival minus its stamp (its
        # nominal instant); answer: from the state's arrival to the command published
        self.state_delay_stats = DurationStats()
        self.answer_stats = DurationStats()
        self._received_at = 0.0
        self._early_state: tuple[int, np.ndarray, np.ndarray] | None = None  # real time, see _on_state
        self.get_logger().info(f"{law} controller ready ({'lockstep' if self.lockstep else 'real time'})")

    @property
    def finished(self) -> bool:
        """Serves until stopped."""
        return False

    def on_shutdown(self) -> None:
        """Log the totals."""
        self.get_logger().info(f"{self.counts}")

    def _bad_input(self, what: str, err: Exception) -> None:
        self.counts["rejected_inputs"] += 1
        issue = f"{what} rejected: {err}"
        self.last_issue = issue
        if issue != self._last_rejection:  # one log line per kind of bad input, not per message
            self._last_rejection = issue
            self.get_logger().warn(issue)

    def _on_state(self, msg: JointState) -> None:
        self._received_at = time.perf_counter()
        try:
            stamp, q, qd = joint_state_arrays(msg)
        except InvalidCommandError as err:
            self._bad_input("joint state", err)
            return
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            self._bad_input("joint state", ValueError("non-finite values"))
            return
        if self.lockstep:
            self.states[stamp] = (q, qd)
            if stamp not in self.references:
                self.counts["waited_for_reference"] += 1
            self._answer_ready(stamp)
            return
        oldest_usable_ns = stamp - self.max_reference_age_ns
        refs = self.references
        while refs:  # references come in stamp order: the first ones are the oldest
            first = next(iter(refs))
            if first >= oldest_usable_ns:
                break
            del refs[first]  # too old to be used for this or any later state
        age_state = (self.get_clock().now().nanoseconds - stamp) * 1e-9
        self.state_delay_stats.add(age_state)
        if age_state > self.max_state_age_s:
            self._hold(stamp, q, qd, "stale state", f"{age_state * 1e3:.1f} ms old, bound {self.max_state_age_s} s")
            return
        ref = self.references.get(stamp)
        if ref is None and age_state < 0.0:
            # A state ahead of its instant (the hardware's start lead: state 0 at rest goes
            # out before the periods begin): its reference is on the way; answer on arrival.
            self._early_state = (stamp, q, qd)
            return
        if ref is None:
            older = [k for k in self.references if oldest_usable_ns <= k < stamp]
            if not older:
                newest = self.newest_reference_ns
                if newest is not None and newest < stamp:
                    age_ms = (stamp - newest) * 1e-6
                    detail = f"newest {age_ms:.1f} ms older than the state, bound {self.max_reference_age_s} s"
                    self._hold(stamp, q, qd, "stale reference", detail)
                else:
                    self._hold(stamp, q, qd, "no reference", "none for this state yet")
                return
            self.counts["late_references"] += 1
            ref = self.references[max(older)]
        self._command(stamp, q, qd, ref)

    def _on_reference(self, msg: JointTrajectory) -> None:
        """Store every point of the message, each for its instant header + time_from_start."""
        try:
            points = joint_reference_points(msg)
        except InvalidCommandError as err:
            self._bad_input("joint reference", err)
            return
        for stamp, q_d, qd_d, qdd_d in points:
            ref = (q_d, qd_d, qdd_d)
            if not (np.all(np.isfinite(q_d)) and np.all(np.isfinite(qd_d)) and np.all(np.isfinite(qdd_d))):
                self._bad_input("joint reference", ValueError("non-finite values"))
                continue
            self.references[stamp] = ref
            self.newest_reference_ns = stamp if self.newest_reference_ns is None else max(stamp, self.newest_reference_ns)
            if self.lockstep:
                self._answer_ready(stamp)
            elif self._early_state is not None and self._early_state[0] == stamp:
                early, self._early_state = self._early_state, None
                self._received_at = time.perf_counter()
                self._command(early[0], early[1], early[2], ref)

    def _answer_ready(self, stamp: int) -> None:
        if stamp in self.states and stamp in self.references:
            q, qd = self.states.pop(stamp)
            self._command(stamp, q, qd, self.references.pop(stamp))
            refs = self.references
            while refs and next(iter(refs)) < stamp:  # stamp order: the oldest first
                del refs[next(iter(refs))]

    def _command(self, stamp: int, q: np.ndarray, qd: np.ndarray, ref: tuple[np.ndarray, ...]) -> None:
        # The command goes out first, the law's update (the SMFC's adaptation) after it.
        tau, pending = self.law.torque(self.law_state, (q, qd), ref)
        self.pub.publish(effort_command_message(stamp, tau))
        self.answer_stats.add(time.perf_counter() - self._received_at)
        self.law_state = self.law.update(self.law_state, pending, self.dt_s)
        self.counts["commands"] += 1
        if self.hold_reason:
            self.get_logger().info(f"tracking again after holding ({self.hold_reason})")
            self.hold_reason = ""
            self._publish_diagnostics()

    def _hold(self, stamp: int, q: np.ndarray, qd: np.ndarray, reason: str, detail: str) -> None:
        """Answer state ``stamp`` with the safe hold: gravity compensation with damping."""
        tau = hold_torque(self.nominal, q, qd, self.hold_damping)
        self.pub.publish(effort_command_message(stamp, tau))
        self.answer_stats.add(time.perf_counter() - self._received_at)
        self.counts["holds"] += 1
        self.last_issue = f"{reason} ({detail})"
        if reason != self.hold_reason:  # report when holding begins or its cause changes
            self.hold_reason = reason
            self.get_logger().warn(f"holding (gravity compensation with damping): {self.last_issue}")
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        level = WARN if self.counts["holds"] or self.counts["rejected_inputs"] else OK
        values = {"law": self.law_name, "holding": bool(self.hold_reason), "hold_reason": self.hold_reason,
                  **self.counts, "last_issue": self.last_issue,
                  "pending_states": len(self.states), "pending_references": len(self.references)}
        timing = {f"answer_{k}": v for k, v in self.answer_stats.summary_us().items()}
        if not self.lockstep:
            timing.update({f"state_delay_{k}": v for k, v in self.state_delay_stats.summary_us().items()})
        self.pub_diag.publish(
            diagnostic_array(
                self.get_clock().now().to_msg(),
                [
                    Status(
                        "smfc_controller: law", "smfc_controller", level,
                        f"holding: {self.last_issue}" if self.hold_reason else (self.last_issue or "ok"), values,
                    ),
                    Status("smfc_controller: timing", "smfc_controller", OK, "statistics in microseconds", timing),
                    connection_status("smfc_controller", [self.pub], [self.sub_state, self.sub_reference]),
                ],
            )
        )


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``smfc_controller``."""
    return run_node(SmfcController, "smfc_controller", args)


if __name__ == "__main__":
    raise SystemExit(main())
