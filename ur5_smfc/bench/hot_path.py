"""The ROS hot path taken apart: the ``hotpath`` section of ``scripts/bench.py``.

A lockstep step is a round trip hardware -> controller -> hardware; in real time the same
round trip is the state-to-command latency. Its cost has three parts, measured here one by
one, each beside the others in the same sitting:

- :func:`pingpong_floors`: the bare rclpy round trip of the stack's message as serialized
  bytes (``ur5_smfc.bench.loop``'s ping-pong), both processes on one CPU (as lockstep pins
  the loop), on two CPUs and unpinned, each alone and with a third process reading both
  topics (``tap``), as the recorder reads the stack's two 1 kHz streams: the difference is
  what the recorder's subscriptions cost the loop.
- :func:`publish_loop_cpu`: the CPU share of a bare 1 kHz loop that sleeps to each period
  and publishes one state (serialized bytes, one reader): the floor under a node that
  streams its state every period (a stopped arm), reliable as the stack's streams are and
  best effort beside it, and the sleep loop alone.
- :func:`shell_costs`: the Python work of the hardware's and the controller's shells per
  step (decode, the core's step, encode, the counters), the real node objects in this
  process with their 1 kHz publishers replaced by a sink: the round trip minus the DDS path.

:class:`CpuSampler` reads the CPU time of the stack's processes during a run
(``lockstep_figures``: ``cpu_us_per_step``). See ``docs/benchmarks.md``.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CpuSampler", "hot_path_figures", "pingpong_floors", "publish_loop_cpu", "shell_costs"]

ROOT = Path(__file__).resolve().parents[2]
PARAMS = ROOT / "config" / "ur5_smfc.yaml"
_TOPIC = "bench_stream"


def _cpu_s(pid: int) -> float | None:
    """User + system CPU time [s] of process ``pid``, every thread (None: it has ended)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class CpuSampler:
    """CPU time of a set of processes sampled every ``period_s`` in a thread of its own,
    for the CPU each used over a window of the run (:meth:`used_s`)."""

    def __init__(self, period_s: float = 0.02) -> None:
        """A sampler not started yet (:meth:`start`)."""
        self.period_s = period_s
        self.samples: dict[str, list[tuple[float, float]]] = {}
        self._pids: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.started_at: float | None = None

    def start(self, pids: Mapping[str, int]) -> None:
        """Sample ``{label: pid}`` from now on (a ``run_experiment`` ``on_start`` callback)."""
        self._pids = dict(pids)
        self.samples = {label: [] for label in self._pids}
        self.started_at = time.monotonic()
        self._thread = threading.Thread(target=self._loop, name="cpu_sampler", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """End the sampling thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def _loop(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            for label, pid in self._pids.items():
                cpu = _cpu_s(pid)
                if cpu is not None:
                    self.samples[label].append((now, cpu))
            self._stop.wait(self.period_s)

    def used_s(self, start: float, end: float) -> dict[str, float]:
        """CPU seconds each process used between the monotonic times ``start`` and ``end``
        [s], interpolated between samples (a process without samples around both is left out)."""
        out: dict[str, float] = {}
        for label, series in self.samples.items():
            if len(series) < 2:
                continue
            t, c = np.array([s[0] for s in series]), np.array([s[1] for s in series])
            if t[0] <= start and end <= t[-1]:
                out[label] = float(np.interp(end, t, c) - np.interp(start, t, c))
        return out


def pingpong_floors(duration_s: float = 3.0) -> dict[str, Any]:
    """The bytes ping-pong on one CPU, on two and unpinned, each without and with the tap
    (see the module doc): round trips per second, median round trip [us], and the tap's
    cost per round trip [us]. Pinned on one CPU the tap runs on another, where lockstep
    puts the recorder."""
    from ur5_smfc.bench.loop import pingpong_figures

    allowed = sorted(os.sched_getaffinity(0))
    layouts: dict[str, dict[str, set[int]]] = {"unpinned": {}}
    if len(allowed) >= 2:
        a, b = {allowed[0]}, {allowed[1]}
        layouts["one_cpu"] = {"ping": a, "echo": a, "tap": b}
        layouts["two_cpus"] = {"ping": a, "echo": b}
    out: dict[str, Any] = {}
    for name, cpus in layouts.items():
        figures: dict[str, Any] = {}
        for tap in (False, True):
            report = pingpong_figures(duration_s, raw=True, cpus=cpus, tap=tap)
            figures["with_tap" if tap else "alone"] = {
                "round_trips_per_s": report["round_trips_per_s"],
                "round_trip_p50_us": report["round_trip_us"]["median_us"],
                "cpus": report["cpus"],
            }
        alone, tapped = figures["alone"]["round_trips_per_s"], figures["with_tap"]["round_trips_per_s"]
        figures["tap_cost_per_round_trip_us"] = 1e6 / tapped - 1e6 / alone
        figures["with_tap_to_alone"] = tapped / alone
        out[name] = figures
    return out


def _publish_loop_main(role: str, reliability: str, duration_s: float, publish: bool) -> int:
    """One side of :func:`publish_loop_cpu` (in its own process): ``reader`` reads the
    stream until stopped; ``writer`` waits for it, then sleeps to each 1 ms period for
    ``duration_s`` and (``publish``) publishes a state, and prints its CPU share as JSON."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from ur5_smfc.nodes.qos import REALTIME_QOS, REALTIME_WRITER_QOS
    from ur5_smfc.nodes.state_codec import JointStateCodec

    stop = {"flag": False}
    signal.signal(signal.SIGINT, lambda *_: stop.__setitem__("flag", True))
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("flag", True))
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"bench_stream_{role}")
    try:
        if role == "reader":
            received = [0]
            qos = REALTIME_QOS if reliability == "reliable" else best_effort
            node.create_subscription(JointState, _TOPIC, lambda _: received.__setitem__(0, received[0] + 1), qos,
                                     raw=True)
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            deadline = time.monotonic() + duration_s + 60.0
            while not stop["flag"] and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
            return 0
        writer = node.create_publisher(JointState, _TOPIC, REALTIME_WRITER_QOS if reliability == "reliable" else best_effort)
        deadline = time.monotonic() + 30.0
        while writer.get_subscription_count() < 1:
            if stop["flag"] or time.monotonic() > deadline:
                print(json.dumps({"error": "no reader matched within 30 s"}))
                return 1
            time.sleep(0.05)
        time.sleep(0.5)
        codec, zeros = JointStateCodec([f"joint_{i}" for i in range(6)]), np.zeros(6)
        dt_ns, k = 1_000_000, 0
        c0, t0 = time.process_time(), time.monotonic_ns()
        end = t0 + int(duration_s * 1e9)
        while not stop["flag"]:
            k += 1
            due = t0 + k * dt_ns
            if due > end:
                break
            wait_s = (due - time.monotonic_ns()) * 1e-9
            if wait_s > 0:
                time.sleep(wait_s)
            if publish:
                writer.publish(codec.encode_state(due, zeros, zeros, zeros))
        elapsed = (time.monotonic_ns() - t0) * 1e-9
        print(json.dumps({"cpu_fraction_of_a_core": (time.process_time() - c0) / elapsed, "periods": k - 1,
                          "published": publish, "reliability": reliability}))
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def publish_loop_cpu(duration_s: float = 4.0) -> dict[str, Any]:
    """CPU share of one core of the bare 1 kHz publishing loop (module doc): sleeping only,
    publishing reliable (the stack's real-time writer QoS) and best effort, one reader each.

    Raises:
        RuntimeError: a writer failed or gave no figures.
    """
    from ur5_smfc.launch.environment import acquire_domain
    from ur5_smfc.launch.process import NodeProcess, stop_all

    out: dict[str, Any] = {}
    base = ["-m", "ur5_smfc.bench.hot_path", "publish-loop"]
    for name, reliability, publish in (("sleep_only", "reliable", False), ("reliable", "reliable", True),
                                       ("best_effort", "best_effort", True)):
        args = ["--reliability", reliability, "--duration", repr(duration_s), *([] if publish else ["--no-publish"])]
        with tempfile.TemporaryDirectory(prefix="ur5_smfc-stream-") as logs, acquire_domain() as domain:
            reader = NodeProcess(sys.executable, domain=domain, log_dir=logs, label="reader", args=[*base, "reader", *args])
            writer = NodeProcess(sys.executable, domain=domain, log_dir=logs, label="writer", args=[*base, "writer", *args])
            try:
                reader.start()
                writer.start()
                code = writer.wait(duration_s + 60.0)
                lines = writer.stdout_path.read_text().strip().splitlines()
            finally:
                stop_all([writer, reader])
        report = json.loads(lines[-1]) if lines else {"error": writer.log_tail()}
        if code != 0 or "error" in report:
            raise RuntimeError(f"publish loop {name} failed (status {code}): {report}")
        out[name] = report
    out["publish_cost_reliable_us"] = (out["reliable"]["cpu_fraction_of_a_core"]
                                       - out["sleep_only"]["cpu_fraction_of_a_core"]) * 1e3
    out["publish_cost_best_effort_us"] = (out["best_effort"]["cpu_fraction_of_a_core"]
                                          - out["sleep_only"]["cpu_fraction_of_a_core"]) * 1e3
    return out


