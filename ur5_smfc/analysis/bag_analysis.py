"""Tracking, torque, IK and timing figures of one recorded run, from its rosbag2 MCAP bag alone.

Nothing here imports rclpy: the bag is read with :class:`~ur5_smfc.bag.reader.BagReader`,
the figures come from :mod:`ur5_smfc.core.metrics`; any bag with standard message types
works. :func:`analyze_bag` gives the streams aligned on their common stamps and every
figure; :func:`metrics_from_bag` the JSON-ready figures, the one source of ``summary.json``
(a later analysis of the same bag reproduces it exactly; :func:`compare_with_summary`).
Samples are paired by ``header.stamp`` in integer nanoseconds (an inner join), batched
streams (``/cartesian_path``, ``/tcp_path``, multi-point ``/joint_reference``) per instant;
topic names are configurable with :class:`TopicNames`. A damaged bag raises
:class:`~ur5_smfc.bag.errors.BagReadError`, or with ``recover=True`` is analysed as far as
its chunks are intact. :func:`comparison_table` sets several runs side by side (Table 3).

See ``docs/analysis.md`` (the streams and the metrics contract).
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ur5_smfc.bag.completeness import completeness_summary, topic_completeness
from ur5_smfc.bag.reader import BagReader, DiagnosticStatusSeries, PoseSeries, RecoveryReport, TopicSummary
from ur5_smfc.core.errors import ConfigurationError, Ur5SmfcError
from ur5_smfc.core.metrics import (
    SATURATION_RTOL,
    orientation_errors,
    position_errors,
    rotation_angles,
    tracking_metrics,
)
from ur5_smfc.core.plant import saturate
from ur5_smfc.core.robot import JOINT_NAMES, robot_parameters
from ur5_smfc.core.rotations import quaternion_to_matrix
from ur5_smfc.core.urdf import KinematicTree, kinematic_tree_from_urdf

__all__ = [
    "METRICS_SCHEMA",
    "CARTESIAN_FIELDS",
    "JOINT_FIELDS",
    "TORQUE_FIELDS",
    "SECTION_NODES",
    "BagAnalysisError",
    "BagAnalysisWarning",
    "TopicNames",
    "AlignedRun",
    "DiagnosticsSeries",
    "BagAnalysis",
    "SummaryComparison",
    "analyze_bag",
    "metrics_from_bag",
    "bag_label",
    "compare_with_summary",
    "comparison_table",
    "label_slug",
]

METRICS_SCHEMA = "ur5_smfc.bag_metrics/2"
"""Value of the ``schema`` key of every :func:`metrics_from_bag` dictionary."""

CARTESIAN_FIELDS: tuple[str, ...] = (
    "position_error_m",
    "position_error_max_m",
    "orientation_error",
    "orientation_error_max",
    "rotation_angle_mean_rad",
    "rotation_angle_max_rad",
)
"""TrackingMetrics fields that need the desired and the actual pose."""

JOINT_FIELDS: tuple[str, ...] = ("joint_error_rms_rad", "joint_error_max_rad")
"""TrackingMetrics fields that need the joint reference."""

TORQUE_FIELDS: tuple[str, ...] = ("torque_rms_nm", "saturation_fraction", "saturation_fraction_any")
"""TrackingMetrics fields that need a torque stream."""

SECTION_NODES: Mapping[str, str] = {"ik": "ekf_ik", "timing": "ur5_hardware", "controller": "smfc_controller"}
"""metrics section -> node whose diagnostic statuses (``"<node>: <aspect>"``) fill it."""

_TRUE_FALSE = {"true": 1.0, "false": 0.0}


class BagAnalysisError(Ur5SmfcError):
    """A readable bag that cannot be analysed (streams missing, nothing in common).

    Attributes:
        path: the bag.
        reason: what is missing and what would be needed.
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"cannot analyse bag {str(self.path)!r}: {reason}")


class BagAnalysisWarning(UserWarning):
    """Something in a bag limits its analysis (dropped samples, a missing stream)."""


@dataclass(frozen=True)
class TopicNames:
    """Topic names of the streams the analysis reads (defaults: the ur5_smfc stack).

    ``cartesian_reference`` (one pose per message) and ``cartesian_path`` (batched,
    nav_msgs/Path) both carry desired poses; either or both may be in a bag. The actual
    pose comes from ``tcp_pose`` (PoseStamped) or, where that topic has no messages, from
    ``tcp_path`` (batched, nav_msgs/Path).
    """

    joint_states: str = "/joint_states"
    joint_reference: str = "/joint_reference"
    cartesian_reference: str = "/cartesian_reference"
    cartesian_path: str = "/cartesian_path"
    tcp_pose: str = "/tcp_pose"
    tcp_path: str = "/tcp_path"
    effort_command: str = "/effort_command"
    diagnostics: str = "/diagnostics"
    robot_description: str = "/robot_description"

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not isinstance(value, str) or not value.startswith("/"):
                raise ValueError(f"TopicNames.{name}={value!r}: expected a fully qualified topic like '/joint_states'")
        if self.cartesian_path == self.cartesian_reference:
            raise ValueError(
                f"TopicNames.cartesian_path and cartesian_reference are both {self.cartesian_path!r}: "
                "the two desired-pose topics must differ"
            )


