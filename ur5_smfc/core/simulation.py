"""The whole closed loop in one process: trajectory, EKF IK, control law, plant, at 1 kHz.

For every step k = 0 .. N-1 at t_k = k dt:

1. the Cartesian reference pose at t_k, carried as position + unit quaternion exactly as
   a geometry_msgs/PoseStamped carries it (so the ROS stack, which sends it so, sees the
   same numbers);
2. the reference stream: EKF IK warm-started from the last solution, hold-last-valid on
   failure, backward differences (``core.reference_stream``);
3. the control law's step on the measured state (q_k, qd_k) and the reference;
4. the plant's step with the (saturated) torque.

The arm starts at rest at q_d(0), the IK solution of the first pose from the configured
seed. The same sequence of operations runs in the nodes, so a lockstep run through ROS
reproduces this one to floating-point round-off.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ur5_smfc.core.errors import UnreachablePoseError
from ur5_smfc.core.experiment import Experiment, ExperimentConfig, build_experiment
from ur5_smfc.core.metrics import TrackingMetrics, tracking_metrics
from ur5_smfc.core.plant import PlantState
from ur5_smfc.core.robot import N_JOINTS
from ur5_smfc.core.rotations import matrix_to_quaternion, quaternion_to_matrix

__all__ = ["SimulationResult", "simulate", "pose_as_transported", "initial_joint_positions", "step_time_s"]

ProgressCallback = Callable[[int, int], None]


def step_time_s(k: int, dt_s: float) -> float:
    """t_k = k dt [s], computed the same way by every node."""
    return k * dt_s


def pose_as_transported(pose: np.ndarray) -> np.ndarray:
    """The 4x4 pose after a trip through position + unit quaternion (geometry_msgs/Pose)."""
    out = np.eye(4)
    out[:3, :3] = quaternion_to_matrix(matrix_to_quaternion(pose[:3, :3]))
    out[:3, 3] = pose[:3, 3]
    return out


def initial_joint_positions(experiment: Experiment) -> np.ndarray:
    """q_d(0) [rad]: the IK solution of the first reference pose from the configured seed.

    Raises:
        UnreachablePoseError: the first pose is not reached.
    """
    pose = pose_as_transported(experiment.trajectory.pose(0.0))
    result = experiment.ik.solve(pose, experiment.ik_seed)
    if not result.converged:
        raise UnreachablePoseError(pose, result.residual, result.iterations)
    return result.q


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Arrays over the N control steps (joint order as ``JOINT_NAMES``, SI units).

    Attributes:
        t: (N,) step times [s].
        q, qd: (N, 6) measured joint positions [rad] and velocities [rad/s] at t_k.
        tau: (N, 6) applied (saturated) torque [N m]; ``tau_command``: as commanded.
        q_ref, qd_ref, qdd_ref: (N, 6) joint reference.
        pose_ref: (N, 4, 4) desired flange poses; ``pose``: FK of the measured q.
        ik_iterations: (N,) IK iterations; ``ik_converged``: (N,) bool.
        saturated: (N, 6) bool, commands clipped by the torque limits.
        wall_time_s: wall time of the loop [s].
        torque_limit_nm: (6,) limits used.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    tau_command: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    pose_ref: np.ndarray
    pose: np.ndarray
    ik_iterations: np.ndarray
    ik_converged: np.ndarray
    saturated: np.ndarray
    wall_time_s: float
    torque_limit_nm: np.ndarray

    def metrics(self) -> TrackingMetrics:
        """E_p (eq. 48), E_o (eq. 49) and the other tracking figures of this run."""
        return tracking_metrics(
            self.pose_ref[:, :3, 3],
            self.pose[:, :3, 3],
            self.pose_ref[:, :3, :3],
            self.pose[:, :3, :3],
            self.q_ref,
            self.q,
            self.tau,
            self.torque_limit_nm,
        )


def simulate(
    config: ExperimentConfig, progress: ProgressCallback | None = None, progress_every: int = 250
) -> SimulationResult:
    """Run ``config``'s closed loop in process (see the module docstring).

    Args:
        config: a validated experiment.
        progress: called as ``progress(k, N)`` every ``progress_every`` steps and at the end.
        progress_every: steps between progress calls.

    Raises:
        UnreachablePoseError: the first reference pose is not reached.
    """
    exp = build_experiment(config)
    n, dt = config.steps, config.dt_s
    stream = exp.reference_stream()
    stream_state = stream.initial_state()
    law_state = exp.law.initial_state()
    state = PlantState.at_rest(initial_joint_positions(exp))
    out = {
        name: np.empty((n, N_JOINTS))
        for name in ("q", "qd", "tau", "tau_command", "q_ref", "qd_ref", "qdd_ref")
    }
    pose_ref = np.empty((n, 4, 4))
    pose = np.empty((n, 4, 4))
    iterations = np.empty(n, dtype=np.int64)
    converged = np.empty(n, dtype=bool)
    saturated = np.empty((n, N_JOINTS), dtype=bool)
    t = np.array([step_time_s(k, dt) for k in range(n)])
    start = time.perf_counter()
    for k in range(n):
        target = pose_as_transported(exp.trajectory.pose(t[k]))
        ref_step, stream_state = stream.step(stream_state, target)
        ref = ref_step.reference
        tau, law_state = exp.law.step(law_state, (state.q, state.qd), (ref.q, ref.qd, ref.qdd), dt)
        plant_step = exp.plant.step(state, tau)
        out["q"][k], out["qd"][k] = state.q, state.qd
        out["tau"][k], out["tau_command"][k] = plant_step.applied_torque_nm, tau
        out["q_ref"][k], out["qd_ref"][k], out["qdd_ref"][k] = ref.q, ref.qd, ref.qdd
        pose_ref[k] = target
        pose[k] = exp.model.forward_kinematics(state.q)
        iterations[k] = ref_step.ik.iterations if ref_step.ik is not None else 0
        converged[k] = not ref_step.held
        saturated[k] = plant_step.saturated
        state = plant_step.state
        if progress is not None and ((k + 1) % progress_every == 0 or k + 1 == n):
            progress(k + 1, n)
    wall = time.perf_counter() - start
    return SimulationResult(
        t=t,
        pose_ref=pose_ref,
        pose=pose,
        ik_iterations=iterations,
        ik_converged=converged,
        saturated=saturated,
        wall_time_s=wall,
        torque_limit_nm=np.array(exp.model.params.limits.torque_nm),
        **out,
    )
