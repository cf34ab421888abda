"""Table 3 of the paper, reproduced: per law and trajectory, E_p and E_o over uncertainty seeds.

Plain data in, plain data out (no simulation here; ``scripts/reproduce_table3.py`` runs the
simulations and hands the per-seed records to :func:`build_table3`):

- :func:`seed_record`: the figures of one run (one law, one trajectory, one uncertainty
  seed) from its tracking metrics and torque arrays;
- :func:`statistics`: mean, sample standard deviation (ddof = 1), min and max over seeds;
- :func:`build_table3`: the JSON-ready table (``table3.json``) with the paper's values
  beside ours and the checks the reproduction must pass;
- :func:`table3_markdown`: the same as Markdown (``table3.md``).

The paper's Table 3 (trajectory 2 only; its PD and SMC rows are the controllers of its
reference [39], not ours): PD 0.0104 m / 0.0049, SMC 0.0068 m / 0.0035, SMFC 8.255e-5 m /
2.086e-4. E_o (eq. 49) is dimensionless, about half the error angle, although the paper
prints "rad" (see :mod:`ur5_smfc.core.metrics`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import PurePosixPath
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "SCHEMA",
    "PAPER_TABLE3",
    "LAW_ORDER",
    "seed_record",
    "statistics",
    "build_table3",
    "table3_markdown",
]

SCHEMA = "ur5_smfc.table3/1"
"""Value of the ``schema`` key of :func:`build_table3`'s dictionary."""

#: The paper's Table 3 (trajectory 2): law -> E_p [m], E_o [-].
PAPER_TABLE3: Mapping[str, Mapping[str, float]] = {
    "pd": {"E_p_m": 0.0104, "E_o": 0.0049},
    "smc": {"E_p_m": 0.0068, "E_o": 0.0035},
    "smfc": {"E_p_m": 8.255e-5, "E_o": 2.086e-4},
}

#: Rows in the paper's order.
LAW_ORDER: tuple[str, ...] = ("pd", "smc", "smfc")

_LAW_NAMES = {"pd": "PD + gravity compensation", "smc": "SMC (boundary layer)", "smfc": "SMFC (proposed)"}
_PEAK_TOLERANCE = 1e-12


def _floats(x: ArrayLike) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=float).ravel()]


def seed_record(
    seed: int,
    tracking: Mapping[str, Any],
    tau_applied_nm: ArrayLike,
    tau_command_nm: ArrayLike,
    torque_limits_nm: ArrayLike,
    ik_converged: ArrayLike,
    wall_time_s: float,
) -> dict[str, Any]:
    """The figures of one run, JSON-ready.

    Args:
        seed: uncertainty seed of the run.
        tracking: :meth:`ur5_smfc.core.metrics.TrackingMetrics.to_dict` of the run.
        tau_applied_nm: (N, 6) torques the plant applied (saturated) [N m].
        tau_command_nm: (N, 6) torques the law commanded [N m].
        torque_limits_nm: (6,) limits [N m].
        ik_converged: (N,) whether the IK converged at each step.
        wall_time_s: wall time of the simulation loop [s].

    Returns:
        ``seed``, ``steps``, ``E_p_m``, ``E_o``, ``position_error_max_m``,
        ``rotation_angle_mean_rad``, ``rotation_angle_max_rad``, ``joint_error_rms_rad``,
        ``saturation_fraction`` (per joint) and ``saturation_fraction_any`` (of the applied
        torques at their limit), ``clipped_steps`` (steps with a command beyond a limit),
        ``peak_torque_fraction`` (max |applied| / limit per joint),
        ``command_peak_fraction`` (max |commanded| / limit), ``ik_failures``, ``wall_time_s``.
    """
    tau = np.asarray(tau_applied_nm, dtype=float)
    cmd = np.asarray(tau_command_nm, dtype=float)
    lim = np.asarray(torque_limits_nm, dtype=float)
    if tau.ndim != 2 or cmd.shape != tau.shape or lim.shape != (tau.shape[1],) or np.any(lim <= 0):
        raise ValueError(f"torques must be (N, n) with (n,) positive limits, got {tau.shape}, {cmd.shape}, {lim.shape}")
    return {
        "seed": int(seed),
        "steps": int(tau.shape[0]),
        "E_p_m": float(tracking["position_error_m"]),
        "E_o": float(tracking["orientation_error"]),
        "position_error_max_m": float(tracking["position_error_max_m"]),
        "rotation_angle_mean_rad": float(tracking["rotation_angle_mean_rad"]),
        "rotation_angle_max_rad": float(tracking["rotation_angle_max_rad"]),
        "joint_error_rms_rad": _floats(tracking["joint_error_rms_rad"]),
        "saturation_fraction": _floats(tracking["saturation_fraction"]),
        "saturation_fraction_any": float(tracking["saturation_fraction_any"]),
        "clipped_steps": int(np.any(np.abs(cmd) > lim, axis=1).sum()),
        "peak_torque_fraction": _floats(np.max(np.abs(tau), axis=0) / lim),
        "command_peak_fraction": _floats(np.max(np.abs(cmd), axis=0) / lim),
        "ik_failures": int(np.size(ik_converged) - np.count_nonzero(ik_converged)),
        "wall_time_s": float(wall_time_s),
    }


