"""The stack driven by hand, as a ROS user drives ros2_control's joint_trajectory_controller
(issue 15): ``ur5_hardware`` and ``smfc_controller`` alone (no IK, no trajectory publisher),
started from ``config/ur5_smfc.yaml`` with ``-p`` overrides, and a client of the test's own.

The client is plain rclpy: its own context on the test's domain, a ``joint_reference``
publisher of trajectory_msgs/JointTrajectory goals, subscriptions to ``joint_states`` and
``/diagnostics``; nothing of the project on its side. The expected path of each goal is
computed here in closed form (the Hermite basis of each segment: linear, cubic with the
points' velocities, quintic with their accelerations) and compared with the arm's measured
joint states. Real time runs the two nodes at SCHED_FIFO 50, as the README's ``chrt -f 50``
does and as ros2_control's controller manager runs its loop.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from numpy.polynomial import Polynomial

from ur5_smfc.launch.cpu_latency import CpuLatencyRequest
from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess
from ur5_smfc.launch.sleep_loop import SleepLoop

# Tiers: each test of a time mode is in that mode's (the ``stacks`` fixture); the rest are stack tests.
MODES = [pytest.param("lockstep", marks=pytest.mark.stack), pytest.param("realtime", marks=pytest.mark.realtime)]

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "config" / "ur5_smfc.yaml"
JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
Q0 = np.array(yaml.safe_load(PARAMS.read_text())["/**"]["ros__parameters"]["initial_positions"])
DEADLINE_S = 60.0  # every wait of the client ends by then
HOLD_BOUND_RAD = {"lockstep": 0.5e-3, "realtime": 5e-3}  # real time: on 100 ms means
HOLD_S = 1.0
# Real time: a window says nothing when the machine itself did not let a loop keep its period,
# as measured by a bare sleep loop beside the stack (ur5_smfc.launch.sleep_loop), never by the
# stack's own figures: beyond this share of the loop's periods missed, or a wake delay longer
# than the arm's 40 ms command timeout.
MAX_MISSED = 0.10
MAX_STALL_MS = 40.0
CORNER_NS = 100_000_000  # linear goals: the time after a knot (a velocity step) the arm takes it in

# --------------------------------------------------------------------------------------------
# the expected path, in closed form (Hermite bases in u = s / T of a segment of length T)

_LINEAR = (Polynomial([1.0, -1.0]), Polynomial([0.0, 1.0]))  # weights p0, p1
_CUBIC = (Polynomial([1, 0, -3, 2]), Polynomial([0, 1, -2, 1]), Polynomial([0, 0, -1, 1]), Polynomial([0, 0, 3, -2]))
# weights p0, T v0, T v1, p1
_QUINTIC = (
    Polynomial([1, 0, 0, -10, 15, -6]), Polynomial([0, 1, 0, -6, 8, -3]), Polynomial([0, 0, 0.5, -1.5, 1.5, -0.5]),
    Polynomial([0, 0, 0, 0.5, -1, 0.5]), Polynomial([0, 0, 0, -4, 7, -3]), Polynomial([0, 0, 0, 10, -15, 6]),
)  # weights p0, T v0, T^2 a0, T^2 a1, T v1, p1


@dataclass(frozen=True)
class Knot:
    """A point of a path: time [s] from the goal's stamp, position, velocity, acceleration."""

    t: float
    q: np.ndarray
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None


def segment(kind: str, a: Knot, b: Knot, s: float, order: int = 0) -> np.ndarray:
    """The ``order``-th derivative of the segment from ``a`` to ``b`` at ``s`` [s] after ``a``."""
    T = b.t - a.t
    zero = np.zeros(6)
    if kind == "linear":
        basis, weights = _LINEAR, (a.q, b.q)
    elif kind == "cubic":
        basis, weights = _CUBIC, (a.q, T * a.qd, T * b.qd, b.q)
    else:
        a0 = zero if a.qdd is None else a.qdd
        basis, weights = _QUINTIC, (a.q, T * a.qd, T * T * a0, T * T * b.qdd, T * b.qd, b.q)
    u = s / T
    return sum(p.deriv(order)(u) * w for p, w in zip(basis, weights, strict=True)) / T**order


