#!/usr/bin/env python3
"""Run an experiment's closed loop in one process: trajectory, EKF IK, control law, plant, 1 kHz.

    simulate.py --config FILE --out DIR [--law smfc|smc|pd] [--seed N] [--duration S] [--no-figures]

        DIR/summary.json   E_p, E_o (eq. 48, 49), steps, timing, and the other tracking, torque
                           and IK figures (the keys of run_experiment.py's summary where they
                           mean the same: ``E_p``, ``E_o``, ``tracking``, ``torque``, ``steps``)
        DIR/result.npz     the arrays over time: t, q, qd, tau (applied), tau_command, q_ref,
                           qd_ref, qdd_ref, pose_ref, pose, ik_iterations, ik_converged,
                           saturated, torque_limit_nm, joint_names
        DIR/figures/*.png  joints, orientation, cartesian_xyz, xy_plane (with a zoom),
                           tracking_error, torques (the paper's Figs. 2 to 9)

This is ``ur5_smfc.core.simulation.simulate``, the same core objects the ROS nodes run, so a
lockstep run of run_experiment.py on the same file reproduces it. The trajectory is checked
first (``ur5_smfc.core.feasibility``: reach, singularity margin, joint speeds along the IK
path): an infeasible one is refused with the reason before anything moves. The run is
deterministic; only the timing figures depend on the machine.

Exit status: 0 done; 2 a bad configuration or an infeasible trajectory (nothing simulated).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only, never a display; before anything imports pyplot

import numpy as np  # noqa: E402

from ur5_smfc.analysis.figures import run_figures_from_arrays  # noqa: E402
from ur5_smfc.core.errors import ConfigurationError, InfeasibleTrajectoryError, UnreachablePoseError  # noqa: E402
from ur5_smfc.core.experiment import ExperimentConfig, build_experiment  # noqa: E402
from ur5_smfc.core.feasibility import check_trajectory  # noqa: E402
from ur5_smfc.core.robot import JOINT_NAMES  # noqa: E402
from ur5_smfc.core.simulation import SimulationResult, simulate  # noqa: E402
from ur5_smfc.experiment_file import load_experiment  # noqa: E402
from ur5_smfc.progress import ProgressBar  # noqa: E402

SUMMARY_SCHEMA = "ur5_smfc.simulation_summary/1"
EXIT_CONFIG = 2


def _floats(x: Any) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=float).ravel()]


def apply_overrides(
    config: ExperimentConfig, law: str | None = None, seed: int | None = None, duration_s: float | None = None
) -> ExperimentConfig:
    """The experiment with the command line's overrides (revalidated).

    ``law``: a law other than the file's replaces the controller section by that law's
    defaults (as run_experiment.py's ``--law``); ``seed``: the uncertainty seed;
    ``duration_s``: the trajectory's duration [s].
    """
    changes: dict[str, Any] = {}
    controller = dict(config.section("controller"))
    if law is not None and controller.get("law", "smfc") != law:
        changes["controller"] = {"law": law}
    if seed is not None:
        changes["uncertainty"] = {**config.section("uncertainty"), "seed": seed}
    if duration_s is not None:
        changes["trajectory"] = {**config.section("trajectory"), "duration_s": duration_s}
    return config.with_changes(**changes) if changes else config


def summary_of(
    config: ExperimentConfig, result: SimulationResult, feasibility: dict[str, Any], config_path: str | None
) -> dict[str, Any]:
    """The JSON-ready summary of one simulated run (see the module docstring)."""
    tracking = result.metrics().to_dict()
    lim = np.asarray(result.torque_limit_nm, dtype=float)
    tau = result.tau
    peak = np.max(np.abs(tau), axis=0)
    n = int(result.t.shape[0])
    dt_ns = int(round(config.dt_s * 1e9))
    wall = float(result.wall_time_s)
    simulated = n * config.dt_s
    return {
        "schema": SUMMARY_SCHEMA,
        "experiment": config.name,
        "config": config_path,
        "mode": "in_process",
        "law": config.section("controller").get("law", "smfc"),
        "uncertainty_seed": config.section("uncertainty").get("seed", 0),
        "steps_planned": config.steps,
        "duration_s": config.duration_s,
        "dt_s": config.dt_s,
        "feasibility": feasibility,
        "E_p": tracking["position_error_m"],
        "E_o": tracking["orientation_error"],
        "tracking": tracking,
        "torque": {
            "source": "applied (the plant's saturated torque)",
            "limits_nm": _floats(lim),
            "rms_nm": tracking["torque_rms_nm"],
            "max_abs_nm": _floats(peak),
            "peak_fraction_of_limit": _floats(peak / lim),
            "mean_abs_fraction_of_limit": _floats(np.mean(np.abs(tau), axis=0) / lim),
            "saturation_fraction": tracking["saturation_fraction"],
            "saturation_fraction_any": tracking["saturation_fraction_any"],
            "clipped_steps": int(np.any(result.saturated, axis=1).sum()),
            "clipped_steps_per_joint": [int(v) for v in result.saturated.sum(axis=0)],
            "command_max_abs_nm": _floats(np.max(np.abs(result.tau_command), axis=0)),
        },
        "steps": {
            "samples": n,
            "first_stamp_ns": 0,
            "last_stamp_ns": (n - 1) * dt_ns,
            "duration_s": float((n - 1) * dt_ns * 1e-9),
            "dt_s": dt_ns * 1e-9,
            "missing_steps": 0,
        },
        "ik": {
            "iterations_mean": float(np.mean(result.ik_iterations)),
            "iterations_max": int(np.max(result.ik_iterations)),
            "failures": int(n - np.count_nonzero(result.ik_converged)),
        },
        "timing": {
            "wall_time_s": wall,
            "steps_per_s": n / wall if wall > 0 else math.inf,
            "step_mean_us": 1e6 * wall / n,
            "real_time_factor": simulated / wall if wall > 0 else math.inf,
        },
        "wall_time_s": wall,
        "real_time_factor": simulated / wall if wall > 0 else math.inf,
    }


def save_result(path: Path, result: SimulationResult) -> Path:
    """Write the result's arrays to ``path`` (NumPy .npz, uncompressed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path,
        t=result.t, q=result.q, qd=result.qd, tau=result.tau, tau_command=result.tau_command,
        q_ref=result.q_ref, qd_ref=result.qd_ref, qdd_ref=result.qdd_ref, pose_ref=result.pose_ref,
        pose=result.pose, ik_iterations=result.ik_iterations, ik_converged=result.ik_converged,
        saturated=result.saturated, torque_limit_nm=result.torque_limit_nm,
        joint_names=np.array(JOINT_NAMES),
    )
    return path