def statistics(values: Sequence[float]) -> dict[str, Any]:
    """``mean``, ``std`` (sample, ddof = 1; None for one value), ``min``, ``max``, ``n``."""
    a = np.asarray(values, dtype=float)
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"statistics needs a non-empty list of finite numbers, got {values!r}")
    return {
        "mean": float(a.mean()),
        "std": float(a.std(ddof=1)) if a.size > 1 else None,
        "min": float(a.min()),
        "max": float(a.max()),
        "n": int(a.size),
    }


def _law_entry(records: Sequence[Mapping[str, Any]], paper: Mapping[str, float] | None) -> dict[str, Any]:
    if not records:
        raise ValueError("a law needs at least one seed record")
    seeds = [int(r["seed"]) for r in records]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"duplicate seeds {seeds}")
    recs = sorted(records, key=lambda r: int(r["seed"]))
    return {
        "n_seeds": len(recs),
        "seeds": sorted(seeds),
        "E_p_m": statistics([r["E_p_m"] for r in recs]),
        "E_o": statistics([r["E_o"] for r in recs]),
        "position_error_max_m": statistics([r["position_error_max_m"] for r in recs]),
        "saturation_fraction_any": statistics([r["saturation_fraction_any"] for r in recs]),
        "clipped_steps_max": max(int(r["clipped_steps"]) for r in recs),
        "peak_torque_fraction_max": [float(v) for v in np.max([r["peak_torque_fraction"] for r in recs], axis=0)],
        "ik_failures": sum(int(r["ik_failures"]) for r in recs),
        "wall_time_s": statistics([r["wall_time_s"] for r in recs]),
        "paper": None if paper is None else dict(paper),
        "per_seed": [dict(r) for r in recs],
    }


def _check(passed: bool, detail: str) -> dict[str, Any]:
    return {"passed": bool(passed), "detail": detail}