@dataclass(frozen=True)
class Path_:
    """A goal as the test expects it to be followed: from ``start`` (the reference it takes
    over from, at the goal's stamp) through ``points``, then the last point held."""

    stamp_ns: int
    kind: str
    start: Knot
    points: tuple[Knot, ...]

    def at(self, stamp_ns: int, order: int = 0) -> np.ndarray:
        """The expected reference (or its derivative) at ``stamp_ns``."""
        t = (stamp_ns - self.stamp_ns) * 1e-9
        knots = (self.start, *self.points)
        if t >= knots[-1].t:
            return knots[-1].q if order == 0 else np.zeros(6)
        i = max(j for j in range(len(knots) - 1) if knots[j].t <= t)
        return segment(self.kind, knots[i], knots[i + 1], t - knots[i].t, order)

    @property
    def end_ns(self) -> int:
        """Stamp of the last point."""
        return self.stamp_ns + int(round(self.points[-1].t * 1e9))


# --------------------------------------------------------------------------------------------
# the user's client: plain rclpy


class UserClient:
    """A user's own rclpy node on the test's domain (its own context)."""

    def __init__(self, domain_id: int, watch: Sequence[NodeProcess]) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        self.watch = watch
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("by_hand_user", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.stamps: list[int] = []
        self.positions: list[list[float]] = []
        self.status: dict[str, list[tuple[int, int, str, dict[str, str]]]] = {}  # name -> (stamp, level, message, values)
        # every state of the last 20 s kept (reliable, as a user's recorder would ask)
        states_qos = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, "/joint_states", self._on_state, states_qos)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 1000)
        self.goals = self.node.create_publisher(JointTrajectory, "/joint_reference", 10)
        self._order: list[int] | None = None

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def _on_state(self, msg: Any) -> None:
        if self._order is None:
            self._order = [list(msg.name).index(n) for n in JOINTS]
        self.stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        position = msg.position
        self.positions.append([position[i] for i in self._order])

    def _on_diagnostics(self, msg: Any) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            level = st.level if isinstance(st.level, int) else st.level[0]
            self.status.setdefault(st.name, []).append((stamp, level, st.message, values))

    def spin_until(self, condition: Callable[[], bool], what: str, timeout_s: float = DEADLINE_S) -> None:
        """Spin until ``condition()``; fail after ``timeout_s`` or when a node process ended."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            for process in self.watch:
                process.check_running()
            assert time.monotonic() < deadline, f"no {what} within {timeout_s} s"
            self.executor.spin_once(timeout_sec=0.01)

    def latest_stamp(self) -> int:
        """Stamp of the newest joint state received."""
        return self.stamps[-1]

    def states_between(self, first_ns: int, last_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """(stamps, positions) of the states received with first <= stamp <= last."""
        stamps = np.array(self.stamps)
        keep = (stamps >= first_ns) & (stamps <= last_ns)
        return stamps[keep], np.array(self.positions)[keep]

    def send(self, stamp_ns: int, points: Sequence[Knot], names: Sequence[str] = JOINTS) -> None:
        """Publish a JointTrajectory goal stamped ``stamp_ns`` (0: now) through ``points``,
        once the controller's subscription is matched (a volatile message published before
        that is lost, as with any ROS publisher)."""
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        msg = JointTrajectory()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        msg.joint_names = list(names)
        # values in the order of ``names`` where they are the known joints, else as given
        order = [JOINTS.index(n) for n in names] if names and set(names) <= set(JOINTS) else None
        for p in points:
            point = JointTrajectoryPoint()
            point.positions = [float(p.q[i]) for i in order] if order else [float(x) for x in p.q]
            if p.qd is not None:
                point.velocities = [float(p.qd[i]) for i in order]
            if p.qdd is not None:
                point.accelerations = [float(p.qdd[i]) for i in order]
            sec, nanosec = divmod(int(round(p.t * 1e9)), 1_000_000_000)
            point.time_from_start = Duration(sec=sec, nanosec=nanosec)
            msg.points.append(point)
        self.spin_until(lambda: self.goals.get_subscription_count() > 0, "subscriber of /joint_reference")
        self.goals.publish(msg)

    def controller_status(self) -> list[tuple[int, int, str, dict[str, str]]]:
        """The controller's ``smfc_controller: law`` statuses so far."""
        return self.status.get("smfc_controller: law", [])


