"""The controller's joint-space reference (q_d, qd_d, qdd_d) from a stream of IK solutions.

The SMFC law (eq. 28) needs q_d, its rate and its acceleration (Remark 2: q_d must be smooth
enough for qdd_d to exist). The IK node receives poses only (geometry_msgs/PoseStamped, no
twist), so the derivatives come from the IK solutions themselves, sampled every control
period ``dt_s``, by backward differences (causal: only samples already received):

- first sample:  qd = 0,  qdd = 0 (nothing to difference yet);
- second sample: qd = (q_k - q_{k-1}) / dt (two-point, first order), qdd = 0;
- from the third: qd = (3 q_k - 4 q_{k-1} + q_{k-2}) / (2 dt) (three-point, second order),
  qdd = (q_k - 2 q_{k-1} + q_{k-2}) / dt^2 (three-point, first order).

Both three-point formulas are exact for quadratics in time; for a smooth q(t) the velocity
error is ``-(dt^2 / 3) q'''`` and the acceleration error ``-dt q'''``. Round-off in q of size
eps gives errors of about ``4 eps / (2 dt)`` and ``4 eps / dt^2``: IK solutions converged to
1e-10 at 1 ms give about 2e-7 rad/s and 4e-4 rad/s^2.

:class:`JointReferenceDifferentiator` is a pure step: ``update(state, q_d) -> (reference,
new_state)`` with an immutable :class:`JointReferenceState`; the same inputs always give
the same outputs (plain float64 arithmetic in a fixed order), so the in-process simulation
and the ROS IK node, which both call it, produce identical references. The IK solutions
stay on their branch (no 2 pi jumps, see :mod:`ur5_smfc.core.ik`), so no angle unwrapping
happens here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ur5_smfc.core.errors import ConfigurationError, Ur5SmfcError
from ur5_smfc.core.robot import N_JOINTS

__all__ = [
    "JointReference",
    "JointReferenceState",
    "JointReferenceDifferentiator",
    "InvalidJointSampleError",
]


class InvalidJointSampleError(Ur5SmfcError, ValueError):
    """A joint sample handed to the differentiator is malformed (shape, NaN/inf); the state
    is left as it was."""


class JointReference(NamedTuple):
    """The joint-space reference at one control step.

    Attributes:
        q: (6,) desired joint angles q_d [rad].
        qd: (6,) desired joint velocities [rad/s].
        qdd: (6,) desired joint accelerations [rad/s^2].
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


@dataclass(frozen=True, eq=False)
class JointReferenceState:
    """The differentiator's memory: the last two samples (read-only arrays) and a count.

    Attributes:
        previous: q_{k-1} [rad], or None before the first sample.
        before_previous: q_{k-2} [rad], or None before the second sample.
        samples: number of samples received so far.
    """

    previous: np.ndarray | None = None
    before_previous: np.ndarray | None = None
    samples: int = 0


class JointReferenceDifferentiator:
    """Backward-difference differentiator of IK solutions at the control period ``dt_s``.

    Usage::

        diff = JointReferenceDifferentiator(dt_s=1e-3)
        state = diff.initial_state()
        for q_d in ik_solutions:
            ref, state = diff.update(state, q_d)
    """

    def __init__(self, dt_s: float) -> None:
        """Args: dt_s: sample (control) period [s], finite and > 0."""
        ok = isinstance(dt_s, (int, float, np.floating)) and not isinstance(dt_s, bool)
        if not ok or not math.isfinite(dt_s) or dt_s <= 0.0:
            raise ConfigurationError("dt_s", dt_s, "a finite period > 0 [s]")
        self.dt_s = float(dt_s)
        self._inv_dt = 1.0 / self.dt_s
        self._inv_2dt = 0.5 / self.dt_s
        self._inv_dt2 = 1.0 / (self.dt_s * self.dt_s)

    @staticmethod
    def initial_state() -> JointReferenceState:
        """The state before any sample."""
        return JointReferenceState()

    def update(self, state: JointReferenceState, q_d: ArrayLike) -> tuple[JointReference, JointReferenceState]:
        """Add the sample q_d [rad] taken one period after the last one.

        Args:
            state: the state returned by the previous call (or :meth:`initial_state`).
            q_d: (6,) IK solution for this step [rad].

        Returns:
            ``(JointReference(q, qd, qdd), new_state)`` (see the module docstring).

        Raises:
            InvalidJointSampleError: q_d is not 6 finite numbers.
        """
        if not isinstance(state, JointReferenceState):
            raise TypeError(f"state must be a JointReferenceState, got {type(state).__name__}")
        try:
            q = np.array(q_d, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidJointSampleError(f"q_d is not an array of numbers ({exc})") from exc
        if q.shape != (N_JOINTS,):
            raise InvalidJointSampleError(f"q_d must have shape ({N_JOINTS},), got {q.shape}")
        if not np.isfinite(q).all():
            raise InvalidJointSampleError("q_d contains NaN or infinite entries")
        q.setflags(write=False)
        q1, q2 = state.previous, state.before_previous
        if q1 is None:
            qd = np.zeros(N_JOINTS)
            qdd = np.zeros(N_JOINTS)
        elif q2 is None:
            qd = (q - q1) * self._inv_dt
            qdd = np.zeros(N_JOINTS)
        else:
            qd = (3.0 * q - 4.0 * q1 + q2) * self._inv_2dt
            qdd = (q - 2.0 * q1 + q2) * self._inv_dt2
        return JointReference(q, qd, qdd), JointReferenceState(q, q1, state.samples + 1)
