"""Tests of ur5_smfc.core.fuzzy: eq. (15)/(18) strengths, numerical safety, configuration."""

from __future__ import annotations

import numpy as np
import pytest

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.fuzzy import (
    FuzzyPartition,
    default_partition,
    firing_strengths,
    fuzzy_output,
    log_spaced_sets,
    partition_from_config,
)

SEED = 1318


def _direct_eq15(e: np.ndarray, edot: np.ndarray, p: FuzzyPartition) -> np.ndarray:
    """Eq. (15) literally: product of memberships over the sum of products."""
    ce, we = np.array(p.e_centres_rad), np.array(p.e_widths_rad)
    cd, wd = np.array(p.edot_centres_rad_s), np.array(p.edot_widths_rad_s)
    out = []
    for ei, di in zip(e, edot):
        mu_e = np.exp(-0.5 * ((ei - ce) / we) ** 2)
        mu_d = np.exp(-0.5 * ((di - cd) / wd) ** 2)
        prod = np.outer(mu_e, mu_d).ravel()
        out.append(prod / prod.sum())
    return np.array(out)


def test_default_partition_is_the_documented_grid() -> None:
    p = default_partition()
    assert p.n_rules == 81
    np.testing.assert_allclose(p.e_centres_rad, [-1e-2, -1e-3, -1e-4, -1e-5, 0, 1e-5, 1e-4, 1e-3, 1e-2], rtol=1e-12)
    np.testing.assert_allclose(p.edot_centres_rad_s, 50 * np.array(p.e_centres_rad), rtol=1e-12)
    np.testing.assert_allclose(p.e_widths_rad, [4e-3, 4e-4, 4e-5, 4e-6, 5e-6, 4e-6, 4e-5, 4e-4, 4e-3], rtol=1e-12)
    assert p.rule_centres.shape == (81, 2)
    # Rule j = a * K_d + b.
    np.testing.assert_allclose(p.rule_centres[9 * 7 + 2], [1e-3, -50 * 1e-4], rtol=1e-12)


def test_strengths_equal_eq15_where_nothing_underflows() -> None:
    rng = np.random.default_rng(SEED)
    p = default_partition()
    for _ in range(20):
        e = rng.choice([-1, 1], 6) * 10 ** rng.uniform(-5.5, -2, 6)
        edot = rng.choice([-1, 1], 6) * 10 ** rng.uniform(-4, -0.5, 6)
        direct = _direct_eq15(e, edot, p)
        assert np.all(direct.sum(axis=1) > 0)  # no underflow in this range
        np.testing.assert_allclose(firing_strengths(e, edot, p), direct, rtol=1e-10, atol=1e-300)


def test_strengths_are_a_partition_of_unity_for_any_finite_input() -> None:
    rng = np.random.default_rng(SEED)
    p = default_partition()
    mags = np.concatenate([[0.0, 1e-300, 1e-30], np.logspace(-12, 300, 60)])
    for _ in range(30):
        e = rng.choice([-1, 1], 6) * rng.choice(mags, 6)
        edot = rng.choice([-1, 1], 6) * rng.choice(mags, 6)
        h = firing_strengths(e, edot, p)
        assert h.shape == (6, 81)
        assert np.all(np.isfinite(h)) and np.all(h >= 0)
        np.testing.assert_allclose(h.sum(axis=1), 1.0, rtol=1e-14)


