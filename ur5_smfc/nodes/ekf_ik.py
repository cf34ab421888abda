"""ekf_ik: EKF inverse kinematics as a stream, Cartesian reference in, joint reference out.

Subscribes ``cartesian_reference`` (PoseStamped) and ``cartesian_path`` (nav_msgs/Path, the
trajectory publisher's batches); runs each pose, in order, through
:class:`~ur5_smfc.core.reference_stream.ReferenceStream` (IK warm-started from the last
valid solution, backward differences for velocity and acceleration) and publishes
``joint_reference``: one JointTrajectory a message received, a point a pose, stamped as it.
A pose not reached (``IkResult.reached`` false) or malformed is held: the last valid
position at rest, never a NaN or an iterate short of the target precision; counted and
reported at once on /diagnostics (WARN while it lasts). A failed first pose has nothing to
hold: nothing is published for it. Parameters: ``dt_s``, ``diagnostics_period_s``, the
``robot.*`` and ``ik.*`` sections (``ik.solver: ekf|lm``, ``ik.seed_rad``, solver options).

See ``docs/nodes.md`` (faults, recovery, diagnostics) and ``docs/references.md``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from ur5_smfc.core.errors import UnreachablePoseError
from ur5_smfc.core.ik_config import ik_from_config
from ur5_smfc.core.robot import robot_from_config
from ur5_smfc.core.ik import InvalidIkInputError
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.reference_stream import ReferenceStream
from ur5_smfc.core.timing import DurationStats, check_period_s
from ur5_smfc.nodes.conversions import joint_trajectory_message, pose_from_message, poses_from_path, stamp_to_ns
from ur5_smfc.nodes.diagnostics import (  # noqa: I001
    OK, WARN, CountedPublisher, Status, connection_status, diagnostic_array, final_report,
)
from ur5_smfc.nodes.parameters import node_options, declare_parameters, help_text, node_sections
from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, REFERENCE_QOS
from ur5_smfc.nodes.runtime import diagnostics_timer, run_node
from ur5_smfc.nodes.settings import EKF_IK, SUMMARIES

__all__ = ["EkfIkNode", "main"]


class EkfIkNode(Node):
    """The IK stream (module docstring)."""

    def __init__(self) -> None:
        """Declare parameters, build the solver, subscribe."""
        super().__init__("ekf_ik", **node_options())
        v = declare_parameters(self, EKF_IK)
        self.dt_s = check_period_s(v["dt_s"])
        diag_period = v["diagnostics_period_s"]
        sections = node_sections(self)
        model = Ur5Model(robot_from_config(sections["robot"]))
        ik, seed = ik_from_config(sections["ik"], model)
        self.stream = ReferenceStream(ik, self.dt_s, seed)
        self.state = self.stream.initial_state()
        self.pub = CountedPublisher(self.create_publisher(JointTrajectory, "joint_reference", REFERENCE_QOS))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.sub_pose = self.create_subscription(PoseStamped, "cartesian_reference", self._on_pose, REFERENCE_QOS)
        self.sub_path = self.create_subscription(Path, "cartesian_path", self._on_path, REFERENCE_QOS)
        diagnostics_timer(self, diag_period, self._publish_diagnostics)
        self.solved = 0
        self.start_failures = 0
        self.iterations_total = 0
        self.iterations_max = 0
        self.last_error = ""
        self.solve_stats = DurationStats()
        self.get_logger().info(f"{type(ik).__name__} ready, seed {seed.round(4).tolist()}")

    @property
    def finished(self) -> bool:
        """Serves until stopped."""
        return False

    def on_shutdown(self) -> None:
        """Publish the final counts once the readers have every reference (1 s at most); log the totals."""
        final_report([self.pub], self._publish_diagnostics, self.pub_diag)
        self.get_logger().info(f"solved {self.solved} poses, {self.state.failures} held after failures")

    def _on_pose(self, msg: PoseStamped) -> None:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        try:
            _, pose = pose_from_message(msg)
        except ValueError:
            pose = np.full((4, 4), np.nan)  # not a rotation: malformed, held by the stream
        self._solve_and_publish([(stamp_ns, pose)])

    def _on_path(self, msg: Path) -> None:
        if msg.poses:
            self._solve_and_publish(poses_from_path(msg))

    def _solve_and_publish(self, poses: list[tuple[int, np.ndarray]]) -> None:
        """Run the reference stream over ``poses`` in order; publish one JointTrajectory."""
        stamps: list[int] = []
        references = []
        for stamp_ns, pose in poses:
            t0 = time.perf_counter()
            try:
                step, self.state = self.stream.step(self.state, pose)
            except UnreachablePoseError as err:
                self._nothing_to_hold(f"first pose not reached (at {stamp_ns * 1e-9:.3f} s): {err}")
                continue
            except InvalidIkInputError as err:
                self._nothing_to_hold(f"malformed first pose (at {stamp_ns * 1e-9:.3f} s): {err}")
                continue
            self.solve_stats.add(time.perf_counter() - t0)
            if step.ik is not None:
                self.solved += 1
                self.iterations_total += step.ik.iterations
                self.iterations_max = max(self.iterations_max, step.ik.iterations)
            if step.held:
                self.last_error = f"pose at {stamp_ns * 1e-9:.3f} s: {step.error}"
                if self.state.consecutive_failures == 1:
                    self.get_logger().warn(f"{self.last_error}: holding the last valid reference")
                    self._publish_diagnostics()
            elif step.recovered:
                self.get_logger().info(f"pose at {stamp_ns * 1e-9:.3f} s reached again: reference recovered")
                self._publish_diagnostics()
            ref = step.reference
            stamps.append(stamp_ns)
            references.append((ref.q, ref.qd, ref.qdd))
        if stamps:
            self.pub.publish(joint_trajectory_message(stamps, references))

    def _nothing_to_hold(self, why: str) -> None:
        self.start_failures += 1
        self.last_error = why
        self.get_logger().error(f"{why}; no valid reference yet, nothing published")
        self._publish_diagnostics()

    def _publish_diagnostics(self, final: bool = False) -> None:
        failures = self.state.failures + self.start_failures
        values = {
            "poses_solved": self.solved,
            "failures": failures,
            "consecutive_failures": self.state.consecutive_failures,
            "first_pose_failures": self.start_failures,
            "recoveries": self.state.recoveries,
            "iterations_mean": self.iterations_total / self.solved if self.solved else 0.0,
            "iterations_max": self.iterations_max,
            "last_error": self.last_error,
            **{f"solve_{k}": v for k, v in self.solve_stats.summary_us().items()},
        }
        # the present: failing now, or nothing valid yet after a failed first pose
        level = WARN if self.state.consecutive_failures or (self.start_failures and self.state.last_valid_q is None) else OK
        message = "holding last valid reference" if self.state.consecutive_failures else "ok"
        self.pub_diag.publish(
            diagnostic_array(
                self.get_clock().now().to_msg(),
                [
                    Status("ekf_ik: solver", "ekf_ik", level, message, values),
                    connection_status("ekf_ik", [self.pub], [self.sub_pose, self.sub_path], final),
                ],
            )
        )


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``ekf_ik``."""
    text = help_text("ekf_ik", SUMMARIES["ekf_ik"], EKF_IK)
    return run_node(EkfIkNode, "ekf_ik", args, text)


if __name__ == "__main__":
    raise SystemExit(main())
