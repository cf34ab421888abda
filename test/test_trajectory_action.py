"""The FollowJointTrajectory action as a ROS user drives it (issue 25): ``ur5_hardware`` and
``smfc_controller`` from ``config/ur5_smfc.yaml``, and a plain rclpy ActionClient of the
test's own (its own context on the test's domain; nothing of the project on its side), the
equivalent of the README's ``ros2 action send_goal``.

The expected reference of each goal is computed here in closed form (the quintic Hermite
basis of ``test_by_hand``) and compared with the feedback's ``desired``; the outcomes with
the codes of control_msgs' FollowJointTrajectory.Result.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from test_by_hand import Knot, Path_, three_points

from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess

MODES = [pytest.param("lockstep", marks=pytest.mark.stack), pytest.param("realtime", marks=pytest.mark.realtime)]

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "config" / "ur5_smfc.yaml"
JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
Q0 = np.array(yaml.safe_load(PARAMS.read_text())["/**"]["ros__parameters"]["initial_positions"])
SCALED = "/scaled_joint_trajectory_controller/follow_joint_trajectory"
PLAIN = "/joint_trajectory_controller/follow_joint_trajectory"
DEADLINE_S = 60.0
# goal statuses of action_msgs/GoalStatus
SUCCEEDED, CANCELED, ABORTED = 4, 5, 6
# codes of control_msgs/action/FollowJointTrajectory.Result
SUCCESSFUL, INVALID_GOAL, INVALID_JOINTS, OLD_HEADER_TIMESTAMP, PATH_TOLERANCE_VIOLATED, GOAL_TOLERANCE_VIOLATED = (
    0, -1, -2, -3, -4, -5)
GOAL_TOLERANCE_RAD = {"lockstep": 2e-3, "realtime": 20e-3}
HOLD_BOUND_RAD = 1e-3  # cancel: the arm holds within this of where it was, once stopped
STOPPING_BOUND_RAD = 2e-3  # ... and while it stops
STOP_NS = 50_000_000


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@dataclass
class GoalRun:
    """One goal sent: its feedback (stamp, desired, error positions) and its result."""

    handle: Any = None
    feedback: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)
    result: Any = None
    status: int | None = None


class ActionUser:
    """A user's plain rclpy node: ActionClients on both names, joint states and the
    controller state, the hardware's stop and reset services."""

    def __init__(self, domain_id: int, watch: Sequence[NodeProcess]) -> None:
        import rclpy
        from control_msgs.action import FollowJointTrajectory
        from control_msgs.msg import JointTrajectoryControllerState
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger

        self.watch = watch
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("action_user", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clients = {name: ActionClient(self.node, FollowJointTrajectory, name) for name in (SCALED, PLAIN)}
        self.stamps: list[int] = []
        self.positions: list[np.ndarray] = []
        self.state_reference: list[tuple[int, np.ndarray]] = []
        self._order: list[int] | None = None
        qos = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, "/joint_states", self._on_state, qos)
        self.node.create_subscription(JointTrajectoryControllerState, "/smfc_controller/controller_state",
                                      self._on_controller_state, 1000)
        self.stop = self.node.create_client(Trigger, "/ur5_hardware/stop")
        self.reset = self.node.create_client(Trigger, "/ur5_hardware/reset")

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def _on_state(self, msg: Any) -> None:
        if self._order is None:
            self._order = [list(msg.name).index(n) for n in JOINTS]
        self.stamps.append(_ns(msg.header.stamp))
        self.positions.append(np.array([msg.position[i] for i in self._order]))

    def _on_controller_state(self, msg: Any) -> None:
        self.state_reference.append((_ns(msg.header.stamp), np.array(msg.reference.positions)))

    def spin_until(self, condition: Callable[[], bool], what: str, timeout_s: float = DEADLINE_S) -> None:
        """Spin until ``condition()``; fail after ``timeout_s`` or when a node process ended."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            for process in self.watch:
                process.check_running()
            assert time.monotonic() < deadline, f"no {what} within {timeout_s} s"
            self.executor.spin_once(timeout_sec=0.01)

    def wait_for_stamp(self, stamp_ns: int) -> None:
        """Until the arm's time has reached ``stamp_ns``."""
        self.spin_until(lambda: bool(self.stamps) and self.stamps[-1] >= stamp_ns, f"state at {stamp_ns * 1e-9:.3f} s")

    def held_reference(self) -> np.ndarray:
        """The controller's reference now (it holds a point between goals)."""
        n = len(self.state_reference)
        self.spin_until(lambda: len(self.state_reference) > n + 1, "controller state")
        return self.state_reference[-1][1]

    def send(self, points: Sequence[Knot], stamp_ns: int = 0, name: str = SCALED, names: Sequence[str] = JOINTS,
             path_tolerance_rad: float = 0.0, goal_tolerance_rad: float = 0.0, goal_time_s: float = 0.0) -> GoalRun:
        """Send a goal as ``ros2 action send_goal --feedback`` does; the run collects its feedback."""
        from builtin_interfaces.msg import Duration
        from control_msgs.action import FollowJointTrajectory
        from control_msgs.msg import JointTolerance
        from trajectory_msgs.msg import JointTrajectoryPoint

        goal = FollowJointTrajectory.Goal()
        goal.trajectory.header.stamp.sec, goal.trajectory.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        goal.trajectory.joint_names = list(names)
        for p in points:
            point = JointTrajectoryPoint(positions=[float(x) for x in p.q])
            if p.qd is not None:
                point.velocities = [float(x) for x in p.qd]
            if p.qdd is not None:
                point.accelerations = [float(x) for x in p.qdd]
            sec, nanosec = divmod(int(round(p.t * 1e9)), 1_000_000_000)
            point.time_from_start = Duration(sec=sec, nanosec=nanosec)
            goal.trajectory.points.append(point)
        if path_tolerance_rad:
            goal.path_tolerance = [JointTolerance(name=n, position=path_tolerance_rad) for n in JOINTS]
        if goal_tolerance_rad:
            goal.goal_tolerance = [JointTolerance(name=n, position=goal_tolerance_rad) for n in JOINTS]
        sec, nanosec = divmod(int(round(goal_time_s * 1e9)), 1_000_000_000)
        goal.goal_time_tolerance = Duration(sec=sec, nanosec=nanosec)
        client = self.clients[name]
        self.spin_until(lambda: client.server_is_ready(), f"action server {name}")
        run = GoalRun()

        def on_feedback(msg: Any) -> None:
            fb = msg.feedback
            run.feedback.append((_ns(fb.header.stamp), np.array(fb.desired.positions), np.array(fb.error.positions)))

        future = client.send_goal_async(goal, feedback_callback=on_feedback)
        self.spin_until(future.done, "goal response")
        run.handle = future.result()
        assert run.handle.accepted
        result = run.handle.get_result_async()

        def done(f: Any) -> None:
            run.result, run.status = f.result().result, f.result().status

        result.add_done_callback(done)
        return run

    def wait_result(self, run: GoalRun) -> None:
        """Until the goal's result is in."""
        self.spin_until(lambda: run.result is not None, "goal result")

    def call(self, client: Any) -> None:
        """Call a Trigger service and wait for its answer."""
        from std_srvs.srv import Trigger

        self.spin_until(lambda: client.service_is_ready(), "service")
        future = client.call_async(Trigger.Request())
        self.spin_until(future.done, "service answer")