class _Sink:
    """Takes what a node publishes on its 1 kHz stream (the DDS path left out of the measure)."""

    def __init__(self, topic: str) -> None:
        self.topic_name = topic
        self.last: Any = None
        self.count = 0

    def publish(self, data: Any) -> None:
        self.last = data
        self.count += 1

    def get_subscription_count(self) -> int:
        return 1


def shell_costs(steps: int = 5000) -> dict[str, Any]:
    """The Python work per lockstep step of the two shells (module doc): the hardware's
    ``effort_command`` callback (decode, the arm's period, encode, FK and counters) and the
    controller's ``joint_states`` callback (decode, reference lookup, the SMFC law, encode,
    its adaptation), median and mean [us]; a goal of points every period arrives every
    ten steps, as the IK node sends them. Runs the nodes in this process, in a ROS domain of
    its own (nothing is published on it)."""
    import rclpy
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from ur5_smfc.core.robot import JOINT_NAMES
    from ur5_smfc.launch.environment import acquire_domain

    args = ["bench", "--ros-args", "--params-file", str(PARAMS), "-p", "use_sim_time:=true", "-p", "autostart:=false"]
    with acquire_domain() as domain:
        rclpy.init(args=args, domain_id=domain.domain_id)  # the nodes are made on the default context
        try:
            from ur5_smfc.nodes.controller import SmfcControllerNode
            from ur5_smfc.nodes.hardware import Ur5HardwareNode

            hardware, controller = Ur5HardwareNode(), SmfcControllerNode()
            hardware.pub_state, hardware.pub_tcp = _Sink("joint_states"), _Sink("tcp_path")
            hardware.pub_clock, controller.pub = _Sink("/clock"), _Sink("effort_command")
            with hardware._lock:
                hardware._start()
            state = hardware.pub_state.last
            _, q0, _ = hardware.codec.decode_state(state)
            hw_s, ctrl_s = np.empty(steps), np.empty(steps)
            for i in range(steps):
                if i % 10 == 0:
                    goal = JointTrajectory(joint_names=list(JOINT_NAMES))
                    goal.header.stamp.sec, goal.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
                    for j in range(10):
                        t = (i + j) * 1e-3
                        goal.points.append(JointTrajectoryPoint(
                            positions=[float(x + 0.05 * np.sin(t)) for x in q0], velocities=[0.05 * np.cos(t)] * 6,
                            accelerations=[-0.05 * np.sin(t)] * 6, time_from_start=Duration(nanosec=j * 1_000_000)))
                    controller._on_goal(goal)
                t0 = time.perf_counter()
                controller._on_state(state)
                t1 = time.perf_counter()
                hardware._on_effort(controller.pub.last)
                t2 = time.perf_counter()
                state = hardware.pub_state.last
                ctrl_s[i], hw_s[i] = t1 - t0, t2 - t1
            counts = dict(hardware.arm.counts)
            hardware._stop.set()
            hardware._wake.set()
            hardware.destroy_node()
            controller.destroy_node()
        finally:
            rclpy.try_shutdown()
    if counts["commands"] != steps or counts["braked_steps"]:
        raise RuntimeError(f"the shells did not run {steps} steps cleanly: {counts}")
    def figures(samples: np.ndarray) -> dict[str, float]:
        us = samples * 1e6
        p50, p90, p99 = np.percentile(us, [50, 90, 99])
        return {"p50": float(p50), "p90": float(p90), "p99": float(p99), "mean": float(us.mean())}

    return {"steps": steps, "hardware_us": figures(hw_s), "controller_us": figures(ctrl_s),
            "hardware_mean_by_step_mod_10_us": [float(hw_s[j::10].mean() * 1e6) for j in range(10)],
            "controller_mean_by_step_mod_10_us": [float(ctrl_s[j::10].mean() * 1e6) for j in range(10)]}


def hot_path_figures(pingpong_s: float = 3.0, stream_s: float = 4.0, steps: int = 5000) -> dict[str, Any]:
    """The three parts (module doc), with the machine."""
    from ur5_smfc.bench.loop import machine_figures

    return {
        "shell_costs": shell_costs(steps),
        "pingpong_floors": pingpong_floors(pingpong_s),
        "publish_loop_cpu": publish_loop_cpu(stream_s),
        "machine": machine_figures(),
    }


def _main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="one side of the 1 kHz publishing loop (publish_loop_cpu)")
    parser.add_argument("command", choices=["publish-loop"])
    parser.add_argument("role", choices=["writer", "reader"])
    parser.add_argument("--reliability", choices=["reliable", "best_effort"], default="reliable")
    parser.add_argument("--duration", type=float, default=4.0, help="measured time [s]")
    parser.add_argument("--no-publish", action="store_true", help="sleep to each period only")
    args = parser.parse_args(argv)
    return _publish_loop_main(args.role, args.reliability, args.duration, not args.no_publish)


if __name__ == "__main__":
    sys.exit(_main())
