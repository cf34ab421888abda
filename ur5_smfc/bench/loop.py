"""Figures of the closed loop: in process, through the five node processes, and in real time.

Measurement (wall clocks, processes), so outside ``ur5_smfc.core``; the ``loop``,
``lockstep`` and ``realtime`` sections of ``scripts/bench.py``:

- :func:`loop_figures`: :func:`ur5_smfc.core.simulation.simulate` (wall time, real-time
  factor), the cost of each component of a step from a timed pass of the same calls, and
  the floor: the same steps' Pinocchio calls alone, timed in the same run;
- :func:`lockstep_figures`: ``run_experiment`` in lockstep (real-time factor, latency, peak
  memory) between two bare rclpy ping-pongs (:func:`pingpong_figures`), the baseline;
- :func:`realtime_figures`: late and missing commands, latency, period, against the 1 kHz
  sleep loops ``run_experiment`` measures (the bare one beside the run, the FIFO one before and after it).

See ``docs/benchmarks.md`` (each figure; the ping-pong, ``-m ur5_smfc.bench.loop``).
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ur5_smfc.bench.hot_path import CpuSampler
from ur5_smfc.launch.cpu_latency import CpuLatencyRequest

__all__ = [
    "DEFAULT_EXPERIMENT",
    "loop_figures",
    "lockstep_figures",
    "realtime_figures",
    "realtime_series",
    "pingpong_figures",
    "machine_figures",
]

DEFAULT_EXPERIMENT: dict[str, Any] = {"name": "default", "trajectory": {"kind": "paper_2", "radius_m": 0.1}}
"""The default experiment: trajectory 2 with the reachable radius of 0.1 m, 1 kHz."""

_PING_TOPIC, _PONG_TOPIC = "bench_ping", "bench_pong"


def _stats_us(samples_s: np.ndarray) -> dict[str, float]:
    v = np.asarray(samples_s, dtype=float) * 1e6
    return {
        "mean_us": float(v.mean()),
        "median_us": float(np.median(v)),
        "p99_us": float(np.percentile(v, 99)),
        "max_us": float(v.max()),
    }


def machine_figures() -> dict[str, Any]:
    """Python version, core count and load average (the context of every figure)."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    return {
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "load_average_1_5_15min": [round(x, 2) for x in load],
    }


# --------------------------------------------------------------------------- in process
_COMPONENTS = ("trajectory_pose", "ik_stream_step", "law_step", "arm_step", "forward_kinematics")
#: The library calls of a step (``_floor_pass``).
_FLOOR_PARTS = ("ik_kinematics", "law_dynamics", "plant_aba", "forward_kinematics")