def figures_of(result: SimulationResult, out_dir: Path, label: str) -> list[Path]:
    """The paper's figures of the run (``ur5_smfc.analysis.figures``)."""
    return run_figures_from_arrays(
        out_dir, result.t, result.q, result.q_ref, result.pose[:, :3, 3], result.pose_ref[:, :3, 3],
        result.pose[:, :3, :3], result.pose_ref[:, :3, :3], result.tau, result.torque_limit_nm, label=label,
    )


def _print(summary: dict[str, Any], out: Path) -> None:
    tr, tq = summary["tracking"], summary["torque"]
    print(f"experiment {summary['experiment']}: law {summary['law']}, uncertainty seed {summary['uncertainty_seed']}, "
          f"in process")
    print(f"  steps                 {summary['steps']['samples']} of {summary['dt_s']} s")
    print(f"  E_p (eq. 48)          {summary['E_p']:.4e} m   (max {tr['position_error_max_m']:.3e} m)")
    print(f"  E_o (eq. 49)          {summary['E_o']:.4e}     (max rotation {tr['rotation_angle_max_rad']:.3e} rad)")
    print(f"  saturated fraction    {tq['saturation_fraction_any']:.3g}   (peak |tau| / limit "
          f"{max(tq['peak_fraction_of_limit']):.3f})")
    ik = summary["ik"]
    print(f"  IK failures           {ik['failures']}   (mean iterations {ik['iterations_mean']:.1f})")
    print(f"  wall time             {summary['wall_time_s']:.2f} s  ({summary['real_time_factor']:.2f} x real time)")
    print(f"  output                {out}")


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, check, simulate, write; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, required=True, help="experiment file (config/experiments/*.yaml)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--law", choices=("smfc", "smc", "pd"), default=None,
                        help="control law overriding the file's (its defaults)")
    parser.add_argument("--seed", type=int, default=None, help="uncertainty seed overriding the file's")
    parser.add_argument("--duration", type=float, default=None, help="trajectory duration [s] overriding the file's")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument("--quiet", action="store_true", help="no progress display")
    args = parser.parse_args(argv)
    try:
        config = apply_overrides(load_experiment(args.config), args.law, args.seed, args.duration)
        experiment = build_experiment(config)
        t0 = time.perf_counter()
        report = check_trajectory(experiment.model, experiment.ik, experiment.trajectory, config.dt_s,
                                  experiment.ik_seed)
        feasibility = {**report.summary(), "wall_time_s": time.perf_counter() - t0}
        report.raise_if_infeasible()
    except (ConfigurationError, InfeasibleTrajectoryError, UnreachablePoseError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_CONFIG
    bar = None if args.quiet else ProgressBar(f"{config.name} ({config.section('controller').get('law', 'smfc')})",
                                              config.steps * config.dt_s, "s simulated")
    try:
        result = simulate(config, progress=None if bar is None else (lambda k, n: bar.update(k * config.dt_s)))
    finally:
        if bar is not None:
            bar.close()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    summary = summary_of(config, result, feasibility, str(args.config))
    save_result(out / "result.npz", result)
    figures = [] if args.no_figures else figures_of(result, out / "figures", f"{config.name}, {summary['law']}")
    summary["outputs"] = {"result": "result.npz", "figures": [str(p.relative_to(out)) for p in figures]}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _print(summary, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
