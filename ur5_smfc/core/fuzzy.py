"""Fuzzy systems of the sliding mode fuzzy controller (eq. 13 to 18).

For each joint i there are two zero-order Takagi-Sugeno systems over the inputs
``(e_i, edot_i)`` (eq. 19: ``e = q_d - q`` [rad], ``edot`` [rad/s]) with M rules each:

- eq. (13), (14): rule j: IF e_i is A_1ij AND edot_i is B_1ij THEN tau = psi_ij sgn(s_i);
  output ``tau_f1,i = sum_j h_ij psi_ij sgn(s_i)``;
- eq. (16), (17): rule j: IF e_i is A_2ij AND edot_i is B_2ij THEN tau = theta_ij s_i
  (the paper names the consequent beta_ij in eq. 16, 17 and theta_i from eq. 28 on);
  output ``tau_f2,i = sum_j w_ij theta_ij s_i``;
- eq. (15), (18): normalized firing strengths (product t-norm)
  ``h_ij = mu_ij(e) mu_ij(edot) / sum_j mu_ij(e) mu_ij(edot)`` and the same for ``w_ij``
  with the memberships pi_ij.

Rule base (the paper does not give it; this is the project's choice). The rules form the
full grid of one membership function per input: with K_e sets on e and K_d sets on edot,
M = K_e K_d, and rule ``j = a K_d + b`` combines set ``a`` of e with set ``b`` of edot.
Every membership is a Gaussian ``exp(-((x - c) / sigma)^2 / 2)``.

Default partition (:func:`default_partition`), for both fuzzy systems of every joint:

- the tracking errors of this arm span three to four decades (about 1e-5 rad in sliding
  mode up to 1e-2 rad in transients), so a uniform grid would put every small error into
  one set. The centres are therefore **log-spaced and symmetric**: zero and +-1e-5, +-1e-4,
  +-1e-3, +-1e-2 rad on e (9 sets: zero, then small to large on each side), and the same
  pattern scaled by lambda = 50 1/s on edot, 0 and +-5e-4 ... +-5e-1 rad/s (on the sliding
  surface s = edot + lambda e = 0, edot = -lambda e), so 81 rules per fuzzy system;
- widths proportional to the centre, ``sigma = 0.4 |c|``, and ``sigma = 0.5 c_1`` for the
  zero set (``c_1`` the smallest non-zero centre). Neighbours one decade apart then cross
  at 1.8 times the smaller centre (e.g. the 1e-4 and 1e-3 rad sets at 1.8e-4 rad), where
  both memberships are about 0.12 before normalization, so the normalized strengths pass
  smoothly from one rule to the next and every input has one or two dominant sets. A
  width proportional to the centre gives every non-zero set the same membership
  exp(-1 / (2 * 0.4^2)) = 0.044 at an input of exactly zero: there the zero set carries
  about three quarters of the weight. A larger ratio makes the sets broader and less
  local (0.6 would give the zero set only a third), a smaller one sharpens the transitions.

Numerics: the strengths are computed in log space (per input, a softmax of the log
memberships; on a full grid the normalization of eq. 15 factorizes), so they are finite,
non-negative and sum to one for every finite input. When every Gaussian underflows (inputs
far outside the grid), the rule with the largest log membership, i.e. the nearest centre
in the width-scaled distance, gets the whole weight, which is the limit of eq. (15) there; inputs are first clipped to 1000 grid spans beyond
the outermost centres, which changes nothing but keeps the squares finite.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ur5_smfc.core.errors import ConfigurationError

__all__ = [
    "FuzzyPartition",
    "log_spaced_sets",
    "default_partition",
    "firing_strengths",
    "fuzzy_output",
    "partition_from_config",
    "MAX_SETS_PER_INPUT",
    "DEFAULT_WIDTH_RATIO",
]

#: Upper bound on the number of membership functions per input (M <= 625 rules).
MAX_SETS_PER_INPUT = 25

#: Default ratio sigma / |centre| of the non-zero membership functions.
DEFAULT_WIDTH_RATIO = 0.4

_CLIP_SPANS = 1e3


def _float_tuple(key: str, value: Any, *, positive: bool, increasing: bool) -> tuple[float, ...]:
    allowed = f"a list of 1 to {MAX_SETS_PER_INPUT} finite numbers"
    if positive:
        allowed += ", each > 0"
    if increasing:
        allowed += ", strictly increasing"
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ConfigurationError(key, value, allowed)
    if isinstance(value, np.ndarray) and value.ndim != 1:
        raise ConfigurationError(key, value, allowed)
    items = list(value)
    if not 1 <= len(items) <= MAX_SETS_PER_INPUT or any(
        isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) for v in items
    ):
        raise ConfigurationError(key, value, allowed)
    out = tuple(float(v) for v in items)
    if not all(math.isfinite(v) for v in out):
        raise ConfigurationError(key, value, allowed)
    if positive and any(v <= 0.0 for v in out):
        raise ConfigurationError(key, value, allowed)
    if increasing and any(b <= a for a, b in zip(out, out[1:])):
        raise ConfigurationError(key, value, allowed)
    return out


@dataclass(frozen=True)
class FuzzyPartition:
    """Gaussian membership functions on e and edot; the rules are their full grid.

    Shared by the joints that use it (vectorized evaluation over joints in
    :func:`firing_strengths`).

    Attributes:
        e_centres_rad: (K_e,) strictly increasing centres on e [rad].
        e_widths_rad: (K_e,) standard deviations sigma > 0 [rad].
        edot_centres_rad_s: (K_d,) strictly increasing centres on edot [rad/s].
        edot_widths_rad_s: (K_d,) sigma > 0 [rad/s].
    """

    e_centres_rad: tuple[float, ...]
    e_widths_rad: tuple[float, ...]
    edot_centres_rad_s: tuple[float, ...]
    edot_widths_rad_s: tuple[float, ...]

    def __post_init__(self) -> None:
        """Validate (ConfigurationError naming the field) and store tuples of floats."""
        for name, positive, increasing in (
            ("e_centres_rad", False, True),
            ("e_widths_rad", True, False),
            ("edot_centres_rad_s", False, True),
            ("edot_widths_rad_s", True, False),
        ):
            object.__setattr__(
                self, name, _float_tuple(name, getattr(self, name), positive=positive, increasing=increasing)
            )
        if len(self.e_widths_rad) != len(self.e_centres_rad):
            raise ConfigurationError(
                "e_widths_rad", self.e_widths_rad, f"{len(self.e_centres_rad)} widths, one per e centre"
            )
        if len(self.edot_widths_rad_s) != len(self.edot_centres_rad_s):
            raise ConfigurationError(
                "edot_widths_rad_s",
                self.edot_widths_rad_s,
                f"{len(self.edot_centres_rad_s)} widths, one per edot centre",
            )

    @property
    def n_rules(self) -> int:
        """Number of rules M = K_e K_d."""
        return len(self.e_centres_rad) * len(self.edot_centres_rad_s)

    @cached_property
    def rule_centres(self) -> np.ndarray:
        """(M, 2) centre (e [rad], edot [rad/s]) of each rule, rule j = a K_d + b."""
        ce, cd = np.meshgrid(self.e_centres_rad, self.edot_centres_rad_s, indexing="ij")
        return np.column_stack([ce.ravel(), cd.ravel()])

    @cached_property
    def _arrays(self) -> tuple[np.ndarray, ...]:
        """Centres, inverse widths and clip bounds as arrays (computed once)."""
        out = []
        for c, w in ((self.e_centres_rad, self.e_widths_rad), (self.edot_centres_rad_s, self.edot_widths_rad_s)):
            ca, wa = np.asarray(c), np.asarray(w)
            margin = _CLIP_SPANS * (ca[-1] - ca[0] + wa.max())
            out += [ca, 1.0 / wa, ca[0] - margin, ca[-1] + margin]
        return tuple(out)


def log_spaced_sets(
    smallest: float, largest: float, sets_per_side: int, width_ratio: float = DEFAULT_WIDTH_RATIO,
    zero_width_ratio: float = 0.5,
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Symmetric, log-spaced Gaussian sets: centres 0 and +-c_k, c_k from smallest to largest.

    Args:
        smallest: smallest non-zero centre c_1 (> 0), in the input's unit.
        largest: largest centre (>= smallest; equal only with ``sets_per_side = 1``).
        sets_per_side: number of non-zero centres on each side (>= 1).
        width_ratio: sigma_k = width_ratio |c_k| for the non-zero sets (> 0).
        zero_width_ratio: sigma_0 = zero_width_ratio c_1 for the zero set (> 0).

    Returns:
        (centres, widths), each of length 2 sets_per_side + 1, centres increasing, each
        rounded to 12 significant digits.
    """
    if isinstance(sets_per_side, bool) or not isinstance(sets_per_side, (int, np.integer)) or not (
        1 <= sets_per_side <= (MAX_SETS_PER_INPUT - 1) // 2
    ):
        raise ConfigurationError("sets_per_side", sets_per_side, f"an integer in [1, {(MAX_SETS_PER_INPUT - 1) // 2}]")
    for key, val in (("smallest", smallest), ("width_ratio", width_ratio), ("zero_width_ratio", zero_width_ratio)):
        if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)) or not (
            math.isfinite(val) and val > 0
        ):
            raise ConfigurationError(key, val, "a finite number > 0")
    if isinstance(largest, bool) or not isinstance(largest, (int, float, np.floating, np.integer)) or not (
        math.isfinite(largest) and largest >= smallest and (largest > smallest or sets_per_side == 1)
    ):
        raise ConfigurationError("largest", largest, f"a finite number > smallest = {smallest!r}")
    if sets_per_side == 1:
        pos = np.array([float(smallest)])
    else:
        pos = float(smallest) * (float(largest) / float(smallest)) ** (np.arange(sets_per_side) / (sets_per_side - 1))
    centres = np.concatenate([-pos[::-1], [0.0], pos])
    widths = np.concatenate([width_ratio * pos[::-1], [zero_width_ratio * float(smallest)], width_ratio * pos])
    return tuple(_decimal(c) for c in centres), tuple(_decimal(w) for w in widths)


