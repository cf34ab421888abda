"""The controller box (core.joint_controller) in virtual time: which reference answers which
state, waiting, holding, rejection; and the trajectory goals and their interpolation
(core.joint_reference), against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ur5_smfc.core.control import SmfcLaw, hold_torque
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.joint_controller import ControllerConfig, JointController
from ur5_smfc.core.joint_reference import (
    Interpolation,
    InvalidGoalError,
    JointReference,
    LookupKind,
    ReferenceBuffer,
    goal_from_points,
)
from ur5_smfc.core.model import NominalModel, Ur5Model
from ur5_smfc.core.robot import robot_parameters

MS = 1_000_000
MODEL = Ur5Model(robot_parameters("paper"))
LIMITS = MODEL.params.limits
NOMINAL = NominalModel(MODEL, seed=0)
Q = np.array([0.2, -1.3, 0.6, -1.4, 0.4, 0.1])
QD = np.array([0.1, -0.2, 0.3, -0.1, 0.2, -0.3])


def controller(mode: str = "lockstep", **config: object) -> JointController:
    return JointController(SmfcLaw(NOMINAL), NOMINAL, ControllerConfig(mode=mode, **config))  # type: ignore[arg-type]


def dense_goal(first_ns: int, n: int, q0: np.ndarray = Q) -> object:
    """A batch of the 1 kHz stream: n points 1 ms apart from first_ns, positions and derivatives."""
    t = np.arange(n)
    q = q0 + 1e-3 * t[:, None]
    return goal_from_points(first_ns, t * MS, q, np.full((n, 6), 1.0), np.zeros((n, 6)), LIMITS)


# -- goals ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "words"),
    [(([], [[0] * 6]), "no point"),
     (([-1], [[0] * 6]), "negative"),
     (([0, 5 * MS, 5 * MS], [[0] * 6] * 3), "increase strictly"),
     (([0, 2 * MS], [[0] * 6]), "2 points of 6 values"),
     (([0], [[0] * 5]), "1 points of 6 values"),
     (([0], [[0, 0, math.nan, 0, 0, 0]]), "not finite"),
     (([0], [[0, 0, 0, 0, 0, 7.0]]), "beyond its limits"),
     (([0], [[0] * 6], None, [[0] * 6]), "accelerations without velocities"),
     (([0], [["a"] * 6]), "not numbers")],
)
def test_invalid_goals_are_refused_with_the_reason(args: tuple, words: str) -> None:
    offsets, positions, *rest = args
    velocities = rest[0] if rest else None
    accelerations = rest[1] if len(rest) > 1 else None
    with pytest.raises(InvalidGoalError, match=words):
        goal_from_points(0, offsets, positions, velocities, accelerations, LIMITS)


def test_interpolation_kind_follows_the_fields_given() -> None:
    pts = [[0.0] * 6, [0.1] * 6]
    assert goal_from_points(0, [0, MS], pts).interpolation is Interpolation.LINEAR
    assert goal_from_points(0, [0, MS], pts, pts).interpolation is Interpolation.CUBIC
    assert goal_from_points(0, [0, MS], pts, pts, pts).interpolation is Interpolation.QUINTIC


@pytest.mark.parametrize("kind", ["linear", "cubic", "quintic"])
def test_segments_meet_their_end_conditions_and_finite_differences(kind: str) -> None:
    """Closed form: the segment starts and ends at the given positions (and velocities,
    accelerations where given); its velocity and acceleration are the derivatives of its
    position (central differences)."""
    rng = np.random.default_rng(3)
    p = rng.uniform(-1, 1, (2, 6))
    v = rng.uniform(-1, 1, (2, 6)) if kind != "linear" else None
    a = rng.uniform(-1, 1, (2, 6)) if kind == "quintic" else None
    T = 400 * MS
    goal = goal_from_points(1_000 * MS, [0, T], p, v, a)
    buf = ReferenceBuffer()
    buf.add(goal, JointReference(p[0], np.zeros(6), np.zeros(6)))
    t0 = goal.times_ns[0]
    ref = lambda s_ns: buf.lookup(t0 + s_ns).reference  # noqa: E731
    near_end = ref(T - 1)
    np.testing.assert_allclose(near_end.q, p[1], atol=1e-7)
    if v is not None:
        np.testing.assert_allclose(ref(1).qd, v[0], atol=1e-7)
        np.testing.assert_allclose(near_end.qd, v[1], atol=1e-6)
    if a is not None:
        np.testing.assert_allclose(ref(1).qdd, a[0], atol=1e-5)  # 1 ns in: the jerk moves it by ~1e-6
        np.testing.assert_allclose(near_end.qdd, a[1], atol=1e-5)
    h = 1e-5
    for s in (0.1, 0.23, 0.31):
        s_ns = int(s * 1e9)
        lo, mid, hi = ref(s_ns - 10_000), ref(s_ns), ref(s_ns + 10_000)
        np.testing.assert_allclose(mid.qd, (hi.q - lo.q) / (2 * h), rtol=1e-6, atol=1e-7)
        if kind != "linear":
            np.testing.assert_allclose(mid.qdd, (hi.qd - lo.qd) / (2 * h), rtol=1e-5, atol=1e-6)
    assert buf.lookup(t0).kind is LookupKind.POINT and buf.lookup(t0 + T // 2).kind is LookupKind.INTERPOLATED


def test_buffer_points_exact_replacement_end_and_prune() -> None:
    buf = ReferenceBuffer()
    assert buf.lookup(0).kind is LookupKind.NONE
    g1 = dense_goal(0, 10)
    buf.add(g1, JointReference(Q, np.zeros(6), np.zeros(6)))
    found = buf.lookup(3 * MS)
    assert found.kind is LookupKind.POINT and np.shares_memory(found.reference.q, g1.q[3])  # the point itself
    ended = buf.lookup(12 * MS)
    assert ended.kind is LookupKind.ENDED and np.array_equal(ended.reference.q, g1.q[-1]) and not ended.reference.qd.any()
    g2 = dense_goal(5 * MS, 10, Q + 0.5)  # replaces g1 from 5 ms on
    buf.add(g2, buf.lookup(5 * MS).reference)
    assert np.shares_memory(buf.lookup(4 * MS).reference.q, g1.q[4])
    assert np.shares_memory(buf.lookup(5 * MS).reference.q, g2.q[0]) and len(buf) == 2
    g3 = dense_goal(2 * MS, 3, Q - 0.5)  # an earlier start drops both from 2 ms on
    buf.add(g3, buf.lookup(2 * MS).reference)
    assert len(buf) == 2 and buf.lookup(5 * MS).kind is LookupKind.ENDED
    buf.prune(3 * MS)
    assert len(buf) == 1 and buf.lookup(1 * MS).kind is LookupKind.NONE


def test_a_goal_whose_first_point_lies_ahead_starts_from_the_current_reference() -> None:
    buf = ReferenceBuffer()
    start = JointReference(Q, np.zeros(6), np.zeros(6))
    goal = goal_from_points(100 * MS, [1000 * MS], [Q + 0.1])  # one point, 1 s after the goal's start
    buf.add(goal, start)
    np.testing.assert_allclose(buf.lookup(100 * MS + 500 * MS).reference.q, Q + 0.05, atol=1e-12)


# -- the controller box ---------------------------------------------------------------------
def test_bad_controller_configuration_is_refused() -> None:
    for kwargs, key in (({"mode": "x"}, "mode"), ({"reference_timeout_s": 0.0}, "reference_timeout_s"),
                        ({"max_state_age_s": -1.0}, "max_state_age_s"), ({"dt_s": 0.5}, "dt_s")):
        with pytest.raises(ConfigurationError, match=key):
            ControllerConfig(**kwargs)


def test_lockstep_commands_equal_the_law_step_with_the_update_after_publishing() -> None:
    box = controller()
    box.on_goal(dense_goal(0, 10), 0)
    law, state = SmfcLaw(NOMINAL), SmfcLaw(NOMINAL).initial_state()
    q, qd = Q.copy(), QD.copy()
    for k in range(10):
        cmd = box.on_state(k * MS, q, qd, 0)
        ref = dense_goal(0, 10).q[k], np.ones(6), np.zeros(6)
        tau, state = law.step(state, (q, qd), ref, 1e-3)
        assert cmd.stamp_ns == k * MS and np.array_equal(cmd.torque_nm, tau)
        q = q + 1e-4
    box.update()
    np.testing.assert_array_equal(box.law_state.psi, state.psi)


def test_lockstep_a_state_waits_for_its_reference_in_order_then_times_out_to_a_hold() -> None:
    box = controller(reference_timeout_s=0.5)
    assert box.on_state(0, Q, QD, 1_000) is None and box.waiting == 1
    assert box.on_state(MS, Q, QD, 2_000) is None and box.waiting == 2  # queued behind the first
    commands = box.on_goal(dense_goal(0, 2), 3_000)
    assert [c.stamp_ns for c in commands] == [0, MS] and box.waiting == 0
    # beyond the end of the newest goal: waits for the next batch...
    assert box.on_state(2 * MS, Q, QD, 4_000) is None
    assert box.tick(4_000 + 499_999_999) == [] and box.next_tick_ns == 4_000 + 500_000_000
    # ...until reference_timeout_s, then holds the last point with the law, and answers at once after
    held = box.tick(4_000 + 500_000_000)
    assert [c.stamp_ns for c in held] == [2 * MS] and box.hold_reason == "goal ended: holding its last point"
    assert box.counts["reference_timeouts"] == 1
    assert box.on_state(3 * MS, Q, QD, 10**10) is not None
    # a new goal ends the hold
    box.on_goal(dense_goal(4 * MS, 5), 10**10)
    assert box.on_state(4 * MS, Q, QD, 10**10) is not None and box.hold_reason == ""
    assert any("tracking again" in e.text for e in box.take_events())


def test_with_no_goal_at_all_the_measured_position_is_held_by_the_law() -> None:
    box = controller("realtime")
    now = 10**12
    cmd = box.on_state(now, Q, QD, now)
    box.update()
    law = SmfcLaw(NOMINAL)
    tau, _ = law.torque(law.initial_state(), (Q, QD), (Q, np.zeros(6), np.zeros(6)))
    np.testing.assert_array_equal(cmd.torque_nm, tau)
    assert box.hold_reason == "no reference: holding the measured position"
    later = box.on_state(now + MS, Q + 0.01, QD, now + MS)  # the hold point stays where the hold began
    box.update()
    assert later is not None and box.counts["holds"] == 2


def test_realtime_a_state_ahead_of_its_instant_waits_for_its_reference() -> None:
    box = controller("realtime")
    now = 10**12
    stamp0 = now + 200 * MS  # the hardware's start lead
    assert box.on_state(stamp0, Q, QD, now) is None and box.waiting == 1
    commands = box.on_goal(dense_goal(stamp0, 10), now + MS)
    assert [c.stamp_ns for c in commands] == [stamp0] and box.hold_reason == ""
    # one whose reference never comes is answered with the hold at its instant
    box2 = controller("realtime")
    assert box2.on_state(stamp0, Q, QD, now) is None
    assert box2.tick(stamp0 - 1) == [] and len(box2.tick(stamp0)) == 1


def test_realtime_a_stale_state_gets_the_safe_hold() -> None:
    box = controller("realtime", max_state_age_s=0.02)
    now = 10**12
    box.on_goal(dense_goal(now - 100 * MS, 200), now)
    cmd = box.on_state(now - 30 * MS, Q, QD, now)
    np.testing.assert_allclose(cmd.torque_nm, hold_torque(NOMINAL, Q, QD, 5.0), rtol=0, atol=0)
    assert box.hold_reason == "stale state" and "ms old, bound 0.02 s" in box.last_issue
    fresh = box.on_state(now + MS, Q, QD, now + MS)
    assert fresh is not None and box.hold_reason == ""


@pytest.mark.parametrize("bad", [np.array([np.nan, 0, 0, 0, 0, 0]), np.array([0, 0, 0, 0, 0, np.inf])])
def test_non_finite_states_are_rejected_and_never_answered(bad: np.ndarray) -> None:
    box = controller("realtime")
    assert box.on_state(10**12, bad, QD, 10**12) is None and box.on_state(10**12, Q, bad, 10**12) is None
    assert box.counts["rejected_inputs"] == 2 and box.counts["commands"] == 0
    assert box.take_events()[0].text == "joint state rejected: non-finite values"
    box.reject_input("goal", "positions of points [0] are not finite")
    assert box.counts["rejected_goals"] == 1


# -- the hardware's protective stop (issue 31) ---------------------------------------------------------
def _tracked_reference(box: JointController, stamp_ns: int, q: np.ndarray) -> JointReference:
    """Answer the state at ``stamp_ns`` (at rest at ``q``) and return the reference the law tracked."""
    box.record_answers(10) if box.answers is None else None
    assert box.on_state(stamp_ns, q, np.zeros(6), 0) is not None
    return box.answers[-1].reference


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_protective_stop_aborts_the_goal_and_the_arm_holds_where_it_stopped_until_a_new_goal(mode: str) -> None:
    box = controller(mode)
    box.record_answers(100)
    far = Q + 0.5
    goal = goal_from_points(0, [0, 1000 * MS], np.stack([Q, far]), limits=LIMITS)
    box.on_goal(goal, 0)
    stopped_at = Q + 0.01  # where the arm is when the stop comes, 100 ms into the goal
    assert box.on_state(100 * MS, stopped_at, np.zeros(6), 100 * MS) is not None
    assert box.on_arm_status(True, "stop requested on ~/stop", 100 * MS) == []
    assert box.counts["goals_aborted"] == 1 and "aborted by the protective stop (stop requested on ~/stop)" in \
        box.last_goal_end
    assert any(e.level == "warn" and e.text.startswith("goal aborted: ") for e in box.take_events())
    assert box.hold_reason == "the arm is in a protective stop: holding where it stopped"
    # while stopped: goals refused, every state held where the arm stopped (braked, it stays there)
    assert box.on_goal(goal_from_points(0, [0, 10 * MS], np.stack([Q, far]), limits=LIMITS), 150 * MS) == []
    assert box.counts["rejected_goals"] == 1 and "protective stop" in box.last_issue
    for k in range(101, 110):
        ref = _tracked_reference(box, k * MS, stopped_at)
        assert np.array_equal(ref.q, stopped_at) and not np.any(ref.qd) and not np.any(ref.qdd)
    assert box.on_arm_status(True, "stop requested on ~/stop", 120 * MS) == []  # nothing new: nothing
    assert box.on_arm_status(False, "running", 200 * MS) == []
    assert box.hold_reason == "after a protective stop: holding where the arm stopped until a new goal"
    # after the reset: still held there, long after the old goal's end (1 s)
    for k in (1500, 2500):
        ref = _tracked_reference(box, k * MS, stopped_at)
        assert np.array_equal(ref.q, stopped_at)
    assert box.hold_reason.startswith("after a protective stop")
    box.on_goal(goal_from_points(0, [0, 100 * MS], np.stack([stopped_at, Q]), limits=LIMITS), 2500 * MS)
    ref = _tracked_reference(box, 2600 * MS, stopped_at)
    assert np.array_equal(ref.q, Q) and box.hold_reason == ""  # its last point, tracked
    assert box.counts["goals_aborted"] == 1


def test_a_stop_after_the_goal_ended_aborts_nothing() -> None:
    box = controller("realtime")
    box.on_goal(goal_from_points(0, [0, 10 * MS], np.stack([Q, Q + 0.1]), limits=LIMITS), 0)
    box.on_state(20 * MS, Q + 0.1, np.zeros(6), 20 * MS)
    box.on_arm_status(True, "protective stop: joint speed limit exceeded", 21 * MS)
    assert box.counts["goals_aborted"] == 0 and box.last_goal_end == "" and box.arm_stop
