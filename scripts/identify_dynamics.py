#!/usr/bin/env python3
"""Identify the UR5's dynamic model (base parameters, a physically consistent full set) and its
friction from the recorded real arm.

    identify_dynamics.py [--data DIR] [--out DIR] [--no-figures]

Reads every movement under ``--data`` (default ``../shared/data/ur5_recorded`` beside the
repository), and fits (``ur5_smfc.analysis.identification``, ``.inertial_parameters``), on
the controller's target motion and target torque ``log_m_target``:

- the base parameters of the chain (10 inertial parameters a link plus one rotor inertia a
  joint, reduced by QR with column pivoting): ordinary least squares, Newey-West intervals,
  condition number;
- a physically consistent full set (every link's pseudo-inertia positive definite, rotor
  inertias >= 0): LMI-constrained least squares with a prior toward Kufieta's Model C in
  the directions the data leave free; this is the parameter set ``ur5_identified``;
- both cross-validated leaving one movement out, against the rotor-only fit on Model C links
  (the previous ``ur5_identified``) and the 0.1 kg m^2 default;
- the torque constant and friction of each joint, from the motor currents ``log_i_actual``
  against the identified model's torque, kept only where the data support them;
- a bang-bang probe at 25 rad/s^2 against the base-parameter model (fast motion);

and writes ``--out`` (default ``out/identification``): ``ur5_identified.yaml`` (the set, its
intervals and method), ``report.md`` and ``report.json`` (everything above, the physical
consistency checks, the inertia-dependent gains of the set) and ``figures/*.png``
(recorded against model torque, the residuals per joint over time, the motor currents, the
cross-validation bars). A short summary goes to stdout.

Exit status: 0 done; 2 no recorded movements, a malformed log, or a fit that failed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only; before anything imports pyplot

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from ur5_smfc.analysis.bag_figures import save_figure  # noqa: E402
from ur5_smfc.analysis.identification import (  # noqa: E402
    FULL_PARAMETER_NAMES,
    FrictionCriteria,
    FrictionDecision,
    IdentificationError,
    assess_friction,
    bang_bang_states,
    batch_inverse_dynamics,
    cross_validate_consistent,
    cross_validate_rotor_inertia,
    fit_base_parameters,
    fit_controller_model,
    fit_rotor_inertia,
    friction_regressor,
    identify_consistent_model,
    minimum_diagonal_inertia,
    model_base_parameters,
    rms,
    smallest_mass_matrix_eigenvalue,
    standard_parameters,
    target_torque_error,
)
from ur5_smfc.analysis.identification_figures import (  # noqa: E402
    cross_validation_figure,
    current_figure,
    residual_figure,
    torque_figure,
)
from ur5_smfc.analysis.inertial_parameters import N_LINK_PARAMETERS, ConsistentFitSettings, link_consistency  # noqa: E402
from ur5_smfc.analysis.ur5_logs import RecordedDataError, RecordedMovement, load_movement, movement_dirs  # noqa: E402
from ur5_smfc.core.model import Ur5Model  # noqa: E402
from ur5_smfc.core.robot import DEFAULT_ARMATURE_KGM2, N_JOINTS, FrictionParameters, robot_parameters  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_DATA = ROOT.parent / "shared" / "data" / "ur5_recorded"
DEFAULT_OUT = ROOT / "out" / "identification"
EXIT_DATA = 2

#: The physical-consistency check of M(q): configurations and seed.
MASS_MATRIX_SAMPLES = 10000
MASS_MATRIX_SEED = 0
#: Names of the models compared in the report.
MODEL_C_01 = "Model C, 0.1 kg m^2"
ROTOR_ONLY = "Model C + fitted rotor inertia"
IDENTIFIED = "ur5_identified"

#: The bang-bang probe: acceleration [rad/s^2], duration [s] (peak 3 rad/s), start every [s].
PROBE_ACCEL_RAD_S2 = 25.0
PROBE_DURATION_S = 0.24
PROBE_EVERY_S = 2.0
#: The gain rules of ur5_smfc.core.control: theta0 = 0.5 m_min / dt, psi0 = 1.15 F_c.
DESIGN_DT_S = 1e-3
PSI0_PER_COULOMB = 1.15
LAMBDA_PER_S = 50.0


def _round_down(x: float, digits: int = 3) -> float:
    """``x`` rounded down to ``digits`` significant digits."""
    if x <= 0:
        return 0.0
    scale = 10 ** (digits - 1 - math.floor(math.log10(x)))
    return math.floor(x * scale) / scale


def _list(x: Any, nd: int = 6) -> list[float]:
    return [round(float(v), nd) for v in np.asarray(x, dtype=float).ravel()]


def _fmt(values: Any, fmt: str = "{:.3g}") -> str:
    return " ".join(fmt.format(float(v)) for v in np.asarray(values).ravel())


def _row(label: str, values: Any, fmt: str = "{:.3g}") -> str:
    return f"| {label} | " + " | ".join(fmt.format(float(v)) for v in values) + " |"


_JOINT_HEADER = "| | joint 1 | joint 2 | joint 3 | joint 4 | joint 5 | joint 6 |\n|---|---|---|---|---|---|---|"


def _friction_set(decisions: list[FrictionDecision], fallback: FrictionParameters, dead_zone: float) -> FrictionParameters:
    coulomb, viscous = fallback.coulomb_nm.copy(), fallback.viscous_nms.copy()
    for d in decisions:
        if d.identified:
            coulomb[d.joint], viscous[d.joint] = d.pooled.coulomb_nm, d.pooled.viscous_nms
    return FrictionParameters(coulomb_nm=coulomb, viscous_nms=viscous, dead_zone_rad_s=dead_zone)


def _model_current(model: Ur5Model, mv: RecordedMovement, decisions: list[FrictionDecision], dz: float) -> np.ndarray:
    tau = batch_inverse_dynamics(model, mv["q_target"], mv["qd_target"], mv["qdd_target"])
    out = np.empty_like(tau)
    for d in decisions:
        j = d.joint
        f = friction_regressor(mv["qd_actual"][:, j], dz) @ np.array([d.pooled.viscous_nms, d.pooled.coulomb_nm])
        out[:, j] = (tau[:, j] + f) / d.pooled.torque_constant_nm_a
    return out


def _probe(reference: Any, models: dict[str, Ur5Model], movements: list[RecordedMovement]) -> dict[str, Any]:
    """Each joint in turn, bang-bang from recorded configurations: RMS error per joint against
    the reference, over all moves and per moving joint."""
    starts = []
    for mv in movements:
        t = mv.t_s - mv.t_s[0]
        starts.extend(mv["q_target"][np.searchsorted(t, np.arange(0.0, t[-1], PROBE_EVERY_S))])
    out: dict[str, Any] = {"configurations": len(starts)}
    by_joint: dict[str, list[list[float]]] = {name: [] for name in models}
    errors: dict[str, list[np.ndarray]] = {name: [] for name in models}
    for j in range(N_JOINTS):
        states = [bang_bang_states(q0, j, PROBE_ACCEL_RAD_S2, PROBE_DURATION_S, 0.002) for q0 in starts]
        q, qd, qdd = (np.vstack([s[k] for s in states]) for k in range(3))
        ref = reference.torque(q, qd, qdd)
        for name, model in models.items():
            err = batch_inverse_dynamics(model, q, qd, qdd) - ref
            errors[name].append(err)
            by_joint[name].append(_list(rms(err), 4))
    for name in models:
        out[name] = _list(rms(np.vstack(errors[name])), 4)
        out[f"{name}, per moving joint"] = by_joint[name]
    return out


def _sig(x: Any, digits: int = 10) -> list[float]:
    """Values rounded to ``digits`` significant digits (the parameter file's numbers)."""
    return [float(f"{float(v):.{digits}g}") for v in np.asarray(x, dtype=float).ravel()]


def _link_record(link: Any, pi: np.ndarray, length_scale_m: float) -> dict[str, Any]:
    c = link_consistency(pi, length_scale_m)
    i = link.inertia_kgm2
    return {
        "mass_kg": _sig(link.mass_kg)[0],
        "com_m": _sig(link.com_m),
        # about the centre of mass, DH link-frame axes: xx, yy, zz, xy, xz, yz
        "inertia_kgm2": _sig([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]),
        "principal_moments_kgm2": _sig(c.principal_moments_kgm2, 4),
        "triangle_margin_kgm2": _sig(c.triangle_margin_kgm2, 4)[0],
        "pseudo_inertia_min_eigenvalue_kg": _sig(c.pseudo_inertia_min_eigenvalue, 4)[0],
        "consistent": c.consistent,
    }


def identify(movements: list[RecordedMovement], criteria: FrictionCriteria,
             settings: ConsistentFitSettings) -> dict[str, Any]:
    """Every fit and figure's data, JSON-ready (plus the objects the figures need under ``_``)."""
    kinematics = robot_parameters("ur5_cb3")  # ur5_cb3 DH, Kufieta's Model C links (the prior)
    rigid_model = Ur5Model(robot_parameters("ur5_cb3", armature_kgm2=0.0))
    # -- base parameters (ordinary least squares)
    base = fit_base_parameters(movements, kinematics, criteria.hac_window_s)
    controller = fit_controller_model(movements, kinematics)
    # -- the physically consistent full set, then its friction from the currents
    consistent = identify_consistent_model(movements, kinematics, kinematics, settings, name="ur5_identified")
    ident_model = Ur5Model(consistent.params)
    decisions = [assess_friction(movements, ident_model, j, criteria) for j in range(N_JOINTS)]
    friction = _friction_set(decisions, kinematics.friction, criteria.dead_zone_rad_s)
    fitted_set = dataclasses.replace(consistent.params, friction=friction)
    fitted_model = Ur5Model(fitted_set)
    # -- the comparisons: Model C with 0.1 kg m^2, Model C with the fitted rotor inertias
    rotor = fit_rotor_inertia(movements, kinematics, criteria.hac_window_s)
    rotor_model = Ur5Model(rotor.with_parameters(kinematics))
    model_c = Ur5Model(robot_parameters("ur5_cb3"))
    models = {MODEL_C_01: model_c, ROTOR_ONLY: rotor_model, IDENTIFIED: fitted_model}
    rotor_folds = cross_validate_rotor_inertia(movements, kinematics, DEFAULT_ARMATURE_KGM2, criteria.hac_window_s)
    folds = cross_validate_consistent(movements, kinematics, kinematics, settings)
    in_sample = {}
    for mv in movements:
        in_sample[mv.name] = {
            "samples": int(len(mv.t_s)),
            "duration_s": round(float(mv.t_s[-1] - mv.t_s[0]), 3),
            "qdd_target_max_rad_s2": _list(np.max(np.abs(mv["qdd_target"]), axis=0), 3),
            "qd_target_max_rad_s": _list(np.max(np.abs(mv["qd_target"]), axis=0), 3),
            "rms_m_target_nm": _list(rms(mv["m_target"]), 4),
            "rms_error_nm": {name: _list(rms(target_torque_error(m, mv)), 6) for name, m in models.items()},
            "rms_error_base_parameters_nm": _list(rms(controller.torque(mv["q_target"], mv["qd_target"],
                                                                        mv["qdd_target"]) - mv["m_target"]), 6),
        }
    # -- physical consistency of the set
    pi = standard_parameters(fitted_set)
    links = [_link_record(link, pi[N_LINK_PARAMETERS * i: N_LINK_PARAMETERS * (i + 1)], settings.length_scale_m)
             for i, link in enumerate(fitted_set.links)]
    low, defect = smallest_mass_matrix_eigenvalue(fitted_set, MASS_MATRIX_SAMPLES, MASS_MATRIX_SEED)
    beta_set = base.base.base(pi)
    ci = base.fit.confidence_intervals()
    inside = (beta_set >= ci[:, 0]) & (beta_set <= ci[:, 1])
    # -- the fast-motion probe against the base-parameter model
    probe = _probe(controller, models, movements)
    # -- the gains of the set
    m_min = minimum_diagonal_inertia(fitted_set)
    m_design = [_round_down(float(v)) for v in m_min]  # as the default gains' m_min
    theta0 = [round(0.5 * m / DESIGN_DT_S, 6) for m in m_design]
    psi0 = [round(PSI0_PER_COULOMB * float(c), 6) for c in friction.coulomb_nm]
    # -- the shipped set against this fit
    shipped = robot_parameters("ur5_identified")
    diff = standard_parameters(shipped) - pi
    shipped_model = Ur5Model(shipped)
    torque_diff = max(float(np.max(np.abs(batch_inverse_dynamics(shipped_model, mv["q_target"], mv["qd_target"],
                                                                     mv["qdd_target"])
                                             - batch_inverse_dynamics(fitted_model, mv["q_target"], mv["qd_target"],
                                                                      mv["qdd_target"])))) for mv in movements)
    kinds = {"mass_kg": [0], "first_moment_kgm": [1, 2, 3], "inertia_kgm2": list(range(4, 10))}
    fit = consistent.fit
    report = {
        "schema": "ur5_smfc.identification/2",
        "movements": [mv.name for mv in movements],
        "kinematics": "ur5_cb3",
        "prior": "kufieta_model_c links",
        "base_parameters": {
            "count": base.base.rank,
            "full_parameters": len(FULL_PARAMETER_NAMES),
            "names": list(base.fit.names),
            "expressions": list(base.base.expressions()),
            "values": _sig(base.fit.coefficients, 8),
            "ci95": [_sig(r, 6) for r in ci],
            "standard_error_newey_west": _sig(base.fit.standard_errors(), 4),
            "standard_error_white": _sig(np.sqrt(np.diag(base.fit.covariance_white)), 4),
            "newey_west_window_samples": base.fit.hac_lag,
            "rows": base.fit.n_samples,
            "condition_number_scaled": round(base.fit.condition_number, 3),
            "condition_number_raw": round(base.condition_number_raw, 2),
            "residual_rms_nm": _sig(base.fit.residual_rms, 4)[0],
        },
        "consistent_set": {
            "method": "LMI-constrained least squares (Wensing, Kim and Slotine 2017), two stages: best fit, then "
                      "the set closest to Model C within the fit tolerance",
            "settings": dataclasses.asdict(settings),
            "solver_status": list(fit.status),
            "rms_best_nm": _sig(fit.rms_best_nm, 4)[0],
            "rms_nm": _sig(fit.rms_nm, 4)[0],
            "prior_distance": _sig(fit.prior_distance, 4)[0],
            "links": links,
            "armature_kgm2": _sig(fitted_set.armature_kgm2),
            "base_parameters_within_ci95": int(np.sum(inside)),
            "base_parameters_outside_ci95": [base.fit.names[k] for k in np.flatnonzero(~inside)],
            "mass_matrix": {"configurations": MASS_MATRIX_SAMPLES, "seed": MASS_MATRIX_SEED,
                            "min_eigenvalue_kgm2": _sig(low, 6)[0], "max_defect": _sig(defect, 3)[0]},
        },
        "cross_validation": [
            {
                "held_out": f.held_out,
                "trained_on": list(f.trained_on),
                "rms_consistent_nm": _list(f.rms_held_out_nm, 6),
                "rms_consistent_train_nm": _list(f.rms_train_nm, 6),
                "rms_base_parameters_nm": _list(f.rms_base_held_out_nm, 6),
                "rms_rotor_only_nm": _list(r.rms_after_nm, 4),
                "rms_armature_0.1_nm": _list(r.rms_before_nm, 4),
                "rms_armature_0_nm": _list(r.rms_rigid_nm, 4),
                "solver_status": list(f.model.fit.status),
            }
            for f, r in zip(folds, rotor_folds, strict=True)
        ],
        "in_sample": in_sample,
        "rotor_only": {
            "armature_kgm2": _list(rotor.armature_kgm2, 4),
            "ci95_kgm2": [_list(r, 4) for r in rotor.confidence_intervals()],
        },
        "friction": {
            "criteria": {k: getattr(criteria, k) for k in criteria.__dataclass_fields__},
            "joints": [
                {
                    "joint": d.joint + 1,
                    "identified": d.identified,
                    "reasons": list(d.reasons),
                    "torque_constant_nm_a": round(d.pooled.torque_constant_nm_a, 4),
                    "viscous_nms": round(d.pooled.viscous_nms, 4),
                    "coulomb_nm": round(d.pooled.coulomb_nm, 4),
                    "ci95": {n: _list(r, 4) for n, r in zip(("torque_constant_nm_a", "viscous_nms", "coulomb_nm"),
                                                            d.pooled.confidence_intervals(), strict=True)},
                    "condition_number": round(d.pooled.fit.condition_number, 2),
                    "moving_samples": d.pooled.fit.n_samples,
                    "per_movement": {p.movements[0]: _list(p.values, 4) for p in d.per_movement},
                    "held_out_rms_a": {mv.name: {"with_friction": round(a, 4), "torque_only": round(b, 4)}
                                       for mv, (a, b) in zip(movements, d.held_out_rms_a, strict=True)},
                }
                for d in decisions
            ],
            "set": {"coulomb_nm": _list(friction.coulomb_nm, 3), "viscous_nms": _list(friction.viscous_nms, 3),
                    "dead_zone_rad_s": friction.dead_zone_rad_s},
        },
        "bang_bang_probe": {"accel_rad_s2": PROBE_ACCEL_RAD_S2, "duration_s": PROBE_DURATION_S,
                            "every_s": PROBE_EVERY_S, "reference": "the base-parameter model", "rms_error_nm": probe},
        "gains": {
            "m_min_kgm2": _list(m_min, 6),
            "m_min_design_kgm2": m_design,
            "theta0_nm_s_rad": theta0,
            "theta_max_nm_s_rad": [round(2 * t, 6) for t in theta0],
            "psi0_nm": psi0,
            "psi_max_nm": [round(2 * p, 6) for p in psi0],
            "smc_boundary_layer_rad_s": [round(p / t, 6) for p, t in zip(psi0, theta0, strict=True)],
            "pd_kp_nm_rad": [round(LAMBDA_PER_S * t, 6) for t in theta0],
        },
        "shipped_set_matches_fit": {
            **{f"{k}_max_abs_difference": _sig(max(float(np.max(np.abs(diff[[N_LINK_PARAMETERS * i + j for i in
                                                                               range(N_JOINTS)]]))) for j in idx), 3)[0]
               for k, idx in kinds.items()},
            "armature_max_abs_difference_kgm2": _sig(np.max(np.abs(diff[N_LINK_PARAMETERS * N_JOINTS:])), 3)[0],
            "torque_max_abs_difference_nm": _sig(torque_diff, 3)[0],
            "friction_max_abs_difference_nm": round(float(max(
                np.max(np.abs(shipped.friction.coulomb_nm - friction.coulomb_nm)),
                np.max(np.abs(shipped.friction.viscous_nms - friction.viscous_nms)),
            )), 6),
        },
    }
    report["_"] = {"folds": folds, "rotor_folds": rotor_folds, "decisions": decisions, "fitted": fitted_model,
                   "models": models}
    return report


def parameter_file(report: dict[str, Any]) -> dict[str, Any]:
    """The ``ur5_identified.yaml`` content: the set's numbers and where they came from."""
    cs, fr, bp = report["consistent_set"], report["friction"], report["base_parameters"]
    return {
        "parameter_set": "ur5_identified",
        "kinematics": report["kinematics"],
        "data": report["movements"],
        "method": cs["method"],
        "settings": cs["settings"],
        "prior": report["prior"],
        "links": [{k: link[k] for k in ("mass_kg", "com_m", "inertia_kgm2")} for link in cs["links"]],
        "links_frame": "each link in its DH frame; inertia about the centre of mass, components xx yy zz xy xz yz",
        "armature_kgm2": cs["armature_kgm2"],
        "base_parameters": {"count": bp["count"], "condition_number_scaled": bp["condition_number_scaled"],
                            "names": bp["names"], "values": bp["values"], "ci95": bp["ci95"]},
        "friction": {
            "model": "kufieta (dead zone, then F_c sign(v) + F_v v_dz)",
            "dead_zone_rad_s": fr["set"]["dead_zone_rad_s"],
            "coulomb_nm": fr["set"]["coulomb_nm"],
            "viscous_nms": fr["set"]["viscous_nms"],
            "identified_joints": [j["joint"] for j in fr["joints"] if j["identified"]],
            "torque_constant_nm_a": {j["joint"]: j["torque_constant_nm_a"] for j in fr["joints"] if j["identified"]},
            "ci95": {j["joint"]: j["ci95"] for j in fr["joints"] if j["identified"]},
            "not_identified": {j["joint"]: "; ".join(j["reasons"]) + " (kept: Kufieta's F)"
                               for j in fr["joints"] if not j["identified"]},
        },
    }


def report_markdown(report: dict[str, Any], figures: list[str]) -> str:
    """``report.md``."""
    bp, cs, cv, fr, g = (report[k] for k in ("base_parameters", "consistent_set", "cross_validation", "friction",
                                             "gains"))
    lines = ["# The UR5's dynamic model, identified from the recorded arm", ""]
    lines += [f"Data: {', '.join(report['movements'])}. Kinematics `ur5_cb3`; torques at the controller's targets "
              "(q, qd, qdd) against `log_m_target`.", ""]
    lines += ["## Base parameters (ordinary least squares)", "",
              f"{bp['count']} identifiable combinations of the {bp['full_parameters']} standard parameters (QR with "
              f"column pivoting on random states); {bp['rows']} rows; condition number of the base regressor on the data "
              f"{bp['condition_number_scaled']:.3g} (unit-norm columns), {bp['condition_number_raw']:.4g} (SI units); "
              f"residual {bp['residual_rms_nm']:.3g} N m RMS. 95 % intervals: Newey-West, window "
              f"{bp['newey_west_window_samples']} samples (1 s).", "",
              "| base parameter | value | 95 % interval | se (Newey-West) | se (white) |", "|---|---|---|---|---|"]
    for e, v, (lo, hi), s1, s2 in zip(bp["expressions"], bp["values"], bp["ci95"], bp["standard_error_newey_west"],
                                      bp["standard_error_white"], strict=True):
        lines.append(f"| {e} | {v:.6g} | {lo:.6g} to {hi:.6g} | {s1:.2g} | {s2:.2g} |")
    lines += ["", "Units: m [kg], m c [kg m], I and Ia [kg m^2] (joint frames, inertia about the frame's origin).", ""]
    lines += ["## The physically consistent set `ur5_identified`", "",
              f"{cs['method']}; settings {cs['settings']}; solver {', '.join(cs['solver_status'])}. RMS {cs['rms_nm']:.3g} "
              f"N m (best consistent fit {cs['rms_best_nm']:.3g} N m); its base parameters are within the 95 % intervals "
              f"of the least squares for {cs['base_parameters_within_ci95']} of {bp['count']}.", "",
              "| link | m [kg] | c [m] (DH frame) | principal moments about c [kg m^2] | triangle margin [kg m^2] "
              "| min eig of pseudo-inertia [kg] |", "|---|---|---|---|---|---|"]
    for i, link in enumerate(cs["links"]):
        lines.append(f"| {i + 1} | {link['mass_kg']:.5g} | {_fmt(link['com_m'], '{:.4g}')} | "
                     f"{_fmt(link['principal_moments_kgm2'], '{:.3g}')} | {link['triangle_margin_kgm2']:.3g} | "
                     f"{link['pseudo_inertia_min_eigenvalue_kg']:.3g} |")
    mm = cs["mass_matrix"]
    lines += ["", _JOINT_HEADER, _row("rotor inertia [kg m^2]", cs["armature_kgm2"], "{:.5g}"), "",
              f"M(q) over {mm['configurations']} configurations uniform in [-pi, pi]^6 (seed {mm['seed']}): smallest "
              f"eigenvalue {mm['min_eigenvalue_kgm2']:.4g} kg m^2; largest defect (|M - M^T|, |M qdd - (rnea - G)|) "
              f"{mm['max_defect']:.2g}.", ""]
    lines += ["## Cross-validation (leave one movement out): RMS error of the held-out movement [N m]", ""]
    for f in cv:
        lines += [f"Held out **{f['held_out']}**, fitted on {', '.join(f['trained_on'])}:", "", _JOINT_HEADER,
                  _row("no rotor inertia (Model C)", f["rms_armature_0_nm"]),
                  _row("0.1 kg m^2 (Model C)", f["rms_armature_0.1_nm"]),
                  _row("rotor inertia fitted (Model C links)", f["rms_rotor_only_nm"]),
                  _row("base parameters (least squares)", f["rms_base_parameters_nm"], "{:.2g}"),
                  _row("**consistent set**", f["rms_consistent_nm"], "{:.2g}"),
                  _row("consistent set, on its training movement", f["rms_consistent_train_nm"], "{:.2g}"), ""]
    lines += ["## Every movement in sample [N m]", ""]
    for name, s in report["in_sample"].items():
        lines += [f"**{name}**: {s['samples']} samples over {s['duration_s']} s; |qdd| up to "
                  f"{max(s['qdd_target_max_rad_s2']):.3g} rad/s^2, |qd| up to {max(s['qd_target_max_rad_s']):.3g} rad/s.",
                  "", _JOINT_HEADER, _row("RMS of m_target", s["rms_m_target_nm"])]
        lines += [_row(f"error, {k}", v, "{:.2g}") for k, v in s["rms_error_nm"].items()]
        lines += [_row("error, base parameters", s["rms_error_base_parameters_nm"], "{:.2g}"), ""]
    lines += ["## Friction and torque constants from the motor currents", "",
              "Per joint, on the samples where it moves (|qd_actual| > "
              f"{fr['criteria']['min_speed_rad_s']} rad/s): i = (tau + F_v v_dz + F_c sgn v) / k, tau the identified "
              "model's torque at the targets, v_dz = v - 0.02 sgn v (the plant's friction form). Kept where the "
              f"95 % interval of k is within {100 * fr['criteria']['max_relative_ci']:.0f} % of k, the fits on each "
              f"movement alone agree within {100 * fr['criteria']['max_relative_spread']:.0f} % on k, F_v and F_c, and "
              "friction lowers the held-out current error.", "",
              "| joint | kept | k [N m/A] (95 %) | F_v [N m s/rad] (95 %) | F_c [N m] (95 %) | per movement (k, F_v, F_c) "
              "| held-out RMS [A]: with friction / torque only |", "|---|---|---|---|---|---|---|"]
    for j in fr["joints"]:
        ci = j["ci95"]
        per = "; ".join(f"{_fmt(v)}" for v in j["per_movement"].values())
        held = "; ".join(f"{v['with_friction']:.3f} / {v['torque_only']:.3f}" for v in j["held_out_rms_a"].values())
        lines.append(
            f"| {j['joint']} | {'yes' if j['identified'] else '**no**'} "
            f"| {j['torque_constant_nm_a']:.3g} ({ci['torque_constant_nm_a'][0]:.3g} to {ci['torque_constant_nm_a'][1]:.3g}) "
            f"| {j['viscous_nms']:.3g} ({ci['viscous_nms'][0]:.3g} to {ci['viscous_nms'][1]:.3g}) "
            f"| {j['coulomb_nm']:.3g} ({ci['coulomb_nm'][0]:.3g} to {ci['coulomb_nm'][1]:.3g}) | {per} | {held} |"
        )
    lines.append("")
    for j in fr["joints"]:
        if not j["identified"]:
            lines.append(f"- Joint {j['joint']} not identified (it keeps Kufieta's friction): " + "; ".join(j["reasons"]) + ".")
    lines += ["", "Friction of the set (joints 1 to 6): F_c = " + _fmt(fr["set"]["coulomb_nm"]) + " N m, F_v = "
              + _fmt(fr["set"]["viscous_nms"]) + " N m s/rad.", ""]
    pr = report["bang_bang_probe"]
    lines += ["## Fast motion: a bang-bang probe against the base-parameter model", "",
              f"Each joint in turn, {pr['accel_rad_s2']:g} rad/s^2 for {pr['duration_s']:g} s (peak "
              f"{pr['accel_rad_s2'] * pr['duration_s'] / 2:.3g} rad/s) from {pr['rms_error_nm']['configurations']} "
              f"recorded configurations: RMS error against {pr['reference']} [N m]:", "", _JOINT_HEADER]
    lines += [_row(name, pr["rms_error_nm"][name], "{:.2g}") for name in (MODEL_C_01, ROTOR_ONLY, IDENTIFIED)]
    lines += ["", "## Inertia-dependent gains of the set (config/experiments/real_arm*.yaml)", "",
              "m_min: the smallest diagonal of M(q) of `ur5_identified` over 20000 uniform configurations in "
              "[-pi, pi]^6 (rotor inertia included), rounded down to 3 digits; theta0 = 0.5 m_min / 1 ms, "
              "psi0 = 1.15 F_c, SMC phi = psi0 / theta0, PD K_p = 50 theta0, bounds twice the initial values.", "",
              _JOINT_HEADER, _row("m_min [kg m^2]", g["m_min_design_kgm2"], "{:g}"),
              _row("theta0 [N m s/rad]", g["theta0_nm_s_rad"], "{:g}"), _row("psi0 [N m]", g["psi0_nm"], "{:g}"),
              _row("SMC phi [rad/s]", g["smc_boundary_layer_rad_s"], "{:g}"), _row("PD K_p [N m/rad]", g["pd_kp_nm_rad"], "{:g}"),
              ""]
    sm = report["shipped_set_matches_fit"]
    lines += ["`core.robot`'s `ur5_identified` (the numbers typed in) against this fit: "
              + ", ".join(f"{k} {v:.2g}" for k, v in sm.items()) + ".", ""]
    if figures:
        lines += ["## Figures", ""] + [f"![{Path(f).stem}]({f})" for f in figures] + [""]
    return "\n".join(lines)


def write_figures(report: dict[str, Any], movements: list[RecordedMovement], out: Path, dz: float) -> list[str]:
    """Torque, residual and current figures per movement and the cross-validation bars; relative paths."""
    fig_dir = out / "figures"
    paths = []
    priv = report["_"]
    held = {f.held_out: Ur5Model(f.model.params) for f in priv["folds"]}
    for mv in movements:
        t = mv.t_s - mv.t_s[0]
        models = {name: batch_inverse_dynamics(m, mv["q_target"], mv["qd_target"], mv["qdd_target"])
                  for name, m in priv["models"].items()}
        paths.append(save_figure(torque_figure(f"{mv.name}: target torque, recorded and model", t, mv["m_target"], models),
                                 fig_dir / f"torque_{mv.name}.png"))
        residuals = {"ur5_identified (fitted on both)": models[IDENTIFIED] - mv["m_target"],
                     "fitted on the other movement only": target_torque_error(held[mv.name], mv)}
        paths.append(save_figure(residual_figure(f"{mv.name}: model torque - log_m_target", t, residuals),
                                 fig_dir / f"residual_{mv.name}.png"))
        notes = ["friction kept" if d.identified else "friction not identified (pooled fit shown)" for d in priv["decisions"]]
        paths.append(save_figure(current_figure(f"{mv.name}: motor current, recorded and model", t, mv["i_actual"],
                                                _model_current(priv["fitted"], mv, priv["decisions"], dz), notes),
                                 fig_dir / f"current_{mv.name}.png"))
    folds = [{"held_out": f["held_out"], "rms": {"0.1 kg m^2 (Model C)": f["rms_armature_0.1_nm"],
                                                 "rotor inertia fitted (Model C links)": f["rms_rotor_only_nm"],
                                                 "consistent set (ur5_identified's method)": f["rms_consistent_nm"]}}
             for f in report["cross_validation"]]
    paths.append(save_figure(cross_validation_figure(folds), fig_dir / "cross_validation.png"))
    return [str(p.relative_to(out)) for p in paths]


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, identify, write the outputs; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="\n".join(__doc__.splitlines()[2:]) + "\n")
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help=f"recorded movements (default {DEFAULT_DATA})")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output directory (default {DEFAULT_OUT})")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    args = parser.parse_args(argv)
    dirs = movement_dirs(args.data)
    if len(dirs) < 2:
        print(f"error: {args.data}: needs at least two recorded movements (directories with log_*.csv), "
              f"found {len(dirs)}; pass --data DIR", file=sys.stderr)
        return EXIT_DATA
    try:
        movements = [load_movement(d) for d in dirs]
        criteria = FrictionCriteria()
        report = identify(movements, criteria, ConsistentFitSettings())
    except (RecordedDataError, IdentificationError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_DATA
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    figures = [] if args.no_figures else write_figures(report, movements, out, criteria.dead_zone_rad_s)
    report.pop("_")
    report["figures"] = figures
    (out / "report.json").write_text(json.dumps(report, indent=2))
    (out / "ur5_identified.yaml").write_text(yaml.safe_dump(parameter_file(report), sort_keys=False, width=120))
    (out / "report.md").write_text(report_markdown(report, figures))
    bp, cs = report["base_parameters"], report["consistent_set"]
    print(f"base parameters: {bp['count']} of {bp['full_parameters']}, condition number {bp['condition_number_scaled']:.3g} "
          f"(unit-norm columns), residual {bp['residual_rms_nm']:.3g} N m RMS")
    print(f"consistent set: RMS {cs['rms_nm']:.3g} N m; masses [kg] {_fmt([k['mass_kg'] for k in cs['links']], '{:.4g}')}; "
          f"rotor inertia [kg m^2] {_fmt(cs['armature_kgm2'], '{:.4g}')}; every link consistent: "
          f"{all(k['consistent'] for k in cs['links'])}; min eig M(q) {cs['mass_matrix']['min_eigenvalue_kgm2']:.4g} kg m^2")
    for f in report["cross_validation"]:
        print(f"held out {f['held_out']} (fitted on {', '.join(f['trained_on'])}): RMS [N m]")
        print("  consistent set:", _fmt(f["rms_consistent_nm"], "{:.2g}"), "  rotor only:", _fmt(f["rms_rotor_only_nm"]))
    for j in report["friction"]["joints"]:
        state = "identified" if j["identified"] else "not identified"
        print(f"joint {j['joint']} friction {state}: k {j['torque_constant_nm_a']:.3g} N m/A, "
              f"F_v {j['viscous_nms']:.3g} N m s/rad, F_c {j['coulomb_nm']:.3g} N m")
    print(f"output: {out}/report.md, ur5_identified.yaml, report.json" + (", figures/" if figures else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
