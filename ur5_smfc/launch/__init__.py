"""Orchestration helpers (no launch files): run environments, node processes, readiness.

- :mod:`ur5_smfc.launch.environment`: a ROS domain id of the run's own and the child
  environment (loopback discovery) every spawned node gets.
- :mod:`ur5_smfc.launch.process`: :class:`~ur5_smfc.launch.process.NodeProcess`, one node
  as its own OS process, stopped by PID with escalating signals and deadlines.
- :mod:`ur5_smfc.launch.readiness`: a small rclpy probe node that waits, with deadlines,
  until nodes are discovered and topics are matched.

Only ``readiness`` imports rclpy, and only when imported itself.
"""

__all__: list[str] = []