@dataclass
class Stack:
    """The two node processes, the user's client, and the point the arm holds now."""

    mode: str
    client: UserClient
    hardware: NodeProcess
    controller: NodeProcess
    held: Knot
    paths: list[Path_]
    baseline: SleepLoop | None = None  # real time: the bare sleep loop beside the stack

    def follow(self, kind: str, points: Sequence[Knot], stamp_ns: int = 0, start: Knot | None = None) -> Path_:
        """Send a goal stamped ``stamp_ns`` (0: now, as a user sends one) that takes over from
        the held point (or from ``start``); return the path it should give, from the start
        the controller reports on /diagnostics (``goal_start_ns``). A goal with a stamp must
        have reached the controller before it (a status of its clock says so)."""
        self.client.send(stamp_ns, points)
        goals = len(self.paths)
        statuses = self.client.controller_status
        self.client.spin_until(lambda: any(int(v["goals"]) > goals for _, _, _, v in statuses()),
                               "controller status counting the goal")
        stamp, _, _, values = next(x for x in statuses() if int(x[3]["goals"]) > goals)
        if stamp_ns:
            assert int(values["goal_start_ns"]) == stamp_ns
            assert stamp < stamp_ns, f"the goal reached the controller {(stamp - stamp_ns) * 1e-9:.3f} s late"
        origin = start or Knot(0.0, self.held.q, np.zeros(6), np.zeros(6))
        path = Path_(int(values["goal_start_ns"]), kind, origin, tuple(points))
        assert int(values["goal_end_ns"]) == path.end_ns
        self.held = Knot(0.0, points[-1].q)
        self.paths.append(path)
        return path

    def wait_for_stamp(self, stamp_ns: int) -> None:
        """Spin until the arm's time has reached ``stamp_ns``."""
        self.client.spin_until(lambda: bool(self.client.stamps) and self.client.latest_stamp() >= stamp_ns,
                               f"joint state stamped {stamp_ns * 1e-9:.3f} s")

    def require_the_loop(self, first_ns: int, last_ns: int) -> None:
        """Real time: skip (inconclusive) when the machine did not let a bare 1 kHz sleep loop
        beside the stack keep its period between the stamps (more than MAX_MISSED of its
        periods missed, or a wake delay beyond the arm's 40 ms command timeout): the reason
        gives that baseline's figures. The stack's own figures (its missed answers, the
        longest gap in its states) are printed beside them, never a reason to skip.
        Lockstep has no such condition."""
        if self.mode == "lockstep" or self.baseline is None:
            return
        statuses = lambda: self.client.status.get("ur5_hardware: state", [])  # noqa: E731
        self.client.spin_until(lambda: any(s[0] >= last_ns for s in statuses()), "hardware status after the window")
        before = [s for s in statuses() if s[0] <= first_ns] or statuses()[:1]
        after = next(s for s in statuses() if s[0] >= last_ns)
        steps = int(after[3]["steps"]) - int(before[-1][3]["steps"])
        missed = (int(after[3]["missing_commands"]) - int(before[-1][3]["missing_commands"])) / max(steps, 1)
        stamps, _ = self.client.states_between(first_ns, last_ns)
        stall_ms = float(np.max(np.diff(stamps), initial=0)) * 1e-6 - 1.0  # beyond the 1 ms period
        to_monotonic = time.monotonic_ns() - time.time_ns()  # real-time stamps are on the system clock
        machine = self.baseline.window(first_ns + to_monotonic, last_ns + to_monotonic)
        print(f"real time: the stack: {missed:.1%} of {steps} periods missed their answer, longest gap in the "
              f"states {stall_ms:.0f} ms; the machine: {machine.describe()}")
        if machine.missed_fraction > MAX_MISSED or machine.max_wake_delay_ms > MAX_STALL_MS:
            pytest.skip(f"inconclusive: {machine.describe()} (limits {MAX_MISSED:.0%}, {MAX_STALL_MS:.0f} ms)")

    def tracking_error(self, path: Path_, first_ns: int, last_ns: int) -> tuple[float, int]:
        """(max |q - q_expected| over joints and states [rad], number of states compared)."""
        stamps, q = self.client.states_between(first_ns, last_ns)
        # Real time: the periods a stalled machine makes the hardware integrate late (overrun)
        # are not published; the next state shows what they did.
        share = 0.9 if self.mode == "lockstep" else 0.2
        assert len(stamps) > share * (last_ns - first_ns) * 1e-6, f"{len(stamps)} states received"
        expected = np.array([path.at(int(s)) for s in stamps])
        return float(np.max(np.abs(q - expected))), len(stamps)


@contextlib.contextmanager
def _client_priority(priority: int | None) -> Iterator[None]:
    """Real time: the test's thread (and the client's DDS threads, created in it) at
    SCHED_FIFO ``priority``, below the control loop's 50, as run_experiment runs its recorder
    at 20: at a load of 6 from other sessions a normal-priority client fell more than the
    hardware's one second of kept samples behind and lost most states."""
    if priority is None:
        yield
        return
    before = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        pass  # without the right: the normal scheduler, as any user
    try:
        yield
    finally:
        os.sched_setscheduler(0, before[0], before[1])


