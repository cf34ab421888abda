"""ur5_hardware: the simulated UR5 arm as a ROS 2 "hardware" node, a shell around
:class:`ur5_smfc.core.arm.SimulatedArm`, which holds every rule (``docs/arm.md``).

In: ``effort_command`` (sensor_msgs/JointState, effort field, stamped with the state it
answers), ``forward_effort_controller/commands`` (std_msgs/Float64MultiArray, ros2_control
style). Out: ``joint_states``, ``tcp_path`` (nav_msgs/Path of the FK of the measured joints;
``tcp_batch_size: 1``: PoseStamped on ``tcp_pose``), ``/tcp_markers``, ``/robot_description``
(the URDF of its ``robot.*`` set, transient local: a viewer joining later gets it), with
``tf_rate_hz`` > 0 ``/tf`` (the measured joints at that rate, as robot_state_publisher
publishes them) and ``/tf_static``, ``/clock`` (lockstep), ``/diagnostics``. Services ``~/start``, ``~/stop``, ``~/reset``. A
period thread ticks the arm at its due times on the steady clock; it and the executor's
callbacks share one lock.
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
from std_msgs.msg import Float64MultiArray, String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray
from std_srvs.srv import Trigger

from ur5_smfc.core.arm import ArmConfig, PublishedState, SimulatedArm
from ur5_smfc.core.errors import InvalidCommandError
from ur5_smfc.core.plant import plant_from_config
from ur5_smfc.core.robot import JOINT_NAMES, robot_from_config
from ur5_smfc.core.markers import PathTrace, tcp_markers
from ur5_smfc.core.urdf import kinematic_tree, urdf_from_parameters
from ur5_smfc.core.timing import DurationStats, check_period_s
from ur5_smfc.nodes.conversions import marker_array_message, path_message, pose_message, tf_message
from ur5_smfc.nodes.diagnostics import (LEVELS, OK, CountedPublisher, Status, connection_status,  # noqa: I001
                                        diagnostic_array, final_report, report_events, timing_values)
from ur5_smfc.nodes.parameters import node_options, declare_parameters, help_text, node_sections
from ur5_smfc.nodes.qos import (DIAGNOSTICS_QOS, MARKER_QOS, ROBOT_DESCRIPTION_QOS,  # noqa: I001
                                TCP_POSE_QOS, TF_QOS, TF_STATIC_QOS, stream_qos, stream_writer_qos)
from ur5_smfc.nodes.runtime import diagnostics_timer, run_node, wall_timer
from ur5_smfc.nodes.settings import HARDWARE, SUMMARIES
from ur5_smfc.nodes.state_codec import JointStateCodec

__all__ = ["Ur5HardwareNode", "main"]


class Ur5HardwareNode(Node):
    """The simulated arm (module docstring)."""

    def __init__(self) -> None:
        """Declare parameters, build the arm, create publishers, subscriptions, services."""
        super().__init__("ur5_hardware", **node_options())
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._wake = threading.Event()  # the arm's next due time may have moved earlier (a service, the start)
        self.fatal_error: BaseException | None = None  # an error of the period thread
        v = declare_parameters(self, HARDWARE)
        self.lockstep = v["use_sim_time"]
        dt_s = check_period_s(v["dt_s"])
        keys = ("command_timeout_s", "lockstep_wait_s", "realtime_start_lead_s", "max_steps", "effort_mode")
        config = ArmConfig(mode="lockstep" if self.lockstep else "realtime", dt_s=dt_s, **{k: v[k] for k in keys})
        self.clock_every, self.autostart = v["clock_period_steps"], v["autostart"]
        self.publish_tcp, self.tcp_batch = v["publish_tcp_pose"], v["tcp_batch_size"]
        q0 = np.array(v["initial_positions"], dtype=float)
        sections = node_sections(self)
        params = robot_from_config(sections["robot"])
        self.arm = SimulatedArm(plant_from_config(sections["plant"], params, dt_s), config, q0)
        self.model = self.arm.plant.model

        qos = stream_qos(self.lockstep)
        self.pub_state = CountedPublisher(self.create_publisher(JointState, "joint_states", stream_writer_qos(self.lockstep)))
        tcp_type, tcp_topic = (PoseStamped, "tcp_pose") if self.tcp_batch == 1 else (Path, "tcp_path")
        self.pub_tcp = CountedPublisher(self.create_publisher(tcp_type, tcp_topic, TCP_POSE_QOS))
        self.pub_clock = CountedPublisher(self.create_publisher(Clock, "/clock", stream_writer_qos(True))) if self.lockstep else None
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, "/tcp_markers", MARKER_QOS)  # the actual TCP path
        self.pub_description = self.create_publisher(String, "/robot_description", ROBOT_DESCRIPTION_QOS)
        self.pub_description.publish(String(data=urdf_from_parameters(params)))  # once: transient local keeps it
        self._tf_published = -1  # the step whose transforms went out last
        if v["tf_rate_hz"] > 0.0:
            self._tree = kinematic_tree(params)
            columns = self._tree.columns(JOINT_NAMES)
            assert columns is not None, "the URDF of the robot names the arm's six joints"
            self._tf_columns = columns
            self._tf_frames = [(j.parent, j.child) for j in self._tree.movable_joints]
            self.pub_tf = self.create_publisher(TFMessage, "/tf", TF_QOS)
            static = self._tree.static_transforms()
            self.create_publisher(TFMessage, "/tf_static", TF_STATIC_QOS).publish(
                tf_message(0, [(p, c) for p, c, _ in static], np.array([pose for _, _, pose in static])))
            wall_timer(self, 1.0 / v["tf_rate_hz"], self._publish_tf)
        # the 1 kHz path as serialized CDR (docs/nodes.md): state and /clock bytes out, raw commands in
        self.codec = JointStateCodec(JOINT_NAMES)
        self.sub_effort = self.create_subscription(JointState, "effort_command", self._on_effort, qos, raw=True)
        self.sub_forward = self.create_subscription(Float64MultiArray, "forward_effort_controller/commands", self._on_forward, qos)
        for name, action in (("start", self._start), ("stop", self._stop_arm), ("reset", self._reset_arm)):
            self.create_service(Trigger, f"~/{name}", self._service(action))
        diagnostics_timer(self, v["diagnostics_period_s"], self._periodic_diagnostics)
        self._tcp: tuple[list[int], list[np.ndarray]] = ([], [])
        self._path, self._path_published = PathTrace(), 0  # the moving TCP for the live marker; points last sent
        wall_timer(self, 0.1, self._publish_markers)
        self._warned: set[str] = set()  # warnings logged since the last periodic report
        self.call_stats = DurationStats()  # command callback to the next state published [s]
        self._autostart_timer = wall_timer(self, 0.2, self._autostart_once) if self.autostart else None
        self._thread = threading.Thread(target=self._period_loop, name="ur5_hw_period", daemon=True)
        self._thread.start()
        self.get_logger().info(f"{config.mode} hardware ready: dt {dt_s} s, robot {params.name}, friction "
                               f"{self.arm.plant.params.friction.model}, effort mode {config.effort_mode}")

    finished = property(lambda self: self.fatal_error is not None, doc="Ends only on an error of the period thread.")

    def on_shutdown(self) -> None:
        """Stop the period thread; publish the batched FK poses, then the final counts."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=1.0)
        with self._lock:
            self._flush_tcp()
            final_report([self.pub_state, self.pub_tcp, self.pub_clock], self._publish_diagnostics, self.pub_diag)
            self.get_logger().info(f"stopped at step {self.arm.k}: {self.arm.counts}, published "
                                   f"{self.pub_state.count} states")

    def _period_loop(self) -> None:
        """Sleep to the arm's next due time on the steady clock and tick it (a thread's sleep
        wakes 0.06 ms late at the median here, an rclpy timer 0.19 ms); with nothing due, until
        a service, the autostart or the shutdown wakes it (docs/arm.md)."""
        try:
            while not self._stop.is_set():
                with self._lock:
                    due = self.arm.next_tick_ns
                if due is None:
                    self._wake.wait()
                    self._wake.clear()
                    continue
                wait_s = (due - time.monotonic_ns()) * 1e-9
                if wait_s > 0.02:  # far (a stopped arm's next state, a lockstep wait): no precision needed
                    self._wake.wait(wait_s)
                    self._wake.clear()
                    continue
                if wait_s > 0.0:
                    time.sleep(wait_s)
                with self._lock:
                    if not self._stop.is_set():
                        self._emit(self.arm.tick(time.monotonic_ns()))
        except Exception as exc:  # noqa: BLE001 - reported, and the node exits with status 1
            self.fatal_error = exc
            self.get_logger().fatal(f"period thread failed at step {self.arm.k}: {exc!r}; the node stops")

    def _autostart_once(self) -> None:
        """Start once a controller is connected: a joint_states reader and an effort writer."""
        with self._lock:
            arm = self.arm
            commands = self.count_publishers("effort_command") + self.count_publishers("forward_effort_controller/commands")
            if not (arm.running or arm.done) and not (self.pub_state.get_subscription_count() > 0 and commands > 0):
                return
            self._autostart_timer.cancel()  # type: ignore[union-attr]
            self._start()
        self._wake.set()

    def _service(self, action: Callable[[], tuple[bool, str]]) -> Callable[[Any, Any], Any]:
        def handle(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            with self._lock:
                response.success, response.message = action()
                self._emit(None)
            self._wake.set()
            return response

        return handle

    def _start(self) -> tuple[bool, str]:
        state = self.arm.start(time.monotonic_ns(), self.get_clock().now().nanoseconds)
        self._emit(state)
        return (True, "time started") if state is not None else (False, "already started")

    def _stop_arm(self) -> tuple[bool, str]:
        self.arm.stop(time.monotonic_ns())
        return True, "protective stop"

    def _reset_arm(self) -> tuple[bool, str]:
        return True, self.arm.reset(time.monotonic_ns())

    def _on_effort(self, data: bytes) -> None:
        t0 = time.perf_counter()
        with self._lock:
            try:
                stamp_ns, tau = self.codec.decode_effort(data)
            except InvalidCommandError as err:  # malformed bytes, names, lengths, non-finite values
                return self._emit(self.arm.reject(self.codec.stamp_of(data), str(err), time.monotonic_ns()))
            self._emit(self.arm.on_command(stamp_ns, tau, time.monotonic_ns()), t0)

    def _on_forward(self, msg: Float64MultiArray) -> None:
        with self._lock:  # an unstamped ros2_control command answers the newest state
            self._emit(self.arm.on_command(None, np.array(msg.data, dtype=float), time.monotonic_ns()))

    def _emit(self, state: PublishedState | None, t0: float | None = None) -> None:
        """Publish ``state`` (and its /clock and FK pose), then report the arm's events."""
        if state is not None:
            if t0 is not None:
                self.call_stats.add(time.perf_counter() - t0)
            self.pub_state.publish(self.codec.encode_state(state.stamp_ns, state.q, state.qd, state.effort_nm))
            if self.pub_clock is not None and state.step % self.clock_every == 0:
                self.pub_clock.publish(self.codec.encode_clock(state.stamp_ns))
            if self.publish_tcp:
                self._add_tcp(state.stamp_ns, self.model.forward_kinematics(state.q))
        if self.arm.events:
            if report_events(self, self.arm.take_events(), self._warned):
                self._publish_diagnostics()
            if self.arm.done:
                self._flush_tcp()

    def _add_tcp(self, stamp_ns: int, pose: np.ndarray) -> None:
        if not self.arm.brakes_on:  # braked, the TCP stays where it is
            self._path.add(self.arm.k, pose[:3, 3])
        if self.tcp_batch == 1:
            return self.pub_tcp.publish(pose_message(stamp_ns, pose))
        self._tcp[0].append(stamp_ns)
        self._tcp[1].append(pose)
        if len(self._tcp[0]) >= self.tcp_batch:
            self._flush_tcp()

    def _publish_markers(self) -> None:
        with self._lock:  # the message is made outside the lock the period thread takes
            if self._path.added == self._path_published or not self.arm.running:  # only a path that grew
                return
            self._path_published, points, stamp_ns = self._path.added, self._path.points(), self.arm.current_stamp_ns
        self.pub_markers.publish(marker_array_message(tcp_markers("actual", points, stamp_ns)))

    def _publish_tf(self) -> None:
        """/tf of the newest state (the timer's; off the 1 kHz path): the transforms of the
        movable joints, stamped as the state; nothing new while time does not move."""
        with self._lock:
            if not (self.arm.running or self.arm.done) or self.arm.k == self._tf_published:
                return
            self._tf_published, q, stamp_ns = self.arm.k, self.arm.q, self.arm.current_stamp_ns
        self.pub_tf.publish(tf_message(stamp_ns, self._tf_frames, self._tree.joint_transforms(q[self._tf_columns])[0]))

    def _flush_tcp(self) -> None:
        """Publish the batched FK poses (nav_msgs/Path on tcp_path), if any."""
        if self._tcp[0]:
            self.pub_tcp.publish(path_message(*self._tcp))
            self._tcp = ([], [])

    def _periodic_diagnostics(self) -> None:
        with self._lock:
            self._warned.clear()
            self._publish_diagnostics()

    def _publish_diagnostics(self, final: bool = False) -> None:
        arm = self.arm
        level, message, values = arm.status()
        st = arm.stats
        timing = timing_values({"latency": st.latency, "command_to_state": self.call_stats} if self.lockstep else {
            "latency": st.latency, "command_to_state": self.call_stats, "period": st.period, "wake_delay": st.wake})
        pubs = [p for p in (self.pub_state, self.pub_tcp, self.pub_clock) if p is not None]
        self.pub_diag.publish(diagnostic_array(self.get_clock().now().to_msg(), [
            Status("ur5_hardware: state", "ur5_sim", LEVELS[level], message, values),
            Status("ur5_hardware: timing", "ur5_sim", OK, "statistics in microseconds", timing),
            connection_status("ur5_hardware", pubs, [self.sub_effort, self.sub_forward], final),
        ]))


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``ur5_hardware``."""
    return run_node(Ur5HardwareNode, "ur5_hardware", args, help_text("ur5_hardware", SUMMARIES["ur5_hardware"], HARDWARE))


if __name__ == "__main__":
    raise SystemExit(main())
