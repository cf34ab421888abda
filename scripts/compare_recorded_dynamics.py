#!/usr/bin/env python3
"""Check the UR5 models against the recorded real arm (``shared/data/ur5_recorded``).

For each movement, prints as JSON:

- forward kinematics of the measured joints against the controller's reported TCP pose
  (``log_tool_vector``): max and mean position error [m] and max orientation error [rad],
  per DH set;
- inverse dynamics (Kufieta's Model C inertias on the ``ur5_cb3`` kinematics) of the
  controller's targets (q, qd, qdd) plus the plant's friction model, against the
  controller's target torques ``log_m_target``: RMS error per joint [N m], with and without
  friction, beside the RMS of the recorded torque itself.

This is a finding about the model, not a pass/fail test.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ur5_smfc.analysis.ur5_logs import load_movement, movement_dirs
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.plant import friction_torque
from ur5_smfc.core.robot import PARAMETER_SET_NAMES, robot_parameters
from ur5_smfc.core.rotations import rotvec_to_matrix

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "ur5_recorded"


def kinematics_check(model: Ur5Model, q: np.ndarray, tool_vector: np.ndarray) -> dict:
    """FK of ``q`` (N, 6) against recorded poses (N, 6: xyz, rotation vector)."""
    pos_err, rot_err = [], []
    for qi, tv in zip(q, tool_vector, strict=True):
        pose = model.forward_kinematics(qi)
        pos_err.append(np.linalg.norm(pose[:3, 3] - tv[:3]))
        rel = pose[:3, :3].T @ rotvec_to_matrix(tv[3:])
        rot_err.append(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1, 1)))
    return {
        "position_error_max_m": float(np.max(pos_err)),
        "position_error_mean_m": float(np.mean(pos_err)),
        "orientation_error_max_rad": float(np.max(rot_err)),
    }


def dynamics_check(model: Ur5Model, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray) -> dict:
    """Inverse dynamics (+ friction) of the targets against the recorded target torques."""
    rigid = np.array([model.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    friction = np.array([friction_torque(v, model.params.friction) for v in qd])
    rms = lambda x: np.sqrt(np.mean(x**2, axis=0)).round(4).tolist()  # noqa: E731
    return {
        "rms_recorded_torque_nm": rms(tau),
        "rms_error_rigid_body_nm": rms(rigid - tau),
        "rms_error_with_friction_nm": rms(rigid + friction - tau),
    }


def main(argv: list[str] | None = None) -> int:
    """Print the kinematic and dynamic comparison of every movement as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="directory of recorded movements")
    args = parser.parse_args(argv)
    dirs = movement_dirs(args.data)
    if not dirs:
        print(f"no recorded movements under {args.data}", file=sys.stderr)
        return 2
    report = {}
    dyn_model = Ur5Model(robot_parameters("ur5_cb3"))
    for directory in dirs:
        mv = load_movement(directory)
        report[mv.name] = {
            "samples": int(len(mv.t_s)),
            "kinematics": {
                name: kinematics_check(Ur5Model(robot_parameters(name)), mv["q_actual"], mv["tool_vector"])
                for name in PARAMETER_SET_NAMES
            },
            "dynamics": dynamics_check(dyn_model, mv["q_target"], mv["qd_target"], mv["qdd_target"], mv["m_target"]),
        }
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