@contextlib.contextmanager
def _start_stack(mode: str, tmp: Path) -> Iterator[Stack]:
    realtime = mode == "realtime"
    with acquire_domain() as lease:
        # As a user types them: the shipped file, then -p overrides.
        overrides = {"use_sim_time": not realtime, "diagnostics_period_s": 0.1}
        priority = 50 if realtime else None
        hardware = NodeProcess("ur5_hardware", domain=lease, log_dir=tmp, params_files=[PARAMS],
                               parameters=overrides, realtime_priority=priority)
        controller = NodeProcess("smfc_controller", domain=lease, log_dir=tmp, params_files=[PARAMS],
                                 parameters=overrides, realtime_priority=priority)
        # Real time on this VM also needs the CPUs kept from halting, as real-time guides for
        # ros2_control and cyclictest do (/dev/cpu_dma_latency = 0, README): without it 12 to
        # 21 % of the periods went without their answer on the idle machine, with it 6 to 9 %.
        latency = CpuLatencyRequest(0) if realtime else contextlib.nullcontext()
        baseline = (lambda: SleepLoop(priority=priority)) if realtime else contextlib.nullcontext
        with latency, hardware, controller, _client_priority(10 if realtime else None), baseline() as loop:
            client = UserClient(lease.domain_id, [hardware, controller])
            try:
                client.spin_until(lambda: client.goals.get_subscription_count() > 0, "subscriber of /joint_reference")
                # Time starts once the controller is connected; the controller holds the arm
                # where it is (no goal yet) with the law.
                client.spin_until(lambda: len(client.stamps) > 100, "running arm")
                yield Stack(mode, client, hardware, controller, Knot(0.0, Q0), [], loop)
                hardware.check_running()
                controller.check_running()
            finally:
                client.close()
        assert hardware.returncode == 0 and controller.returncode == 0, hardware.log_tail() + controller.log_tail()


class Stacks:
    """The stack of one time mode, shared by the tests, started anew only when a machine too
    busy for the real-time loop left the arm in a protective stop (a test then skipped)."""

    def __init__(self, mode: str, tmp_path_factory: pytest.TempPathFactory) -> None:
        self.mode, self.tmp_path_factory = mode, tmp_path_factory
        self.exits = contextlib.ExitStack()
        self.current: Stack | None = None

    def get(self) -> Stack:
        """The running stack (a new one if the last is in a protective stop)."""
        if self.current is not None:
            status = self.current.client.status.get("ur5_hardware: state", [])
            if not (status and status[-1][3]["protective_stop"] == "true"):
                return self.current
            self.exits.close()
            self.exits = contextlib.ExitStack()
        self.current = self.exits.enter_context(_start_stack(self.mode, self.tmp_path_factory.mktemp(self.mode)))
        return self.current


@pytest.fixture(scope="module", params=MODES)
def stacks(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stacks]:
    """The hardware and the controller in one time mode, with the user's client."""
    holder = Stacks(request.param, tmp_path_factory)
    with holder.exits:
        yield holder
    holder.exits.close()


@pytest.fixture()
def stack(stacks: Stacks) -> Stack:
    """The running stack of the mode."""
    return stacks.get()


# --------------------------------------------------------------------------------------------
# goals

DELTA = (np.array([0.10, -0.08, 0.12, 0.10, -0.10, 0.15]), np.array([0.20, 0.05, 0.05, 0.20, 0.00, 0.30]),
         np.array([0.15, 0.10, -0.05, 0.10, 0.10, 0.20]))
VELOCITY = (np.array([0.15, 0.10, -0.05, 0.15, 0.05, 0.20]), np.array([0.0, 0.10, -0.10, 0.0, 0.15, 0.0]), np.zeros(6))
ACCELERATION = (np.array([0.1, -0.2, 0.0, 0.1, 0.3, -0.1]), np.array([-0.2, 0.0, 0.1, -0.3, 0.0, -0.2]), np.zeros(6))
TIMES = (0.6, 1.3, 2.0)  # three points over 2 s


def three_points(kind: str, base: np.ndarray, sign: float = 1.0) -> tuple[Knot, ...]:
    """The test's 3-point goal over 2 s around ``base`` [rad]: positions only (linear), with
    velocities (cubic), or with velocities and accelerations (quintic)."""
    return tuple(
        Knot(t, base + sign * d, None if kind == "linear" else sign * v, sign * a if kind == "quintic" else None)
        for t, d, v, a in zip(TIMES, DELTA, VELOCITY, ACCELERATION, strict=True)
    )