def _checks(trajectories: Mapping[str, Mapping[str, Any]], paper_trajectory: str) -> dict[str, Any]:
    checks: dict[str, Any] = {}
    t2 = trajectories.get(paper_trajectory, {}).get("laws", {})
    if "smfc" in t2:
        for key, name in (("E_p_m", "E_p"), ("E_o", "E_o")):
            ours, paper = t2["smfc"][key]["mean"], PAPER_TABLE3["smfc"][key]
            checks[f"smfc_{name}_at_most_paper"] = _check(
                ours <= paper, f"{paper_trajectory}: SMFC mean {name} {ours:.4g} vs the paper's {paper:.4g}"
            )
    for tname, tr in trajectories.items():
        laws = tr["laws"]
        if "smfc" not in laws:
            continue
        for other in ("smc", "pd"):
            if other not in laws:
                continue
            for key, name in (("E_p_m", "E_p"), ("E_o", "E_o")):
                ours = {r["seed"]: r[key] for r in laws["smfc"]["per_seed"]}
                theirs = {r["seed"]: r[key] for r in laws[other]["per_seed"]}
                common = sorted(set(ours) & set(theirs))
                wins = sum(ours[s] < theirs[s] for s in common)
                mean_ok = laws["smfc"][key]["mean"] < laws[other][key]["mean"]
                checks[f"{tname}_smfc_beats_{other}_{name}"] = _check(
                    mean_ok and wins == len(common) and len(common) > 0,
                    f"mean {laws['smfc'][key]['mean']:.4g} vs {laws[other][key]['mean']:.4g}; "
                    f"lower on {wins} of {len(common)} seeds",
                )
    peaks = [
        (tname, law, max(entry["peak_torque_fraction_max"]))
        for tname, tr in trajectories.items()
        for law, entry in tr["laws"].items()
    ]
    worst = max(peaks, key=lambda p: p[2]) if peaks else ("-", "-", 0.0)
    checks["no_applied_torque_over_limit"] = _check(
        all(p <= 1.0 + _PEAK_TOLERANCE for _, _, p in peaks),
        f"largest |applied torque| / limit {worst[2]:.3f} ({worst[0]}, {worst[1]})",
    )
    return checks


def build_table3(
    results: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]],
    trajectories: Mapping[str, Mapping[str, Any]],
    conditions: Mapping[str, Any],
    paper_trajectory: str = "trajectory_2",
) -> dict[str, Any]:
    """The reproduced Table 3 as a JSON-ready dictionary.

    Args:
        results: trajectory name -> law (``pd``, ``smc``, ``smfc``) -> per-seed records
            (:func:`seed_record`).
        trajectories: trajectory name -> description: ``title`` (short), ``description``,
            ``config`` (file), ``duration_s``, ``steps``, and anything else to keep.
        conditions: the common conditions (period, friction, uncertainty, seeds, ...).
        paper_trajectory: the trajectory of the paper's Table 3 (its values are put beside
            ours there only).

    Returns:
        ``schema``, ``conditions``, ``trajectories`` (name -> description plus ``laws`` ->
        law -> ``n_seeds``, ``seeds``, ``E_p_m``, ``E_o``, ``position_error_max_m``,
        ``saturation_fraction_any`` (each :func:`statistics`), ``clipped_steps_max``,
        ``peak_torque_fraction_max`` (per joint, over the seeds), ``ik_failures``,
        ``wall_time_s``, ``paper`` (or None), ``per_seed``), ``checks`` (name ->
        ``passed``, ``detail``) and ``all_checks_passed``.

    Raises:
        ValueError: an unknown law, a trajectory without description, no records.
    """
    out: dict[str, Any] = {}
    for tname, laws in results.items():
        if tname not in trajectories:
            raise ValueError(f"trajectory {tname!r} has results but no description")
        unknown = set(laws) - set(LAW_ORDER)
        if unknown:
            raise ValueError(f"unknown laws {sorted(unknown)}; expected some of {LAW_ORDER}")
        entry = dict(trajectories[tname])
        entry["laws"] = {
            law: _law_entry(laws[law], PAPER_TABLE3[law] if tname == paper_trajectory else None)
            for law in LAW_ORDER
            if law in laws
        }
        out[tname] = entry
    if not out:
        raise ValueError("build_table3 needs results for at least one trajectory")
    checks = _checks(out, paper_trajectory)
    return {
        "schema": SCHEMA,
        "conditions": dict(conditions),
        "trajectories": out,
        "checks": checks,
        "all_checks_passed": all(c["passed"] for c in checks.values()),
    }


def _pm(stats: Mapping[str, Any] | None, digits: int = 3) -> str:
    if stats is None:
        return "-"
    std = stats.get("std")
    if std is None:
        return f"{stats['mean']:.{digits}e}"
    return f"{stats['mean']:.{digits}e} ± {std:.1e}"


