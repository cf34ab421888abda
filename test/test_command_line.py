"""The node executables' command line read as rcl reads it, without rcl's silent drops
(``ur5_smfc.nodes.command_line``), and the one-line start-up errors' wording (issue 31)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.nodes.command_line import matches_node, parse_command_line, parse_value, ros_scalar

ROOT = Path(__file__).resolve().parents[1]
FILE = ["--ros-args", "--params-file", str(ROOT / "config" / "ur5_smfc.yaml")]


@pytest.mark.parametrize(("text", "value"), [
    ("true", True), ("Yes", True), ("OFF", False), ("12", 12), ("+3", 3), ("0x10", 16), ("1.", 1.0), ("-.5", -0.5),
    ("1e-3", 1e-3), ("1e3", 1000.0), ("inf", float("inf")), ("abc", "abc"), ("1_000", "1_000"), ("0o7", "0o7"),
    ("flase", "flase"), ("1:2", "1:2"),
])
def test_scalars_are_typed_as_rcl_types_them(text: str, value: object) -> None:
    """Measured with rclpy 7.1's ``-p x:=<text>`` (the module docstring)."""
    got = ros_scalar(text)
    assert got == value and type(got) is type(value)


def test_a_quoted_scalar_is_a_string() -> None:
    assert parse_value("x", "'yes'") == "yes" and parse_value("x", '"1.0"') == "1.0"
    assert parse_value("x", "[1, 2]") == [1, 2] and parse_value("x", "[a, 'b']") == ["a", "b"]


@pytest.mark.parametrize(("text", "words"), [
    ("~", "a null is no ROS parameter value"), ("", "a value after ':='"), ("[]", "a non-empty list"),
    ("[0, 1.5]", "one type (write 0.0, not 0)"), ("[[1]]", "no nested list"), ("{a: 1}", "not a mapping"),
    ("[1,", "a YAML value"),
])
def test_what_no_ros_parameter_holds_is_refused_naming_it(text: str, words: str) -> None:
    with pytest.raises(ConfigurationError, match=r"^x=") as err:
        parse_value("x", text)
    assert words in str(err.value)


@pytest.mark.parametrize(("rule", "name", "value"), [
    ("dt_s:=abc", "dt_s", "abc"), ("use_sim_time:=flase", "use_sim_time", "flase"),
    ("plant.friction:=[1,2]", "plant.friction", [1, 2]), ("initial_positions:=[1,2,3,4,5,6]", "initial_positions",
                                                          [1, 2, 3, 4, 5, 6]),
])
def test_a_later_rule_of_another_type_replaces_the_file_s_value(rule: str, name: str, value: object) -> None:
    """rcl keeps the file's value in each of these cases (issue 31); here the rule wins."""
    line = parse_command_line("ur5_hardware", [*FILE, "-p", rule])
    assert line.parameters[name] == value and line.sources[name] == "-p"
    assert line.parameters["robot.parameter_set"] == "paper"  # the rest of the file is there


def test_order_and_node_entries_decide_as_in_rcl(tmp_path: Path) -> None:
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    dt_s: 0.001\n    max_steps: 7\n"
                      "ur5_hardware:\n  ros__parameters:\n    max_steps: 9\n    plant: {friction: none}\n"
                      "smfc_controller:\n  ros__parameters:\n    law: pd\n")
    before = parse_command_line("ur5_hardware", ["--ros-args", "-p", "dt_s:=0.002", "--params-file", str(params)])
    assert before.parameters["dt_s"] == 0.001  # the file, after the rule, wins
    line = parse_command_line("ur5_hardware", ["--ros-args", "--params-file", str(params), "-p", "max_steps:=3"])
    assert line.parameters["max_steps"] == 9  # the node's own entry beats /** (where -p goes)
    assert "law" not in line.parameters and line.parameters["plant.friction"] == "none"
    assert line.named == {"max_steps", "plant.friction"}
    renamed = parse_command_line("ur5_hardware", ["--ros-args", "-r", "__node:=smfc_controller", "--params-file",
                                                  str(params)])
    assert renamed.node_name == "smfc_controller" and renamed.parameters["law"] == "pd"


def test_node_entries_match_as_rcl_matches_them() -> None:
    assert matches_node("/**", "/ur5_hardware") and matches_node("/**", "/a/b/ur5_hardware")
    assert matches_node("ur5_hardware", "/ur5_hardware") and matches_node("/ur5_hardware", "/ur5_hardware")
    assert matches_node("/ur5/*", "/ur5/ur5_hardware") and matches_node("/**/ur5_hardware", "/a/ur5_hardware")
    assert not matches_node("smfc_controller", "/ur5_hardware") and not matches_node("/ur5/*", "/ur5_hardware")