# Bounds of the tracking error [rad] by mode and interpolation. Lockstep (deterministic): a
# goal with accelerations (quintic, as MoveIt's time-parameterized trajectories come) within
# 1 mrad, and so the cubic and linear ones (the linear beyond CORNER_NS of a knot). Real time
# asserts that the arm follows, a bound an order of magnitude under the goals' 0.1 to 0.3 rad
# steps: how closely it tracks depends on how the machine schedules the loop, and is a figure
# of ``scripts/bench.py`` (measured here 1 to 5 mrad), not an assert.
BOUNDS = {
    ("lockstep", "quintic"): 1e-3, ("lockstep", "cubic"): 1e-3, ("lockstep", "linear"): 1e-3,
    ("realtime", "quintic"): 20e-3, ("realtime", "cubic"): 20e-3, ("realtime", "linear"): 20e-3,
}
LINEAR_CORNER_BOUND_RAD = {"lockstep": 10e-3, "realtime": 30e-3}
# The replacement and the rejections test what is followed, not how closely.
FOLLOWED = {"lockstep": 1e-3, "realtime": 20e-3}


@pytest.mark.parametrize("kind", ["quintic", "cubic", "linear"])
def test_a_three_point_goal_is_tracked_and_its_last_point_held(stack: Stack, kind: str) -> None:
    """A 3-point goal over 2 s from the held point: the arm follows the interpolated path
    (lockstep: within 1 mrad), then holds the last point with the law for HOLD_S (lockstep:
    0.5 mrad; in real time on 100 ms means, the raw maximum printed)."""
    sign = {"quintic": 1.0, "cubic": -1.0, "linear": 1.0}[kind]  # back and forth around Q0
    path = stack.follow(kind, three_points(kind, Q0, sign))
    stack.wait_for_stamp(path.end_ns + int(HOLD_S * 1e9))
    stack.require_the_loop(path.stamp_ns, path.end_ns + int(HOLD_S * 1e9))
    error, n = stack.tracking_error(path, path.stamp_ns, path.end_ns)
    bound = BOUNDS[stack.mode, kind]
    print(f"{stack.mode} {kind}: tracking error {error * 1e3:.3f} mrad over {n} states (bound {bound * 1e3:g})")
    if kind == "linear":
        # A velocity step at every knot (0.2 to 0.4 rad/s here), which no arm follows at
        # once: the bound applies beyond CORNER_NS of a knot; within, the error stays below
        # LINEAR_CORNER_BOUND_RAD.
        knots = [path.stamp_ns] + [path.stamp_ns + int(round(p.t * 1e9)) for p in path.points[:-1]]
        corner = max(stack.tracking_error(path, k, k + CORNER_NS)[0] for k in knots)
        smooth = max(stack.tracking_error(path, a + CORNER_NS, b)[0] for a, b in zip(knots, knots[1:] + [path.end_ns]))
        print(f"{stack.mode} linear: {smooth * 1e3:.3f} mrad beyond {CORNER_NS * 1e-6:.0f} ms of a knot, "
              f"{corner * 1e3:.3f} mrad within")
        assert smooth < bound and corner < LINEAR_CORNER_BOUND_RAD[stack.mode]
    else:
        assert error < bound
    # After the last point the law holds it (not the safe hold, which sags).
    stamps, q = stack.client.states_between(path.end_ns, path.end_ns + int(HOLD_S * 1e9))
    assert stamps[-1] - stamps[0] >= (HOLD_S - 0.01) * 1e9
    deviation = np.max(np.abs(q - path.points[-1].q), axis=1)
    drift = _window_means(stamps, deviation)
    print(f"{stack.mode} {kind}: hold over {HOLD_S} s: max deviation {deviation.max() * 1e3:.3f} mrad, "
          f"of 100 ms means {drift.max() * 1e3:.3f} mrad, last minus first {np.abs(q[-1] - q[0]).max() * 1e3:.3f} mrad")
    assert (deviation.max() if stack.mode == "lockstep" else drift.max()) < HOLD_BOUND_RAD[stack.mode]


def _window_means(stamps: np.ndarray, values: np.ndarray, window_ns: int = 100_000_000) -> np.ndarray:
    """Means of ``values`` over consecutive windows of ``window_ns`` of the stamps."""
    index = (stamps - stamps[0]) // window_ns
    return np.array([values[index == i].mean() for i in np.unique(index)])


