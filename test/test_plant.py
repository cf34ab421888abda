"""The simulated arm: energy conservation, friction, saturation, bad commands."""

from __future__ import annotations

import numpy as np
import pytest

from ur5_smfc.core.errors import ConfigurationError, InvalidCommandError
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.plant import PlantConfig, PlantState, Ur5Plant, dynamics, friction_torque, saturate
from ur5_smfc.core.robot import FrictionParameters, robot_parameters


@pytest.mark.parametrize(("armature", "substeps"), [(0.1, 1), (0.0, 2)])
def test_unforced_frictionless_arm_keeps_its_energy(armature: float, substeps: int) -> None:
    """Released from rest, 10 s at 1 kHz: total energy within 1e-6 relative (the default
    scheme; the rigid-body model without rotor inertia with two sub-steps)."""
    model = Ur5Model(robot_parameters("kufieta_model_c", armature_kgm2=armature))
    plant = Ur5Plant(model, PlantConfig(substeps=substeps), model.params.friction.with_model("none"))
    kufieta_model = model
    state = PlantState.at_rest(np.array([0.3, -0.8, 1.2, -1.0, 0.7, 0.2]))
    e0 = plant.total_energy(state)
    potentials, drift = [], 0.0
    for _ in range(10_000):
        state = plant.step(state, np.zeros(6)).state
        drift = max(drift, abs(plant.total_energy(state) - e0))
        potentials.append(kufieta_model.potential_energy(state.q))
    swing = np.ptp(potentials)
    assert swing > 10.0  # the arm really fell and swung
    assert np.max(np.abs(state.qd)) > 0.1
    assert drift / swing < 1e-6
    assert state.t_s == pytest.approx(10.0)


def test_friction_dissipates_energy(kufieta_model: Ur5Model) -> None:
    plant = Ur5Plant(kufieta_model)
    state = PlantState.at_rest(np.array([0.3, -0.8, 1.2, -1.0, 0.7, 0.2]))
    energies = [plant.total_energy(state)]
    for _ in range(2000):
        state = plant.step(state, np.zeros(6)).state
        energies.append(plant.total_energy(state))
    assert energies[-1] < energies[0] - 1.0


def test_kufieta_friction_closed_form() -> None:
    f = FrictionParameters(coulomb_nm=np.full(6, 7.2), viscous_nms=np.full(6, 7.2), dead_zone_rad_s=0.02)
    v = np.array([0.0, 0.019, -0.019, 0.5, -0.5, 2.0])
    v_dz = np.abs(v) - 0.02
    expected = np.where(np.abs(v) > 0.02, 7.2 * np.sign(v) * (1 + v_dz), 0.0)  # F sign(v_dz)(1 + |v_dz|)
    np.testing.assert_allclose(friction_torque(v, f), expected)
    assert friction_torque(np.array([1.0] * 6), f.with_model("none")).tolist() == [0.0] * 6
    smooth = friction_torque(np.array([1.0, -1.0, 0.0, 0.0, 0.0, 0.0]), f.with_model("tanh"))
    np.testing.assert_allclose(smooth[:3], [7.2 * np.tanh(100) + 7.2, -(7.2 * np.tanh(100) + 7.2), 0.0])


def test_saturation_clips_and_reports(paper_model: Ur5Model) -> None:
    plant = Ur5Plant(paper_model)
    state = PlantState.at_rest(np.zeros(6))
    command = np.array([500.0, -500.0, 10.0, 40.0, -1e9, 27.9])
    result = plant.step(state, command)
    np.testing.assert_array_equal(result.applied_torque_nm, [150.0, -150.0, 10.0, 28.0, -28.0, 27.9])
    np.testing.assert_array_equal(result.saturated, [True, True, False, True, True, False])
    clipped, flags = saturate(np.array([1.0, 200.0, -200.0, 0, 0, 0]), np.full(6, 150.0))
    assert clipped.tolist() == [1.0, 150.0, -150.0, 0, 0, 0] and flags.tolist() == [False, True, True] + [False] * 3


def test_applied_torque_drives_the_dynamics(paper_model: Ur5Model) -> None:
    # Saturated torque is what reaches the arm: stepping with 500 N m equals stepping with 150.
    plant = Ur5Plant(paper_model)
    state = PlantState.at_rest(np.array([0.0, -1.0, 1.0, 0.0, 0.5, 0.0]))
    a = plant.step(state, np.array([500.0, 0, 0, 0, 0, 0])).state
    b = plant.step(state, np.array([150.0, 0, 0, 0, 0, 0])).state
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.qd, b.qd)


def test_holding_gravity_torque_keeps_the_arm_still(paper_model: Ur5Model) -> None:
    plant = Ur5Plant(paper_model)
    state = PlantState.at_rest(np.array([0.2, -1.2, 1.1, -0.5, 0.4, 0.0]))
    for _ in range(100):
        state = plant.step(state, paper_model.gravity(state.q)).state
    np.testing.assert_allclose(state.qd, 0.0, atol=1e-9)


@pytest.mark.parametrize(
    "command",
    [np.array([0, 0, np.nan, 0, 0, 0]), np.array([np.inf, 0, 0, 0, 0, 0]), np.zeros(5), np.zeros(7), "torque", None],
)
def test_bad_command_raises_and_leaves_state(paper_model: Ur5Model, command: object) -> None:
    plant = Ur5Plant(paper_model)
    state = PlantState(q=np.full(6, 0.1), qd=np.full(6, 0.2), t_s=1.0)
    before = (state.q.copy(), state.qd.copy(), state.t_s)
    with pytest.raises(InvalidCommandError):
        plant.step(state, command)
    assert np.array_equal(state.q, before[0]) and np.array_equal(state.qd, before[1]) and state.t_s == before[2]


def test_states_are_immutable_and_validated() -> None:
    state = PlantState.at_rest(np.zeros(6))
    with pytest.raises(ValueError):
        state.q[0] = 1.0
    with pytest.raises(ValueError, match="finite"):
        PlantState(q=np.full(6, np.nan), qd=np.zeros(6))
    with pytest.raises(ValueError, match="shape"):
        PlantState(q=np.zeros(3), qd=np.zeros(6))


def test_config_validation() -> None:
    with pytest.raises(ConfigurationError, match="plant.dt_s"):
        PlantConfig(dt_s=0.0)
    with pytest.raises(ConfigurationError, match="plant.substeps"):
        PlantConfig(substeps=0)
    with pytest.raises(ConfigurationError, match="plant.integrator"):
        PlantConfig(integrator="euler")  # type: ignore[arg-type]


def test_dynamics_form(paper_model: Ur5Model) -> None:
    plant = Ur5Plant(paper_model)
    x = np.concatenate((np.full(6, 0.3), np.full(6, 0.5)))
    xdot = dynamics(0.0, x, np.zeros(6), plant.params)
    np.testing.assert_array_equal(xdot[:6], x[6:])
    tau_f = friction_torque(x[6:], plant.params.friction)
    np.testing.assert_allclose(xdot[6:], paper_model.forward_dynamics(x[:6], x[6:], -tau_f))