@contextlib.contextmanager
def _start(mode: str, tmp: Path) -> Iterator[ActionUser]:
    realtime = mode == "realtime"
    with acquire_domain() as lease:
        overrides = {"use_sim_time": not realtime, "diagnostics_period_s": 0.1}
        priority = 50 if realtime else None
        hardware = NodeProcess("ur5_hardware", domain=lease, log_dir=tmp, params_files=[PARAMS],
                               parameters=overrides, realtime_priority=priority)
        controller = NodeProcess("smfc_controller", domain=lease, log_dir=tmp, params_files=[PARAMS],
                                 parameters=overrides, realtime_priority=priority)
        with hardware, controller:
            user = ActionUser(lease.domain_id, [hardware, controller])
            try:
                user.spin_until(lambda: len(user.stamps) > 100, "running arm")
                yield user
                hardware.check_running()
                controller.check_running()
            finally:
                user.close()
        assert hardware.returncode == 0 and controller.returncode == 0, hardware.log_tail() + controller.log_tail()


@pytest.fixture(scope="module", params=MODES)
def user(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[ActionUser]:
    """The hardware and the controller in one time mode, with the user's client."""
    with _start(request.param, tmp_path_factory.mktemp(request.param)) as u:
        u.mode = request.param  # type: ignore[attr-defined]
        yield u


def _stamped_goal(user: ActionUser) -> int:
    """A stamp ahead of the arm's time, so that the goal arrives before it and starts there:
    0.3 s in real time; in lockstep, where the arm's time runs several times faster than the
    wall clock and a loaded machine delays the goal by a wall-time amount, 2 s (0.3 s was
    passed before the goal arrived: its reference started late, off the closed form)."""
    lead_s = 2.0 if user.mode == "lockstep" else 0.3  # type: ignore[attr-defined]
    return user.stamps[-1] + int(lead_s * 1e9)


def _check_desired(run: GoalRun, path: Path_) -> float:
    """Largest |desired - closed form| over the goal's feedback [rad]."""
    assert len(run.feedback) >= 10, f"{len(run.feedback)} feedback messages"
    return max(float(np.max(np.abs(desired - path.at(stamp)))) for stamp, desired, _ in run.feedback)


def test_a_three_point_goal_succeeds_with_the_interpolated_feedback(user: ActionUser) -> None:
    """A 3-point quintic goal of 2 s through the scaled controller's name: SUCCESSFUL; the
    feedback's desired is the closed-form interpolation from the held point; the arm ends
    within the goal tolerance."""
    held = user.held_reference()
    points = three_points("quintic", held, 1.0)
    stamp = _stamped_goal(user)
    tol = GOAL_TOLERANCE_RAD[user.mode]  # type: ignore[attr-defined]
    run = user.send(points, stamp_ns=stamp, goal_tolerance_rad=tol, goal_time_s=1.0)
    user.wait_result(run)
    path = Path_(stamp, "quintic", Knot(0.0, held, np.zeros(6), np.zeros(6)), tuple(points))
    assert run.status == SUCCEEDED and run.result.error_code == SUCCESSFUL, run.result.error_string
    off = _check_desired(run, path)
    user.wait_for_stamp(path.end_ns)
    stamps = np.array(user.stamps)
    q_end = user.positions[int(np.searchsorted(stamps, path.end_ns))]
    final = float(np.max(np.abs(q_end - points[-1].q)))
    rate = len(run.feedback) / ((run.feedback[-1][0] - run.feedback[0][0]) * 1e-9)
    print(f"{user.mode}: SUCCESSFUL; {len(run.feedback)} feedback messages ({rate:.1f} per s of the arm's time), "  # type: ignore[attr-defined]
          f"desired off the closed form by {off:.2e} rad; final error {final * 1e3:.3f} mrad (goal tolerance "
          f"{tol * 1e3:g} mrad)")
    assert off < 1e-9
    assert final < tol


def _refused_cases() -> list[Any]:
    q = Q0 + 0.05
    beyond = q.copy()
    beyond[2] = 3.5
    return [
        pytest.param({"points": (Knot(1.0, beyond),)}, INVALID_GOAL, "beyond its limits", id="beyond-limits"),
        pytest.param({"points": (Knot(1.0, q),), "names": (*JOINTS[:5], "gripper_joint")}, INVALID_JOINTS,
                     "unknown joint names ['gripper_joint']", id="unknown-joints"),
        pytest.param({"points": (Knot(1.0, q), Knot(0.5, q + 0.01))}, INVALID_GOAL,
                     "time_from_start must increase strictly", id="non-monotonic"),
    ]


@pytest.mark.parametrize(("kwargs", "code", "text"), _refused_cases())
def test_an_invalid_goal_ends_with_its_code(user: ActionUser, kwargs: dict[str, Any], code: int, text: str) -> None:
    """Beyond the limits, unknown joints, times not increasing: aborted at once with the code and the reason."""
    run = user.send(**kwargs)
    user.wait_result(run)
    print(f"{user.mode}: {run.result.error_code} {run.result.error_string!r}")  # type: ignore[attr-defined]
    assert run.status == ABORTED and run.result.error_code == code and text in run.result.error_string


def test_a_goal_ending_in_the_past_is_an_old_header_timestamp(user: ActionUser) -> None:
    """A goal stamped so that it ends before the arm's time: OLD_HEADER_TIMESTAMP."""
    user.wait_for_stamp(3_000_000_000)
    run = user.send((Knot(0.5, Q0 + 0.01),), stamp_ns=1_000_000_000)
    user.wait_result(run)
    assert run.status == ABORTED and run.result.error_code == OLD_HEADER_TIMESTAMP, run.result.error_string


def test_a_goal_time_tolerance_too_tight_for_the_arm_aborts(user: ActionUser) -> None:
    """A goal tolerance of 1 urad, which no arm meets, with 50 ms of goal time: GOAL_TOLERANCE_VIOLATED."""
    held = user.held_reference()
    run = user.send((Knot(0.5, held + 0.02),), goal_tolerance_rad=1e-6, goal_time_s=0.05)
    user.wait_result(run)
    print(f"{user.mode}: {run.result.error_string!r}")  # type: ignore[attr-defined]
    assert run.status == ABORTED and run.result.error_code == GOAL_TOLERANCE_VIOLATED
    assert "goal_time_tolerance" in run.result.error_string


def _stop_mid_goal(user: ActionUser, path_tolerance_rad: float) -> GoalRun:
    held = user.held_reference()
    points = three_points("quintic", held, -1.0)
    stamp = _stamped_goal(user)
    run = user.send(points, stamp_ns=stamp, path_tolerance_rad=path_tolerance_rad)
    user.wait_for_stamp(stamp + 700_000_000)
    user.call(user.stop)
    user.wait_result(run)
    user.call(user.reset)
    n = len(user.stamps)
    user.spin_until(lambda: len(user.stamps) > n + 200, "the arm running again after the reset")
    return run


def test_a_protective_stop_mid_goal_breaks_the_path_tolerance(user: ActionUser) -> None:
    """A goal with a path tolerance of 0.05 rad; the hardware's ~/stop 0.7 s into it: the arm
    stops, the goal aborts as PATH_TOLERANCE_VIOLATED (from the hardware's report of the stop
    or from the tolerance itself, whichever the controller takes first)."""
    run = _stop_mid_goal(user, 0.05)
    print(f"{user.mode}: {run.result.error_string!r}")  # type: ignore[attr-defined]
    assert run.status == ABORTED and run.result.error_code == PATH_TOLERANCE_VIOLATED
    assert "protective stop" in run.result.error_string or "path tolerance" in run.result.error_string


def test_a_protective_stop_aborts_the_goal_with_its_reason(user: ActionUser) -> None:
    """Without any tolerance, the stop itself aborts the goal, with the hardware's reason."""
    run = _stop_mid_goal(user, 0.0)
    assert run.status == ABORTED and run.result.error_code == PATH_TOLERANCE_VIOLATED
    assert "stop requested on ~/stop" in run.result.error_string, run.result.error_string


def test_cancel_holds_the_arm_where_it_was(user: ActionUser) -> None:
    """Cancel 0.8 s into a goal (joints moving at up to 0.2 rad/s): CANCELED; the controller
    holds the measured position of the arm at that instant (JTC's hold position), and the
    arm stays within 1 mrad of it once it has stopped (after STOP_NS; while it stops, within
    2 mrad) for the next second."""
    held = user.held_reference()
    stamp = _stamped_goal(user)
    points = three_points("quintic", held, 1.0)
    path = Path_(stamp, "quintic", Knot(0.0, held, np.zeros(6), np.zeros(6)), points)
    run = user.send(points, stamp_ns=stamp)
    user.wait_for_stamp(stamp + 800_000_000)
    requested = user.stamps[-1]
    cancel = run.handle.cancel_goal_async()
    user.spin_until(cancel.done, "cancel response")
    user.wait_result(run)
    assert run.status == CANCELED and run.result.error_code == SUCCESSFUL
    user.wait_for_stamp(user.stamps[-1] + 1_000_000_000)
    # the controller's reference from the request on: it moves until the cancel acts (at the
    # controller's newest state then, which the user may see later in lockstep, where the
    # arm's time outruns the wall clock), then holds one point, unchanged, to the end
    refs = [(s, r) for s, r in user.state_reference if s > requested]
    hold = refs[-1][1]
    first = next(i for i, (_, r) in enumerate(refs) if np.array_equal(r, hold))
    assert all(np.array_equal(r, hold) for _, r in refs[first:])
    after = refs[first][0]  # the first report of the hold
    # JTC's hold position: the arm's measured position at a state between the request and then
    assert any(np.array_equal(q, hold) for s, q in zip(user.stamps, user.positions) if requested <= s <= after)
    stamps = np.array(user.stamps)
    window = (stamps > after) & (stamps <= after + 1_000_000_000)
    deviation = np.max(np.abs(np.array(user.positions)[window] - hold), axis=1)
    stopped = stamps[window] > after + STOP_NS
    speed = float(np.max(np.abs(path.at(after, 1))))
    print(f"{user.mode}: cancel at {(after - stamp) * 1e-9:.3f} s into the goal (reference speed up to "  # type: ignore[attr-defined]
          f"{speed:.3f} rad/s): the arm within {deviation.max() * 1e3:.3f} mrad of the hold point while it "
          f"stops, {deviation[stopped].max() * 1e3:.3f} mrad after {STOP_NS * 1e-6:.0f} ms ({len(deviation)} states)")
    assert deviation[stopped].max() < HOLD_BOUND_RAD and deviation.max() < STOPPING_BOUND_RAD


def test_a_preempting_goal_takes_over_at_its_stamp(user: ActionUser) -> None:
    """Goal A (3 s) on one name; goal B stamped 2 s into A on the other: A ends aborted
    (INVALID_GOAL, JTC's "preempted"); B's desired is the closed form from A's reference at
    B's stamp (position, velocity, acceleration)."""
    held = user.held_reference()
    a_points = tuple(Knot(1.5 * p.t, p.q, p.qd / 1.5, p.qdd / 1.5**2) for p in three_points("quintic", held, 1.0))
    a_stamp = _stamped_goal(user)
    a = Path_(a_stamp, "quintic", Knot(0.0, held, np.zeros(6), np.zeros(6)), a_points)
    run_a = user.send(a_points, stamp_ns=a_stamp, name=SCALED)
    b_stamp = a_stamp + 2_000_000_000
    takeover = Knot(0.0, a.at(b_stamp), a.at(b_stamp, 1), a.at(b_stamp, 2))
    b_points = tuple(Knot(2.0 * p.t, p.q, p.qd / 2.0, p.qdd / 4.0) for p in three_points("quintic", held, -1.0))
    b = Path_(b_stamp, "quintic", takeover, b_points)
    user.wait_for_stamp(a_stamp + 1_000_000_000)
    run_b = user.send(b_points, stamp_ns=b_stamp, name=PLAIN)
    user.wait_result(run_a)
    assert run_a.status == ABORTED and run_a.result.error_code == INVALID_GOAL
    assert "preempted" in run_a.result.error_string
    user.wait_result(run_b)
    assert run_b.status == SUCCEEDED, run_b.result.error_string
    off_a = _check_desired(run_a, a)
    off_b = _check_desired(run_b, b)
    assert min(s for s, _, _ in run_b.feedback) >= b_stamp
    # the reference follows A up to B's stamp, then B
    refs = [(s, r) for s, r in user.state_reference if a_stamp <= s <= b.end_ns]
    before = max(float(np.max(np.abs(r - a.at(s)))) for s, r in refs if s < b_stamp)
    after = max(float(np.max(np.abs(r - b.at(s)))) for s, r in refs if s >= b_stamp)
    print(f"{user.mode}: A's feedback off its closed form {off_a:.1e} rad, B's {off_b:.1e}; controller state "  # type: ignore[attr-defined]
          f"reference off A before B's stamp {before:.1e}, off B after {after:.1e}")
    assert max(off_a, off_b, before, after) < 1e-9


def test_the_readme_sends_the_goal_this_test_sends() -> None:
    """The README's ``ros2 action send_goal`` line: the scaled controller's name, the action
    type, and a goal whose every key is a field of FollowJointTrajectory.Goal, the six joints
    and three points over 2 s as this module's goals."""
    import shlex

    from control_msgs.action import FollowJointTrajectory

    text = (ROOT / "README.md").read_text()
    line = next(x for x in text.splitlines() if x.startswith("ros2 action send_goal"))
    args = shlex.split(line)[3:]
    assert args[:3] == ["--feedback", SCALED, "control_msgs/action/FollowJointTrajectory"]
    goal = yaml.safe_load(args[3])
    assert set(goal) <= set(FollowJointTrajectory.Goal.get_fields_and_field_types())
    assert tuple(goal["trajectory"]["joint_names"]) == JOINTS
    times = [p["time_from_start"].get("sec", 0) + p["time_from_start"].get("nanosec", 0) * 1e-9
             for p in goal["trajectory"]["points"]]
    assert times == pytest.approx([0.6, 1.3, 2.0], abs=1e-12)
