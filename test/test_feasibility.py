"""Tests of ur5_smfc.core.feasibility: reach, singularity margin and joint speed along a path."""

from __future__ import annotations

import numpy as np
import pytest

from ur5_smfc.core.errors import ConfigurationError, InfeasibleTrajectoryError
from ur5_smfc.core.feasibility import DEFAULT_SINGULAR_VALUE_MIN, check_trajectory, reach_radius_m
from ur5_smfc.core.ik import Q_HOME_RAD, EkfIk
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.trajectory import paper_trajectory_2, sample_times

DT = 1e-3
#: "Wrist 2 up": a seed that puts trajectory 2 on a branch with q5 > 0 (see the facts file).
Q_WRIST_UP = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, 0.0])


def test_reach_radius_is_the_sum_of_link_offsets(paper_model: Ur5Model) -> None:
    assert reach_radius_m(paper_model) == pytest.approx(0.425 + 0.392 + 0.1092 + 0.0947 + 0.0823, abs=1e-12)


def test_default_trajectory_2_passes(paper_model: Ur5Model) -> None:
    trajectory = paper_trajectory_2(0.1)  # one revolution
    report = check_trajectory(paper_model, EkfIk(paper_model), trajectory, DT, Q_HOME_RAD)
    assert report.feasible and report.failure is None and report.reason is None
    assert report.t_s.shape == (len(sample_times(trajectory.duration_s, DT)),)
    assert report.t_s[-1] == pytest.approx(trajectory.duration_s, abs=DT)
    assert report.converged.all() and report.residual.max() < 1e-9
    assert report.singular_value_min.min() > 0.15 > DEFAULT_SINGULAR_VALUE_MIN
    assert report.joint_speed_rad_s.max() < 1.0 < np.pi
    report.raise_if_infeasible()  # no-op
    assert report.summary()["feasible"] is True


def test_printed_trajectory_2_is_refused_at_start_as_out_of_reach(paper_model: Ur5Model) -> None:
    printed = paper_trajectory_2(1.0)
    report = check_trajectory(paper_model, EkfIk(paper_model), printed, DT, Q_HOME_RAD)
    assert not report.feasible
    assert report.first_failure_time_s == 0.0
    assert "out of reach" in report.reason and "1.422 m" in report.reason
    assert report.t_s.shape == (1,)
    with pytest.raises(InfeasibleTrajectoryError, match=r"t = 0\.000 s: pose out of reach") as info:
        check_trajectory(paper_model, EkfIk(paper_model, strict=True), printed, DT, Q_HOME_RAD, raise_on_failure=True)
    assert info.value.time_s == 0.0


def test_radius_0_2_fails_early_on_the_wrist_up_branch(paper_model: Ur5Model) -> None:
    """The facts file's 'leaves the workspace after about 0.2 s' is branch-dependent: on the
    branch with q5 > 0 the elbow straightens and its speed passes the limit at 0.199 s."""
    trajectory = paper_trajectory_2(0.2)
    report = check_trajectory(paper_model, EkfIk(paper_model), trajectory, DT, Q_WRIST_UP)
    assert not report.feasible
    assert 0.15 < report.first_failure_time_s < 0.25
    assert report.q[0, 4] > 0  # wrist 2 up
    assert "elbow_joint" in report.reason or "singularity margin" in report.reason
    assert report.singular_value_min[-1] < 0.03


def test_radius_0_2_passes_on_the_home_branch(paper_model: Ur5Model) -> None:
    report = check_trajectory(paper_model, EkfIk(paper_model), paper_trajectory_2(0.2), DT, Q_HOME_RAD)
    assert report.feasible
    assert report.q[0, 4] < 0
    assert report.singular_value_min.min() > 0.1


