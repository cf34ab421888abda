"""trajectory_publisher: the Cartesian reference (``cartesian_reference``, PoseStamped).

Parameters: ``dt_s``, the ``trajectory.*`` section (``core.trajectory`` configuration;
default: the paper's trajectory 2 with radius 0.1 m), ``lead_steps``, ``frame_id``.

- lockstep (``use_sim_time: true``): follows ``/clock``: on hearing step k it publishes, in
  order, every pose up to step k + ``lead_steps`` (the first burst at step 0), stamped
  j dt with the pose at t_j = j dt. Staying a bounded number of steps ahead keeps the IK
  node busy while the controller and the arm exchange the current step, without flooding.
- real time: a wall timer of period ``dt_s`` publishes the pose of step j at each tick,
  stamped with the node clock.

After the last pose (t = duration) nothing more is published.
"""

from __future__ import annotations

from collections.abc import Sequence

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ur5_smfc.core.experiment import dt_from_config, n_steps
from ur5_smfc.core.simulation import step_time_s
from ur5_smfc.core.trajectory import trajectory_from_config
from ur5_smfc.nodes.conversions import pose_message, stamp_to_ns
from ur5_smfc.nodes.parameters import NODE_OPTIONS, declare, section
from ur5_smfc.nodes.qos import LOCKSTEP_QOS, stream_qos
from ur5_smfc.nodes.runtime import run_node, wall_timer

__all__ = ["DEFAULT_TRAJECTORY", "TrajectoryPublisher", "main"]

#: The default experiment's reference: the paper's trajectory 2 at radius 0.1 m.
DEFAULT_TRAJECTORY = {"kind": "paper_2", "radius_m": 0.1}


class TrajectoryPublisher(Node):
    """Publishes the reference poses (module docstring)."""

    def __init__(self) -> None:
        """Declare parameters, build the trajectory, start following time."""
        super().__init__("trajectory_publisher", **NODE_OPTIONS)
        self.lockstep = bool(declare(self, "use_sim_time", False, "lockstep (true) or real time (false)"))
        self.dt_s = dt_from_config(declare(self, "dt_s", 0.001, "control period [s]", 1e-4, 0.01))
        self.dt_ns = int(round(self.dt_s * 1e9))
        self.lead_steps = declare(
            self, "lead_steps", 50, "lockstep: poses published ahead of /clock (>= the clock period in steps)", 1, 100000
        )
        self.frame_id = declare(self, "frame_id", "base", "frame of the poses (the DH base frame)")
        config = section(self, "trajectory") or dict(DEFAULT_TRAJECTORY)
        self.trajectory = trajectory_from_config(config)
        self.steps = n_steps(self.trajectory.duration_s, self.dt_s)
        self.next_step = 0
        self.pub = self.create_publisher(PoseStamped, "cartesian_reference", stream_qos(self.lockstep))
        if self.lockstep:
            self.create_subscription(Clock, "/clock", self._on_clock, LOCKSTEP_QOS)
        else:
            wall_timer(self, self.dt_s, self._tick)
        self.get_logger().info(
            f"{config.get('kind')} trajectory, {self.trajectory.duration_s:.3f} s = {self.steps} steps, "
            f"{'lockstep' if self.lockstep else 'real time'}"
        )

    @property
    def finished(self) -> bool:
        """Keeps running after the last pose (the orchestrator ends it)."""
        return False

    def on_shutdown(self) -> None:
        """Log how far it got."""
        self.get_logger().info(f"published {self.next_step} of {self.steps} poses")

    def _publish(self, k: int, stamp_ns: int) -> None:
        pose = self.trajectory.pose(step_time_s(k, self.dt_s))
        self.pub.publish(pose_message(stamp_ns, pose, self.frame_id))

    def _on_clock(self, msg: Clock) -> None:
        k_now = stamp_to_ns(msg.clock) // self.dt_ns
        horizon = min(k_now + self.lead_steps, self.steps - 1)
        while self.next_step <= horizon:
            self._publish(self.next_step, self.next_step * self.dt_ns)
            self.next_step += 1

    def _tick(self) -> None:
        if self.next_step < self.steps:
            self._publish(self.next_step, self.get_clock().now().nanoseconds)
            self.next_step += 1


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``trajectory_publisher``."""
    return run_node(TrajectoryPublisher, "trajectory_publisher", args)


if __name__ == "__main__":
    raise SystemExit(main())
