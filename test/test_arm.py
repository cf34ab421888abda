"""The simulated UR controller box (core.arm) in virtual time: every rule of ur5_hardware,
tested by passing the clock in (as the UR driver's test_hardware_interface_faults does),
with no process and no wall clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ur5_smfc.core.arm import ArmConfig, PublishedState, SimulatedArm
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.ik import Q_HOME_RAD
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.plant import PlantConfig, Ur5Plant
from ur5_smfc.core.robot import robot_parameters

DT_NS = 1_000_000
MODEL = Ur5Model(robot_parameters("paper"))
LIMITS = MODEL.params.limits
TORQUE_LIMIT = np.asarray(LIMITS.torque_nm)
#: At home with wrist 3 just short of its upper limit (gravity does not act on it).
Q0 = np.array(Q_HOME_RAD, dtype=float)
Q0[5] = LIMITS.position_upper_rad[5] - 0.03
WAIT_NS = 2_000_000_000  # lockstep_wait_s default


def hold(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """A well-behaved controller: gravity compensation with damping."""
    return MODEL.gravity(q) - 2.0 * qd


def make_arm(mode: str = "lockstep", friction: str = "kufieta", **config: object) -> SimulatedArm:
    params = MODEL.params
    plant = Ur5Plant(MODEL, PlantConfig(), params.friction.with_model(friction))  # type: ignore[arg-type]
    return SimulatedArm(plant, ArmConfig(mode=mode, **config), Q0)  # type: ignore[arg-type]


def assert_safe(state: PublishedState) -> None:
    assert np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.qd)) and np.all(np.isfinite(state.effort_nm))
    assert np.all(np.abs(state.effort_nm) <= TORQUE_LIMIT)


def lockstep_steps(arm: SimulatedArm, state: PublishedState, n: int, now_ns: int = 0) -> PublishedState:
    """Answer ``n`` states with :func:`hold`."""
    for _ in range(n):
        state = arm.on_command(state.stamp_ns, hold(state.q, state.qd), now_ns)
        assert state is not None
        assert_safe(state)
    return state


# -- configuration ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "key"),
    [({"mode": "fast"}, "mode"), ({"dt_s": 0.5}, "dt_s"), ({"command_timeout_s": 0.0}, "command_timeout_s"),
     ({"lockstep_wait_s": -1.0}, "lockstep_wait_s"), ({"max_steps": -1}, "max_steps"),
     ({"max_steps": 1.5}, "max_steps"), ({"effort_mode": "position"}, "effort_mode"),
     ({"realtime_start_lead_s": math.nan}, "realtime_start_lead_s")],
)
def test_bad_configuration_is_refused_naming_the_key(kwargs: dict, key: str) -> None:
    with pytest.raises(ConfigurationError, match=key):
        ArmConfig(**kwargs)


@pytest.mark.parametrize("q0", [np.zeros(5), np.full(6, np.nan), np.array([0, 0, 4.0, 0, 0, 0])])
def test_bad_initial_positions_are_refused(q0: np.ndarray) -> None:
    with pytest.raises(ConfigurationError, match="initial_positions"):
        SimulatedArm(Ur5Plant(MODEL), ArmConfig(), q0)


# -- lockstep ----------------------------------------------------------------------------------
def test_lockstep_publishes_each_state_once_answered() -> None:
    arm = make_arm()
    assert arm.next_tick_ns is None and arm.current_stamp_ns == -1
    state = arm.start(5)
    assert state is not None and (state.step, state.stamp_ns) == (0, 0) and arm.start(6) is None
    assert np.array_equal(state.q, Q0) and np.all(state.qd == 0.0) and arm.brakes_on
    tau = hold(state.q, state.qd)
    nxt = arm.on_command(0, tau, 10)
    assert nxt is not None and (nxt.step, nxt.stamp_ns) == (1, DT_NS) and not arm.brakes_on
    q, qd = Ur5Plant(MODEL).advance(np.array(Q0), np.zeros(6), np.clip(tau, -TORQUE_LIMIT, TORQUE_LIMIT))
    np.testing.assert_array_equal(nxt.q, q)
    np.testing.assert_array_equal(nxt.qd, qd)
    np.testing.assert_array_equal(nxt.effort_nm, tau)
    assert arm.counts["steps"] == 1 and arm.counts["published_states"] == 2
    assert arm.next_tick_ns == 10 + WAIT_NS  # an answer is overdue lockstep_wait_s after the publication


@pytest.mark.parametrize(
    ("command", "words"),
    [(np.array([np.nan, 0, 0, 0, 0, 0]), "non-finite values at joints [0]"),
     (np.array([0, 0, 0, 0, np.inf, 0]), "non-finite values at joints [4]"),
     (np.zeros(5), "must have 6 values"), (np.zeros(7), "must have 6 values"),
     (["x"] * 6, "not numeric"), (None, "not numeric")],
)
def test_lockstep_bad_command_is_rejected_and_the_last_valid_one_held_at_once(command: object, words: str) -> None:
    arm = make_arm()
    state = lockstep_steps(arm, arm.start(0), 3)
    valid = hold(state.q, state.qd)
    state = arm.on_command(state.stamp_ns, valid, 0)
    nxt = arm.on_command(state.stamp_ns, command, 0)  # the bad answer to this state
    assert nxt is not None and nxt.step == state.step + 1  # lockstep goes on at once
    np.testing.assert_array_equal(nxt.effort_nm, valid)
    assert arm.counts["rejected_commands"] == 1 and arm.counts["held_steps"] == 1 and arm.counts["missing_commands"] == 0
    assert words in arm.last_rejection and any(words in e.text for e in arm.take_events())
    assert arm.reject(nxt.stamp_ns, "unknown joint names ['gripper_joint']", 0) is not None  # a conversion's rejection
    assert arm.counts["rejected_commands"] == 2 and "gripper_joint" in arm.last_rejection


def test_lockstep_stale_and_future_commands_are_counted_never_applied() -> None:
    arm = make_arm()
    state = lockstep_steps(arm, arm.start(0), 5)
    assert arm.on_command(state.stamp_ns - DT_NS, np.full(6, 100.0), 0) is None
    assert arm.on_command(state.stamp_ns + DT_NS, np.full(6, 100.0), 0) is None
    assert arm.counts["stale_commands"] == 1 and arm.counts["future_commands"] == 1
    nxt = lockstep_steps(arm, state, 1)
    assert np.all(np.abs(nxt.effort_nm) < 50.0)


def test_torques_are_clipped_and_overspeed_is_a_protective_stop() -> None:
    arm = make_arm()
    state = lockstep_steps(arm, arm.start(0), 2)
    huge = np.array([1e4, -1e4, 1e4, 1e3, -1e3, -1e6])  # wrist 3 pushed away from its upper limit
    first = arm.on_command(state.stamp_ns, huge, 0)
    np.testing.assert_array_equal(first.effort_nm, np.sign(huge) * TORQUE_LIMIT)
    assert arm.counts["saturated_steps"] == 1 and arm.saturation_bits == 0b111111
    state = first
    for _ in range(500):
        state = arm.on_command(state.stamp_ns, huge, 0)
        assert_safe(state)
        assert np.all(np.abs(state.qd) <= LIMITS.speed_rad_s)
        if arm.protective_stop:
            break
    assert arm.protective_stop.startswith("joint speed limit exceeded at joints")
    assert np.all(state.qd == 0.0) and arm.brakes_on
    braked = [arm.on_command(state.stamp_ns, huge, 0)]
    for _ in range(5):
        braked.append(arm.on_command(braked[-1].stamp_ns, huge, 0))
    assert all(np.array_equal(s.q, state.q) and np.all(s.qd == 0.0) and np.all(s.effort_nm == 0.0) for s in braked)
    assert any(e.level == "error" and "protective stop" in e.text for e in arm.take_events())


def test_lockstep_watchdog_stops_a_silent_controller_after_40_ms_of_simulated_time() -> None:
    arm = make_arm()
    state = lockstep_steps(arm, arm.start(0), 10)
    last_valid_stamp = state.stamp_ns - DT_NS  # the state answered last
    now = 0
    assert arm.tick(now + WAIT_NS - 1) is None  # not yet overdue
    now = arm.next_tick_ns
    state = arm.tick(now)  # one held period, then running on in real time
    assert arm.catching_up and arm.counts["missing_commands"] == 1
    while not arm.protective_stop:
        now = arm.next_tick_ns
        state = arm.tick(now)
    assert arm.protective_stop == "no valid command for 0.040 s"
    assert arm.stop_stamp_ns - last_valid_stamp == 40 * DT_NS  # in the 40th held period after the last valid one
    assert arm.counts["missing_commands"] == 40 and not arm.catching_up
    nxt = arm.on_command(state.stamp_ns, hold(state.q, state.qd), now)  # commands during the stop do not move it
    assert np.all(nxt.qd == 0.0) and np.all(nxt.effort_nm == 0.0)
    assert arm.reset(now) == "reset from protective stop (no valid command for 0.040 s)"
    nxt = arm.on_command(nxt.stamp_ns, np.zeros(6) + MODEL.gravity(nxt.q) + 1.0, now)
    assert np.any(nxt.qd != 0.0) and nxt.effort_nm[5] != 0.0  # released by a fresh command


def test_lockstep_silence_with_the_brakes_on_only_waits() -> None:
    arm = make_arm()
    state = lockstep_steps(arm, arm.start(0), 3)
    arm.reset(0)  # brakes on until a valid command
    due = arm.next_tick_ns
    braked = arm.tick(due)
    assert braked.stamp_ns == state.stamp_ns + DT_NS and np.array_equal(braked.q, state.q) and np.all(braked.qd == 0)
    assert not arm.catching_up and not arm.protective_stop
    assert arm.next_tick_ns == due + WAIT_NS  # a whole lockstep_wait_s again for the next one


def test_lockstep_running_on_ends_when_an_answer_to_the_current_state_arrives() -> None:
    arm = make_arm()
    state = lockstep_steps(arm, arm.start(0), 5)
    now = arm.next_tick_ns
    state = arm.tick(now)
    for _ in range(5):
        now = arm.next_tick_ns
        state = arm.tick(now)
    assert arm.catching_up and arm.counts["missing_commands"] == 6
    nxt = arm.on_command(state.stamp_ns, hold(state.q, state.qd), now + 1)
    assert nxt.step == state.step + 1 and not arm.catching_up
    assert any("lockstep resumes" in e.text for e in arm.take_events())


def test_a_late_tick_when_running_on_integrates_the_periods_it_missed() -> None:
    arm = make_arm()
    lockstep_steps(arm, arm.start(0), 2)
    start = arm.next_tick_ns
    arm.tick(start)
    k = arm.k
    arm.tick(start + 10 * DT_NS + 1)  # ten periods of wall time later
    assert arm.k == k + 10


def test_stop_and_reset() -> None:
    arm = make_arm()
    state = lockstep_steps(arm, arm.start(0), 3)
    arm.stop(0)
    assert arm.protective_stop == "stop requested on ~/stop" and arm.counts["protective_stops"] == 1
    frozen = state.q
    for _ in range(3):
        state = arm.on_command(state.stamp_ns, hold(state.q, state.qd) + 5.0, 0)
        assert np.array_equal(state.q, frozen) and np.all(state.qd == 0.0) and np.all(state.effort_nm == 0.0)
    assert arm.reset(0) == "reset from protective stop (stop requested on ~/stop)"
    assert arm.reset(0) == "nothing to reset" and arm.brakes_on
    state = arm.on_command(state.stamp_ns, hold(state.q, state.qd) + 5.0, 0)
    assert np.any(state.qd != 0.0)


def test_position_limits_are_hard_stops() -> None:
    arm = make_arm()
    state = lockstep_steps(arm, arm.start(0), 2)
    upper = LIMITS.position_upper_rad[5]
    push = np.zeros(6)
    push[5] = 2.0
    seen = []
    for _ in range(400):
        state = arm.on_command(state.stamp_ns, hold(state.q, state.qd) + push, 0)
        seen.append(state)
    q5 = np.array([s.q[5] for s in seen])
    assert q5.max() == upper  # reached, never passed
    assert all(s.qd[5] == 0.0 for s in seen if s.q[5] == upper)
    assert arm.counts["position_limit_events"] == 1 and arm.counts["position_limit_hits"] >= 1
    assert arm.joints_at_position_limit == [5] and not arm.protective_stop
    assert any("joint position limit reached at joints [5]: hard stop" in e.text for e in arm.take_events())
    for _ in range(200):
        state = arm.on_command(state.stamp_ns, hold(state.q, state.qd) - push, 0)
    assert state.q[5] < upper and arm.joints_at_position_limit == []


def test_time_stops_after_max_steps() -> None:
    arm = make_arm(max_steps=5)
    state = arm.start(0)
    for _ in range(4):
        state = arm.on_command(state.stamp_ns, hold(state.q, state.qd), 0)
    assert arm.on_command(state.stamp_ns, hold(state.q, state.qd), 0) is None
    assert arm.done and not arm.running and arm.k == 5 and arm.next_tick_ns is None
    assert "reached max_steps = 5" in arm.take_events()[-1].text
    assert arm.current_stamp_ns == 4 * DT_NS  # the last state published


# -- real time --------------------------------------------------------------------------------
def start_realtime(**config: object) -> tuple[SimulatedArm, PublishedState, int]:
    """A real-time arm started at t = 1 s on its clock, stamp origin 1000 s, lead 0.2 s."""
    arm = make_arm("realtime", **config)
    state = arm.start(1_000_000_000, 1_000_000_000_000)
    assert state is not None
    return arm, state, 1_200_000_000  # t0: the periods begin a lead later


def test_realtime_state_0_goes_out_a_lead_ahead_and_states_are_stamped_on_the_grid() -> None:
    arm, state, t0 = start_realtime()
    assert state.stamp_ns == 1_000_200_000_000 and arm.next_tick_ns == t0 + DT_NS
    stamps = [state.stamp_ns]
    for k in range(1, 20):
        arm.on_command(stamps[-1], hold(state.q, state.qd), t0 + (k - 1) * DT_NS + 300_000)
        state = arm.tick(t0 + k * DT_NS + 50_000)
        stamps.append(state.stamp_ns)
    assert np.all(np.diff(stamps) == DT_NS)
    assert arm.counts["answered_in_time"] == 19 and arm.counts["missing_commands"] == 0
    assert arm.stats.wake.percentile_s(50) == pytest.approx(50e-6)


def test_realtime_answer_in_time_is_integrated_on_arrival_the_tick_only_publishes() -> None:
    arm, s0, t0 = start_realtime()
    tau = hold(s0.q, s0.qd) + 1.0
    assert arm.on_command(s0.stamp_ns, tau, t0 - 1000) is None
    assert arm.k == 1  # integrated already
    assert arm.on_command(s0.stamp_ns, tau * 2, t0) is None and arm.counts["duplicate_commands"] == 1
    s1 = arm.tick(t0 + DT_NS)
    q, qd = Ur5Plant(MODEL).advance(np.array(Q0), np.zeros(6), tau)
    np.testing.assert_array_equal(s1.q, q)
    np.testing.assert_array_equal(s1.qd, qd)
    assert arm.counts["steps"] == 1


def test_realtime_answer_after_the_due_time_but_before_the_tick_still_serves_its_period() -> None:
    arm, s0, t0 = start_realtime()
    arm.on_command(s0.stamp_ns, hold(s0.q, s0.qd), t0 + DT_NS + 10_000)  # the tick is 10 us late
    assert arm.counts["answered_after_due_time"] == 1 and arm.counts["answered_in_time"] == 1
    arm.tick(t0 + DT_NS + 20_000)
    assert arm.counts["late_commands"] == 0 and arm.counts["missing_commands"] == 0


def test_realtime_late_and_missing_commands_zero_order_hold_and_exact_accounting() -> None:
    arm, state, t0 = start_realtime()
    now = t0
    a = hold(state.q, state.qd)
    arm.on_command(state.stamp_ns, a, now)  # in time
    state = arm.tick(now + DT_NS)
    # no answer to this state: the tick holds the last valid command (missing)
    state_missing = arm.tick(now + 2 * DT_NS)
    np.testing.assert_array_equal(state_missing.effort_nm, a)
    # two late answers, the newer first: the older (reordered) never replaces it
    b, c = a + 0.5, a - 0.5
    arm.on_command(state_missing.stamp_ns - DT_NS, c, now + 2 * DT_NS + 10)  # answers the state before: late
    arm.on_command(state_missing.stamp_ns - 2 * DT_NS, b, now + 2 * DT_NS + 20)  # older still
    state_late = arm.tick(now + 3 * DT_NS)
    np.testing.assert_array_equal(state_late.effort_nm, c)
    assert arm.counts["late_commands"] == 1 and arm.counts["missing_commands"] == 1
    assert arm.counts["stale_commands"] == 2
    counts = arm.counts
    assert counts["answered_in_time"] + counts["late_commands"] + counts["missing_commands"] == counts["steps"]


def test_realtime_reset_drops_a_kept_late_answer() -> None:
    arm, state, t0 = start_realtime()
    arm.on_command(state.stamp_ns, hold(state.q, state.qd), t0)
    state = arm.tick(t0 + DT_NS)
    state = arm.tick(t0 + 2 * DT_NS)  # missing
    arm.on_command(state.stamp_ns - DT_NS, np.full(6, 20.0), t0 + 2 * DT_NS + 1)  # late, kept
    arm.reset(t0 + 2 * DT_NS + 2)
    state = arm.tick(t0 + 3 * DT_NS)
    assert np.all(state.effort_nm == 0.0) and np.all(state.qd == 0.0)  # brakes, not the kept answer


def test_realtime_watchdog_stops_a_silent_controller_after_40_served_periods() -> None:
    arm, state, t0 = start_realtime()
    arm.on_command(state.stamp_ns, hold(state.q, state.qd), t0)
    k = 1
    while not arm.protective_stop:
        state = arm.tick(t0 + k * DT_NS)
        k += 1
    assert arm.protective_stop == "no valid command for 0.040 s"
    assert arm.counts["missing_commands"] == 40 and arm.counts["answered_in_time"] == 1
    assert arm.stop_stamp_ns - arm.stamp0_ns == 40 * DT_NS  # the 40th period after state 0, its last answer
    assert arm.command_stamp_ns == arm.stamp0_ns  # the step the last command was applied in
    assert arm.status()[2]["last_command_stamp_ns"] == arm.command_stamp_ns


def test_realtime_watchdog_counts_from_the_step_a_late_command_was_applied_in() -> None:
    """A command that comes after its state's period (late) is applied in the next one: the
    40 periods count from there, not from the state it answered."""
    arm, state, t0 = start_realtime()
    arm.on_command(state.stamp_ns, hold(state.q, state.qd), t0)
    first = arm.tick(t0 + DT_NS)
    for k in range(2, 12):  # ten periods without an answer to ``first``
        arm.tick(t0 + k * DT_NS)
    arm.on_command(first.stamp_ns, hold(first.q, first.qd), t0 + 11 * DT_NS + 1)  # 10 periods late
    k = 12
    while not arm.protective_stop:
        arm.tick(t0 + k * DT_NS)
        k += 1
    assert arm.counts["late_commands"] == 1
    assert arm.command_stamp_ns - first.stamp_ns == 10 * DT_NS  # the step from state 11, at whose tick it came
    assert arm.stop_stamp_ns - arm.command_stamp_ns == 40 * DT_NS
    assert arm.status()[2]["last_command_stamp_ns"] == arm.command_stamp_ns


def test_realtime_a_stall_of_the_hardware_itself_does_not_trip_the_watchdog() -> None:
    arm, state, t0 = start_realtime()
    now = t0
    for k in range(1, 11):
        arm.on_command(state.stamp_ns, hold(state.q, state.qd), now)
        now = t0 + k * DT_NS
        state = arm.tick(now)
    arm.on_command(state.stamp_ns, hold(state.q, state.qd), now)
    stalled = arm.tick(now + 150 * DT_NS)  # the tick comes 0.15 s late (the process was stopped)
    assert arm.counts["overrun_periods"] == 149 and not arm.protective_stop
    assert stalled.stamp_ns - state.stamp_ns == 150 * DT_NS
    assert arm.next_tick_ns == now + 151 * DT_NS  # the next due time still ahead


def test_gravity_compensated_mode_holds_still_with_zero_torque_and_full_mode_falls() -> None:
    q_start = np.array([0.3, -1.2, 1.1, -1.0, 0.7, 0.2])
    out = {}
    for mode in ("gravity_compensated", "full"):
        plant = Ur5Plant(MODEL, PlantConfig(), MODEL.params.friction.with_model("none"))
        arm = SimulatedArm(plant, ArmConfig(effort_mode=mode), q_start)
        state = arm.start(0)
        for _ in range(5000):
            state = arm.on_command(state.stamp_ns, np.zeros(6), 0)
        out[mode] = np.max(np.abs(state.q - q_start))
    assert out["gravity_compensated"] < 1e-6
    assert out["full"] > 0.1


def test_realtime_in_a_protective_stop_states_go_out_every_stride_and_time_passes() -> None:
    arm, state, t0 = start_realtime(stopped_publish_period_s=0.05)
    arm.on_command(state.stamp_ns, hold(state.q, state.qd), t0)
    arm.tick(t0 + DT_NS)
    arm.stop(t0 + DT_NS + 1)
    due = arm.next_tick_ns
    assert due == t0 + 51 * DT_NS  # 50 periods on: 20 states a second while stopped
    stopped = arm.tick(due)
    assert stopped.step == 51 and np.all(stopped.qd == 0.0) and arm.counts["overrun_periods"] == 0
    counts = arm.counts
    assert counts["answered_in_time"] + counts["late_commands"] + counts["missing_commands"] + counts[
        "stopped_periods"] == counts["steps"]
    assert counts["stopped_periods"] == 50 and counts["missing_commands"] == 0  # no command is due while stopped
    arm.reset(due + 1)
    assert arm.next_tick_ns == due + DT_NS  # every period again


def test_realtime_periods_in_a_protective_stop_are_neither_late_nor_missing() -> None:
    """Issue 31: a stopped arm's periods are counted as stopped, whether answered or not;
    late and missing count again from the reset on."""
    arm, state, t0 = start_realtime(stopped_publish_period_s=0.01)
    arm.on_command(state.stamp_ns, hold(state.q, state.qd), t0)
    arm.tick(t0 + DT_NS)
    arm.stop(t0 + DT_NS + 1)
    before = dict(arm.counts)
    now = t0 + DT_NS
    for _ in range(5):  # answered, late (after the due time) and not answered
        now = arm.next_tick_ns
        state = arm.tick(now)
        arm.on_command(state.stamp_ns, hold(state.q, state.qd), now + 2 * DT_NS)
    counts = arm.counts
    for key in ("late_commands", "missing_commands", "answered_after_due_time", "answered_in_time"):
        assert counts[key] == before[key], key
    assert counts["stopped_periods"] == counts["steps"] - before["steps"] > 0
    arm.reset(now + 3 * DT_NS)
    arm.tick(arm.next_tick_ns)  # the period of the state answered last
    arm.tick(arm.next_tick_ns)  # one without an answer
    assert arm.counts["missing_commands"] == before["missing_commands"] + 1


def test_lockstep_a_stopped_arm_s_unanswered_wait_is_no_missing_command() -> None:
    arm = make_arm()
    state = lockstep_steps(arm, arm.start(0), 3)
    arm.stop(0)
    state = arm.tick(arm.next_tick_ns)  # lockstep_wait_s without an answer, stopped
    assert arm.counts["missing_commands"] == 0 and arm.counts["stopped_periods"] == 1 and not arm.catching_up
    assert np.all(state.qd == 0.0)
