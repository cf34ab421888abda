"""From a stream of Cartesian poses to the controller's joint reference, one step at a time.

This is what the ``ekf_ik`` node does with each ``cartesian_reference`` and what the
in-process simulation does with each sample of the trajectory, so both call it:

1. solve the pose by inverse kinematics, warm-started from the last solution (the first
   solve from the configured seed);
2. if the solve did not converge, keep the last valid solution (never publish a jump or
   a NaN), count the failure, and keep going: the next reachable pose is solved from the
   last valid solution, so the stream recovers by itself;
3. differentiate the joint solutions (``core.joint_reference``) into (q_d, qd_d, qdd_d).

The very first pose must be solved: with nothing valid to hold, an unreachable start
raises :class:`~ur5_smfc.core.errors.UnreachablePoseError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ur5_smfc.core.errors import UnreachablePoseError
from ur5_smfc.core.ik import EkfIk, IkResult, LevenbergMarquardtIk
from ur5_smfc.core.joint_reference import JointReference, JointReferenceDifferentiator, JointReferenceState

__all__ = ["ReferenceStreamState", "ReferenceStep", "ReferenceStream"]


@dataclass(frozen=True, eq=False)
class ReferenceStreamState:
    """Memory of the stream.

    Attributes:
        last_valid_q: last converged IK solution [rad] (None before the first pose).
        differentiator: state of the joint-reference differentiator.
        failures: number of poses not reached so far.
        consecutive_failures: poses not reached since the last one reached.
    """

    last_valid_q: np.ndarray | None
    differentiator: JointReferenceState
    failures: int = 0
    consecutive_failures: int = 0


@dataclass(frozen=True, eq=False)
class ReferenceStep:
    """One step's output: the joint reference and the IK solve behind it."""

    reference: JointReference
    ik: IkResult
    held: bool


class ReferenceStream:
    """IK + hold-last-valid + differentiation (see the module docstring)."""

    def __init__(self, ik: EkfIk | LevenbergMarquardtIk, dt_s: float, seed_q: np.ndarray) -> None:
        """A stream solving with ``ik`` at period ``dt_s`` [s], the first pose from ``seed_q`` [rad]."""
        self.ik = ik
        self.differentiator = JointReferenceDifferentiator(dt_s)
        self.seed_q = np.array(seed_q, dtype=float)
        self.seed_q.setflags(write=False)

    def initial_state(self) -> ReferenceStreamState:
        """The state before the first pose."""
        return ReferenceStreamState(last_valid_q=None, differentiator=self.differentiator.initial_state())

    def step(self, state: ReferenceStreamState, pose: np.ndarray) -> tuple[ReferenceStep, ReferenceStreamState]:
        """Solve ``pose`` (4x4) and return the joint reference for it and the new state.

        Raises:
            UnreachablePoseError: the first pose of the stream is not reached.
        """
        seed = self.seed_q if state.last_valid_q is None else state.last_valid_q
        result = self.ik.solve(pose, seed)
        if result.converged:
            q, failures, consecutive = result.q, state.failures, 0
        elif state.last_valid_q is None:
            raise UnreachablePoseError(pose, result.residual, result.iterations)
        else:
            q, failures, consecutive = state.last_valid_q, state.failures + 1, state.consecutive_failures + 1
        reference, diff_state = self.differentiator.update(state.differentiator, q)
        new_state = ReferenceStreamState(
            last_valid_q=reference.q, differentiator=diff_state, failures=failures, consecutive_failures=consecutive
        )
        return ReferenceStep(reference=reference, ik=result, held=not result.converged), new_state