@dataclass(frozen=True, eq=False)
class AlignedRun:
    """The streams of one bag on their common stamps (N samples, joints in UR order).

    Attributes:
        stamp_ns: (N,) common header stamps [ns], increasing.
        t_s: (N,) time since the first common stamp [s].
        joint_names: column order of the (N, 6) arrays.
        q, qd: measured joint positions [rad] and velocities [rad/s] (qd NaN if not sent).
        q_ref, qd_ref: joint reference positions [rad] and velocities [rad/s], or None.
        p_ref, R_ref: desired flange positions (N, 3) [m] and rotations (N, 3, 3), or None.
        p, R: actual flange positions and rotations (from ``/tcp_pose``), or None.
        tau: (N, 6) applied torque [N m], or None; ``tau_command``: as commanded, or None.
        saturated: (N, 6) bool, commands clipped by the limits, or None.
        torque_limits_nm: (6,) limits used [N m].
        torque_source: where ``tau`` came from, in words.
        pose_frame: the frame id of the poses (desired ones if any, else actual), or None.
    """

    stamp_ns: np.ndarray
    t_s: np.ndarray
    joint_names: tuple[str, ...]
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray | None
    qd_ref: np.ndarray | None
    p_ref: np.ndarray | None
    R_ref: np.ndarray | None
    p: np.ndarray | None
    R: np.ndarray | None
    tau: np.ndarray | None
    tau_command: np.ndarray | None
    saturated: np.ndarray | None
    torque_limits_nm: np.ndarray
    torque_source: str
    pose_frame: str | None = None

    @property
    def n_samples(self) -> int:
        """Number of common samples N."""
        return int(self.stamp_ns.shape[0])

    @property
    def has_cartesian(self) -> bool:
        """Whether desired and actual poses are both available."""
        return self.p_ref is not None and self.p is not None

    def position_errors_m(self) -> np.ndarray:
        """Per-sample ``||p_d - p||`` [m] (the terms of E_p, eq. 48)."""
        if self.p_ref is None or self.p is None:
            raise ValueError("no Cartesian streams in this run")
        return position_errors(self.p_ref, self.p)

    def orientation_errors(self) -> np.ndarray:
        """Per-sample terms of E_o (eq. 49) [-]."""
        if self.R_ref is None or self.R is None:
            raise ValueError("no Cartesian streams in this run")
        return orientation_errors(self.R_ref, self.R)

    def rotation_angles_rad(self) -> np.ndarray:
        """Per-sample angle of the orientation error [rad]."""
        if self.R_ref is None or self.R is None:
            raise ValueError("no Cartesian streams in this run")
        return rotation_angles(self.R_ref, self.R)


@dataclass(frozen=True, eq=False)
class DiagnosticsSeries:
    """The numeric values of one diagnostic status over time.

    Attributes:
        name: status name (``"<node>: <aspect>"``).
        stamp_s: (M,) DiagnosticArray header stamps [s].
        level: (M,) status levels (0 OK, 1 WARN, 2 ERROR, 3 STALE).
        messages: status message texts.
        numeric: key -> (M,) float values (NaN where a status lacks the key); true/false -> 1/0.
        text: key -> last value, for keys whose values are not numbers.
    """

    name: str
    stamp_s: np.ndarray
    level: np.ndarray
    messages: tuple[str, ...]
    numeric: dict[str, np.ndarray]
    text: dict[str, str]

    def last(self, key: str) -> float | None:
        """Last non-NaN value of ``key`` (None if it never had one)."""
        v = self.numeric[key]
        ok = np.flatnonzero(np.isfinite(v))
        return float(v[ok[-1]]) if ok.size else None


@dataclass(frozen=True, eq=False)
class BagAnalysis:
    """Everything the analysis of one bag produced.

    Attributes:
        path: the bag directory (or .mcap file) as given.
        label: name of the run in tables and legends.
        run: the aligned streams, for figures.
        metrics: the JSON-ready dictionary (see :func:`metrics_from_bag` for the schema).
        diagnostics: status name -> :class:`DiagnosticsSeries`.
        warnings: what limits the analysis, in words (also issued as warnings).
        recovery: set when the bag was read through the recovery path.
        robot_description: the URDF on ``/robot_description`` (its first message), or None.
        kinematic_tree: that URDF's joint tree, or None (no URDF, or one that does not parse).
    """

    path: Path
    label: str
    run: AlignedRun
    metrics: dict[str, Any]
    diagnostics: dict[str, DiagnosticsSeries] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    recovery: RecoveryReport | None = None
    robot_description: str | None = None
    kinematic_tree: KinematicTree | None = None


# ---------------------------------------------------------------------- helpers
def _floats(a: np.ndarray) -> list[float]:
    return [float(v) for v in a]


def _bag_metadata(path: Path) -> dict[str, Any]:
    """rosbag2_bagfile_information of ``path``'s metadata.yaml ({} if absent or unreadable)."""
    meta = path / "metadata.yaml" if path.is_dir() else path.parent / "metadata.yaml"
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return {}
    return info if isinstance(info, dict) else {}