def test_a_replacing_goal_takes_over_at_its_stamp(stack: Stack) -> None:
    """Goal A (3 s); while it runs, goal B (4 s) stamped 2 s into A: A is followed up to B's
    stamp, then B from A's reference there (position, velocity, acceleration)."""
    a_points = tuple(Knot(1.5 * p.t, p.q, p.qd / 1.5, p.qdd / 1.5**2) for p in three_points("quintic", Q0, 1.0))
    a = stack.follow("quintic", a_points)
    b_stamp = a.stamp_ns + 2_000_000_000
    takeover = Knot(0.0, a.at(b_stamp), a.at(b_stamp, 1), a.at(b_stamp, 2))
    b_points = tuple(Knot(2.0 * p.t, p.q, p.qd / 2.0, p.qdd / 4.0) for p in three_points("quintic", Q0, -1.0))
    b = stack.follow("quintic", b_points, stamp_ns=b_stamp, start=takeover)
    stack.wait_for_stamp(b.end_ns + 200_000_000)
    stack.require_the_loop(a.stamp_ns, b.end_ns)
    before, n_before = stack.tracking_error(a, a.stamp_ns, b_stamp - 1)
    after, n_after = stack.tracking_error(b, b_stamp, b.end_ns)
    stamps, q = stack.client.states_between(b_stamp, b.end_ns)
    off_a = float(np.max(np.abs(q - np.array([a.at(int(t)) for t in stamps]))))
    print(f"{stack.mode} replacement: A {before * 1e3:.3f} mrad before B's stamp ({n_before} states), "
          f"B {after * 1e3:.3f} mrad after ({n_after}); the arm {off_a * 1e3:.1f} mrad off A's continuation")
    assert before < FOLLOWED[stack.mode] and after < FOLLOWED[stack.mode]
    assert off_a > 0.1  # B, not A, after its stamp


def _rejection_cases() -> list[tuple[str, dict[str, Any], str]]:
    q = Q0 + 0.05
    beyond = q.copy()
    beyond[2] = 3.5  # the elbow's limits are +-pi
    nan = q.copy()
    nan[4] = math.nan
    two = (Knot(1.0, q), Knot(0.5, q + 0.01))
    names5 = JOINTS[:5]
    return [
        ("non-monotonic times", {"points": two},
         "time_from_start must increase strictly: point 1 at 0.5 s after point 0 at 1 s"),
        ("unknown name", {"points": (Knot(1.0, q),), "names": (*JOINTS[:5], "gripper_joint")},
         "unknown joint names ['gripper_joint']"),
        ("missing name", {"points": (Knot(1.0, q[:5]),), "names": names5},
         f"joint names {list(names5)} must name each of the 6 joints once"),
        ("no names", {"points": (Knot(1.0, q),), "names": ()}, "joint_names is empty: name each of the 6 joints"),
        ("NaN", {"points": (Knot(0.5, q), Knot(1.0, nan))}, "positions of points [1] are not finite"),
        ("beyond the limits", {"points": (Knot(1.0, beyond),)},
         "point 0 puts joint 2 at 3.5000 rad, beyond its limits [-3.1416, 3.1416]"),
    ]


def test_each_invalid_goal_is_rejected_with_its_reason_and_the_arm_keeps_tracking(stack: Stack) -> None:
    """While the arm follows a goal, each invalid goal is refused, with its reason in the
    controller's log and on /diagnostics (``last_issue``, ``rejected_goals``); the goal in
    progress goes on as if nothing had come."""
    points = tuple(Knot(2.0 * p.t, p.q, p.qd / 2.0, p.qdd / 4.0) for p in three_points("quintic", Q0, 1.0))
    path = stack.follow("quintic", points)
    client = stack.client
    counts = client.controller_status()[-1][3]
    for what, goal, reason in _rejection_cases():
        client.send(0, goal["points"], goal.get("names", JOINTS))
        client.spin_until(lambda r=reason: client.controller_status()[-1][3]["last_issue"] == f"goal rejected: {r}",
                          f"rejection of the goal with {what} on /diagnostics")
    stamp, _, _, last = client.controller_status()[-1]
    assert stamp < path.end_ns, "the goal ended before every rejection came (it must be longer)"
    assert int(last["rejected_goals"]) == int(counts["rejected_goals"]) + len(_rejection_cases())
    assert int(last["goals"]) == int(counts["goals"])  # none of them was taken
    stack.wait_for_stamp(path.end_ns + 500_000_000)
    log = stack.controller.stderr_path.read_text()
    for _, _, reason in _rejection_cases():
        assert f"goal rejected: {reason}" in log
    stack.require_the_loop(path.stamp_ns, path.end_ns)
    error, n = stack.tracking_error(path, path.stamp_ns, path.end_ns)
    print(f"{stack.mode}: tracking error {error * 1e3:.3f} mrad through {len(_rejection_cases())} rejected goals")
    assert error < FOLLOWED[stack.mode]


