"""What an idle and a protectively stopped ``ur5_hardware`` costs: the ``idle`` section of
``scripts/bench.py`` (it was a timed test; a CPU share is a figure of the machine too).

The node runs as a user starts it (``config/ur5_smfc.yaml``, ``-p use_sim_time:=false -p
autostart:=false``); its CPU time (user + system, every thread, ``/proc/PID/stat``) is read
over a window idle (time not started) and over a window stopped (``~/start``, then
``~/stop``: a protective stop in real time), with the states it published in the stopped
window counted by a subscriber of the bench's own, against the periods of that window.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess

__all__ = ["cpu_seconds", "idle_figures"]

ROOT = Path(__file__).resolve().parents[2]
PARAMS = ROOT / "config" / "ur5_smfc.yaml"
DEADLINE_S = 60.0


def cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] of process ``pid`` (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def idle_figures(window_s: float = 10.0) -> dict[str, Any]:
    """CPU share of one core of an idle and of a stopped real-time hardware node over
    ``window_s`` [s] each, and the share of the stopped window's 1 ms periods that published
    a state."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    with tempfile.TemporaryDirectory() as tmp, acquire_domain() as lease:
        hardware = NodeProcess("ur5_hardware", domain=lease, log_dir=Path(tmp), params_files=[PARAMS],
                               parameters={"use_sim_time": False, "autostart": False})
        with hardware:
            context = rclpy.Context()
            rclpy.init(context=context, domain_id=lease.domain_id, signal_handler_options=SignalHandlerOptions.NO)
            node = rclpy.create_node("idle_bench", context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            states: list[int] = []
            node.create_subscription(JointState, "/joint_states", lambda m: states.append(time.monotonic_ns()), 1000)
            try:
                def call(name: str) -> str:
                    client = node.create_client(Trigger, f"/ur5_hardware/{name}")
                    deadline = time.monotonic() + DEADLINE_S
                    while not client.service_is_ready():
                        hardware.check_running()
                        if time.monotonic() > deadline:
                            raise TimeoutError(f"no /ur5_hardware/{name} within {DEADLINE_S} s")
                        executor.spin_once(timeout_sec=0.05)
                    future = client.call_async(Trigger.Request())
                    executor.spin_until_future_complete(future, timeout_sec=DEADLINE_S)
                    if not future.done():
                        raise TimeoutError(f"/ur5_hardware/{name} did not answer")
                    return future.result().message

                def window() -> tuple[float, int, int]:
                    c0, t0 = cpu_seconds(hardware.pid), time.monotonic_ns()
                    while time.monotonic_ns() - t0 < window_s * 1e9:
                        executor.spin_once(timeout_sec=0.05)
                    t1 = time.monotonic_ns()
                    return (cpu_seconds(hardware.pid) - c0) / ((t1 - t0) * 1e-9), t0, t1

                call("stop")  # the service is up: the node is past its start-up
                time.sleep(1.0)
                idle, _, _ = window()
                started, stopped_message = call("start"), call("stop")
                time.sleep(1.0)
                stopped, t0, t1 = window()
                received = sum(1 for t in states if t0 <= t <= t1)
                hardware.check_running()
            finally:
                node.destroy_node()
                rclpy.try_shutdown(context=context)
    return {
        "window_s": window_s,
        "idle_cpu_fraction_of_a_core": idle,
        "stopped_cpu_fraction_of_a_core": stopped,
        "stopped_states_per_period": received / ((t1 - t0) * 1e-6),
        "services": {"start": started, "stop": stopped_message},
        "load_average_1min": os.getloadavg()[0],
    }
