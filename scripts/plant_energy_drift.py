#!/usr/bin/env python3
"""Energy drift of the plant's integrators: the measurement behind the default scheme.

An unforced, frictionless UR5 is released from rest and simulated for ``--duration`` s at
the control period; the relative drift of total energy (max |E - E0| / scale, where scale
is the swing of potential energy, so that the figure does not depend on where P = 0) is
printed as JSON for each integrator and number of sub-steps, with the wall time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.plant import PlantConfig, PlantState, Ur5Plant
from ur5_smfc.core.robot import robot_parameters


def energy_drift(integrator: str, substeps: int, duration_s: float, dt_s: float, q0: np.ndarray) -> dict:
    """Release the arm from rest at ``q0`` and return the relative energy drift and timing."""
    model = Ur5Model(robot_parameters("kufieta_model_c"))
    friction = model.params.friction.with_model("none")
    plant = Ur5Plant(model, PlantConfig(dt_s=dt_s, substeps=substeps, integrator=integrator), friction)
    state = PlantState.at_rest(q0)
    e0 = plant.total_energy(state)
    energies, potentials = [e0], [model.potential_energy(state.q)]
    tau = np.zeros(6)
    start = time.perf_counter()
    for _ in range(int(round(duration_s / dt_s))):
        state = plant.step(state, tau).state
        energies.append(plant.total_energy(state))
        potentials.append(model.potential_energy(state.q))
    wall = time.perf_counter() - start
    scale = max(np.ptp(potentials), 1e-12)
    return {
        "integrator": integrator,
        "substeps": substeps,
        "relative_drift": float(np.max(np.abs(np.array(energies) - e0)) / scale),
        "potential_swing_J": float(scale),
        "wall_s": wall,
    }


def main(argv: list[str] | None = None) -> int:
    """Print the drift of each scheme as JSON lines."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--dt", type=float, default=1e-3, help="control period [s]")
    args = parser.parse_args(argv)
    poses = [
        np.array([0.3, -0.8, 1.2, -1.0, 0.7, 0.2]),
        np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0]),
        np.array([0.0, -0.3, 0.5, 0.2, -0.4, 0.0]),
    ]
    schemes = [("rk4", 1), ("rk4", 2), ("rk4", 4), ("semi_implicit_euler", 1), ("semi_implicit_euler", 10)]
    for integrator, substeps in schemes:
        for q0 in poses:
            row = energy_drift(integrator, substeps, args.duration, args.dt, q0)
            print(json.dumps({"q0_rad": q0.round(4).tolist(), **row}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