def test_diagnostics_say_ok_while_tracking_and_warn_with_the_reason_while_waiting_or_holding(stack: Stack) -> None:
    """Over every goal of this module (and one of its own): the controller's level describes
    the present (OK "tracking" inside a goal, WARN with the reason after its end), the
    hardware's stays OK."""
    path = stack.follow("quintic", three_points("quintic", Q0, 1.0))
    stack.wait_for_stamp(path.end_ns + 1_500_000_000)
    stack.require_the_loop(stack.paths[0].stamp_ns, path.end_ns + 1_500_000_000)
    # each status at the instant it describes: the newest state the controller had taken (in
    # real time the message's stamp is the wall clock, ahead of it after a stall of the machine)
    statuses = [(int(s[3]["state_stamp_ns"]), *s[1:]) for s in stack.client.controller_status()
                if int(s[3]["state_stamp_ns"]) >= 0]
    margin = 50_000_000
    inside, after = [], []
    for path, next_ns in zip(stack.paths, [p.stamp_ns for p in stack.paths[1:]] + [stack.client.latest_stamp()]):
        inside += [s for s in statuses if path.stamp_ns + margin < s[0] < path.end_ns - margin]
        after += [s for s in statuses if path.end_ns + margin < s[0] < next_ns - margin]
    assert len(inside) > 10 and len(after) > 5
    tracking = [s for s in inside if s[1] == 0]
    assert all(s[2] == "tracking" for s in tracking)
    # In real time a stall of the machine can make a state stale: the controller then says so.
    assert all(s[1] == 1 and s[2] == "holding: stale state" for s in inside if s[1] != 0), inside
    # lockstep: every status inside a goal says tracking; real time: a share that depends on the machine
    assert len(tracking) >= (0.9 * len(inside) if stack.mode == "lockstep" else 1)
    reasons = ("holding: goal ended", "waiting for a reference", "holding: stale state")
    assert all(s[1] == 1 and s[2].startswith(reasons) for s in after), [s[:3] for s in after if not s[2].startswith(reasons)]
    assert any(s[2] == "holding: goal ended: holding its last point" for s in after)
    hardware = stack.client.status["ur5_hardware: state"]
    assert all(s[1] == 0 and s[2] == "running" for s in hardware[-50:])


@pytest.mark.parametrize(("node", "names"), [
    ("smfc_controller", ("law", "dt_s", "max_state_age_s", "reference_timeout_s", "controller.lambda",
                         "controller.realtime.smfc.theta0_nm_s_rad", "initial_positions")),
    ("ur5_hardware", ("command_timeout_s", "max_steps", "autostart", "initial_positions", "robot.parameter_set",
                      "plant.friction", "controller.law")),
])
def test_every_parameter_is_described_read_only_and_refuses_changes(stack: Stack, node: str, names: tuple) -> None:
    """However given (the file, -p), a parameter has a description and is read-only; a change
    at run time is refused with the reason (rclpy's ``use_sim_time`` too)."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import DescribeParameters, SetParameters

    client = stack.client

    def call(srv: Any, service: str, request: Any) -> Any:
        cli = client.node.create_client(srv, f"/{node}/{service}")
        client.spin_until(cli.service_is_ready, f"/{node}/{service}")
        future = cli.call_async(request)
        client.spin_until(future.done, f"answer of /{node}/{service}")
        return future.result()

    described = call(DescribeParameters, "describe_parameters", DescribeParameters.Request(names=list(names)))
    for name, d in zip(names, described.descriptors, strict=True):
        assert d.name == name and d.description and d.read_only, (name, d)
    ranged = [d for d in described.descriptors if d.name in ("dt_s", "command_timeout_s")]
    assert all(d.floating_point_range and d.floating_point_range[0].to_value > 0 for d in ranged)
    change = Parameter(name=names[0], value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.0))
    sim = Parameter(name="use_sim_time", value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True))
    results = call(SetParameters, "set_parameters", SetParameters.Request(parameters=[change, sim])).results
    assert len(results) == 2 and not any(r.successful for r in results)
    assert all("cannot change at run time" in r.reason or "read-only" in r.reason for r in results), results


@pytest.mark.stack
def test_an_unknown_parameter_is_refused_at_start_up_naming_it(tmp_path: Path) -> None:
    """The issue's misspelt key: the node exits at once (status 2) naming it and the nearest."""
    with acquire_domain() as lease:
        node = NodeProcess("ur5_hardware", domain=lease, log_dir=tmp_path, params_files=[PARAMS],
                           parameters={"comand_timeout_s": 0.1})
        with node:
            assert node.wait(timeout_s=DEADLINE_S) == 2
    log = node.stderr_path.read_text()
    assert "comand_timeout_s=0.1 is not a parameter of ur5_hardware; did you mean command_timeout_s?" in log, log


# --------------------------------------------------------------------------------------------
# the hardware's protective stop (issue 31): last in the module, its statuses are its own