def _num(x: float | None, digits: int = 4) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}g}"


def table3_markdown(table: Mapping[str, Any], figures: Sequence[str] = ()) -> str:
    """Markdown of :func:`build_table3`'s dictionary (``table3.md``).

    Args:
        table: the dictionary.
        figures: PNG paths relative to the Markdown file, listed at the end.
    """
    cond = table["conditions"]
    lines = ["# Table 3 of Khanesar & Branson (2022), reproduced", ""]
    lines += ["Conditions: " + "; ".join(f"{k} = {v}" for k, v in cond.items() if not isinstance(v, (dict, list))), ""]
    if cond.get("seeds") is not None:
        lines += [f"Uncertainty seeds: {cond['seeds']} (mean ± sample standard deviation over them).", ""]
    for tname, tr in table["trajectories"].items():
        lines += [f"## {tr.get('title', tname)}", ""]
        if tr.get("description"):
            lines += [str(tr["description"]), ""]
        lines += [
            "| Method | E_p [m] ours | E_p [m] paper | E_o [-] ours | E_o [-] paper "
            "| max per-sample error [m] | saturated fraction (max over seeds) | peak \\|τ\\|/limit |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for law, e in tr["laws"].items():
            paper = e.get("paper") or {}
            lines.append(
                f"| {_LAW_NAMES.get(law, law)} | {_pm(e['E_p_m'])} | {_num(paper.get('E_p_m'))} "
                f"| {_pm(e['E_o'])} | {_num(paper.get('E_o'))} | {e['position_error_max_m']['max']:.2e} "
                f"| {e['saturation_fraction_any']['max']:.3g} | {max(e['peak_torque_fraction_max']):.3f} |"
            )
        lines.append("")
        walls = [e["wall_time_s"]["mean"] for e in tr["laws"].values()]
        lines += [
            f"{tr.get('steps', '?')} steps of {cond.get('dt_s', '?')} s per run; "
            f"mean wall time per run {np.mean(walls):.2f} s; IK failures (held steps) over all runs: "
            f"{sum(e['ik_failures'] for e in tr['laws'].values())}.",
            "",
        ]
        lines += ["Per seed (E_p [m] / E_o [-]):", ""]
        laws = list(tr["laws"])
        lines += ["| seed | " + " | ".join(_LAW_NAMES.get(law, law) for law in laws) + " |",
                  "|---|" + "---|" * len(laws)]
        by_seed: dict[int, dict[str, Mapping[str, Any]]] = {}
        for law in laws:
            for r in tr["laws"][law]["per_seed"]:
                by_seed.setdefault(int(r["seed"]), {})[law] = r
        for seed in sorted(by_seed):
            cells = [
                f"{by_seed[seed][law]['E_p_m']:.3e} / {by_seed[seed][law]['E_o']:.3e}" if law in by_seed[seed] else "-"
                for law in laws
            ]
            lines.append(f"| {seed} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += ["## Checks", ""]
    for name, c in table["checks"].items():
        lines.append(f"- {'PASS' if c['passed'] else 'FAIL'} `{name}`: {c['detail']}")
    lines += [
        "",
        "Notes: E_o (eq. 49) is the mean of ||q_d ⊗ conj(q) - (1, 0, 0, 0)||, dimensionless and about half "
        "the error angle, although the paper labels it rad. The paper's PD and SMC rows are the controllers "
        "of its reference [39]; ours are the baselines of `ur5_smfc.core.control`, under the same plant, "
        "friction and model uncertainty as our SMFC. The saturated fraction counts samples with an applied "
        "torque at its limit; the plant clips every command, so no applied torque exceeds its limit, and the "
        "peak column shows how close each law came.",
        "",
    ]
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{PurePosixPath(f).stem}]({f})" for f in figures]
        lines.append("")
    return "\n".join(lines)