def bag_label(path: str | Path) -> str:
    """Name of a run for tables and legends, from the bag alone.

    In order: metadata.yaml ``custom_data`` ``label``, then ``law`` (as the orchestrator
    records it), then the bag directory's name, or its parent's when the bag is called
    ``bag`` (the ``run_experiment.py --out DIR`` layout, ``DIR/bag``).
    """
    p = Path(path)
    custom = _bag_metadata(p).get("custom_data") or {}
    if isinstance(custom, dict):
        for key in ("label", "law"):
            value = custom.get(key)
            if isinstance(value, str) and value.strip():
                return value.strip()
    p = p.resolve()
    bag_dir = p.parent if p.suffix == ".mcap" else p
    if bag_dir.name == "bag" and bag_dir.parent.name:
        return bag_dir.parent.name
    return bag_dir.name or str(p)


@dataclass
class _Stream:
    """One stamped stream before the join: stamps and the row of each, first of duplicates.

    A stream has one sample per row of its arrays (a message, a trajectory point or a Path
    element) and may merge several topics: ``origin`` says which of ``topics`` each row
    came from, so that what fell out of the join is reported per topic.
    """

    topic: str
    stamp_ns: np.ndarray  # the unique stamps, sorted
    messages: int  # samples (rows)
    rows: np.ndarray  # index into the stream's arrays of each unique stamp (its first row)
    topics: tuple[str, ...]
    origin: np.ndarray  # (messages,) index into topics of each row

    @classmethod
    def of(
        cls, topic: str, stamp_ns: np.ndarray, topics: tuple[str, ...] = (), origin: np.ndarray | None = None
    ) -> _Stream:
        """The stream of the rows stamped ``stamp_ns`` (in receive order), all from ``topic``
        unless ``topics`` and ``origin`` (per row) say otherwise."""
        unique, first = np.unique(stamp_ns, return_index=True)  # sorted, first occurrence
        n = int(stamp_ns.shape[0])
        return cls(
            topic, unique, n, first, topics or (topic,),
            np.zeros(n, np.intp) if origin is None else np.asarray(origin, np.intp),
        )

    def take(self, common: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The rows of ``values`` at the stamps ``common`` (all present in this stream)."""
        pos = np.searchsorted(self.stamp_ns, common)
        return values[self.rows[pos]]

    def report(self, common: np.ndarray) -> dict[str, dict[str, int]]:
        """Per topic: ``samples`` (messages, or the points / poses of a batched topic's
        messages), ``duplicates`` (samples repeating an earlier
        stamp of the stream) and ``dropped`` (samples not used on the common stamps)."""
        kept = np.zeros(self.messages, dtype=bool)
        kept[self.rows] = True
        used = np.zeros(self.messages, dtype=bool)
        used[self.rows[np.searchsorted(self.stamp_ns, common)]] = True
        out: dict[str, dict[str, int]] = {}
        for i, topic in enumerate(self.topics):
            mine = self.origin == i
            messages = int(mine.sum())
            out[topic] = {
                "samples": messages,
                "duplicates": int((mine & ~kept).sum()),
                "dropped": messages - int((mine & used).sum()),
            }
        return out


def _merge_poses(parts: Sequence[PoseSeries]) -> tuple[PoseSeries, np.ndarray]:
    """The poses of several topics as one series in receive order (stable: at equal receive
    times, the order of ``parts``), and the index into ``parts`` of each row."""
    log = np.concatenate([s.log_time_ns for s in parts])
    source = np.concatenate([np.full(s.stamp_ns.shape[0], i, np.intp) for i, s in enumerate(parts)])
    order = np.argsort(log, kind="stable")
    stamp = np.concatenate([s.stamp_ns for s in parts])[order]
    frames: dict[str, None] = {}
    for s in parts:
        frames.update(dict.fromkeys(s.frame_ids))
    merged = PoseSeries(
        log_time_ns=log[order],
        stamp_ns=stamp,
        stamp_s=stamp * 1e-9,
        position=np.concatenate([s.position for s in parts])[order],
        quaternion_wxyz=np.concatenate([s.quaternion_wxyz for s in parts])[order],
        frame_ids=tuple(frames),
    )
    return merged, source[order]


def _parse_number(text: str) -> float | None:
    low = text.strip().lower()
    if low in _TRUE_FALSE:
        return _TRUE_FALSE[low]
    try:
        return float(low)
    except ValueError:
        return None


def _diagnostics_series(status: DiagnosticStatusSeries) -> DiagnosticsSeries:
    m = len(status.values)
    numeric: dict[str, np.ndarray] = {}
    text: dict[str, str] = {}
    non_numeric: set[str] = set()
    for key in status.keys():
        series = np.full(m, np.nan)
        last_text = ""
        for i, pairs in enumerate(status.values):
            for k, v in pairs:
                if k != key:
                    continue
                last_text = v
                number = _parse_number(v)
                if number is None:
                    non_numeric.add(key)
                else:
                    series[i] = number
        if key in non_numeric:
            text[key] = last_text
        else:
            numeric[key] = series
    return DiagnosticsSeries(
        name=status.name,
        stamp_s=np.asarray(status.stamp_s, dtype=float),
        level=np.asarray(status.level, dtype=np.uint8),
        messages=status.message,
        numeric=numeric,
        text=text,
    )


def _diagnostics_dict(series: Mapping[str, DiagnosticsSeries]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, s in series.items():
        values: dict[str, Any] = {}
        for key, v in s.numeric.items():
            finite = v[np.isfinite(v)]
            values[key] = {
                "last": s.last(key),
                "min": float(finite.min()) if finite.size else None,
                "max": float(finite.max()) if finite.size else None,
                "mean": float(finite.mean()) if finite.size else None,
                "n": int(finite.size),
            }
        out[name] = {
            "messages": int(s.level.shape[0]),
            "level_last": int(s.level[-1]) if s.level.size else None,
            "level_max": int(s.level.max()) if s.level.size else None,
            "message_last": s.messages[-1] if s.messages else "",
            "values": values,
            "text": dict(s.text),
        }
    return out


def _node_section(series: Mapping[str, DiagnosticsSeries], node: str) -> dict[str, Any] | None:
    """Last values (numbers, and texts as strings) of every status of ``node``; a key two
    statuses share is prefixed by the status' aspect (``"timing.steps"``)."""
    statuses = [s for name, s in series.items() if name.split(":", 1)[0].strip() == node]
    if not statuses:
        return None
    section: dict[str, Any] = {"statuses": [s.name for s in statuses]}
    owners: dict[str, int] = {}
    for s in statuses:
        for key in (*s.numeric, *s.text):
            owners[key] = owners.get(key, 0) + 1
    for s in statuses:
        aspect = s.name.split(":", 1)[1].strip() if ":" in s.name else s.name
        values: dict[str, Any] = {key: s.last(key) for key in s.numeric}
        values.update(s.text)
        for key, value in values.items():
            section[key if owners[key] == 1 else f"{aspect}.{key}"] = value
    return section


def _stamp_steps(stamp_ns: np.ndarray) -> dict[str, Any]:
    """Period and gaps of the common stamps (the period is the most frequent difference)."""
    n = int(stamp_ns.shape[0])
    out: dict[str, Any] = {
        "samples": n,
        "first_stamp_ns": int(stamp_ns[0]),
        "last_stamp_ns": int(stamp_ns[-1]),
        "duration_s": float((int(stamp_ns[-1]) - int(stamp_ns[0])) * 1e-9),
        "dt_s": None,
        "missing_steps": 0,
    }
    if n >= 2:
        diffs = np.diff(stamp_ns)
        values, counts = np.unique(diffs, return_counts=True)
        dt_ns = int(values[np.argmax(counts)])
        out["dt_s"] = dt_ns * 1e-9
        out["missing_steps"] = int(np.sum(np.maximum(np.rint(diffs / dt_ns).astype(np.int64) - 1, 0)))
    return out


def _topic_dict(topics: Mapping[str, TopicSummary]) -> dict[str, Any]:
    return {name: {"type": t.msgtype, "messages": t.count} for name, t in topics.items()}


def _warn(notes: list[str], text: str) -> None:
    notes.append(text)
    warnings.warn(BagAnalysisWarning(text), stacklevel=3)


# ---------------------------------------------------------------------- analysis
def analyze_bag(
    path: str | Path,
    *,
    recover: bool = False,
    topics: TopicNames | None = None,
    torque_limits_nm: Sequence[float] | None = None,
    label: str | None = None,
) -> BagAnalysis:
    """Read one bag and compute every figure of the metrics contract (module docstring).

    Args:
        path: rosbag2 MCAP bag directory (or a bare ``.mcap`` file).
        recover: analyse the intact part of a damaged bag (with a warning) instead of raising.
        topics: topic names of the streams (default: the ur5_smfc stack's).
        torque_limits_nm: (6,) torque limits [N m]; default the UR5's from core.robot.
        label: name of the run (default :func:`bag_label`).

    Returns:
        The aligned streams, the metrics dictionary, the diagnostics series and warnings.

    Raises:
        BagReadError: the bag is missing, truncated or corrupt (and ``recover`` is False
            or nothing is left), or a stream has the wrong type or malformed messages.
        BagAnalysisError: ``/joint_states`` is missing or empty, neither the joint nor the
            Cartesian reference can be paired with it, or the streams share no stamp.
        ValueError: ``torque_limits_nm`` is not six positive numbers.
    """
    path = Path(path)
    names = topics or TopicNames()
    limits = np.asarray(
        robot_parameters("paper").limits.torque_nm if torque_limits_nm is None else torque_limits_nm, dtype=float
    )
    if limits.shape != (len(JOINT_NAMES),) or not np.all(np.isfinite(limits)) or np.any(limits <= 0):
        raise ValueError(f"torque_limits_nm must be {len(JOINT_NAMES)} positive numbers [N m], got {limits.tolist()}")
    notes: list[str] = []
    with BagReader(path, recover=recover) as bag:
        recovery = bag.recovery
        if recovery is not None:
            notes.append(f"damaged bag read through recovery: {recovery.describe()}")
        available = bag.topics()
        present = {t for t, info in available.items() if info.count > 0}

        if names.joint_states not in present:
            why = "is not in the bag" if names.joint_states not in available else "has no messages"
            if recovery is not None:
                why = f"{why}: none survived the damage ({recovery.messages} messages recovered in all)"
            raise BagAnalysisError(path, f"{names.joint_states} {why}; topics with messages: {sorted(present)}")
        js = bag.joint_states(names.joint_states, JOINT_NAMES)
        jr = (
            bag.joint_trajectory_points(names.joint_reference, JOINT_NAMES)
            if names.joint_reference in present
            else None
        )
        cr_parts = [
            (topic, bag.poses(topic)) for topic in (names.cartesian_reference, names.cartesian_path) if topic in present
        ]
        tcp_topic = next((t for t in (names.tcp_pose, names.tcp_path) if t in present), names.tcp_pose)
        tcp = bag.poses(tcp_topic) if tcp_topic in present else None
        ec = bag.joint_states(names.effort_command, JOINT_NAMES) if names.effort_command in present else None
        diag = bag.diagnostics(names.diagnostics) if names.diagnostics in present else {}
        description = None
        if names.robot_description in present and available[names.robot_description].msgtype == "std_msgs/msg/String":
            description = str(next(iter(bag.messages([names.robot_description]))).message.data)
        topic_info = _topic_dict(available)

    def lacks(topic: str) -> str:
        return "is not in the bag" if topic not in available else "has no messages"

    if np.isnan(js.position).any():
        raise BagAnalysisError(path, f"{names.joint_states} has messages without positions")
    # The desired poses: one topic's, or both merged in receive order.
    cr: PoseSeries | None = None
    cr_stream: _Stream | None = None
    if len(cr_parts) == 1:
        cr = cr_parts[0][1]
        cr_stream = _Stream.of(cr_parts[0][0], cr.stamp_ns)
    elif cr_parts:
        cr, source = _merge_poses([series for _, series in cr_parts])
        cr_topics = tuple(topic for topic, _ in cr_parts)
        cr_stream = _Stream.of(" + ".join(cr_topics), cr.stamp_ns, cr_topics, source)
    cartesian_reason: str | None = None
    if tcp is None:
        cartesian_reason = (
            f"position and orientation figures need {names.tcp_pose} or {names.tcp_path} (the actual flange pose; "
            "it cannot be computed from the joints without the robot model), which "
            f"{lacks(names.tcp_pose)}: joint-space figures only"
        )
    elif cr is None:
        cartesian_reason = (
            f"position and orientation figures need {names.cartesian_reference} or {names.cartesian_path} "
            f"(the desired pose): {names.cartesian_reference} {lacks(names.cartesian_reference)}, "
            f"{names.cartesian_path} {lacks(names.cartesian_path)}"
        )
    if cartesian_reason is not None:
        _warn(notes, cartesian_reason)
    if jr is None:
        _warn(notes, f"joint-space error figures need {names.joint_reference}, which {lacks(names.joint_reference)}")
    if jr is None and cartesian_reason is not None:
        raise BagAnalysisError(
            path,
            f"nothing to compare {names.joint_states} with: the bag has neither {names.joint_reference} "
            f"nor both {names.cartesian_reference} (or {names.cartesian_path}) and {names.tcp_pose}",
        )

    # Torque source.
    tau_values: np.ndarray | None
    if ec is not None:
        if np.isnan(ec.effort).any():
            raise BagAnalysisError(path, f"{names.effort_command} has messages without efforts")
        tau_stream_topic, tau_stamps, tau_values = names.effort_command, ec.stamp_ns, ec.effort
        torque_source = f"{names.effort_command} clipped to the torque limits (core.plant.saturate)"
    elif not np.isnan(js.effort).any():
        tau_stream_topic, tau_stamps, tau_values = names.joint_states, js.stamp_ns, js.effort
        torque_source = (
            f"{names.joint_states} effort as recorded ({names.effort_command} {lacks(names.effort_command)})"
        )
        _warn(notes, f"{names.effort_command} {lacks(names.effort_command)}: torques are the {names.joint_states} "
              "efforts as recorded")
    else:
        tau_stream_topic, tau_stamps, tau_values = "", np.empty(0, np.int64), None
        torque_source = "none"
        _warn(notes, f"no torque figures: {names.effort_command} {lacks(names.effort_command)} and "
              f"{names.joint_states} has no efforts")

    # Inner join on stamps.
    streams: dict[str, _Stream] = {names.joint_states: _Stream.of(names.joint_states, js.stamp_ns)}
    if jr is not None:
        streams[names.joint_reference] = _Stream.of(names.joint_reference, jr.stamp_ns)
    if cartesian_reason is None:
        assert cr_stream is not None and tcp is not None
        streams[cr_stream.topic] = cr_stream
        streams[tcp_topic] = _Stream.of(tcp_topic, tcp.stamp_ns)
    if tau_values is not None and tau_stream_topic not in streams:
        streams[tau_stream_topic] = _Stream.of(tau_stream_topic, tau_stamps)
    common = streams[names.joint_states].stamp_ns
    for s in streams.values():
        common = np.intersect1d(common, s.stamp_ns, assume_unique=True)
    if common.size == 0:
        raise BagAnalysisError(
            path,
            "the streams share no header stamp: "
            + ", ".join(f"{t} has {s.messages} messages, stamps {_span(s.stamp_ns)}" for t, s in streams.items()),
        )
    stream_report: dict[str, Any] = {}
    for s in streams.values():
        for topic, entry in s.report(common).items():
            stream_report[topic] = entry
            if entry["dropped"]:
                _warn(
                    notes,
                    f"{topic}: {entry['dropped']} of its {entry['samples']} samples are not used "
                    "(not every stream has their stamp)"
                    + (f" ({entry['duplicates']} repeat an earlier stamp)" if entry["duplicates"] else ""),
                )

    # Arrays on the common stamps.
    js_s = streams[names.joint_states]
    q = js_s.take(common, js.position)
    qd = js_s.take(common, js.velocity)
    q_ref = qd_ref = None
    if jr is not None:
        if np.isnan(jr.positions).any():
            raise BagAnalysisError(path, f"{names.joint_reference} has points without positions")
        jr_s = streams[names.joint_reference]
        q_ref = jr_s.take(common, jr.positions)
        qd_ref = jr_s.take(common, jr.velocities)
    p_ref = R_ref = p = R = None
    if cartesian_reason is None:
        assert cr is not None and cr_stream is not None and tcp is not None
        cr_s, tcp_s = cr_stream, streams[tcp_topic]
        p_ref = cr_s.take(common, cr.position)
        R_ref = quaternion_to_matrix(cr_s.take(common, cr.quaternion_wxyz))
        p = tcp_s.take(common, tcp.position)
        R = quaternion_to_matrix(tcp_s.take(common, tcp.quaternion_wxyz))
    tau = tau_command = saturated = None
    if tau_values is not None:
        raw = streams[tau_stream_topic].take(common, tau_values)
        if ec is not None:
            tau_command = raw
            tau, saturated = saturate(raw, limits)
        else:
            tau = raw
            saturated = np.abs(raw) >= limits * (1.0 - SATURATION_RTOL)  # as tracking_metrics counts
    frames = (cr.frame_ids if cr is not None else ()) + (tcp.frame_ids if tcp is not None else ())
    run = AlignedRun(
        stamp_ns=common,
        t_s=(common - common[0]) * 1e-9,
        joint_names=JOINT_NAMES,
        q=q,
        qd=qd,
        q_ref=q_ref,
        qd_ref=qd_ref,
        p_ref=p_ref,
        R_ref=R_ref,
        p=p,
        R=R,
        tau=tau,
        tau_command=tau_command,
        saturated=saturated,
        torque_limits_nm=limits,
        torque_source=torque_source,
        pose_frame=frames[0] if frames else None,
    )
    tree = None
    if description is not None:
        try:
            tree = kinematic_tree_from_urdf(description)
        except ConfigurationError as err:
            _warn(notes, f"{names.robot_description} is not a usable URDF ({err}): no picture of the arm")

    diagnostics = {name: _diagnostics_series(s) for name, s in diag.items()}
    if not diag:
        _warn(notes, f"{names.diagnostics} {lacks(names.diagnostics)}: IK and timing figures are unavailable")
    metrics = _metrics_dict(
        path, label or bag_label(path), run, stream_report, topic_info, diagnostics, cartesian_reason
    )
    metrics["recovery"] = None if recovery is None else {
        "source": str(recovery.source),
        "reason": recovery.reason,
        "file_bytes": recovery.file_bytes,
        "intact_bytes": recovery.intact_bytes,
        "chunks": recovery.chunks,
        "messages": recovery.messages,
    }
    metrics["warnings"] = list(notes)
    metrics["completeness"] = completeness_summary(
        topic_completeness({t: i["messages"] for t, i in topic_info.items()}, diag)
    )
    return BagAnalysis(
        path=path,
        label=metrics["label"],
        run=run,
        metrics=metrics,
        diagnostics=diagnostics,
        warnings=tuple(notes),
        recovery=recovery,
        robot_description=description,
        kinematic_tree=tree,
    )


def _span(stamp_ns: np.ndarray) -> str:
    if stamp_ns.size == 0:
        return "none"
    return f"{int(stamp_ns[0])}..{int(stamp_ns[-1])} ns"


def _metrics_dict(
    path: Path,
    label: str,
    run: AlignedRun,
    stream_report: dict[str, Any],
    topic_info: dict[str, Any],
    diagnostics: Mapping[str, DiagnosticsSeries],
    cartesian_reason: str | None,
) -> dict[str, Any]:
    n = run.n_samples
    # core.metrics.tracking_metrics computes every figure at once; a missing stream is given
    # a neutral stand-in (zero error, zero torque) and its figures are reported as null.
    ident = np.broadcast_to(np.eye(3), (n, 3, 3))
    zeros3 = np.zeros((n, 3))
    zeros6 = np.zeros((n, len(run.joint_names)))
    tm = tracking_metrics(
        run.p_ref if run.p_ref is not None else zeros3,
        run.p if run.p is not None else zeros3,
        run.R_ref if run.R_ref is not None else ident,
        run.R if run.R is not None else ident,
        run.q_ref if run.q_ref is not None else run.q,
        run.q,
        run.tau if run.tau is not None else zeros6,
        run.torque_limits_nm,
    ).to_dict()
    nulled = (
        (CARTESIAN_FIELDS if not run.has_cartesian else ())
        + (JOINT_FIELDS if run.q_ref is None else ())
        + (TORQUE_FIELDS if run.tau is None else ())
    )
    tracking: dict[str, Any] = {k: (None if k in nulled else v) for k, v in tm.items()}

    torque: dict[str, Any] | None = None
    if run.tau is not None:
        assert run.saturated is not None
        lim = run.torque_limits_nm
        peak = np.max(np.abs(run.tau), axis=0)
        torque = {
            "source": run.torque_source,
            "limits_nm": _floats(lim),
            "rms_nm": tm["torque_rms_nm"],
            "max_abs_nm": _floats(peak),
            "peak_fraction_of_limit": _floats(peak / lim),
            "mean_abs_fraction_of_limit": _floats(np.mean(np.abs(run.tau), axis=0) / lim),
            "saturation_fraction": tm["saturation_fraction"],
            "saturation_fraction_any": tm["saturation_fraction_any"],
            "clipped_steps": int(np.any(run.saturated, axis=1).sum()),
            "clipped_steps_per_joint": [int(v) for v in run.saturated.sum(axis=0)],
            "command_max_abs_nm": None if run.tau_command is None else _floats(np.max(np.abs(run.tau_command), axis=0)),
        }

    steps = _stamp_steps(run.stamp_ns)
    sections = {key: _node_section(diagnostics, node) for key, node in SECTION_NODES.items()}
    return {
        "schema": METRICS_SCHEMA,
        "bag": str(path.resolve()),
        "label": label,
        "joint_names": list(run.joint_names),
        "E_p": tracking["position_error_m"],
        "E_o": tracking["orientation_error"],
        "tracking": tracking,
        "cartesian": {"available": run.has_cartesian, "reason": cartesian_reason},
        "torque": torque,
        "steps": steps,
        "streams": stream_report,
        "ik": sections["ik"],
        "timing": sections["timing"],
        "controller": sections["controller"],
        "diagnostics": _diagnostics_dict(diagnostics),
        "topics": topic_info,
    }


def metrics_from_bag(
    bag_path: str | Path,
    *,
    recover: bool = False,
    topics: TopicNames | None = None,
    torque_limits_nm: Sequence[float] | None = None,
    label: str | None = None,
) -> dict[str, Any]:
    """The metrics of one recorded run, from its bag alone: the one source of summary.json.

    JSON-ready (ints, floats, strings, lists, dicts, None; no NaN). Keys:

    - ``schema`` (:data:`METRICS_SCHEMA`), ``bag`` (absolute path), ``label``, ``joint_names``;
    - ``E_p`` [m] and ``E_o`` [-] (eq. 48, 49), or None without Cartesian streams;
    - ``tracking``: every :class:`~ur5_smfc.core.metrics.TrackingMetrics` field (per-joint
      lists in ``joint_names`` order), None where its stream is missing;
    - ``cartesian``: ``available`` and the ``reason`` when not;
    - ``torque``: ``source``, ``limits_nm``, ``rms_nm``, ``max_abs_nm``,
      ``peak_fraction_of_limit``, ``mean_abs_fraction_of_limit``, ``saturation_fraction``,
      ``saturation_fraction_any``, ``clipped_steps`` (steps with a clipped command),
      ``clipped_steps_per_joint``, ``command_max_abs_nm``; or None;
    - ``steps``: ``samples`` (common stamps N), ``first_stamp_ns``, ``last_stamp_ns``,
      ``duration_s``, ``dt_s`` (most frequent stamp difference), ``missing_steps`` (gaps);
    - ``streams``: topic -> ``samples``, ``duplicates``, ``dropped`` (not in the join), all
      counted in samples: messages, or the points / poses of a batched topic's messages
      (``topics`` has the message counts);
    - ``ik``, ``timing``, ``controller``: last diagnostic values of the nodes ``ekf_ik``,
      ``ur5_hardware``, ``smfc_controller`` (numbers as floats, texts such as ``law`` as
      strings; ``statuses`` lists the status names), or None;
    - ``diagnostics``: status -> ``messages``, ``level_last``, ``level_max``,
      ``message_last``, ``values`` (key -> ``last``, ``min``, ``max``, ``mean``, ``n``), ``text``;
    - ``topics``: topic -> ``type``, ``messages``;
    - ``recovery``: None, or what the recovery of a damaged bag found; ``warnings``: list.

    See :func:`analyze_bag` for the arguments and errors.
    """
    return analyze_bag(
        bag_path, recover=recover, topics=topics, torque_limits_nm=torque_limits_nm, label=label
    ).metrics


# ---------------------------------------------------------------------- summary.json check
@dataclass(frozen=True)
class SummaryComparison:
    """How a run's summary.json agrees with the analysis of its bag.

    Attributes:
        compared: number of numeric values found in both and compared exactly.
        mismatches: ``"path: summary value != analysis value"`` for each difference.
        prefix: where in summary.json the analysis' figures were found ("" = top level).
    """

    compared: int
    mismatches: tuple[str, ...]
    prefix: str

    @property
    def agrees(self) -> bool:
        """True when at least one figure was compared and none differs."""
        return self.compared > 0 and not self.mismatches


_NUMERIC_SECTIONS = ("E_p", "E_o", "tracking", "torque", "steps", "streams", "ik", "timing", "controller")


def _leaves(value: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(value, Mapping):
        for k, v in value.items():
            out.update(_leaves(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out.update(_leaves(v, f"{prefix}[{i}]"))
    elif value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)):
        out[prefix] = value
    return out


def compare_with_summary(metrics: Mapping[str, Any], summary: Mapping[str, Any]) -> SummaryComparison:
    """Compare the figures of :func:`metrics_from_bag` with a run's summary.json, exactly.

    The figures (``E_p``, ``E_o`` and the ``tracking``, ``torque``, ``steps``, ``streams``,
    ``ik``, ``timing``, ``controller`` sections) are looked for at the top level of
    ``summary`` or in any nested mapping holding ``E_p`` (e.g. ``summary["metrics"]``);
    every number present in both is compared with ``==`` (no tolerance).
    """
    wanted = {k: metrics[k] for k in _NUMERIC_SECTIONS if k in metrics}
    ours = _leaves(wanted)

    def candidates(node: Any, prefix: str) -> list[tuple[str, Mapping[str, Any]]]:
        found: list[tuple[str, Mapping[str, Any]]] = []
        if isinstance(node, Mapping):
            if "E_p" in node or "tracking" in node:
                found.append((prefix, node))
            for k, v in node.items():
                found += candidates(v, f"{prefix}.{k}" if prefix else str(k))
        return found

    best = SummaryComparison(0, (), "")
    for prefix, node in candidates(summary, ""):
        theirs = _leaves({k: node[k] for k in _NUMERIC_SECTIONS if k in node})
        common = sorted(set(ours) & set(theirs))
        mism = tuple(f"{k}: summary {theirs[k]!r} != analysis {ours[k]!r}" for k in common if theirs[k] != ours[k])
        if len(common) > best.compared:
            best = SummaryComparison(len(common), mism, prefix)
    return best


# ---------------------------------------------------------------------- comparison (Table 3)
_LABEL_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


_TIMING_COUNTS = ("steps", "late_commands", "missing_commands", "overrun_periods", "protective_stops")
_TIMING_TIMES = ("latency_p50_us", "latency_p99_us", "latency_max_us")


def _timing_row(m: Mapping[str, Any], summary: Mapping[str, Any]) -> dict[str, Any]:
    """The mode and the hardware's timing of one run for the comparison (from the bag's last
    ``ur5_hardware`` diagnostics; the mode from summary.json where there is one)."""
    hw = m.get("timing") or {}

    def number(key: str) -> float | None:
        value = hw.get(key)
        return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None

    row: dict[str, Any] = {"mode": summary.get("mode") or hw.get("mode"), "experiment": summary.get("experiment")}
    row.update({key: (None if number(key) is None else int(number(key))) for key in _TIMING_COUNTS})  # type: ignore[arg-type]
    row.update({key: number(key) for key in _TIMING_TIMES})
    steps, late, missing = row["steps"], row["late_commands"], row["missing_commands"]
    row["late_or_missing_fraction"] = (late + missing) / steps if steps and late is not None and missing is not None else None
    return row


def comparison_table(
    metrics: Sequence[Mapping[str, Any]], summaries: Sequence[Mapping[str, Any] | None] | None = None
) -> dict[str, Any]:
    """The Table 3 style comparison of several runs (one row per run, in the given order).

    Each row: ``label``, ``bag``, ``samples``, ``E_p_m``, ``E_o``, ``position_error_max_m``,
    ``orientation_error_max``, ``rotation_angle_max_rad``, ``joint_error_rms_rad`` (per joint),
    ``torque_rms_nm`` (per joint), ``torque_rms_total_nm`` (the norm over the joints of the
    per-joint RMS, i.e. the RMS of ``||tau||``), ``saturation_fraction_any``, ``clipped_steps``,
    ``ik_failures`` (from the ``ik`` section when the node reports ``failures``), ``law``
    (the controller's ``law`` diagnostic value, when it reports one); the run's ``mode`` and
    ``experiment`` (from its summary.json in ``summaries``, the mode else from the hardware's
    diagnostics) and the hardware's timing: ``steps``, ``late_commands``,
    ``missing_commands``, ``overrun_periods`` (the arm's own, among the missing),
    ``protective_stops``, ``late_or_missing_fraction``, ``latency_p50_us``,
    ``latency_p99_us``, ``latency_max_us`` (None where the bag has no hardware diagnostics).

    Raises:
        ValueError: no runs, two runs with the same label, or not one summary per run.
    """
    if not metrics:
        raise ValueError("comparison_table needs at least one run")
    if summaries is not None and len(summaries) != len(metrics):
        raise ValueError(f"{len(summaries)} summaries for {len(metrics)} runs")
    summaries = list(summaries) if summaries is not None else [None] * len(metrics)
    labels = [m["label"] for m in metrics]
    if len(set(labels)) != len(labels):
        raise ValueError(f"runs must have distinct labels to be compared, got {labels}")
    rows = []
    for m, summary in zip(metrics, summaries):
        tr, tq = m["tracking"], m.get("torque")
        ik = m.get("ik") or {}
        rms = tr["torque_rms_nm"]
        rows.append(
            {
                "label": m["label"],
                "bag": m["bag"],
                "samples": m["steps"]["samples"],
                "E_p_m": m["E_p"],
                "E_o": m["E_o"],
                "position_error_max_m": tr["position_error_max_m"],
                "orientation_error_max": tr["orientation_error_max"],
                "rotation_angle_max_rad": tr["rotation_angle_max_rad"],
                "joint_error_rms_rad": tr["joint_error_rms_rad"],
                "torque_rms_nm": rms,
                "torque_rms_total_nm": None if rms is None else float(np.sqrt(np.sum(np.square(rms)))),
                "saturation_fraction_any": tr["saturation_fraction_any"],
                "clipped_steps": None if tq is None else tq["clipped_steps"],
                "ik_failures": ik.get("failures"),
                "law": (m.get("controller") or {}).get("law") or (summary or {}).get("law"),
                **_timing_row(m, summary or {}),
            }
        )
    return {"schema": "ur5_smfc.comparison/2", "joint_names": list(metrics[0]["joint_names"]), "rows": rows}


def label_slug(label: str) -> str:
    """``label`` made safe as a directory name."""
    return _LABEL_SAFE.sub("_", label).strip("._") or "run"
