"""trajectory_publisher: the Cartesian reference poses, stamped on the arm's time.

The pose of step j, stamped j dt, is the ``trajectory.*`` section's pose at t_j = j dt
(``core.trajectory``; default: the paper's trajectory 2 with radius 0.1 m), published in
order, ``batch_size`` poses a message (10: nav_msgs/Path on ``cartesian_path``; 1: one
PoseStamped a message on ``cartesian_reference``), at most ``lead_steps`` ahead of time:

- lockstep (``use_sim_time: true``): on hearing step k of ``/clock``, every pose up to
  step k + ``lead_steps``;
- real time: t0 is the stamp of the first ``joint_states`` (the arm's step 0); a wall timer
  of period ``batch_size`` x ``dt_s`` publishes every pose up to ``lead_steps`` periods
  ahead of the wall clock.

After the last pose nothing more is published. See ``docs/nodes.md`` (the parameters).
"""

from __future__ import annotations

from collections.abc import Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.timing import check_period_s, n_steps, step_time_s
from ur5_smfc.core.trajectory import trajectory_from_config
from ur5_smfc.core.markers import tcp_markers
from ur5_smfc.nodes.conversions import marker_array_message, path_message, pose_message, stamp_to_ns
from ur5_smfc.nodes.diagnostics import (  # noqa: I001
    OK, CountedPublisher, Status, connection_status, diagnostic_array, final_report,
)
from ur5_smfc.nodes.parameters import node_options, declare_parameters, help_text, node_sections
from ur5_smfc.nodes.qos import DIAGNOSTICS_QOS, LOCKSTEP_QOS, MARKER_QOS, REFERENCE_QOS, stream_qos
from ur5_smfc.nodes.runtime import diagnostics_timer, run_node, wall_timer
from ur5_smfc.nodes.settings import SUMMARIES, TRAJECTORY_PUBLISHER

__all__ = ["DEFAULT_TRAJECTORY", "TrajectoryPublisherNode", "main"]

#: The default experiment's reference: the paper's trajectory 2 at radius 0.1 m.
DEFAULT_TRAJECTORY = {"kind": "paper_2", "radius_m": 0.1}


class TrajectoryPublisherNode(Node):
    """Publishes the reference poses (module docstring)."""

    def __init__(self) -> None:
        """Declare parameters, build the trajectory, start following time."""
        super().__init__("trajectory_publisher", **node_options())
        v = declare_parameters(self, TRAJECTORY_PUBLISHER)
        self.lockstep = v["use_sim_time"]
        self.dt_s = check_period_s(v["dt_s"])
        self.dt_ns = int(round(self.dt_s * 1e9))
        self.lead_steps, self.frame_id, self.batch = v["lead_steps"], v["frame_id"], v["batch_size"]
        config = node_sections(self)["trajectory"] or dict(DEFAULT_TRAJECTORY)
        self.trajectory = trajectory_from_config(config)
        self.steps = n_steps(self.trajectory.duration_s, self.dt_s)
        self.next_step = 0
        if self.batch > 1 and self.batch > self.lead_steps:
            raise ConfigurationError("batch_size", self.batch, f"at most lead_steps = {self.lead_steps}")
        if self.batch == 1:
            self.pub = CountedPublisher(self.create_publisher(PoseStamped, "cartesian_reference", REFERENCE_QOS))
        else:
            self.pub = CountedPublisher(self.create_publisher(Path, "cartesian_path", REFERENCE_QOS))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        diagnostics_timer(self, v["diagnostics_period_s"], self._publish_diagnostics)
        self.pub_markers = self.create_publisher(MarkerArray, "/tcp_markers", MARKER_QOS)  # the desired TCP path
        wall_timer(self, 0.5, self._publish_markers)
        if self.lockstep:
            self._input = self.create_subscription(Clock, "/clock", self._on_clock, LOCKSTEP_QOS)
        else:
            self._timer = None
            self._input = self.create_subscription(JointState, "joint_states", self._on_first_state, stream_qos(False))
        self.get_logger().info(
            f"{config.get('kind')} trajectory, {self.trajectory.duration_s:.3f} s = {self.steps} steps, "
            f"{'lockstep' if self.lockstep else 'real time'}"
        )

    @property
    def finished(self) -> bool:
        """Keeps running after the last pose (the orchestrator ends it)."""
        return False

    def on_shutdown(self) -> None:
        """Publish the final counts once the readers have every pose (1 s at most); log how far it got."""
        final_report([self.pub], self._publish_diagnostics, self.pub_diag)
        self.get_logger().info(f"published {self.next_step} of {self.steps} poses")

    def _publish_diagnostics(self, final: bool = False) -> None:
        values = {"published": self.next_step, "steps": self.steps, "duration_s": self.trajectory.duration_s}
        self.pub_diag.publish(
            diagnostic_array(
                self.get_clock().now().to_msg(),
                [
                    Status("trajectory_publisher: reference", "trajectory_publisher", OK, "ok", values),
                    connection_status("trajectory_publisher", [self.pub], [self._input] if self._input else [], final),
                ],
            )
        )

    def _publish_markers(self) -> None:
        """The desired path published so far (every 10 ms) and its newest point."""
        if self.next_step == 0:
            return
        times = [step_time_s(k, self.dt_s) for k in range(0, self.next_step, 10)]
        points = self.trajectory.sample_many(times).position
        stamp = getattr(self, "t0_ns", 0) + (self.next_step - 1) * self.dt_ns
        self.pub_markers.publish(marker_array_message(tcp_markers("desired", points, stamp, self.frame_id)))

    def _publish_up_to(self, horizon: int, t0_ns: int) -> None:
        """Publish, in order and in batches, every pose of step <= ``horizon`` (stamped
        t0 + j dt); a batch goes out once its last pose is within the horizon, the last
        (partial) batch at the end of the trajectory."""
        horizon = min(horizon, self.steps - 1)
        while self.next_step <= horizon:
            count = min(self.batch, self.steps - self.next_step)
            if self.next_step + count - 1 > horizon:
                return
            ks = range(self.next_step, self.next_step + count)
            stamps = [t0_ns + k * self.dt_ns for k in ks]
            poses = self.trajectory.sample_many([step_time_s(k, self.dt_s) for k in ks]).poses
            if self.batch == 1:
                self.pub.publish(pose_message(stamps[0], poses[0], self.frame_id))
            else:
                self.pub.publish(path_message(stamps, poses, self.frame_id))
            self.next_step += count

    def _on_clock(self, msg: Clock) -> None:
        self._publish_up_to(stamp_to_ns(msg.clock) // self.dt_ns + self.lead_steps, 0)

    def _on_first_state(self, msg: JointState) -> None:
        if self._timer is None:
            # One state gives t0; 1,000 more a second would only cost CPU.
            self.destroy_subscription(self._input)
            self._input = None
            self.t0_ns = stamp_to_ns(msg.header.stamp)
            # A batch is due every batch_size periods: waking more often only costs CPU,
            # which the 1 kHz loop needs (lead_steps >= batch_size keeps the IK supplied).
            self._timer = wall_timer(self, self.dt_s * self.batch, self._tick)
            self._tick()

    def _tick(self) -> None:
        now_step = (self.get_clock().now().nanoseconds - self.t0_ns) // self.dt_ns
        self._publish_up_to(now_step + self.lead_steps, self.t0_ns)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``trajectory_publisher``."""
    return run_node(TrajectoryPublisherNode, "trajectory_publisher", args,
                    help_text("trajectory_publisher", SUMMARIES["trajectory_publisher"], TRAJECTORY_PUBLISHER))


if __name__ == "__main__":
    raise SystemExit(main())
