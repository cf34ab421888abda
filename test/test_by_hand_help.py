"""``--help`` and ``-h`` on each of the five executables (issue 15): exit 0, print the node's
parameters (name, type, default, range, description), start no node (a plain rclpy probe
on the same domain sees none appear), and load neither rclpy nor Pinocchio nor numba (numpy only), which
is what makes it fast (the times are printed, not asserted: 0.3-0.5 s each on a quiet
machine, more under load). The chunk size the recorder's help shows is the writer's.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.nodes.settings import BAG_RECORDER, SUMMARIES, TABLES, help_text

pytestmark = pytest.mark.stack

EXECUTABLES = ("ur5_hardware", "smfc_controller", "ekf_ik", "trajectory_publisher", "bag_recorder")
WATCH_S = 1.5  # discovery of a node that started takes well under this on loopback


def test_help_on_every_executable_exits_at_once_and_starts_no_node() -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    with acquire_domain() as lease:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=lease.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        probe = rclpy.create_node("help_probe", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        seen: set[str] = set()

        def watch(duration_s: float) -> None:
            deadline = time.monotonic() + duration_s
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.02)
                seen.update(probe.get_node_names())

        try:
            # The probe sees a node that appears on the domain (here one of its own making).
            other = rclpy.Context()
            rclpy.init(context=other, domain_id=lease.domain_id, signal_handler_options=SignalHandlerOptions.NO)
            control = rclpy.create_node("help_probe_control", context=other)
            watch(WATCH_S)
            assert "help_probe_control" in seen, seen
            control.destroy_node()
            rclpy.try_shutdown(context=other)
            seen.clear()
            times = {}
            for name in EXECUTABLES:
                for flag in ("--help", "-h"):
                    start = time.monotonic()
                    done = subprocess.run([str(Path(sys.executable).parent / name), flag], env=lease.environment(),
                                          capture_output=True, text=True, timeout=30)
                    times[name, flag] = time.monotonic() - start
                    assert done.returncode == 0, done.stderr
                    assert done.stdout == help_text(name, SUMMARIES[name], TABLES[name]) + "\n"
                    for p in TABLES[name]:
                        assert p.name in done.stdout and p.description in done.stdout
                    watch(0.05)
            watch(WATCH_S)
        finally:
            probe.destroy_node()
            rclpy.try_shutdown(context=context)
    print("help times [s]: " + ", ".join(f"{n} {f} {t:.2f}" for (n, f), t in times.items()))
    assert seen <= {"help_probe"}, f"nodes appeared: {sorted(seen - {'help_probe'})}"


@pytest.mark.parametrize("name", EXECUTABLES)
def test_help_loads_no_ros_no_dynamics_no_compiler(name: str) -> None:
    code = ("import sys; from ur5_smfc.nodes import executables as e; "
            f"assert e.run({name!r}, ['--help']) == 0; "
            "print(sorted(m for m in ('rclpy', 'pinocchio', 'numba') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "[]", done.stdout


def test_the_recorder_help_shows_the_writer_chunk_size() -> None:
    from ur5_smfc.bag.writer import DEFAULT_CHUNK_SIZE_BYTES

    chunk = next(p for p in BAG_RECORDER if p.name == "chunk_size_bytes")
    assert chunk.default == DEFAULT_CHUNK_SIZE_BYTES


def test_help_is_only_the_program_s_own_flag() -> None:
    from ur5_smfc.nodes.executables import wants_help

    assert wants_help(["--help"]) and wants_help(["-h", "--ros-args"])
    assert not wants_help(["--ros-args", "-p", "x:=1", "-h"])  # after --ros-args it is rcl's
    assert not wants_help([])
