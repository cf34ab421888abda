#!/usr/bin/env python3
"""A user's plain rclpy client of a live stack (``test/test_run_stack.py`` runs it in a shell
given only the lines ``run_stack.py`` printed): nothing of the project on its side.

It subscribes to ``/joint_states`` (reliable, every state kept) and ``/robot_description``
(transient local, as robot_state_publisher offers it), waits for both, sends one
trajectory_msgs/JointTrajectory goal on ``/joint_reference`` (stamp 0: now; one point
``OFFSET_RAD`` from where the arm is, ``GOAL_S`` from now), takes the goal's end from the
controller's ``/diagnostics`` (``goal_end_ns``), follows the arm for ``AFTER_S`` past it and prints one JSON line: the states received and their stamps'
spacing, the description's size, the start and target positions and the positions held.
Exit status 0, or 1 with the reason on stderr when a wait passed its deadline.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import rclpy
from builtin_interfaces.msg import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

__all__ = ["main"]

JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
OFFSET_RAD = (0.05, -0.05, 0.05, -0.05, 0.05, -0.05)
GOAL_S = 1.0
AFTER_S = 1.0
HELD_STATES = 100  # the last states, whose positions are reported as the one held


class Client:
    """The user's node: states, the description, a goal publisher."""

    def __init__(self) -> None:
        self.node = rclpy.create_node("live_stack_user")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.stamps_ns: list[int] = []
        self.positions: list[list[float]] = []
        self.description = ""
        self.controller: dict[str, str] = {}  # the last ``smfc_controller: law`` status's values
        states_qos = QoSProfile(depth=50000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(JointState, "/joint_states", self._on_state, states_qos)
        self.node.create_subscription(String, "/robot_description", self._on_description, latched)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 100)
        self.goals = self.node.create_publisher(JointTrajectory, "/joint_reference", 10)

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name == "smfc_controller: law":
                self.controller = {kv.key: kv.value for kv in status.values}

    def _on_state(self, msg: Any) -> None:
        order = [list(msg.name).index(n) for n in JOINTS]
        self.stamps_ns.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        self.positions.append([msg.position[i] for i in order])

    def _on_description(self, msg: Any) -> None:
        self.description = msg.data

    def spin_until(self, condition: Any, what: str, timeout_s: float) -> None:
        """Spin until ``condition()``; raise TimeoutError naming ``what`` after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {what} within {timeout_s} s")
            self.executor.spin_once(timeout_sec=0.01)

    def send_goal(self, target: list[float]) -> None:
        """One point at ``target``, ``GOAL_S`` after now (stamp 0)."""
        msg = JointTrajectory()
        msg.joint_names = list(JOINTS)
        point = JointTrajectoryPoint()
        point.positions = [float(x) for x in target]
        sec, nanosec = divmod(int(GOAL_S * 1e9), 1_000_000_000)
        point.time_from_start = Duration(sec=sec, nanosec=nanosec)
        msg.points.append(point)
        self.goals.publish(msg)


def main(argv: list[str] | None = None) -> int:
    """Connect, send the goal, follow it; print the JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timeout-s", type=float, default=60.0, help="deadline of every wait [s]")
    parser.add_argument("--subscribers", type=int, default=1,
                        help="subscriptions of /joint_reference to wait for before the goal (2 with a recorder)")
    args = parser.parse_args(argv)
    rclpy.init()
    try:
        client = Client()
        client.spin_until(lambda: len(client.stamps_ns) > 500 and client.description, "states and description",
                          args.timeout_s)
        client.spin_until(lambda: client.goals.get_subscription_count() >= args.subscribers,
                          "subscribers of /joint_reference",
                          args.timeout_s)
        client.spin_until(lambda: "goals" in client.controller, "status of the controller", args.timeout_s)
        goals = int(client.controller["goals"])
        start = list(client.positions[-1])
        target = [q + d for q, d in zip(start, OFFSET_RAD)]
        client.send_goal(target)
        # the goal's end in the arm's time, as the controller reports it (README: goal_end_ns)
        client.spin_until(lambda: int(client.controller["goals"]) > goals, "status counting the goal", args.timeout_s)
        end_ns = int(client.controller["goal_end_ns"]) + int(AFTER_S * 1e9)
        client.spin_until(lambda: client.stamps_ns[-1] >= end_ns, "state past the goal's end", args.timeout_s)
        stamps = client.stamps_ns
        steps = [b - a for a, b in zip(stamps, stamps[1:])]
        print(json.dumps({
            "states": len(stamps),
            "first_stamp_ns": stamps[0],
            "last_stamp_ns": stamps[-1],
            "stamp_steps_ns": sorted(set(steps))[:10],
            "median_step_ns": sorted(steps)[len(steps) // 2],
            "one_period_steps": sum(1 for s in steps if s == 1_000_000),
            "description_chars": len(client.description),
            "description_is_urdf": "<robot" in client.description,
            "start": start,
            "target": target,
            "held": [sum(col) / len(col) for col in zip(*client.positions[-HELD_STATES:])],
        }), flush=True)
        return 0
    except TimeoutError as err:
        print(f"live_stack_client: {err}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 1
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