def _decimal(x: float) -> float:
    """``x`` rounded to 12 significant digits: the powers and products above leave round-off
    in the last bits (1e-5 * 1000^(1/3) = 9.999999999999999e-05); rounding makes the default
    sets the short decimals (1e-4, 4e-5) that a parameter file writes out, so a partition
    written out in a YAML file is exactly the default one."""
    return float(f"{float(x):.12g}")


def default_partition(lambda_: float = 50.0) -> FuzzyPartition:
    """The project's default partition (module docstring): 9 x 9 = 81 rules.

    e: 0, +-1e-5, +-1e-4, +-1e-3, +-1e-2 rad; edot: the same centres times ``lambda_``
    [1/s] (default 50, Table 2); sigma = 0.4 |c|, zero set sigma = 0.5 c_1.
    """
    if isinstance(lambda_, bool) or not isinstance(lambda_, (int, float)) or not (
        math.isfinite(lambda_) and lambda_ > 0
    ):
        raise ConfigurationError("lambda", lambda_, "a finite number > 0")
    ce, we = log_spaced_sets(1e-5, 1e-2, 4, DEFAULT_WIDTH_RATIO)
    cd, wd = log_spaced_sets(1e-5 * lambda_, 1e-2 * lambda_, 4, DEFAULT_WIDTH_RATIO)
    return FuzzyPartition(ce, we, cd, wd)


