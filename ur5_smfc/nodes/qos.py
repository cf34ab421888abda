"""Quality-of-service profiles of the stack's streams, one place, each with its reason.

No writer is keep-all: a keep-all writer's ``publish`` fails ("cannot publish data") once a
stuck reader holds 5,000 unacknowledged samples; writers keep a deep last-N history, so the
stack's own readers, which lag by a message or a lead, get every sample.

No real-time writer keeps more than 1,000 samples (1 s at 1 kHz): when a stuck reader's
participant expires (its lease, 20 s after it stopped answering), its writers free every
sample they held for it at once, inside a ``publish`` (``scripts/fault_expiry.py``: that
``publish`` took 39.7 to 48.8 ms at 5,000, a late command on a 40 ms watchdog, 1.5 ms at
1,000; ``docs/faults.md``, "Stuck subscribers"). The recorder's margin is then 1 s of lag;
its scheduling priority is what keeps it within it.

- :data:`LOCKSTEP_QOS`: the lockstep readers (reliable, keep-all, volatile: every message in
  order); :data:`LOCKSTEP_WRITER_QOS` their writers (keep-last 5,000).
- real time: :data:`REALTIME_WRITER_QOS` (keep-last 1,000: 1 s, for a lagging recorder; see above) and
  :data:`REALTIME_QOS`, the control loop's readers (keep-last 5: the newest state matters).
  :func:`stream_qos`, :func:`stream_writer_qos` choose by mode.
- :data:`REFERENCE_QOS` (references, both modes) and :data:`TCP_POSE_QOS`: keep-last 1,000.
- :data:`DIAGNOSTICS_QOS` (diagnostic_updater's), :data:`ROBOT_DESCRIPTION_QOS`
  (robot_state_publisher's, transient local), :data:`MARKER_QOS` (a default publisher's).

See ``docs/nodes.md`` and ``docs/faults.md`` (the reasons and the measurements).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = [
    "LOCKSTEP_QOS", "LOCKSTEP_WRITER_QOS", "REALTIME_QOS", "REALTIME_WRITER_QOS", "REFERENCE_QOS", "DIAGNOSTICS_QOS",
    "TCP_POSE_QOS", "ROBOT_DESCRIPTION_QOS", "MARKER_QOS", "TF_QOS", "TF_STATIC_QOS", "stream_qos", "stream_writer_qos",
]

LOCKSTEP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LOCKSTEP_WRITER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

REALTIME_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

REALTIME_WRITER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

REFERENCE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

TCP_POSE_QOS = REFERENCE_QOS

#: /robot_description: as robot_state_publisher offers it (keep last 1, transient local).
ROBOT_DESCRIPTION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: /tcp_markers: a default publisher's (keep last 10, reliable, volatile), as in the bags.
MARKER_QOS = DIAGNOSTICS_QOS
#: /tf: as robot_state_publisher and tf2's broadcaster offer it (keep last 100, reliable, volatile).
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
#: /tf_static: tf2's static broadcaster's (keep last 1, reliable, transient local).
TF_STATIC_QOS = ROBOT_DESCRIPTION_QOS


def stream_qos(lockstep: bool) -> QoSProfile:
    """The QoS of the control loop's readers of the 1 kHz streams in the given time mode."""
    return LOCKSTEP_QOS if lockstep else REALTIME_QOS


def stream_writer_qos(lockstep: bool) -> QoSProfile:
    """The QoS of the writers of the 1 kHz streams in the given time mode."""
    return LOCKSTEP_WRITER_QOS if lockstep else REALTIME_WRITER_QOS
