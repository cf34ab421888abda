"""Tests of ur5_smfc.core.trajectory: paper equations, finite differences, configuration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.rotations import rpy_to_matrix, vee
from ur5_smfc.core.trajectory import (
    CartesianSample,
    CircleTrajectory,
    HelixTrajectory,
    LinearTrajectory,
    StraightLineTrajectory,
    Trajectory,
    paper_trajectory_1,
    paper_trajectory_2,
    sample_times,
    trajectory_from_config,
)

SEED = 46047


def _trajectories() -> list[Trajectory]:
    return [
        paper_trajectory_1(),
        paper_trajectory_2(),
        HelixTrajectory((0.3, -0.2, 0.1), 0.07, -0.9, 0.4, -0.02, (0.3, -0.4, 2.0), 8.0),
        CircleTrajectory((0.4, 0.1, 0.3), (0.0, 1.0, 1.0), 0.05, 0.7, 1.0, (0.2, 1.2, -0.5), 9.0, 0.01,
                         (1.0, 0.3, 0.0), "follow"),
        CircleTrajectory((0.4, 0.1, 0.3), (1.0, -1.0, 0.5), 0.08, -1.3, 0.0, (0.2, 1.2, -0.5), 9.0),
        StraightLineTrajectory((0.4, 0.2, 0.3), (0.1, -1.3, 0.4), (0.2, 0.45, 0.1), (-0.4, 0.2, 2.5), 3.0),
        StraightLineTrajectory((0.4, 0.2, 0.3), (3.0, 0.2, -2.9), (0.5, 0.1, 0.25), (-3.0, -0.3, 3.0), 2.0,
                               "linear"),
    ]


@pytest.mark.parametrize("traj", _trajectories(), ids=lambda t: type(t).__name__)
def test_derivatives_match_central_finite_differences(traj: Trajectory) -> None:
    h = 1e-5
    rng = np.random.default_rng(SEED)
    t = rng.uniform(2 * h, traj.duration_s - 2 * h, 25)
    mid, plus, minus = traj.sample_many(t), traj.sample_many(t + h), traj.sample_many(t - h)
    np.testing.assert_allclose((plus.position - minus.position) / (2 * h), mid.velocity, atol=1e-9)
    np.testing.assert_allclose((plus.velocity - minus.velocity) / (2 * h), mid.acceleration, atol=1e-8)
    np.testing.assert_allclose(
        (plus.position - 2 * mid.position + minus.position) / h**2, mid.acceleration, atol=2e-5
    )
    dR = (plus.rotation - minus.rotation) / (2 * h)
    R = mid.rotation
    Rt = np.swapaxes(R, 1, 2)
    omega_body = vee(Rt @ dR)
    np.testing.assert_allclose(omega_body, np.einsum("nji,nj->ni", R, mid.angular_velocity), atol=1e-9)
    np.testing.assert_allclose(vee(dR @ Rt), mid.angular_velocity, atol=1e-9)
    np.testing.assert_allclose(
        (plus.angular_velocity - minus.angular_velocity) / (2 * h), mid.angular_acceleration, atol=1e-8
    )
    # Rotations stay orthonormal.
    np.testing.assert_allclose(Rt @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-14)


@pytest.mark.parametrize("traj", _trajectories(), ids=lambda t: type(t).__name__)
def test_vectorized_sampling_equals_scalar_sampling(traj: Trajectory) -> None:
    times = sample_times(traj.duration_s, traj.duration_s / 7.3)
    many = traj.sample_many(times)
    assert len(many) == times.size and many.poses.shape == (times.size, 4, 4)
    for k in (0, 3, times.size - 1):
        one = traj.sample(float(times[k]))
        assert isinstance(one, CartesianSample)
        for name in ("position", "velocity", "acceleration", "rotation", "angular_velocity", "angular_acceleration"):
            np.testing.assert_array_equal(getattr(one, name), getattr(many, name)[k])
        np.testing.assert_array_equal(one.pose, many.poses[k])
        np.testing.assert_array_equal(one.twist, np.r_[one.velocity, one.angular_velocity])


def test_paper_trajectory_1_is_eq_46() -> None:
    traj = paper_trajectory_1(duration_s=6.0)
    t = sample_times(6.0, 0.001)
    assert t.size == 6001 and t[-1] == pytest.approx(6.0)
    s = traj.sample_many(t)
    np.testing.assert_allclose(s.position[:, 0], 0.37 + 0.05 * t, atol=1e-15)
    np.testing.assert_allclose(s.position[:, 1], 0.37 - 0.05 * t, atol=1e-15)
    np.testing.assert_array_equal(s.position[:, 2], 0.0)
    np.testing.assert_array_equal(s.rotation, np.broadcast_to(np.eye(3), (t.size, 3, 3)))
    np.testing.assert_array_equal(s.velocity, np.tile([0.05, -0.05, 0.0], (t.size, 1)))
    np.testing.assert_array_equal(s.acceleration, 0.0)
    assert paper_trajectory_1().duration_s == 5.0


def test_paper_trajectory_2_is_eq_47() -> None:
    printed = paper_trajectory_2(radius_m=1.0, duration_s=10.0)
    t = np.array([0.0, 0.37, 1.0, 2.5, 4.2, 9.999])
    s = printed.sample_many(t)
    np.testing.assert_allclose(s.position[:, 0], 0.37 + np.cos(1.26 * t), atol=1e-15)
    np.testing.assert_allclose(s.position[:, 1], 0.37 + np.sin(1.26 * t), atol=1e-15)
    np.testing.assert_allclose(s.position[:, 2], 0.05 * t, atol=1e-15)
    expected_R = rpy_to_matrix([0.01, -1.0, -0.01])
    np.testing.assert_array_equal(s.rotation, np.broadcast_to(expected_R, (t.size, 3, 3)))
    # Default: radius 0.1 m, one revolution.
    d = paper_trajectory_2()
    assert d.radius_m == 0.1 and d.duration_s == pytest.approx(2 * math.pi / 1.26)
    ends = d.sample_many([0.0, d.duration_s])
    np.testing.assert_allclose(ends.position[1] - ends.position[0], [0.0, 0.0, 0.05 * d.duration_s], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(d.sample(1.0).velocity[:2]), 0.1 * 1.26, rtol=1e-14)


def test_circle_with_z_normal_equals_helix() -> None:
    helix = HelixTrajectory((0.3, 0.2, 0.1), 0.06, 0.8, 0.3, 0.01, (0.1, 0.2, 0.3), 5.0)
    circle = CircleTrajectory((0.3, 0.2, 0.1), (0.0, 0.0, 2.0), 0.06, 0.8, 0.3, (0.1, 0.2, 0.3), 5.0, 0.01)
    t = np.linspace(0, 5, 11)
    a, b = helix.sample_many(t), circle.sample_many(t)
    for name in ("position", "velocity", "acceleration", "rotation"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-15)


def test_circle_geometry_in_tilted_plane_and_follow_mode() -> None:
    c = np.array([0.4, 0.1, 0.3])
    traj = CircleTrajectory(tuple(c), (0.0, 1.0, 1.0), 0.05, 0.7, 1.0, (0.2, 1.2, -0.5), 9.0,
                            reference_direction=(1.0, 0.0, 0.0), orientation_mode="follow")
    n = np.array([0.0, 1.0, 1.0]) / math.sqrt(2)
    s = traj.sample_many(np.linspace(0, 9, 50))
    d = s.position - c
    np.testing.assert_allclose(d @ n, 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 0.05, rtol=1e-14)
    # At th = 0 (t = -phase / rate is outside; use the basis): u is base x here.
    u, v, nn = traj.plane_basis
    np.testing.assert_allclose(u, [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(np.cross(u, v), nn, atol=1e-15)
    # "follow": the radius vector is constant in the tool frame.
    body = np.einsum("nji,nj->ni", s.rotation, d)
    np.testing.assert_allclose(body, np.broadcast_to(body[0], body.shape), atol=1e-15)
    np.testing.assert_allclose(s.angular_velocity, np.broadcast_to(0.7 * n, (50, 3)), atol=1e-15)


def test_straight_line_endpoints_and_quintic_rest() -> None:
    T0 = np.eye(4)
    T0[:3, :3] = rpy_to_matrix([0.1, -1.3, 0.4])
    T0[:3, 3] = [0.4, 0.2, 0.3]
    T1 = np.eye(4)
    T1[:3, :3] = rpy_to_matrix([-0.4, 0.2, 2.5])
    T1[:3, 3] = [0.2, 0.45, 0.1]
    traj = StraightLineTrajectory.from_poses(T0, T1, 3.0)
    ends = traj.sample_many([0.0, 3.0])
    np.testing.assert_allclose(ends.poses[0], T0, atol=1e-14)
    np.testing.assert_allclose(ends.poses[1], T1, atol=1e-14)
    for field in ("velocity", "acceleration", "angular_velocity", "angular_acceleration"):
        np.testing.assert_allclose(getattr(ends, field), 0.0, atol=1e-15)
    mid = traj.sample(1.5)
    np.testing.assert_allclose(mid.position, (T0[:3, 3] + T1[:3, 3]) / 2, atol=1e-15)
    # Peak quintic speed is 15/8 of the mean speed, at mid-time.
    mean_speed = np.linalg.norm(T1[:3, 3] - T0[:3, 3]) / 3.0
    assert np.linalg.norm(mid.velocity) == pytest.approx(15 / 8 * mean_speed, rel=1e-12)
    linear = StraightLineTrajectory.from_poses(T0, T1, 3.0, "linear")
    np.testing.assert_allclose(np.linalg.norm(linear.sample(0.0).velocity), mean_speed, rtol=1e-12)


def test_sample_times_grid() -> None:
    np.testing.assert_allclose(sample_times(1.0, 0.25), [0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(sample_times(1.1, 0.25), [0, 0.25, 0.5, 0.75, 1.0])
    t = sample_times(2 * math.pi / 1.26, 0.001)
    assert t[-1] <= 2 * math.pi / 1.26 and t.size == 4987
    assert sample_times(0.3, 0.1).size == 4  # 0.3 / 0.1 = 2.9999999999999996
    assert sample_times(0.3, 0.1)[-1] == 0.3
    with pytest.raises(ConfigurationError, match="dt_s"):
        sample_times(1.0, 0.0)
    with pytest.raises(ConfigurationError, match="dt_s"):
        sample_times(1.0, 2.0)
    with pytest.raises(ConfigurationError, match="duration_s"):
        sample_times(float("nan"), 0.1)


def test_times_outside_the_trajectory_are_refused() -> None:
    traj = paper_trajectory_1(duration_s=2.0)
    traj.sample(2.0 + 5e-10)  # within the round-off tolerance
    for bad in (-1e-6, 2.001, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            traj.sample(bad)
    with pytest.raises(ValueError, match="1-D"):
        traj.sample_many(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="real number"):
        traj.sample("1.0")  # type: ignore[arg-type]


def test_config_builds_each_kind() -> None:
    helix_cfg = {
        "kind": "helix", "centre_m": [0.37, 0.37, 0.0], "radius_m": 0.1, "angular_rate_rad_s": 1.26,
        "phase_rad": 0.0, "axial_rate_m_s": 0.05, "rpy_rad": [0.01, -1.0, -0.01],
        "duration_s": 2 * math.pi / 1.26,
    }
    assert trajectory_from_config(helix_cfg) == paper_trajectory_2()
    assert trajectory_from_config({"kind": "paper_2"}) == paper_trajectory_2()
    assert trajectory_from_config({"kind": "paper_2", "radius_m": 0.05, "duration_s": 9.8}) == paper_trajectory_2(
        0.05, 9.8
    )
    assert trajectory_from_config({"kind": "paper_1", "duration_s": 3}) == paper_trajectory_1(3.0)
    lin = trajectory_from_config({"kind": "linear", "start_m": [0.37, 0.37, 0], "velocity_m_s": [0.05, -0.05, 0],
                                  "rpy_rad": [0, 0, 0], "duration_s": 5})
    assert isinstance(lin, LinearTrajectory) and lin == paper_trajectory_1()
    circ = trajectory_from_config({"kind": "circle", "centre_m": [0.4, 0.1, 0.3], "normal": [0, 1, 1],
                                   "radius_m": 0.05, "angular_rate_rad_s": 0.5, "phase_rad": 0.0,
                                   "rpy_rad": [0, 3.1, 0], "duration_s": 10, "orientation_mode": "follow"})
    assert isinstance(circ, CircleTrajectory) and circ.orientation_mode == "follow"
    line = trajectory_from_config({"kind": "line", "start_position_m": [0.4, 0.2, 0.3], "start_rpy_rad": [0, 0, 0],
                                   "end_position_m": [0.3, 0.2, 0.3], "end_rpy_rad": [0, 0, 1],
                                   "duration_s": 2.0, "time_scaling": "linear"})
    assert isinstance(line, StraightLineTrajectory) and line.time_scaling == "linear"


@pytest.mark.parametrize(
    ("config", "key"),
    [
        ({"kind": "spiral"}, "trajectory.kind"),
        ({"duration_s": 1.0}, "trajectory.kind"),
        ({"kind": "paper_1", "duration": 5.0}, "trajectory.duration"),
        ({"kind": "paper_1", "duration_s": 0.0}, "trajectory.duration_s"),
        ({"kind": "paper_1", "duration_s": -1.0}, "trajectory.duration_s"),
        ({"kind": "paper_1", "duration_s": 1e5}, "trajectory.duration_s"),
        ({"kind": "paper_1", "duration_s": True}, "trajectory.duration_s"),
        ({"kind": "paper_1", "duration_s": "5"}, "trajectory.duration_s"),
        ({"kind": "paper_2", "radius_m": -0.1}, "trajectory.radius_m"),
        ({"kind": "paper_2", "radius_m": float("nan")}, "trajectory.radius_m"),
        ({"kind": "paper_2", "radius_m": 5.0}, "trajectory.radius_m"),
        ({"kind": "linear", "start_m": [0, 0, 0], "velocity_m_s": [0, 0, 0], "duration_s": 1}, "trajectory.rpy_rad"),
        ({"kind": "linear", "start_m": [0, 0], "velocity_m_s": [0, 0, 0], "rpy_rad": [0, 0, 0], "duration_s": 1},
         "trajectory.start_m"),
        ({"kind": "linear", "start_m": "abc", "velocity_m_s": [0, 0, 0], "rpy_rad": [0, 0, 0], "duration_s": 1},
         "trajectory.start_m"),
        ({"kind": "linear", "start_m": [0, 0, 0], "velocity_m_s": [3, 0, 0], "rpy_rad": [0, 0, 0], "duration_s": 1},
         "trajectory.velocity_m_s"),
        ({"kind": "linear", "start_m": [0, 0, 0], "velocity_m_s": [0, 0, 0], "rpy_rad": [0, 0, 7], "duration_s": 1},
         "trajectory.rpy_rad"),
        ({"kind": "helix", "centre_m": [0, 0, 0], "radius_m": 0.1, "angular_rate_rad_s": 99.0, "phase_rad": 0,
          "axial_rate_m_s": 0, "rpy_rad": [0, 0, 0], "duration_s": 1}, "trajectory.angular_rate_rad_s"),
        ({"kind": "circle", "centre_m": [0, 0, 0], "normal": [0, 0, 0], "radius_m": 0.1, "angular_rate_rad_s": 1,
          "phase_rad": 0, "rpy_rad": [0, 0, 0], "duration_s": 1}, "trajectory.normal"),
        ({"kind": "circle", "centre_m": [0, 0, 0], "normal": [0, 0, 1], "radius_m": 0.1, "angular_rate_rad_s": 1,
          "phase_rad": 0, "rpy_rad": [0, 0, 0], "duration_s": 1, "reference_direction": [0, 0, -3]},
         "trajectory.reference_direction"),
        ({"kind": "circle", "centre_m": [0, 0, 0], "normal": [0, 0, 1], "radius_m": 0.1, "angular_rate_rad_s": 1,
          "phase_rad": 0, "rpy_rad": [0, 0, 0], "duration_s": 1, "orientation_mode": "tangent"},
         "trajectory.orientation_mode"),
        ({"kind": "line", "start_position_m": [0, 0, 0], "start_rpy_rad": [0, 0, 0], "end_position_m": [0, 0, 0],
          "end_rpy_rad": [0, 0, 0], "duration_s": 1, "time_scaling": "cubic"}, "trajectory.time_scaling"),
    ],
)
def test_bad_configs_name_the_key(config: dict, key: str) -> None:
    with pytest.raises(ConfigurationError) as info:
        trajectory_from_config(config)
    assert info.value.key == key
    assert info.value.allowed


def test_config_must_be_a_mapping_and_prefix_is_used() -> None:
    with pytest.raises(ConfigurationError, match="mapping"):
        trajectory_from_config([("kind", "paper_1")])  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError) as info:
        trajectory_from_config({"kind": "paper_2", "radius_m": 0}, prefix="experiment.reference")
    assert info.value.key == "experiment.reference.radius_m"
    assert "(0, 2]" in str(info.value)


def test_direct_construction_is_validated_and_samples_are_read_only() -> None:
    with pytest.raises(ConfigurationError, match="radius_m"):
        HelixTrajectory((0, 0, 0), 0.0, 1.0, 0.0, 0.0, (0, 0, 0), 1.0)
    with pytest.raises(ConfigurationError, match="centre_m"):
        HelixTrajectory(np.zeros((1, 3)), 0.1, 1.0, 0.0, 0.0, (0, 0, 0), 1.0)  # type: ignore[arg-type]
    s = paper_trajectory_1().sample(1.0)
    with pytest.raises(ValueError):
        s.position[0] = 1.0
    with pytest.raises(ValueError, match="rotation"):
        CartesianSample(0.0, np.zeros(3), np.zeros(3), np.zeros(3), np.eye(4), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="velocity"):
        CartesianSample(0.0, np.zeros(3), [np.nan, 0, 0], np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3))
    # Parameters are hashable values.
    assert len({paper_trajectory_2(), paper_trajectory_2()}) == 1
