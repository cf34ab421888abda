"""A stopped real-time ur5_hardware publishes at its stride whether answered or not, in
virtual time (issue 15). What an idle and a stopped node costs in CPU is a figure of the
machine too: ``scripts/bench.py --only idle`` (``ur5_smfc.bench.idle``), not a timed test.
"""

from __future__ import annotations

import numpy as np

from ur5_smfc.core.arm import ArmConfig, SimulatedArm
from ur5_smfc.core.experiment import plant_from_config, robot_from_config


def test_a_stopped_real_time_arm_publishes_every_stride_even_when_answered() -> None:
    """In a protective stop the states go out every ``stopped_publish_period_s`` whether or
    not a controller answers them; the braked periods are stopped periods (issue 31: neither
    missing commands nor answered ones), not overruns."""
    params = robot_from_config({})
    arm = SimulatedArm(plant_from_config({}, params, 1e-3), ArmConfig(mode="realtime"), np.array(
        [0.0, -1.57, 0.0, -1.57, 0.0, 0.0]))
    dt = 1_000_000
    state = arm.start(0, 0)
    arm.stop(0)
    stride = round(arm.config.stopped_publish_period_s / arm.config.dt_s)
    assert state is not None and stride == 200
    for n in range(1, 6):
        due = arm.next_tick_ns
        assert due == arm.t0_ns + (state.step + stride) * dt
        state = arm.tick(due)
        assert state is not None and state.step == n * stride
        arm.on_command(state.stamp_ns, np.zeros(6), due + 1)  # a controller that answers each state
        assert arm.next_tick_ns == arm.t0_ns + (state.step + stride) * dt
    counts = arm.counts
    assert counts["overrun_periods"] == 0
    assert counts["stopped_periods"] == counts["steps"]
    assert counts["answered_in_time"] == counts["late_commands"] == counts["missing_commands"] == 0
    assert counts["braked_steps"] == counts["steps"] and np.all(arm.qd == 0.0)