def firing_strengths(e: ArrayLike, edot: ArrayLike, partition: FuzzyPartition, *, validate: bool = True) -> np.ndarray:
    """Normalized firing strengths (eq. 15 / eq. 18) of every rule for every joint.

    Args:
        e: (n,) tracking errors ``q_d - q`` [rad] (n = 6 for the UR5).
        edot: (n,) error rates [rad/s].
        partition: the membership functions.
        validate: check shapes and finiteness (callers that already did, such as the
            controller at 1 kHz, pass False; non-finite input then gives NaN rows).

    Returns:
        (n, M) strengths, each row non-negative and summing to 1 (to round-off).

    Raises:
        ValueError: e and edot not 1-D of equal length, or not finite.
    """
    ea = np.asarray(e, dtype=float)
    da = np.asarray(edot, dtype=float)
    if validate:
        if ea.ndim != 1 or da.shape != ea.shape:
            raise ValueError(f"e and edot must be 1-D arrays of equal length, got shapes {ea.shape} and {da.shape}")
        if not (np.isfinite(ea).all() and np.isfinite(da).all()):
            raise ValueError(f"e and edot must be finite, got e={ea!r}, edot={da!r}")
    ce, inv_we, lo_e, hi_e, cd, inv_wd, lo_d, hi_d = partition._arrays
    ze = (np.minimum(np.maximum(ea, lo_e), hi_e)[:, None] - ce) * inv_we
    zd = (np.minimum(np.maximum(da, lo_d), hi_d)[:, None] - cd) * inv_wd
    # On a full grid the denominator of eq. (15) factorizes,
    # sum_ab mu_a(e) mu_b(edot) = (sum_a mu_a(e)) (sum_b mu_b(edot)), so each input is
    # normalized on its own (a softmax of its log memberships) and the strengths are the
    # outer product of the two.
    log_e = -0.5 * (ze * ze)
    log_d = -0.5 * (zd * zd)
    pe = np.exp(log_e - log_e.max(axis=1, keepdims=True))
    pd = np.exp(log_d - log_d.max(axis=1, keepdims=True))
    pe /= pe.sum(axis=1, keepdims=True)
    pd /= pd.sum(axis=1, keepdims=True)
    weights = (pe[:, :, None] * pd[:, None, :]).reshape(ea.shape[0], -1)
    return weights