def _timed_pass(config: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The loop of ``simulate`` (lockstep, through the arm) with a clock around each call:
    ((N, 5) costs [s], (N, 6) q, (N, 6) qd, (N, 6) applied torque, (N,) IK kinematics passes)."""
    from ur5_smfc.core.arm import ArmConfig, SimulatedArm
    from ur5_smfc.core.experiment import build_experiment
    from ur5_smfc.core.simulation import initial_joint_positions, pose_as_transported, step_time_s

    n, dt = config.steps, config.dt_s
    exp = build_experiment(config)
    stream = exp.reference_stream()
    stream_state = stream.initial_state()
    law, law_state = exp.law, exp.law.initial_state()
    arm = SimulatedArm(exp.plant, ArmConfig(mode="lockstep", dt_s=dt, realtime_start_lead_s=0.0),
                       initial_joint_positions(exp))
    dt_ns = arm.config.dt_ns
    state = arm.start(0)
    cost = np.empty((n, len(_COMPONENTS)))
    q, qd, tau_applied = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    passes = np.zeros(n, dtype=np.int64)
    clock = time.perf_counter
    for k in range(n):
        t0 = clock()
        target = pose_as_transported(exp.trajectory.pose(step_time_s(k, dt)))
        t1 = clock()
        ref_step, stream_state = stream.step(stream_state, target)
        t2 = clock()
        ref = ref_step.reference
        tau, law_state = law.step(law_state, (state.q, state.qd), ref, dt)
        t3 = clock()
        q[k], qd[k] = state.q, state.qd
        state = arm.on_command(state.stamp_ns, tau, k * dt_ns)
        t4 = clock()
        exp.model.forward_kinematics(q[k])
        t5 = clock()
        cost[k] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)
        tau_applied[k] = state.effort_nm
        ik = ref_step.ik
        passes[k] = 0 if ik is None else ik.iterations + 1 + ik.restarts  # one pass an update, one a start
    return cost, q, qd, tau_applied, passes


def _floor_pass(config: Any, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, passes: np.ndarray) -> np.ndarray:
    """The library calls of each step alone, (N, 4) costs [s] (IK, law, plant, FK): the
    step's Pinocchio calls at its own joint values, in its order. IK: a frame Jacobian and
    the flange placement a kinematics pass; law: CRBA, nonlinear effects, gravity; plant:
    four ABA (one RK4 step); FK: forward kinematics and the flange placement."""
    import pinocchio as pin

    from ur5_smfc.core.experiment import build_experiment

    exp = build_experiment(config)
    m, d, frame = exp.model.model, exp.model.data, exp.model.flange_frame_id
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    jacobian, placement, crba, nle, gravity, aba = (
        pin.computeFrameJacobian, pin.updateFramePlacement, pin.crba, pin.nonLinearEffects,
        pin.computeGeneralizedGravity, pin.aba,
    )
    forward = pin.forwardKinematics
    n = q.shape[0]
    cost = np.empty((n, 4))
    clock = time.perf_counter
    rows = [(q[k].copy(), qd[k].copy(), tau[k].copy(), int(passes[k])) for k in range(n)]
    for k, (qk, vk, uk, npass) in enumerate(rows):
        t0 = clock()
        for _ in range(npass):
            jacobian(m, d, qk, frame, lwa)
            placement(m, d, frame).homogeneous  # noqa: B018 - the conversion the IK makes
        t1 = clock()
        crba(m, d, qk)
        nle(m, d, qk, vk)
        gravity(m, d, qk)
        t2 = clock()
        aba(m, d, qk, vk, uk)
        aba(m, d, qk, vk, uk)
        aba(m, d, qk, vk, uk)
        aba(m, d, qk, vk, uk)
        t3 = clock()
        forward(m, d, qk)
        placement(m, d, frame).homogeneous  # noqa: B018
        t4 = clock()
        cost[k] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3)
    return cost


def loop_figures(raw: dict[str, Any] | None = None, repeats: int = 3) -> dict[str, Any]:
    """``simulate`` on ``raw`` (default: :data:`DEFAULT_EXPERIMENT`) ``repeats`` times, and as
    many timed passes giving the cost of each component of a step.

    The timed pass makes the calls of ``simulate``'s loop in the same order with a clock
    around each (trajectory pose with its quaternion round trip, IK stream step, law step,
    plant step, forward kinematics of the measured joints); its joint trajectory is checked
    to equal ``simulate``'s. The fastest of the runs is reported in each case (the others
    mostly measure what else the machine was doing).

    Returns a JSON-ready dict: ``steps``, ``simulated_s``, ``simulate_wall_time_s`` (min,
    median), ``real_time_factor`` (simulated s per wall s, of the fastest run),
    ``step_cost_us`` (median, p99, mean of the timed pass), ``components_us`` (each
    component's mean, median, p99, max per step), ``floor_us`` (the same steps' library
    calls alone, timed interleaved with the timed passes: median, p99 and each part),
    ``step_to_floor_ratio`` (median step / median floor), ``first_steps`` (the median of
    the first 100 steps against the rest: no compilation on the path), ``timer_overhead_us``
    and ``timed_pass_matches_simulate``.
    """
    from ur5_smfc.core.experiment import experiment_from_dict
    from ur5_smfc.core.simulation import simulate

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    config = experiment_from_dict(raw or DEFAULT_EXPERIMENT)
    walls, result = [], None
    for _ in range(repeats):
        result = simulate(config)
        walls.append(result.wall_time_s)
    assert result is not None
    passes, floors = [], []
    for _ in range(repeats):  # interleaved: the step and its floor meet the machine in the same state
        passes.append(_timed_pass(config))
        cost_k, q_k, qd_k, tau_k, n_k = passes[-1]
        floors.append(_floor_pass(config, q_k, qd_k, tau_k, n_k))
    cost, q, *_ = min(passes, key=lambda p: float(p[0].sum()))
    floor = min(floors, key=lambda f: float(f.sum()))
    matches = all(np.array_equal(p[1], result.q) for p in passes)
    total = cost.sum(axis=1)
    floor_total = floor.sum(axis=1)
    first = min(100, total.size // 10)
    overhead = np.empty(10_000)
    for i in range(overhead.size):
        t0 = time.perf_counter()
        overhead[i] = time.perf_counter() - t0
    best = float(min(walls))
    return {
        "experiment": config.name,
        "steps": config.steps,
        "simulated_s": config.duration_s,
        "simulate_wall_time_s": {"min": best, "median": float(np.median(walls)), "runs": repeats},
        "real_time_factor": config.duration_s / best,
        "steps_per_wall_s": config.steps / best,
        "step_cost_us": {
            "median": float(np.median(total) * 1e6),
            "p99": float(np.percentile(total, 99) * 1e6),
            "mean": float(total.mean() * 1e6),
        },
        "components_us": {name: _stats_us(cost[:, i]) for i, name in enumerate(_COMPONENTS)},
        "floor_us": {
            "median": float(np.median(floor_total) * 1e6),
            "p99": float(np.percentile(floor_total, 99) * 1e6),
            **{name: _stats_us(floor[:, i]) for i, name in enumerate(_FLOOR_PARTS)},
        },
        "step_to_floor_ratio": float(np.median(total) / np.median(floor_total)),
        "ik_kinematics_passes_per_step": float(np.mean(passes[0][4])),
        "first_steps": {
            "steps": first,
            "median_us": float(np.median(total[:first]) * 1e6),
            "rest_median_us": float(np.median(total[first:]) * 1e6),
        },
        "timed_pass_wall_time_s": [round(float(p[0].sum()), 3) for p in passes],
        "timer_overhead_us": float(np.median(overhead) * 1e6),
        "timed_pass_matches_simulate": bool(matches),
        "E_p": float(result.metrics().position_error_m),
        "machine": machine_figures(),
    }


# --------------------------------------------------------------------------- ping-pong
def _pingpong_main(role: str, duration_s: float, ready_timeout_s: float, raw: bool = False) -> int:
    """One side of the ping-pong (run in its own process); ``ping`` prints its figures.
    ``raw``: the messages travel as serialized bytes (a raw subscription, ``publish(bytes)``),
    the floor of an rclpy round trip; else as message objects."""
    import signal

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    from ur5_smfc.nodes.qos import LOCKSTEP_QOS
    from ur5_smfc.nodes.state_codec import JointStateCodec

    stop = {"flag": False}

    def on_signal(signum: int, frame: Any) -> None:
        del signum, frame
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"bench_{role}")
    executor = EventsExecutor()
    executor.add_node(node)
    never: Future = Future()
    lifetime_s = ready_timeout_s + duration_s + 30.0  # the echo ends by itself at the latest then
    t_start = time.monotonic()
    try:
        if role == "tap":  # a third reader of both topics, as the recorder reads the stack's streams
            for topic in (_PING_TOPIC, _PONG_TOPIC):
                node.create_subscription(JointState, topic, lambda message: None, LOCKSTEP_QOS, raw=raw)
            while not stop["flag"] and time.monotonic() - t_start < lifetime_s:
                executor.spin_until_future_complete(never, timeout_sec=0.1)
            return 0
        if role == "echo":
            pong = node.create_publisher(JointState, _PONG_TOPIC, LOCKSTEP_QOS)
            node.create_subscription(JointState, _PING_TOPIC, pong.publish, LOCKSTEP_QOS, raw=raw)
            while not stop["flag"] and time.monotonic() - t_start < lifetime_s:
                executor.spin_until_future_complete(never, timeout_sec=0.1)
            return 0
        ping = node.create_publisher(JointState, _PING_TOPIC, LOCKSTEP_QOS)
        rtt: list[float] = []
        state = {"sent_at": 0.0, "seq": 0, "measuring": False, "t0": 0.0}
        msg = JointState()
        msg.name = [f"joint_{i}" for i in range(6)]
        msg.position = [0.0] * 6
        msg.velocity = [0.0] * 6
        msg.effort = [0.0] * 6
        codec, zeros = JointStateCodec(msg.name), np.zeros(6)

        def send() -> None:
            state["seq"] += 1
            seq = state["seq"] % 1_000_000_000
            msg.header.stamp.nanosec = seq
            data = codec.encode_state(seq, zeros, zeros, zeros) if raw else msg  # the same message
            state["sent_at"] = time.perf_counter()
            ping.publish(data)

        def on_pong(answer: Any) -> None:
            seq = codec.stamp_of(answer) if raw else answer.header.stamp.nanosec
            if seq != state["seq"] % 1_000_000_000:
                return  # an answer to a ping that was re-sent
            now = time.perf_counter()
            if state["measuring"]:
                rtt.append(now - state["sent_at"])
            send()

        node.create_subscription(JointState, _PONG_TOPIC, on_pong, LOCKSTEP_QOS, raw=raw)
        deadline = time.monotonic() + ready_timeout_s
        while ping.get_subscription_count() < 1 or node.count_publishers(_PONG_TOPIC) < 1:
            if stop["flag"] or time.monotonic() > deadline:
                print(json.dumps({"error": f"echo not matched within {ready_timeout_s} s"}))
                return 1
            executor.spin_until_future_complete(never, timeout_sec=0.1)
        send()
        warmup_end = time.monotonic() + 0.5
        end = warmup_end + duration_s
        while not stop["flag"] and time.monotonic() < end:
            if not state["measuring"] and time.monotonic() >= warmup_end:
                state["measuring"], state["t0"] = True, time.perf_counter()
                rtt.clear()
            if time.perf_counter() - state["sent_at"] > 0.5:
                send()  # lost during matching (never seen after it): ask again
            executor.spin_until_future_complete(never, timeout_sec=0.1)
        elapsed = time.perf_counter() - state["t0"]
        if not rtt:
            print(json.dumps({"error": "no round trip completed"}))
            return 1
        samples = np.array(rtt)
        print(json.dumps({
            "round_trips": len(rtt),
            "measured_s": elapsed,
            "round_trips_per_s": len(rtt) / elapsed,
            "round_trip_us": _stats_us(samples),
            "message_as": "serialized bytes" if raw else "message objects",
        }))
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def pingpong_figures(duration_s: float = 3.0, ready_timeout_s: float = 30.0, transport: str | None = None,
                     raw: bool = False, cpus: Mapping[str, set[int]] | None = None, tap: bool = False) -> dict[str, Any]:
    """Round trips per second of a bare two-process rclpy ping-pong (see the module doc), of
    a sensor_msgs/JointState as message objects or (``raw``) as serialized bytes.

    Both processes run in a ROS domain of their own with loopback discovery, on the DDS
    ``transport`` given (None: the environment's choice), so that the baseline of a run
    uses the run's; both are ended by PID (the echo by SIGINT once the ping has reported).
    ``cpus``: the CPUs of the roles ``ping``, ``echo`` and ``tap`` (a role not named: any);
    ``tap``: a third process reads both topics, as the recorder reads the stack's two 1 kHz
    streams (its cost to the writers is the difference with the ping-pong without it).

    Raises:
        RuntimeError: the ping reported an error or did not finish by its deadline.
    """
    from ur5_smfc.launch.environment import acquire_domain
    from ur5_smfc.launch.process import NodeProcess, stop_all

    command = ["-m", "ur5_smfc.bench.loop", "pingpong"]
    times = ["--duration", repr(duration_s), "--ready-timeout", repr(ready_timeout_s), *(["--raw"] if raw else [])]
    cpus = cpus or {}
    with tempfile.TemporaryDirectory(prefix="ur5_smfc-pingpong-") as logs, acquire_domain() as domain:
        roles = ["tap", "echo", "ping"] if tap else ["echo", "ping"]
        procs = {role: NodeProcess(sys.executable, domain=domain, log_dir=logs, label=role,
                                   args=[*command, role, *times], transport=transport, cpus=cpus.get(role))
                 for role in roles}
        ping = procs["ping"]
        try:
            for role in roles:
                procs[role].start()
            code = ping.wait(ready_timeout_s + duration_s + 30.0)
            text = ping.stdout_path.read_text().strip().splitlines()
        finally:
            stop_all(list(procs.values())[::-1])
        report = json.loads(text[-1]) if text else {"error": f"no output:\n{ping.log_tail()}"}
        if code != 0 or "error" in report:
            raise RuntimeError(f"ping-pong failed (status {code}): {report}\n{ping.log_tail()}")
        report["ros_domain_id"] = domain.domain_id
        report["dds_transport"] = transport or "as the environment chooses"
        report["cpus"] = {role: sorted(c) for role, c in cpus.items()}
        report["tap"] = tap
    return report


# --------------------------------------------------------------------------- through ROS
def _timing_from_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """The hardware's command timing as run_experiment summarized it."""
    return dict(summary.get("command_timing") or {})


def _run(
    raw: dict[str, Any] | None,
    mode: str,
    run_dir: Path | None,
    progress: Callable[[float, float, str], None] | None,
    sampler: CpuSampler | None = None,
) -> dict[str, Any]:
    """``run_and_analyse`` of the experiment in ``mode``; ``sampler`` follows the nodes' CPU
    time from the moment time starts (its samples stop with the run)."""
    from ur5_smfc.core.experiment import experiment_from_dict
    from ur5_smfc.launch.experiment_run import RunOptions
    from ur5_smfc.stack_run import run_and_analyse

    config = experiment_from_dict(raw or DEFAULT_EXPERIMENT)
    on_start = sampler.start if sampler is not None else None
    try:
        if run_dir is not None:
            out = Path(run_dir) / mode
            return run_and_analyse(config, out, RunOptions(mode=mode), progress=progress, on_start=on_start)
        with tempfile.TemporaryDirectory(prefix=f"ur5_smfc-bench-{mode}-") as tmp:
            return run_and_analyse(config, tmp, RunOptions(mode=mode), progress=progress, on_start=on_start)
    finally:
        if sampler is not None:
            sampler.stop()


def _cpu_per_step(sampler: CpuSampler, summary: dict[str, Any]) -> dict[str, float] | None:
    """CPU [us] each node used per step over the middle 80 % of the run's wall time
    (time started at ``sampler.started_at``; its start and end left out)."""
    wall, steps = summary.get("wall_time_s"), summary.get("steps_planned")
    if sampler.started_at is None or not wall or not steps:
        return None
    t0 = sampler.started_at
    used = sampler.used_s(t0 + 0.1 * wall, t0 + 0.9 * wall)
    per_step = {label: cpu / (0.8 * steps) * 1e6 for label, cpu in used.items()}
    if per_step:
        per_step["all_nodes"] = sum(per_step.values())
    return per_step


def _json_ready(value: Any) -> Any:
    """``value`` with NaN and infinities as None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    return value


def _run_figures(summary: dict[str, Any]) -> dict[str, Any]:
    timing = _json_ready(_timing_from_summary(summary))
    wall = summary.get("wall_time_s")
    steps = summary.get("steps_planned")
    return {
        "experiment": summary.get("experiment"),
        "steps": steps,
        "simulated_s": summary.get("duration_s"),
        "wall_time_s": wall,
        "real_time_factor": summary.get("real_time_factor"),
        "steps_per_wall_s": steps / wall if wall else None,
        "ready_s": summary.get("ready_s"),
        "latency_p50_us": timing.get("latency_p50_us"),
        "latency_p99_us": timing.get("latency_p99_us"),
        "command_timing": timing,
        "peak_rss_mb": summary.get("peak_rss_mb"),
        "E_p": summary.get("E_p"),
        "E_o": summary.get("E_o"),
        "exit_codes": summary.get("exit_codes"),
    }


def lockstep_figures(
    raw: dict[str, Any] | None = None,
    pingpong_s: float = 3.0,
    run_dir: Path | None = None,
    progress: Callable[[float, float, str], None] | None = None,
) -> dict[str, Any]:
    """The experiment (default: :data:`DEFAULT_EXPERIMENT`) in lockstep through the five
    node processes, between two ping-pong baselines (see the module doc).

    ``steps_per_round_trip_rate`` divides the lockstep's steps per wall second by the mean
    of the two baselines' round trips per second: each step needs at least the round trip
    hardware -> controller -> hardware, so the ratio is comparable between machines.
    ``run_dir`` keeps the run (``run_dir/lockstep``); default: a removed temporary directory.
    """
    # The run holds a CPU wake-up latency request (RunOptions.cpu_latency_us); the
    # ping-pongs meet the machine in the same state.
    from ur5_smfc.launch.experiment_run import RunOptions, run_transport

    transport = run_transport(RunOptions(mode="lockstep"))  # the baselines on the run's own transport
    sampler = CpuSampler()
    with CpuLatencyRequest(0) as request:
        held = request.held
        before = pingpong_figures(pingpong_s, transport=transport)
        before_bytes = pingpong_figures(pingpong_s, transport=transport, raw=True)
        summary = _run(raw, "lockstep", run_dir, progress, sampler)
        after = pingpong_figures(pingpong_s, transport=transport)
        after_bytes = pingpong_figures(pingpong_s, transport=transport, raw=True)
    out = _run_figures(summary)
    out["cpu_us_per_step"] = _cpu_per_step(sampler, summary)
    out["cpu_latency_request"] = {"held": held, "refusal": request.refusal}
    baseline = 0.5 * (before["round_trips_per_s"] + after["round_trips_per_s"])
    out["pingpong_baseline"] = {"before": before, "after": after, "round_trips_per_s_mean": baseline}
    out["steps_per_round_trip_rate"] = out["steps_per_wall_s"] / baseline if out["steps_per_wall_s"] else None
    floor = 0.5 * (before_bytes["round_trips_per_s"] + after_bytes["round_trips_per_s"])
    out["pingpong_bytes_baseline"] = {"before": before_bytes, "after": after_bytes, "round_trips_per_s_mean": floor}
    out["steps_per_bytes_round_trip_rate"] = out["steps_per_wall_s"] / floor if out["steps_per_wall_s"] else None
    out["hardware_final"] = summary.get("hardware_final")
    out["machine"] = machine_figures()
    return _json_ready(out)


def realtime_figures(
    raw: dict[str, Any] | None = None,
    run_dir: Path | None = None,
    progress: Callable[[float, float, str], None] | None = None,
    pingpong_s: float = 3.0,
) -> dict[str, Any]:
    """The experiment (default: :data:`DEFAULT_EXPERIMENT`) in real time: late and missing
    commands, latency and period percentiles, and the two 1 kHz sleep loops that
    ``run_experiment`` runs as baselines (bare, beside the run; scheduled as the hardware,
    alone before and after it); the bytes ping-pong on the run's transport before and after
    (``latency_p50_to_bytes_round_trip``: the latency's median over the round trip's); E_p
    against the in-process loop's (lockstep's, bit for bit: ``E_p_to_lockstep``)."""
    from ur5_smfc.core.experiment import experiment_from_dict
    from ur5_smfc.core.simulation import simulate
    from ur5_smfc.launch.experiment_run import RunOptions, run_transport

    transport = run_transport(RunOptions(mode="realtime"))  # the baselines on the run's own transport
    with CpuLatencyRequest(0):
        before_bytes = pingpong_figures(pingpong_s, transport=transport, raw=True)
        summary = _run(raw, "realtime", run_dir, progress)
        after_bytes = pingpong_figures(pingpong_s, transport=transport, raw=True)
    out = _run_figures(summary)
    floor_us = 0.5 * (before_bytes["round_trip_us"]["median_us"] + after_bytes["round_trip_us"]["median_us"])
    out["pingpong_bytes_baseline"] = {"before": before_bytes, "after": after_bytes, "median_round_trip_us_mean": floor_us}
    latency = out.get("latency_p50_us")
    out["latency_p50_to_bytes_round_trip"] = latency / floor_us if latency else None
    # lockstep is bit for bit the in-process loop: its E_p is the reference of the real-time run's
    reference = simulate(experiment_from_dict(raw or DEFAULT_EXPERIMENT)).metrics().position_error_m
    out["E_p_lockstep"] = float(reference)
    out["E_p_to_lockstep"] = out["E_p"] / reference if out.get("E_p") is not None else None
    timing = out["command_timing"]
    out["late_or_missing_fraction"] = timing.get("late_or_missing_fraction")
    out["period_p50_us"] = timing.get("period_p50_us")
    out["period_p99_us"] = timing.get("period_p99_us")
    out["ratio_to_baseline"] = timing.get("ratio_to_baseline")
    out["ratio_to_fifo_baseline"] = timing.get("ratio_to_fifo_baseline")
    out["baseline_sleep_loop"] = summary.get("baseline_sleep_loop")
    out["baseline_sleep_loop_fifo"] = summary.get("baseline_sleep_loop_fifo")
    out["cpu_latency_request"] = summary.get("cpu_latency_request")
    out["hardware_final"] = summary.get("hardware_final")
    out["machine"] = machine_figures()
    return _json_ready(out)


def realtime_series(
    runs: int,
    raw: dict[str, Any] | None = None,
    run_dir: Path | None = None,
    pingpong_s: float = 3.0,
) -> dict[str, Any]:
    """:func:`realtime_figures` ``runs`` times in a row, each with its own baselines, and
    the series' figures: late or missing (median, max) against the FIFO sleep loop's missed
    periods in the same windows, protective stops, the latency's ratio to the bytes round
    trip (median, max), and the runs whose E_p is within 5 % of lockstep's."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    each = []
    for i in range(runs):
        figures = realtime_figures(raw, None if run_dir is None else Path(run_dir) / f"run{i:02d}", pingpong_s=pingpong_s)
        fifo = figures.get("baseline_sleep_loop_fifo") or {}
        windows = [w.get("missed_fraction") for w in (fifo.get("before") or {}, fifo.get("after") or {})]
        windows = [w for w in windows if w is not None]
        each.append({
            "late_or_missing_fraction": figures.get("late_or_missing_fraction"),
            "fifo_floor_missed_fraction": max(windows) if windows else None,
            "protective_stops": int((figures.get("hardware_final") or {}).get("protective_stops", -1)),
            "latency_p50_us": figures.get("latency_p50_us"),
            "latency_p50_to_bytes_round_trip": figures.get("latency_p50_to_bytes_round_trip"),
            "E_p": figures.get("E_p"),
            "E_p_to_lockstep": figures.get("E_p_to_lockstep"),
        })

    def column(key: str) -> np.ndarray:
        return np.array([r[key] for r in each if r[key] is not None], dtype=float)

    late, ratio, ep = column("late_or_missing_fraction"), column("latency_p50_to_bytes_round_trip"), column("E_p_to_lockstep")
    floor = column("fifo_floor_missed_fraction")
    return _json_ready({
        "runs": each,
        "late_or_missing_median": float(np.median(late)) if late.size else None,
        "late_or_missing_max": float(late.max()) if late.size else None,
        "fifo_floor_median": float(np.median(floor)) if floor.size else None,
        "runs_with_protective_stop": sum(1 for r in each if r["protective_stops"] != 0),
        "latency_to_bytes_round_trip_median": float(np.median(ratio)) if ratio.size else None,
        "latency_to_bytes_round_trip_max": float(ratio.max()) if ratio.size else None,
        "runs_E_p_within_5_percent": int(np.sum(np.abs(ep - 1.0) <= 0.05)),
        "machine": machine_figures(),
    })


def _main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="one side of the rclpy ping-pong baseline")
    parser.add_argument("command", choices=["pingpong"])
    parser.add_argument("role", choices=["ping", "echo", "tap"])
    parser.add_argument("--duration", type=float, default=3.0, help="measured time [s] (ping)")
    parser.add_argument("--ready-timeout", type=float, default=30.0, help="deadline for matching [s]")
    parser.add_argument("--raw", action="store_true", help="serialized bytes instead of message objects")
    args = parser.parse_args(argv)
    return _pingpong_main(args.role, args.duration, args.ready_timeout, args.raw)


if __name__ == "__main__":
    sys.exit(_main())
