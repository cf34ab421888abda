"""The ``ur5_identified`` parameter set, ``real_arm*.yaml`` and ``scripts/identify_dynamics.py``.

The tests on the recorded arm skip where ``../shared/data/ur5_recorded`` is absent.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from ur5_smfc.analysis.identification import (
    cross_validate_consistent,
    minimum_diagonal_inertia,
    rms,
    smallest_mass_matrix_eigenvalue,
    standard_parameters,
    target_torque_error,
)
from ur5_smfc.analysis.inertial_parameters import link_parameters, pseudo_inertia
from ur5_smfc.analysis.ur5_logs import load_movement, movement_dirs
from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.experiment import build_experiment, experiment_from_dict, robot_from_config
from ur5_smfc.core.model import Ur5Model
from ur5_smfc.core.plant import PlantState, friction_torque
from ur5_smfc.core.robot import (
    DEFAULT_ARMATURE_KGM2,
    PARAMETER_SET_NAMES,
    UR5_IDENTIFIED_ARMATURE_KGM2,
    UR5_IDENTIFIED_FRICTION,
    robot_parameters,
    ur5_identified_links,
)
from ur5_smfc.core.simulation import simulate
from ur5_smfc.experiment_file import load_experiment

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "identify_dynamics.py"
EXPERIMENTS = ROOT / "config" / "experiments"
PNG = b"\x89PNG\r\n\x1a\n"


def _run(*args: object, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


# ------------------------------------------------------------------ the set


def test_ur5_identified_is_ur5_cb3_with_its_own_links_rotor_inertia_and_friction() -> None:
    assert "ur5_identified" in PARAMETER_SET_NAMES
    ident, cb3 = robot_parameters("ur5_identified"), robot_parameters("ur5_cb3")
    assert ident.name == "ur5_identified"
    for key in ("d_m", "a_m", "alpha_rad"):
        np.testing.assert_array_equal(getattr(ident.dh, key), getattr(cb3.dh, key))
    for a, b in zip(ident.links, ur5_identified_links(), strict=True):
        assert a.mass_kg == b.mass_kg
        np.testing.assert_array_equal(a.com_m, b.com_m)
        np.testing.assert_array_equal(a.inertia_kgm2, b.inertia_kgm2)
    # Model C's cylinders are kept as geometry only (the URDF's visuals): the masses are the identified ones
    for a, b in zip(ident.links, cb3.links, strict=True):
        assert [(c.height_m, c.radius_m, tuple(c.offset_m), c.axis) for c in a.cylinders] == \
            [(c.height_m, c.radius_m, tuple(c.offset_m), c.axis) for c in b.cylinders]
    masses = [k.mass_kg for k in ident.links]
    # what the data cannot see stays Model C's: link 1's mass (the base axis is vertical) and link 2's
    np.testing.assert_allclose(masses[:2], [cb3.links[0].mass_kg, cb3.links[1].mass_kg], rtol=1e-6)
    assert abs(masses[2] - cb3.links[2].mass_kg) > 0.1  # the forearm: 2.56 kg, Model C 2.275 (UR: 2.33)
    np.testing.assert_array_equal(ident.armature_kgm2, UR5_IDENTIFIED_ARMATURE_KGM2)
    assert ident.friction is UR5_IDENTIFIED_FRICTION and ident.friction.model == "kufieta"
    np.testing.assert_array_equal(cb3.armature_kgm2, np.full(6, DEFAULT_ARMATURE_KGM2))
    # Joints 5 and 6 were not identified: Kufieta's friction, as every other set has.
    np.testing.assert_array_equal(ident.friction.coulomb_nm[4:], cb3.friction.coulomb_nm[4:])
    np.testing.assert_array_equal(ident.friction.viscous_nms[4:], cb3.friction.viscous_nms[4:])
    np.testing.assert_array_equal(robot_parameters("ur5_identified", armature_kgm2=0.0).armature_kgm2, np.zeros(6))


def test_the_set_is_physically_consistent() -> None:
    params = robot_parameters("ur5_identified")
    pi = standard_parameters(params)
    for i, link in enumerate(params.links):
        assert link.mass_kg > 0
        eig = np.linalg.eigvalsh(link.inertia_kgm2)
        assert eig[0] > 0, (i, eig)
        # triangle inequalities of the principal moments about the centre of mass, strictly
        assert eig[0] + eig[1] - eig[2] > 1e-6, (i, eig)
        # the pseudo-inertia (joint frame) is positive definite (Wensing et al. 2017)
        j = pseudo_inertia(pi[10 * i: 10 * i + 10])
        assert np.linalg.eigvalsh(j)[0] > 0, (i, np.linalg.eigvalsh(j))
        # and the same pseudo-inertia from the DH-frame data: J' = T J T^T for the frame change T
        fixed = params.dh.fixed_transform(i)
        j_dh = pseudo_inertia(link_parameters(link.mass_kg, link.com_m, link.inertia_kgm2))
        np.testing.assert_allclose(fixed @ j_dh @ fixed.T, j, atol=1e-12)
    assert np.all(params.armature_kgm2 > 0)


def test_mass_matrix_is_symmetric_positive_definite_on_10000_configurations() -> None:
    low, defect = smallest_mass_matrix_eigenvalue(robot_parameters("ur5_identified"), n_samples=10000, seed=0)
    # bounded below by the smallest rotor inertia (M = M_links + diag(I_a), M_links >= 0)
    assert low >= min(UR5_IDENTIFIED_ARMATURE_KGM2) * (1 - 1e-9) and defect < 1e-9, (low, defect)
    rigid = smallest_mass_matrix_eigenvalue(robot_parameters("ur5_identified", armature_kgm2=0.0), n_samples=2000)
    assert rigid[0] > 0  # the links alone: positive definite too (every link consistent, with mass)


def test_inverse_dynamics_of_the_set_includes_its_rotor_inertia(rng: np.random.Generator) -> None:
    # Pinocchio's rnea adds model.armature * qdd: the check of the public API equals eq. (1).
    model = Ur5Model(robot_parameters("ur5_identified"))
    rigid = Ur5Model(robot_parameters("ur5_identified", armature_kgm2=0.0))
    for _ in range(20):
        q, qd, qdd = rng.uniform(-np.pi, np.pi, 6), rng.normal(size=6), rng.normal(scale=10.0, size=6)
        tau = model.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(tau, model.mass_matrix(q) @ qdd + model.coriolis(q, qd) + model.gravity(q), atol=1e-9)
        np.testing.assert_allclose(tau - rigid.inverse_dynamics(q, qd, qdd), np.asarray(UR5_IDENTIFIED_ARMATURE_KGM2) * qdd,
                                   atol=1e-9)


def test_robot_section_selects_the_set_and_keeps_its_rotor_inertia() -> None:
    params = robot_from_config({"parameter_set": "ur5_identified"})
    np.testing.assert_array_equal(params.armature_kgm2, UR5_IDENTIFIED_ARMATURE_KGM2)
    np.testing.assert_array_equal(robot_from_config({}).armature_kgm2, np.full(6, DEFAULT_ARMATURE_KGM2))
    np.testing.assert_array_equal(robot_from_config({"parameter_set": "ur5_identified", "armature_kgm2": 0.5}).armature_kgm2,
                                  np.full(6, 0.5))
    with pytest.raises(ConfigurationError, match="robot.parameter_set"):
        robot_from_config({"parameter_set": "ur5_identifed"})
    with pytest.raises(ConfigurationError, match="robot.armature_kgm2"):
        robot_from_config({"parameter_set": "ur5_identified", "armature_kgm2": -1.0})
    with pytest.raises(ConfigurationError, match="robot"):
        robot_parameters("nope")


def test_the_hardware_plant_and_the_nominal_model_come_from_the_set() -> None:
    # The sections the nodes parse (robot.parameter_set: ur5_identified) build the plant with
    # the identified friction and the controller's model from the same set, scaled.
    config = experiment_from_dict({"robot": {"parameter_set": "ur5_identified"},
                                   "trajectory": {"kind": "paper_2", "radius_m": 0.1, "duration_s": 0.01}})
    exp = build_experiment(config)
    assert exp.model.params.name == "ur5_identified"
    q = np.array([0.3, -1.2, 1.0, -1.4, -1.6, 0.2])
    qd = np.array([0.5, -0.8, 1.0, -0.3, 0.6, -1.0])
    step = exp.plant.step(PlantState(q=q, qd=qd), exp.model.inverse_dynamics(q, qd, np.zeros(6)))
    np.testing.assert_allclose(step.friction_torque_nm, friction_torque(qd, UR5_IDENTIFIED_FRICTION), rtol=1e-12)
    ratio = exp.nominal.mass_matrix(q) / exp.model.mass_matrix(q)
    assert np.all(np.abs(ratio - 1.0) <= 0.1 + 1e-12)


# ------------------------------------------------------------------ real_arm*.yaml


def test_real_arm_gains_follow_the_rules_for_the_set() -> None:
    smfc = load_experiment(EXPERIMENTS / "real_arm.yaml")
    smc = load_experiment(EXPERIMENTS / "real_arm_smc.yaml")
    pd = load_experiment(EXPERIMENTS / "real_arm_pd.yaml")
    for cfg in (smfc, smc, pd):
        assert cfg.section("robot") == {"parameter_set": "ur5_identified"}
        assert cfg.section("uncertainty")["max_relative_error"] == 0.1
        assert cfg.section("trajectory") == smfc.section("trajectory")
        assert cfg.section("plant") == smfc.section("plant")
    c = smfc.section("controller")
    m_min = minimum_diagonal_inertia(robot_parameters("ur5_identified"))
    m_design = np.asarray(c["theta0_nm_s_rad"]) * smfc.dt_s / 0.5
    assert np.all(m_design <= m_min) and np.all(m_design >= 0.99 * m_min)  # m_min rounded down
    np.testing.assert_allclose(c["psi0_nm"], 1.15 * UR5_IDENTIFIED_FRICTION.coulomb_nm, rtol=1e-9)
    np.testing.assert_allclose(c["psi_max_nm"], 2 * np.asarray(c["psi0_nm"]), rtol=1e-9)
    np.testing.assert_allclose(c["theta_max_nm_s_rad"], 2 * np.asarray(c["theta0_nm_s_rad"]), rtol=1e-9)
    s = smc.section("controller")
    np.testing.assert_allclose(s["switching_gain_nm"], c["psi0_nm"], rtol=1e-12)
    np.testing.assert_allclose(s["linear_gain_nm_s_rad"], c["theta0_nm_s_rad"], rtol=1e-12)
    np.testing.assert_allclose(s["boundary_layer_rad_s"], np.asarray(c["psi0_nm"]) / c["theta0_nm_s_rad"], rtol=1e-4)
    p = pd.section("controller")
    np.testing.assert_allclose(p["kd_nm_s_rad"], c["theta0_nm_s_rad"], rtol=1e-12)
    np.testing.assert_allclose(p["kp_nm_rad"], c["lambda"] * np.asarray(c["theta0_nm_s_rad"]), rtol=1e-12)
    # Everything else is the default experiment's SMFC.
    default = load_experiment(EXPERIMENTS / "default.yaml").section("controller")
    changed = {k for k in default if default[k] != c[k]}
    assert changed == {"psi0_nm", "psi_max_nm", "theta0_nm_s_rad", "theta_max_nm_s_rad"}


def test_real_arm_runs_in_process() -> None:
    base = load_experiment(EXPERIMENTS / "real_arm.yaml")
    config = base.with_changes(trajectory={**base.section("trajectory"), "duration_s": 0.3})
    result = simulate(config)
    metrics = result.metrics()
    assert metrics.position_error_m < 1e-4
    assert np.all(np.abs(result.tau) <= result.torque_limit_nm + 1e-9)


# ------------------------------------------------------------------ the script


@pytest.mark.stack
def test_script_help_and_missing_data(tmp_path: Path) -> None:
    proc = _run("--help")
    assert proc.returncode == 0 and "--data" in proc.stdout and "ur5_identified.yaml" in proc.stdout
    proc = _run("--data", tmp_path / "nowhere", "--out", tmp_path / "out")
    assert proc.returncode == 2
    assert "nowhere" in proc.stderr and "at least two recorded movements" in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.stack
def test_script_names_a_malformed_log(tmp_path: Path, recorded_data_dir: Path) -> None:
    for directory in movement_dirs(recorded_data_dir):
        copy = tmp_path / "data" / directory.name
        copy.mkdir(parents=True)
        for f in directory.glob("log_*.csv"):
            (copy / f.name).write_bytes(f.read_bytes())
    (tmp_path / "data" / movement_dirs(recorded_data_dir)[0].name / "log_i_actual.csv").write_text("0.0, 1, 2\n")
    proc = _run("--data", tmp_path / "data", "--out", tmp_path / "out", "--no-figures")
    assert proc.returncode == 2 and "log_i_actual.csv" in proc.stderr and "7 columns" in proc.stderr


@pytest.fixture(scope="module")
def identified_report(tmp_path_factory: pytest.TempPathFactory, recorded_data_dir: Path) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("identification")
    proc = _run("--data", recorded_data_dir, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "rotor inertia [kg m^2]" in proc.stdout
    return out, json.loads((out / "report.json").read_text())


@pytest.mark.stack
def test_script_reproduces_the_shipped_set(identified_report: tuple[Path, dict]) -> None:
    out, report = identified_report
    match = report["shipped_set_matches_fit"]
    assert match["mass_kg_max_abs_difference"] < 1e-6 and match["first_moment_kgm_max_abs_difference"] < 1e-6
    assert match["inertia_kgm2_max_abs_difference"] < 1e-6 and match["armature_max_abs_difference_kgm2"] < 1e-6
    assert match["torque_max_abs_difference_nm"] < 1e-5
    assert match["friction_max_abs_difference_nm"] < 1e-2
    params = yaml.safe_load((out / "ur5_identified.yaml").read_text())
    np.testing.assert_allclose(params["armature_kgm2"], UR5_IDENTIFIED_ARMATURE_KGM2, atol=1e-6)
    shipped = robot_parameters("ur5_identified")
    for link, ref in zip(params["links"], shipped.links, strict=True):
        assert link["mass_kg"] == pytest.approx(ref.mass_kg, abs=1e-6)
        np.testing.assert_allclose(link["com_m"], ref.com_m, atol=1e-6)
        i = ref.inertia_kgm2
        np.testing.assert_allclose(link["inertia_kgm2"], [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]], atol=1e-7)
    np.testing.assert_allclose(params["friction"]["coulomb_nm"], UR5_IDENTIFIED_FRICTION.coulomb_nm, atol=1e-2)
    np.testing.assert_allclose(params["friction"]["viscous_nms"], UR5_IDENTIFIED_FRICTION.viscous_nms, atol=1e-2)
    kept = params["friction"]["identified_joints"]
    assert set(kept) | set(params["friction"]["not_identified"]) == set(range(1, 7))
    for joint, reason in params["friction"]["not_identified"].items():
        assert "k =" in reason and "Kufieta" in reason, (joint, reason)
    assert params["base_parameters"]["count"] == len(params["base_parameters"]["values"]) == 40


@pytest.mark.stack
def test_script_cross_validation_and_consistency(identified_report: tuple[Path, dict]) -> None:
    _, report = identified_report
    folds = report["cross_validation"]
    assert len(folds) == 2 and {f["held_out"] for f in folds} == set(report["movements"])
    for f in folds:
        assert np.all(np.array(f["rms_consistent_nm"]) <= 0.01), f
        assert np.all(np.array(f["rms_consistent_nm"]) < 0.2 * np.array(f["rms_rotor_only_nm"]) + 1e-3)
    cs = report["consistent_set"]
    assert all(link["consistent"] and link["mass_kg"] > 0 and link["triangle_margin_kgm2"] > 0 for link in cs["links"])
    assert cs["mass_matrix"]["configurations"] == 10000 and cs["mass_matrix"]["min_eigenvalue_kgm2"] > 0
    assert report["base_parameters"]["condition_number_scaled"] < 100
    for joint in report["friction"]["joints"]:
        lo, hi = joint["ci95"]["torque_constant_nm_a"]
        assert lo < joint["torque_constant_nm_a"] < hi


@pytest.mark.stack
def test_script_writes_report_and_figures(identified_report: tuple[Path, dict]) -> None:
    out, report = identified_report
    md = (out / "report.md").read_text()
    for text in ("## Base parameters", "95 % interval", "## The physically consistent set", "## Cross-validation",
                 "## Friction", "held-out RMS", "## Fast motion", "## Inertia-dependent gains"):
        assert text in md
    names = {Path(f).name for f in report["figures"]}
    for mv in report["movements"]:
        for kind in ("torque", "residual", "current"):
            assert f"{kind}_{mv}.png" in names
    assert "cross_validation.png" in names
    for f in report["figures"]:
        assert (out / f).read_bytes()[:8] == PNG


def test_the_public_check_on_the_recorded_movements(recorded_data_dir: Path) -> None:
    # The acceptance check's form: Ur5Model(robot_parameters("ur5_identified")).inverse_dynamics
    # at (q, qd, qdd)_target against log_m_target (here on the movements it was fitted on: the
    # rotor-only fit on Model C links left 0.03 to 0.1 N m on joints 1 to 3).
    model = Ur5Model(robot_parameters("ur5_identified"))
    for directory in movement_dirs(recorded_data_dir):
        mv = load_movement(directory)
        tau = np.array([model.inverse_dynamics(q, qd, qdd)
                        for q, qd, qdd in zip(mv["q_target"], mv["qd_target"], mv["qdd_target"], strict=True)])
        err = rms(tau - mv["m_target"])
        np.testing.assert_allclose(err, rms(target_torque_error(model, mv)), rtol=1e-12)
        assert np.all(err <= 1e-3), (directory.name, err)


def test_cross_validation_between_the_recorded_movements(recorded_data_dir: Path) -> None:
    # Identified on one shared movement, the consistent set predicts the other's target
    # torque within 0.01 N m RMS on every joint, both ways (the bar; here below 1e-3).
    movements = [load_movement(d) for d in movement_dirs(recorded_data_dir)]
    kin = robot_parameters("ur5_cb3")
    folds = cross_validate_consistent(movements, kin, kin)
    assert len(folds) == 2
    for f in folds:
        assert np.all(f.rms_held_out_nm <= 0.01), (f.held_out, f.rms_held_out_nm)
        assert np.all(f.rms_held_out_nm <= 2e-3), (f.held_out, f.rms_held_out_nm)


# ------------------------------------------------------------------ the hardware node


@pytest.mark.stack
def test_the_hardware_node_selects_the_set(tmp_path: Path) -> None:
    import time

    from ur5_smfc.launch.environment import acquire_domain
    from ur5_smfc.launch.process import NodeProcess

    with acquire_domain() as lease:
        bad = NodeProcess("ur5_hardware", domain=lease, log_dir=tmp_path, label="bad",
                          parameters={"robot.parameter_set": "ur5_identifed"})
        with bad:
            assert bad.wait(timeout_s=30.0) == 2
        log = bad.stderr_path.read_text() + bad.stdout_path.read_text()
        assert "robot.parameter_set='ur5_identifed' is invalid" in log and "ur5_identified" in log
        good = NodeProcess("ur5_hardware", domain=lease, log_dir=tmp_path, label="good",
                           parameters={"robot.parameter_set": "ur5_identified"})
        with good:
            deadline = time.monotonic() + 30.0
            text = ""
            while "ready" not in text and time.monotonic() < deadline and good.is_alive():
                time.sleep(0.1)
                text = good.stderr_path.read_text() + good.stdout_path.read_text()
            assert good.is_alive() and "ready" in text, text
    assert "ur5_identified" in text


@pytest.mark.stack
def test_reproduce_table3_runs_the_real_arm_files(tmp_path: Path) -> None:
    out = tmp_path / "real_arm"
    files = {k: EXPERIMENTS / f for k, f in (("smfc", "real_arm.yaml"), ("smc", "real_arm_smc.yaml"),
                                              ("pd", "real_arm_pd.yaml"))}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "reproduce_table3.py"), "--out", str(out), "--no-trajectory1",
         "--trajectory2", str(files["smfc"]), "--smfc", str(files["smfc"]), "--smc", str(files["smc"]),
         "--pd", str(files["pd"]), "--seeds", "2", "--duration", "0.1", "--jobs", "2", "--no-figures", "--quiet"],
        capture_output=True, text=True, timeout=300, cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    table = json.loads((out / "table3.json").read_text())
    assert list(table["trajectories"]) == ["trajectory_2"]
    assert table["conditions"]["robot"] == "ur5_identified"
    np.testing.assert_allclose(table["conditions"]["armature_kgm2"], UR5_IDENTIFIED_ARMATURE_KGM2)
    assert list(table["trajectories"]["trajectory_2"]["laws"]) == ["pd", "smc", "smfc"]