def fuzzy_output(strengths: ArrayLike, consequents: ArrayLike) -> np.ndarray:
    """Defuzzified output ``sum_j h_ij c_ij`` per joint (the sums of eq. 14 and 17).

    Args:
        strengths: (n, M) normalized firing strengths.
        consequents: (n, M) rule consequents (psi_i or theta_i).

    Returns:
        (n,).
    """
    h = np.asarray(strengths, dtype=float)
    c = np.asarray(consequents, dtype=float)
    if h.ndim != 2 or c.shape != h.shape:
        raise ValueError(f"strengths and consequents must be (n, M) of equal shape, got {h.shape} and {c.shape}")
    return np.einsum("ij,ij->i", h, c)


_LOG_KEYS = {
    "kind",
    "e_smallest_rad",
    "e_largest_rad",
    "edot_smallest_rad_s",
    "edot_largest_rad_s",
    "sets_per_side",
    "width_ratio",
    "zero_width_ratio",
}
_EXPLICIT_KEYS = {"kind", "e_centres_rad", "e_widths_rad", "edot_centres_rad_s", "edot_widths_rad_s"}


def partition_from_config(
    config: Mapping[str, Any] | None, prefix: str = "fuzzy", lambda_: float = 50.0
) -> FuzzyPartition:
    """Build a :class:`FuzzyPartition` from a configuration mapping.

    Formats::

        None or {}                                   -> default_partition(lambda_)
        {"kind": "log_spaced", "e_smallest_rad": 1e-5, "e_largest_rad": 1e-2,
         "edot_smallest_rad_s": 5e-4, "edot_largest_rad_s": 0.5, "sets_per_side": 4,
         "width_ratio": 0.4, "zero_width_ratio": 0.5}  (every key but kind optional,
                                                        defaults as shown)
        {"kind": "explicit", "e_centres_rad": [...], "e_widths_rad": [...],
         "edot_centres_rad_s": [...], "edot_widths_rad_s": [...]}

    Raises:
        ConfigurationError: unknown kind or key, missing key, bad value; key ``prefix.<name>``.
    """
    if config is None or (isinstance(config, Mapping) and len(config) == 0):
        return default_partition(lambda_)
    if not isinstance(config, Mapping):
        raise ConfigurationError(prefix, config, "a mapping with a 'kind' key (log_spaced or explicit)")
    kind = config.get("kind")
    if kind not in ("log_spaced", "explicit"):
        raise ConfigurationError(f"{prefix}.kind", kind, "'log_spaced' or 'explicit'")
    accepted = _LOG_KEYS if kind == "log_spaced" else _EXPLICIT_KEYS
    for key in config:
        if key not in accepted:
            raise ConfigurationError(
                f"{prefix}.{key}",
                config[key],
                f"no such key for kind {kind!r}; accepted: {', '.join(sorted(accepted))}",
            )
    try:
        if kind == "explicit":
            for key in sorted(_EXPLICIT_KEYS - {"kind"}):
                if key not in config:
                    raise ConfigurationError(key, None, "a value (required for kind 'explicit')")
            return FuzzyPartition(
                config["e_centres_rad"],
                config["e_widths_rad"],
                config["edot_centres_rad_s"],
                config["edot_widths_rad_s"],
            )
        n = config.get("sets_per_side", 4)
        wr = config.get("width_ratio", DEFAULT_WIDTH_RATIO)
        zr = config.get("zero_width_ratio", 0.5)
        sets = []
        for name, lo_default, hi_default in (
            ("e", 1e-5, 1e-2),
            ("edot", 1e-5 * lambda_, 1e-2 * lambda_),
        ):
            unit = "rad" if name == "e" else "rad_s"
            lo_key, hi_key = f"{name}_smallest_{unit}", f"{name}_largest_{unit}"
            try:
                sets.append(log_spaced_sets(config.get(lo_key, lo_default), config.get(hi_key, hi_default), n, wr, zr))
            except ConfigurationError as err:
                key = {"smallest": lo_key, "largest": hi_key}.get(err.key, err.key)
                raise ConfigurationError(key, err.value, err.allowed) from err
        (ce, we), (cd, wd) = sets
        return FuzzyPartition(ce, we, cd, wd)
    except ConfigurationError as err:
        raise ConfigurationError(f"{prefix}.{err.key}", err.value, err.allowed) from err