def test_far_inputs_fall_back_to_the_nearest_rule() -> None:
    p = default_partition()
    e = np.array([1e300, -1e300, 1.0, -5.0, 1e300, 0.0])
    edot = np.array([-1e300, 1e300, 50.0, 0.0, 1e300, -1e200])
    h = firing_strengths(e, edot, p).reshape(6, 9, 9)
    # An input far outside the grid puts all of its weight on the outermost set.
    e_marginal, edot_marginal = h.sum(axis=2), h.sum(axis=1)
    for i, a in enumerate([8, 0, 8, 0, 8, None]):
        if a is not None:
            np.testing.assert_allclose(e_marginal[i], np.eye(9)[a], rtol=0, atol=1e-15)
    for i, b in enumerate([0, 8, 8, None, 8, 0]):
        if b is not None:
            np.testing.assert_allclose(edot_marginal[i], np.eye(9)[b], rtol=0, atol=1e-15)
    # An input at zero keeps a smooth spread over the sets near zero.
    g = np.exp(-0.5 / 0.4**2)  # membership of every non-zero set at zero input
    np.testing.assert_allclose(edot_marginal[3], np.where(np.arange(9) == 4, 1.0, g) / (1 + 8 * g), rtol=1e-12)
    assert e_marginal[5, 4] == e_marginal[5].max()


def test_rule_at_its_centre_dominates_and_symmetry() -> None:
    p = default_partition()
    rc = p.rule_centres
    for j in (0, 17, 40, 57, 80):
        h = firing_strengths(rc[j : j + 1, 0], rc[j : j + 1, 1], p)
        assert np.argmax(h[0]) == j
    rng = np.random.default_rng(SEED)
    e = rng.normal(scale=1e-3, size=6)
    d = rng.normal(scale=5e-2, size=6)
    # Mirroring the inputs mirrors the (symmetric) grid: rule j <-> M - 1 - j.
    np.testing.assert_allclose(firing_strengths(-e, -d, p), firing_strengths(e, d, p)[:, ::-1], rtol=1e-12, atol=1e-300)


def test_rows_are_independent_per_joint() -> None:
    rng = np.random.default_rng(SEED)
    p = default_partition()
    e = rng.normal(scale=1e-3, size=6)
    d = rng.normal(scale=5e-2, size=6)
    h = firing_strengths(e, d, p)
    for i in range(6):
        np.testing.assert_array_equal(firing_strengths(e[i : i + 1], d[i : i + 1], p)[0], h[i])


def test_fuzzy_output() -> None:
    p = default_partition()
    h = firing_strengths(np.full(6, 3e-4), np.full(6, -1e-2), p)
    np.testing.assert_allclose(fuzzy_output(h, np.full((6, 81), 0.7)), 0.7, rtol=1e-14)
    c = np.arange(6 * 81, dtype=float).reshape(6, 81)
    np.testing.assert_allclose(fuzzy_output(h, c), (h * c).sum(axis=1))
    with pytest.raises(ValueError, match="equal shape"):
        fuzzy_output(h, np.ones((6, 80)))


@pytest.mark.parametrize(
    ("e", "edot"),
    [
        (np.zeros(6), np.zeros(5)),
        (np.zeros((6, 1)), np.zeros((6, 1))),
        (np.array([0, 0, np.nan, 0, 0, 0]), np.zeros(6)),
        (np.zeros(6), np.array([0, 0, 0, 0, 0, np.inf])),
    ],
)
def test_bad_inputs_raise(e: np.ndarray, edot: np.ndarray) -> None:
    with pytest.raises(ValueError):
        firing_strengths(e, edot, default_partition())


def test_unvalidated_path_gives_the_same_strengths() -> None:
    rng = np.random.default_rng(SEED)
    e, d = rng.normal(scale=1e-3, size=6), rng.normal(scale=5e-2, size=6)
    p = default_partition()
    np.testing.assert_array_equal(firing_strengths(e, d, p, validate=False), firing_strengths(e, d, p))


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"e_centres_rad": (0.0, 0.0)}, "e_centres_rad"),
        ({"e_centres_rad": (1.0, -1.0)}, "e_centres_rad"),
        ({"e_widths_rad": (1.0, 0.0)}, "e_widths_rad"),
        ({"e_widths_rad": (1.0, 1.0, 1.0)}, "e_widths_rad"),
        ({"edot_widths_rad_s": (np.nan, 1.0)}, "edot_widths_rad_s"),
        ({"edot_centres_rad_s": ()}, "edot_centres_rad_s"),
        ({"edot_centres_rad_s": tuple(range(26))}, "edot_centres_rad_s"),
        ({"edot_centres_rad_s": (True, 2.0)}, "edot_centres_rad_s"),
        ({"edot_centres_rad_s": "ab"}, "edot_centres_rad_s"),
    ],
)
def test_partition_validation_names_the_field(kwargs: dict, key: str) -> None:
    base = {"e_centres_rad": (-1.0, 1.0), "e_widths_rad": (1.0, 1.0),
            "edot_centres_rad_s": (-1.0, 1.0), "edot_widths_rad_s": (1.0, 1.0)}
    base.update(kwargs)
    with pytest.raises(ConfigurationError) as info:
        FuzzyPartition(**base)
    assert info.value.key == key


