"""Strict start-up of every node executable (issue 31): a bad value is refused whatever its
source and whatever the parameter file says; a missing or malformed parameter file and an
argument the program does not take get one line and exit status 2; an unknown name or
section key gets the nearest known one. Each case runs the executable as a user would."""

from __future__ import annotations

from pathlib import Path

import pytest

from ur5_smfc.launch.environment import acquire_domain
from ur5_smfc.launch.process import NodeProcess

pytestmark = pytest.mark.stack

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "config" / "ur5_smfc.yaml")
FILE = ["--ros-args", "--params-file", PARAMS]
DEADLINE_S = 60.0
NODES = ("ur5_hardware", "smfc_controller", "ekf_ik", "trajectory_publisher", "bag_recorder")


def refusal(tmp_path: Path, executable: str, argv: list[str]) -> str:
    """Run ``executable argv``; assert exit status 2 and one line of output; return it."""
    with acquire_domain() as lease:
        process = NodeProcess(executable, domain=lease, log_dir=tmp_path, args=argv)
        with process:
            status = process.wait(timeout_s=DEADLINE_S)
    lines = (process.stderr_path.read_text() + process.stdout_path.read_text()).strip().splitlines()
    assert status == 2 and len(lines) == 1, (status, lines)
    assert "invalid configuration: " in lines[0] and "Traceback" not in lines[0], lines
    return lines[0].split("invalid configuration: ", 1)[1]


@pytest.mark.parametrize(("rule", "message"), [
    ("dt_s:=abc", "dt_s='abc' is invalid: expected a number"),
    ("use_sim_time:=abc", "use_sim_time='abc' is invalid: expected true or false"),
    ("use_sim_time:=flase", "use_sim_time='flase' is invalid: expected true or false"),
    ("plant.friction:=[1,2]", "plant.friction=[1, 2] is invalid: expected 'kufieta', 'tanh' or 'none'"),
], ids=["dt_s", "use_sim_time", "use_sim_time_typo", "plant.friction"])
def test_the_issues_silent_rules_over_the_file_exit_2_with_one_line(tmp_path: Path, rule: str, message: str) -> None:
    """rcl dropped each of these for the file's value (the node started normally)."""
    assert refusal(tmp_path, "ur5_hardware", [*FILE, "-p", rule]) == message


def test_a_rule_of_another_type_than_the_file_s_is_used_not_dropped(tmp_path: Path) -> None:
    """-p initial_positions:=[...] in integers: rcl kept the file's floats; now the rule's
    values are the node's (and out of its limits here, so refused naming them)."""
    message = refusal(tmp_path, "ur5_hardware", [*FILE, "-p", "initial_positions:=[0,0,4,0,0,0]"])
    assert message == ("initial_positions=[0.0, 0.0, 4.0, 0.0, 0.0, 0.0] is invalid: expected joint angles within "
                       "the position limits")


@pytest.mark.parametrize("executable", NODES)
def test_a_missing_parameter_file_exits_2_with_one_line(tmp_path: Path, executable: str) -> None:
    missing = tmp_path / "missing.yaml"
    assert refusal(tmp_path, executable, ["--ros-args", "--params-file", str(missing)]) == (
        f"--params-file='{missing}' is invalid: expected an existing parameter file (no such file)")


def test_an_unparsable_parameter_file_exits_2_with_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    dt_s: [0.001\n")
    message = refusal(tmp_path, "smfc_controller", ["--ros-args", "--params-file", str(bad)])
    assert message.startswith(f"--params-file='{bad}' is invalid: expected a YAML parameter file (while parsing a "
                              "flow sequence"), message


@pytest.mark.parametrize("executable", NODES)
def test_an_unknown_argument_exits_2_with_one_line(tmp_path: Path, executable: str) -> None:
    message = refusal(tmp_path, executable, ["--version", *FILE])
    assert message.startswith("argument='--version' is invalid: expected only -h/--help, then --ros-args"), message
    assert f"`{executable} --help` lists the parameters" in message


def test_an_unknown_ros_argument_exits_2_with_one_line(tmp_path: Path) -> None:
    message = refusal(tmp_path, "ekf_ik", [*FILE, "--param-file", PARAMS])
    assert message.startswith("--ros-args='--param-file' is invalid: expected an argument rcl knows"), message


@pytest.mark.parametrize(("executable", "rule", "message"), [
    ("ur5_hardware", "torque_limt_nm:=10",
     "torque_limt_nm=10 is not a parameter of ur5_hardware (`ur5_hardware --help` lists them)"),
    ("ur5_hardware", "comand_timeout_s:=0.1", "comand_timeout_s=0.1 is not a parameter of ur5_hardware; did you "
                                              "mean command_timeout_s? (`ur5_hardware --help` lists them)"),
    ("smfc_controller", "controller.lamda:=40.0",
     "controller.lamda=40.0 is not a key of smfc_controller's controller section; did you mean controller.lambda? "
     "(for law 'smfc'; accepted: boundary_layer_rad_s, delta, feedforward, fuzzy_linear, fuzzy_switching, gamma, "
     "lambda, psi0_nm, psi_max_nm, rho, switching, theta0_nm_s_rad, theta_max_nm_s_rad)"),
    ("ur5_hardware", "robot.parameter_sett:=paper", "robot.parameter_sett='paper' is not a key of ur5_hardware's "
                                                    "robot section; did you mean robot.parameter_set? (accepted: "
                                                    "armature_kgm2, parameter_set)"),
], ids=["unknown", "misspelt", "nested", "robot"])
def test_unknown_names_get_the_nearest_known_one(tmp_path: Path, executable: str, rule: str, message: str) -> None:
    assert refusal(tmp_path, executable, [*FILE, "-p", rule]) == message