def test_singularity_margin_is_flagged(paper_model: Ur5Model) -> None:
    """A joint path through the wrist singularity (q5 = 0), given as an array of poses."""
    n = 200
    q = np.array([0.2, -1.3, 1.4, -1.6, 0.1, 0.3]) + np.outer(np.arange(n) * DT, [0, 0, 0, 0, -1.0, 0])
    poses = np.array([paper_model.forward_kinematics(qi) for qi in q])
    report = check_trajectory(paper_model, EkfIk(paper_model), poses, DT, q[0])
    assert not report.feasible
    assert "singularity margin" in report.reason
    sigma_at_failure = report.singular_value_min[-1]
    assert sigma_at_failure < DEFAULT_SINGULAR_VALUE_MIN
    assert report.singular_value_min[:-1].min() >= DEFAULT_SINGULAR_VALUE_MIN
    # the wrist passes q5 = 0 at t = 0.1 s; the margin (sigma_min about 0.3 |q5| here) is
    # lost before, when |q5| < 0.07
    assert 0.02 < report.first_failure_time_s < 0.1
    loose = check_trajectory(paper_model, EkfIk(paper_model), poses, DT, q[0], singular_value_min=0.0)
    assert loose.feasible


def test_joint_speed_limit_is_flagged_with_the_joint_name(paper_model: Ur5Model) -> None:
    q0 = np.array([0.2, -1.3, 1.4, -1.6, 1.0, 0.3])
    path = lambda t: paper_model.forward_kinematics(q0 + np.array([0, 0, 0, 4.0 * t, 0, 0]))  # noqa: E731
    report = check_trajectory(paper_model, EkfIk(paper_model), path, DT, q0, duration_s=0.05)
    assert not report.feasible
    assert report.first_failure_time_s == pytest.approx(DT)
    assert "wrist_1_joint" in report.reason and "4.000 rad/s" in report.reason
    slow = check_trajectory(paper_model, EkfIk(paper_model), path, DT, q0, duration_s=0.05, speed_limit=5.0)
    assert slow.feasible
    assert slow.joint_speed_rad_s[1:, 3] == pytest.approx(4.0, abs=1e-6)


def test_all_failures_are_collected_on_request(paper_model: Ur5Model) -> None:
    q0 = np.array([0.2, -1.3, 1.4, -1.6, 1.0, 0.3])
    path = lambda t: paper_model.forward_kinematics(q0 + np.array([0, 0, 0, 4.0 * t, 0, 0]))  # noqa: E731
    report = check_trajectory(
        paper_model, EkfIk(paper_model), path, DT, q0, duration_s=0.01, stop_at_first_failure=False
    )
    assert len(report.failures) == 10 and report.t_s.shape == (11,)
    assert report.failure is report.failures[0]


def test_forms_of_trajectory_agree(paper_model: Ur5Model) -> None:
    trajectory = paper_trajectory_2(0.1)
    ik = EkfIk(paper_model)
    a = check_trajectory(paper_model, ik, trajectory, DT, Q_HOME_RAD, duration_s=0.2)
    b = check_trajectory(paper_model, ik, lambda t: trajectory.sample(t).pose, DT, Q_HOME_RAD, duration_s=0.2)
    poses = trajectory.sample_many(sample_times(0.2, DT)).poses
    c = check_trajectory(paper_model, ik, poses, DT, Q_HOME_RAD)
    for other in (b, c):
        np.testing.assert_allclose(other.t_s, a.t_s, atol=1e-12)
        np.testing.assert_allclose(other.q, a.q, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"dt_s": 0.0}, "dt_s"),
        ({"dt_s": float("nan")}, "dt_s"),
        ({"singular_value_min": -0.1}, "singular_value_min"),
        ({"speed_limit": -1.0}, "speed_limit"),
        ({"trajectory": np.zeros((3, 4))}, "trajectory"),
        ({"trajectory": lambda t: np.eye(4)}, "duration_s"),
    ],
)
def test_bad_arguments_are_refused(paper_model: Ur5Model, kwargs: dict, key: str) -> None:
    args = {"trajectory": paper_trajectory_2(0.1), "dt_s": DT, **kwargs}
    with pytest.raises(ConfigurationError) as info:
        check_trajectory(paper_model, EkfIk(paper_model), args["trajectory"], args["dt_s"], Q_HOME_RAD,
                         **{k: v for k, v in args.items() if k not in ("trajectory", "dt_s")})
    assert info.value.key == key
