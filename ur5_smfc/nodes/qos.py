"""Quality-of-service profiles of the stack's streams, one place, each with its reason.

- :data:`LOCKSTEP_QOS` (joint_states, effort_command, cartesian_reference,
  joint_reference, /clock): reliable, keep-all, volatile. Lockstep needs every message in
  order: a lost effort command would stall the hardware, a lost or reordered reference
  would break the reproduction of the in-process run. Reliable delivery retransmits;
  keep-all never overwrites a sample the reader has not taken (with keep-last a reader
  that lags ``depth`` samples behind during a scheduling stall would lose the oldest);
  volatile, since late joiners must not be replayed a stale past. A reliable writer also
  matches best-effort readers, such as rclpy's TimeSource on /clock.
- :data:`REALTIME_QOS` (the same streams in real-time mode): reliable with a short
  keep-last history. A real controller wants the newest sample: when a reader falls
  behind, old states and commands are worth nothing, so a depth of a few samples bounds
  the latency instead of queueing seconds of history.
- :data:`REFERENCE_QOS` (cartesian_reference, joint_reference, both modes): like
  lockstep. The references are produced ahead of time, so nothing is gained by dropping
  old ones, and the joint reference's velocity and acceleration are differences of
  consecutive IK solutions one period apart: every reference must arrive.
- :data:`DIAGNOSTICS_QOS`: reliable, keep-last 10, as diagnostic_updater publishes.
- :data:`TCP_POSE_QOS`: like the lockstep streams (the bag holds every sample).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["LOCKSTEP_QOS", "REALTIME_QOS", "REFERENCE_QOS", "DIAGNOSTICS_QOS", "TCP_POSE_QOS", "stream_qos"]

LOCKSTEP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

REALTIME_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

TCP_POSE_QOS = LOCKSTEP_QOS
REFERENCE_QOS = LOCKSTEP_QOS


def stream_qos(lockstep: bool) -> QoSProfile:
    """The QoS of the 1 kHz control streams in the given time mode."""
    return LOCKSTEP_QOS if lockstep else REALTIME_QOS