def test_nested_node_entries_of_a_file_are_read(tmp_path: Path) -> None:
    params = tmp_path / "p.yaml"
    params.write_text("ur5:\n  ur5_hardware:\n    ros__parameters:\n      max_steps: 4\n")
    line = parse_command_line("ur5_hardware", ["--ros-args", "-r", "__ns:=/ur5", "--params-file", str(params)])
    assert line.full_name == "/ur5/ur5_hardware" and line.parameters == {"max_steps": 4}


@pytest.mark.parametrize(("argv", "message"), [
    (["--version", *FILE], "argument='--version' is invalid: expected only -h/--help, then --ros-args"),
    (["--ros-args", "-p", "dt_s:=1", "--", "extra"], "argument='extra' is invalid"),
    (["--ros-args", "--params-file", "/nonexistent/p.yaml"],
     "--params-file='/nonexistent/p.yaml' is invalid: expected an existing parameter file (no such file)"),
    (["--ros-args", "--bogus"], "--ros-args='--bogus' is invalid: expected an argument rcl knows"),
    (["--ros-args", "-p"], "-p=None is invalid: expected a value after -p"),
    (["--ros-args", "-p", "dt_s=1"], "-p='dt_s=1' is invalid: expected a parameter rule NAME:=VALUE"),
])
def test_arguments_the_node_does_not_take_are_refused_in_one_line(argv: list[str], message: str) -> None:
    with pytest.raises(ConfigurationError) as err:
        parse_command_line("ur5_hardware", argv)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


@pytest.mark.parametrize(("text", "words"), [
    ("a: [1,\n", "expected a YAML parameter file (while parsing a flow node: expected the node content, but found '<stream end>' at line 2, column 1)"),
    ("- 1\n- 2\n", "a ROS parameter file ({node: {ros__parameters: {...}}}"),
    ("ur5_hardware: {dt_s: 0.001}\n", "ur5_hardware holds 'dt_s', not a node's ros__parameters"),
    ("/**:\n  ros__parameters:\n    initial_positions: [0, -1.5, 0, 0, 0, 0]\n", "one type (write 0.0, not 0)"),
])
def test_a_malformed_parameter_file_is_refused_in_one_line(tmp_path: Path, text: str, words: str) -> None:
    params = tmp_path / "p.yaml"
    params.write_text(text)
    with pytest.raises(ConfigurationError) as err:
        parse_command_line("ur5_hardware", ["--ros-args", "--params-file", str(params)])
    assert words in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_help_and_logging_flags_are_taken() -> None:
    line = parse_command_line("ur5_hardware", ["-h", "--ros-args", "--log-level", "debug", "--disable-rosout-logs"])
    assert line.own == ["-h"] and line.parameters == {}


# ---------------------------------------------------------------------------- the table's checks and messages
def test_the_table_checks_every_source_before_rclpy() -> None:
    from ur5_smfc.nodes.parameters import check_command_line
    from ur5_smfc.nodes.settings import HARDWARE

    for rule, message in (("dt_s:=abc", "dt_s='abc' is invalid: expected a number"),
                          ("use_sim_time:=flase", "use_sim_time='flase' is invalid: expected true or false"),
                          ("dt_s:=5", "dt_s=5.0 is invalid: expected a value in [0.0001, 0.01]")):
        with pytest.raises(ConfigurationError, match=message.replace("[", r"\[").replace("(", r"\(")):
            check_command_line(parse_command_line("ur5_hardware", [*FILE, "-p", rule]), HARDWARE)
    check_command_line(parse_command_line("ur5_hardware", FILE), HARDWARE)


def test_an_unknown_section_key_gets_the_nearest_one() -> None:
    from ur5_smfc.nodes.parameters import UnknownParameterError, explain

    err = ConfigurationError("controller.lamda", 3.0, "no such key for law 'smfc'; accepted: delta, gamma, lambda")
    text = str(explain(err, "smfc_controller"))
    assert text == ("controller.lamda=3.0 is not a key of smfc_controller's controller section; did you mean "
                    "controller.lambda? (for law 'smfc'; accepted: delta, gamma, lambda)")
    plain = ConfigurationError("robot.sett", "x", "one of the keys armature_kgm2, parameter_set")
    assert "did you mean" not in str(explain(plain, "ur5_hardware"))
    other = ConfigurationError("dt_s", 0.5, "a value in [0.0001, 0.01]")
    assert explain(other, "ur5_hardware") is other
    unknown = UnknownParameterError("torque_limt_nm", 10, "ur5_hardware", "", "`ur5_hardware --help` lists them")
    assert str(unknown) == "torque_limt_nm=10 is not a parameter of ur5_hardware (`ur5_hardware --help` lists them)"
    assert isinstance(unknown, ConfigurationError)
