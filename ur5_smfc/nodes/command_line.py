"""A node executable's command line read as rcl reads it, before rclpy: the program's own
arguments, the ``--ros-args`` rules, and the parameter values this node gets from them.

rcl parses ``--params-file`` files and ``-p NAME:=VALUE`` rules into one table in argument
order, and a later value of another type than the first one is dropped without a word
(measured with rclpy 7.1: ``--params-file config/ur5_smfc.yaml -p dt_s:=abc`` gives the
file's 0.001; ``-p use_sim_time:=abc`` the file's true; ``-p plant.friction:=[1,2]`` the
file's ``kufieta``; ``-p initial_positions:=[1,2,3,4,5,6]`` the file's floats; the same rules
without the file give the bad values, which the checks refuse). :func:`parse_command_line`
reads the same arguments itself: every file and rule in order, a later value replacing an
earlier one whatever its type, the entries matched to the node as rcl matches them (the
node's full name, ``/**``, ``*``; in the order the entries first appear, so that a file's
node-specific entry beats a ``-p`` in ``/**``, as in rcl). The nodes then declare these values
(``parameter_overrides`` of the Node, which replace rcl's), so no value is lost and a bad one
is refused by the checks whatever its source.

Scalars are typed as rcl types them (measured): ``true``/``yes``/``on`` and ``false``/
``no``/``off`` (lower, Title or UPPER case) are booleans, ``12``, ``+3``, ``0x10`` integers,
``1.``, ``-.5``, ``1e-3``, ``inf``, ``.nan`` floats, a quoted or any other scalar a string.
What rcl or rclpy cannot hold is refused here in one line instead of a traceback: a null, an
empty list, a list of mixed types (``[0, 1.5]``: write ``0.0``), a list of lists.

Plain Python (YAML only): no rclpy, so that a mistake is refused before anything starts.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ur5_smfc.core.errors import ConfigurationError

__all__ = [
    "CommandLine", "ROS_FLAGS_WITH_VALUE", "ROS_FLAGS", "parse_command_line", "parse_value", "ros_scalar",
    "matches_node",
]

#: rcl's ``--ros-args`` flags that take a value (the next argument).
ROS_FLAGS_WITH_VALUE = ("-p", "--param", "-r", "--remap", "--params-file", "-e", "--enclave", "--log-level",
                        "--log-config-file", "--log-file-name")
#: rcl's ``--ros-args`` flags without a value.
ROS_FLAGS = ("--enable-rosout-logs", "--disable-rosout-logs", "--enable-stdout-logs", "--disable-stdout-logs",
             "--enable-external-lib-logs", "--disable-external-lib-logs")
#: The program's own arguments.
OWN_FLAGS = ("-h", "--help")
_WILDCARD = "/**"

_TRUE = {"true", "True", "TRUE", "yes", "Yes", "YES", "on", "On", "ON"}
_FALSE = {"false", "False", "FALSE", "no", "No", "NO", "off", "Off", "OFF"}
_INT = re.compile(r"[+-]?(?:0[xX][0-9a-fA-F]+|[0-9]+)")
_FLOAT = re.compile(r"[+-]?(?:[0-9]+\.[0-9]*(?:[eE][+-]?[0-9]+)?|\.[0-9]+(?:[eE][+-]?[0-9]+)?|[0-9]+[eE][+-]?[0-9]+"
                    r"|\.?inf(?:inity)?|\.?nan)", re.IGNORECASE)
_ARGUMENTS_HINT = ("only -h/--help, then --ros-args with --params-file FILE, -p NAME:=VALUE, -r FROM:=TO, "
                   "--log-level LEVEL")


@dataclass
class CommandLine:
    """What a node's command line says.

    Attributes:
        executable: the node executable's name.
        node_name: the node's name (``-r __node:=`` applied).
        namespace: its namespace (``-r __ns:=`` applied; ``/`` by default).
        own: the program's own arguments (outside ``--ros-args``).
        params_files: the ``--params-file`` files, in order.
        parameters: every parameter this node gets, by dotted name, as rcl types it (the
            last value given wins).
        sources: for each name, where its value came from (``-p`` or the file's path).
        named: the names given to this node by its own name (not a wildcard entry).
    """

    executable: str
    node_name: str
    namespace: str = "/"
    own: list[str] = field(default_factory=list)
    params_files: list[Path] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    named: set[str] = field(default_factory=set)

    @property
    def full_name(self) -> str:
        """``/namespace/node_name``."""
        return f"{self.namespace.rstrip('/')}/{self.node_name}"


def ros_scalar(text: str, quoted: bool = False) -> bool | int | float | str:
    """A YAML scalar typed as rcl types it (module docstring)."""
    if quoted:
        return text
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    if _INT.fullmatch(text):
        return int(text, 16) if "x" in text.lower() else int(text, 10)
    if _FLOAT.fullmatch(text):
        return float(text.replace(".", "", 1) if "inf" in text.lower() or "nan" in text.lower() else text)
    return text


def _typed(node: yaml.Node, name: str) -> Any:
    """A composed YAML node as rcl reads it; refuses what a ROS parameter cannot hold."""
    if isinstance(node, yaml.ScalarNode):
        if node.style is None and node.value in ("", "~", "null", "Null", "NULL"):
            raise ConfigurationError(name, None, "a value (a null is no ROS parameter value)")
        return ros_scalar(node.value, quoted=node.style is not None)
    if isinstance(node, yaml.SequenceNode):
        if not node.value:
            raise ConfigurationError(name, [], "a non-empty list (ROS cannot type an empty one)")
        items = []
        for item in node.value:
            if not isinstance(item, yaml.ScalarNode):
                raise ConfigurationError(name, yaml.safe_load(yaml.serialize(node)), "a list of numbers, booleans or "
                                         "strings (a ROS parameter holds no nested list or mapping)")
            items.append(_typed(item, name))
        kinds = {type(x) for x in items}
        if len(kinds) > 1:
            hint = " (write 0.0, not 0)" if kinds == {int, float} else ""
            raise ConfigurationError(name, items, f"a list of values of one type{hint}")
        return items
    raise ConfigurationError(name, "{...}", "a value, not a mapping (nested keys are written NAME.KEY:=VALUE)")


def parse_value(name: str, text: str) -> Any:
    """The value of a ``-p NAME:=VALUE`` rule, typed as rcl types it.

    Raises:
        ConfigurationError: a value no ROS parameter can hold (see :func:`_typed`).
    """
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        raise ConfigurationError(name, text, f"a YAML value ({_first_line(exc)})") from exc
    if node is None:
        raise ConfigurationError(name, text, "a value after ':='")
    return _typed(node, name)


def _first_line(exc: yaml.YAMLError) -> str:
    """A YAML error in a few words: what, and where (line, column)."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        return f"{exc.context + ': ' if exc.context else ''}{exc.problem}{where}"
    return " ".join(str(exc).split())


def matches_node(key: str, full_name: str) -> bool:
    """Whether a parameter file's node entry ``key`` (``/**``, ``name``, ``/ns/*``...)
    applies to the node ``full_name`` (``/ns/name``), as rcl matches it."""
    key = key if key.startswith("/") else "/" + key
    pattern = ""
    i = 0
    while i < len(key):
        if key.startswith("/**", i):
            pattern += r"(?:/[^/]+)*"
            i += 3
        elif key[i] == "*":
            pattern += r"[^/]*"
            i += 1
        else:
            pattern += re.escape(key[i])
            i += 1
    return re.fullmatch(pattern, full_name) is not None


def _flatten(node: yaml.MappingNode, prefix: str, out: dict[str, Any]) -> None:
    for key_node, value_node in node.value:
        name = f"{prefix}{key_node.value}"
        if isinstance(value_node, yaml.MappingNode):
            _flatten(value_node, name + ".", out)
        else:
            out[name] = _typed(value_node, name)


def _file_entries(path: Path) -> list[tuple[str, dict[str, Any]]]:
    """The node entries of a parameter file, in order: (node key, {dotted name: value}).

    Raises:
        ConfigurationError: a missing or unreadable file, not YAML, not a parameter file.
    """
    flag = "--params-file"
    try:
        text = path.read_text()
    except FileNotFoundError as exc:
        raise ConfigurationError(flag, str(path), "an existing parameter file (no such file)") from exc
    except OSError as exc:
        raise ConfigurationError(flag, str(path), f"a readable parameter file ({exc.strerror})") from exc
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        raise ConfigurationError(flag, str(path), f"a YAML parameter file ({_first_line(exc)})") from exc
    if root is None:
        return []
    shape = "a ROS parameter file ({node: {ros__parameters: {...}}}, docs/nodes.md)"
    if not isinstance(root, yaml.MappingNode):
        raise ConfigurationError(flag, str(path), shape)
    entries: list[tuple[str, dict[str, Any]]] = []

    def walk(node: yaml.MappingNode, prefix: str) -> None:
        for key_node, value_node in node.value:
            key = str(key_node.value)
            if key == "ros__parameters":
                if not prefix:
                    raise ConfigurationError(flag, str(path), shape + ": ros__parameters must be under a node name")
                values: dict[str, Any] = {}
                if isinstance(value_node, yaml.MappingNode):
                    _flatten(value_node, "", values)
                elif not (isinstance(value_node, yaml.ScalarNode) and value_node.value in ("", "~", "null")):
                    raise ConfigurationError(flag, str(path), shape + f": {prefix}'s ros__parameters is no mapping")
                entries.append((prefix, values))
            elif isinstance(value_node, yaml.MappingNode):
                walk(value_node, f"{prefix.rstrip('/')}/{key.lstrip('/')}" if prefix else key)
            else:
                raise ConfigurationError(flag, str(path), shape + f": {prefix or '(top)'} holds {key!r}, "
                                                                  "not a node's ros__parameters")

    walk(root, "")
    return entries


def _remap(rule: str, executable: str, line: CommandLine) -> None:
    target, sep, value = rule.partition(":=")
    if not sep:
        raise ConfigurationError("-r", rule, "a remapping FROM:=TO")
    node, _, name = target.rpartition(":")
    if node and node != executable:
        return
    if name == "__node":
        line.node_name = value
    elif name == "__ns":
        line.namespace = value if value.startswith("/") else "/" + value


def parse_command_line(executable: str, argv: Sequence[str]) -> CommandLine:
    """Read the arguments ``argv`` (without the program's name) of the node executable
    ``executable`` (its default node name); see the module docstring.

    Raises:
        ConfigurationError: an argument of the program's own but ``-h``/``--help`` (e.g.
            ``--version``), an unknown or incomplete ROS argument, a missing or malformed
            parameter file or ``-p`` rule, a value no ROS parameter can hold.
    """
    line = CommandLine(executable, executable)
    table: dict[str, dict[str, tuple[Any, str]]] = {}  # node key -> name -> (value, source), in order
    args = list(argv)
    i, in_ros = 0, False
    rules: list[tuple[str, str]] = []
    while i < len(args):
        arg = args[i]
        if arg == "--ros-args":
            in_ros = True
        elif in_ros and arg == "--":
            in_ros = False
        elif not in_ros:
            line.own.append(arg)
        elif arg in ROS_FLAGS:
            pass
        elif arg in ROS_FLAGS_WITH_VALUE:
            if i + 1 >= len(args) or args[i + 1] in ("--", "--ros-args"):
                raise ConfigurationError(arg, None, f"a value after {arg}")
            rules.append((arg, args[i + 1]))
            i += 1
        else:
            raise ConfigurationError("--ros-args", arg, "an argument rcl knows: --params-file FILE, -p NAME:=VALUE, "
                                     "-r FROM:=TO, --log-level LEVEL, -e ENCLAVE, --log-config-file FILE, "
                                     "--enable/--disable-rosout/stdout/external-lib-logs")
        i += 1
    unknown = [a for a in line.own if a not in OWN_FLAGS]
    if unknown:
        raise ConfigurationError("argument", unknown[0], f"{_ARGUMENTS_HINT} (`{executable} --help` lists the "
                                                         "parameters)")
    for flag, value in rules:
        if flag in ("-r", "--remap"):
            _remap(value, executable, line)
    for flag, value in rules:
        if flag == "--params-file":
            path = Path(value)
            line.params_files.append(path)
            for key, values in _file_entries(path):
                entry = table.setdefault(key, {})
                entry.update({name: (v, str(path)) for name, v in values.items()})
        elif flag in ("-p", "--param"):
            target, sep, text = value.partition(":=")
            node, colon, name = target.rpartition(":")
            if not sep or not name or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.]*", name):
                raise ConfigurationError("-p", value, "a parameter rule NAME:=VALUE (e.g. dt_s:=0.001)")
            table.setdefault(node if colon else _WILDCARD, {})[name] = (parse_value(name, text), "-p")
    for key, entry in table.items():
        if not matches_node(key, line.full_name):
            continue
        for name, (value, source) in entry.items():
            line.parameters[name] = value
            line.sources[name] = source
            if "*" in key:
                line.named.discard(name)
            else:
                line.named.add(name)
    return line