def test_log_spaced_sets_and_validation() -> None:
    c, w = log_spaced_sets(1e-3, 1e-1, 3, width_ratio=0.5, zero_width_ratio=0.25)
    np.testing.assert_allclose(c, [-0.1, -0.01, -0.001, 0, 0.001, 0.01, 0.1], rtol=1e-12)
    np.testing.assert_allclose(w, [0.05, 0.005, 0.0005, 0.00025, 0.0005, 0.005, 0.05], rtol=1e-12)
    c1, w1 = log_spaced_sets(0.2, 0.2, 1)
    assert c1 == (-0.2, 0.0, 0.2) and w1 == pytest.approx((0.08, 0.1, 0.08))
    for args, key in (((1e-3, 1e-4, 3), "largest"), ((0.0, 1.0, 3), "smallest"), ((1e-3, 1.0, 0), "sets_per_side"),
                      ((1e-3, 1.0, 2.0), "sets_per_side"), ((1e-3, 1.0, 13), "sets_per_side")):
        with pytest.raises(ConfigurationError) as info:
            log_spaced_sets(*args)
        assert info.value.key == key


def test_partition_from_config() -> None:
    assert partition_from_config(None) == default_partition()
    assert partition_from_config({}) == default_partition()
    assert partition_from_config({"kind": "log_spaced"}) == default_partition()
    assert partition_from_config({"kind": "log_spaced"}, lambda_=20.0) == default_partition(20.0)
    small = partition_from_config({"kind": "log_spaced", "sets_per_side": 2, "e_smallest_rad": 1e-4})
    assert small.n_rules == 25 and small.e_centres_rad[3] == pytest.approx(1e-4)
    explicit = partition_from_config({"kind": "explicit", "e_centres_rad": [-1, 0, 1], "e_widths_rad": [1, 1, 1],
                                      "edot_centres_rad_s": [0], "edot_widths_rad_s": [2]})
    assert explicit.n_rules == 3


@pytest.mark.parametrize(
    ("config", "key"),
    [
        ([1, 2], "controller.fuzzy"),
        ({"kind": "grid"}, "controller.fuzzy.kind"),
        ({"kind": "log_spaced", "sets": 3}, "controller.fuzzy.sets"),
        ({"kind": "log_spaced", "e_largest_rad": -1.0}, "controller.fuzzy.e_largest_rad"),
        ({"kind": "log_spaced", "edot_smallest_rad_s": 0.0}, "controller.fuzzy.edot_smallest_rad_s"),
        ({"kind": "log_spaced", "width_ratio": -0.1}, "controller.fuzzy.width_ratio"),
        ({"kind": "explicit", "e_centres_rad": [0], "e_widths_rad": [1], "edot_centres_rad_s": [0]},
         "controller.fuzzy.edot_widths_rad_s"),
        ({"kind": "explicit", "e_centres_rad": [0, 1], "e_widths_rad": [1], "edot_centres_rad_s": [0],
          "edot_widths_rad_s": [1]}, "controller.fuzzy.e_widths_rad"),
    ],
)
def test_partition_config_errors_name_the_key(config, key: str) -> None:
    with pytest.raises(ConfigurationError) as info:
        partition_from_config(config, prefix="controller.fuzzy")
    assert info.value.key == key