STOP_HOLD_BOUND_RAD = {"lockstep": 1e-3, "realtime": 5e-3}  # real time: how the machine schedules the loop


def test_a_stop_aborts_the_goal_and_after_the_reset_the_arm_holds_where_it_stopped(stack: Stack) -> None:
    """A goal, ``~/stop`` 0.7 s into it, a goal sent during the stop, ``~/reset``: the
    controller reports the goal aborted and says holding (not tracking) while stopped; the
    goal sent during the stop is refused; after the reset the arm holds where it stopped
    (lockstep: within 1 mrad) past the old goal's end, until the next goal, which it follows."""
    from std_srvs.srv import Trigger

    client = stack.client
    path = stack.follow("quintic", three_points("quintic", Q0, 1.0))
    before = client.controller_status()[-1][3]

    def call(service: str) -> str:
        trigger = client.node.create_client(Trigger, f"/ur5_hardware/{service}")
        client.spin_until(lambda: trigger.service_is_ready(), f"{service} service")
        future = trigger.call_async(Trigger.Request())
        client.spin_until(future.done, f"{service} answer")
        assert future.result().success
        return future.result().message

    stack.wait_for_stamp(path.stamp_ns + 700_000_000)
    call("stop")
    hw = lambda: client.status.get("ur5_hardware: state", [])  # noqa: E731
    client.spin_until(lambda: hw() and hw()[-1][3]["protective_stop"] == "true", "the hardware's stop")
    stop_ns = int(hw()[-1][3]["protective_stop_stamp_ns"])
    client.spin_until(lambda: int(client.controller_status()[-1][3]["goals_aborted"]) > int(before["goals_aborted"]),
                      "the controller's report of the aborted goal")
    stopped = client.controller_status()[-1]
    assert stopped[1] == 1 and stopped[2] == "holding: the arm is in a protective stop: holding where it stopped"
    assert stopped[3]["arm_stop"] == "stop requested on ~/stop"
    assert stopped[3]["last_goal_end"].startswith("aborted by the protective stop (stop requested on ~/stop) at ")
    # a goal during the stop: refused (it would have played out after the reset)
    client.send(0, (Knot(1.0, Q0 + 0.2),))
    client.spin_until(lambda: int(client.controller_status()[-1][3]["rejected_goals"]) > int(before["rejected_goals"]),
                      "the refusal of the goal sent during the stop")
    assert "the arm is in a protective stop (stop requested on ~/stop)" in client.controller_status()[-1][3]["last_issue"]
    stack.wait_for_stamp(stop_ns + 300_000_000)
    assert call("reset").startswith("reset from protective stop (stop requested on ~/stop)")
    client.spin_until(lambda: client.controller_status()[-1][3]["arm_stop"] == "", "the controller seeing the reset")
    reset_ns = client.latest_stamp()
    stack.wait_for_stamp(max(path.end_ns, reset_ns) + 1_500_000_000)  # past the old goal's end, and the refused one's
    after = client.controller_status()[-1]
    assert after[2] == "holding: after a protective stop: holding where the arm stopped until a new goal", after[:3]
    stamps, q = client.states_between(stop_ns, client.latest_stamp())
    q_stop = q[0]
    deviation = np.max(np.abs(q - q_stop), axis=1)
    after_reset = stamps > reset_ns
    print(f"{stack.mode}: stop at {stop_ns * 1e-9:.3f} s, {path.end_ns * 1e-9 - stop_ns * 1e-9:.3f} s before the goal's "
          f"end; held within {deviation.max() * 1e3:.4f} mrad of the stop position over {len(stamps)} states "
          f"({after_reset.sum()} after the reset, {deviation[after_reset].max() * 1e3:.4f} mrad)")
    assert after_reset.sum() > 500 * (0.9 if stack.mode == "lockstep" else 0.2)
    assert deviation.max() < STOP_HOLD_BOUND_RAD[stack.mode]
    assert int(after[3]["goals_aborted"]) == int(before["goals_aborted"]) + 1
    log = stack.controller.stderr_path.read_text()
    assert "goal aborted: aborted by the protective stop (stop requested on ~/stop)" in log
    # the next goal is followed from where the arm stopped
    stack.held = Knot(0.0, q_stop)
    nxt = stack.follow("quintic", tuple(Knot(p.t, p.q, p.qd, p.qdd) for p in three_points("quintic", q_stop, -1.0)))
    stack.wait_for_stamp(nxt.end_ns + 200_000_000)
    error, n = stack.tracking_error(nxt, nxt.stamp_ns, nxt.end_ns)
    print(f"{stack.mode}: the next goal followed within {error * 1e3:.3f} mrad ({n} states)")
    assert error < FOLLOWED[stack.mode]
