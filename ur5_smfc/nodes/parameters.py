"""Node parameters: one table a node (:class:`~ur5_smfc.nodes.settings.Param`, in
``nodes.settings`` with the tables), declared with descriptors and ranges, its experiment
sections as mappings, unknown names refused, changes at run time refused.

- **Node settings** (``dt_s``, ``command_timeout_s``, ...): a node's table of :class:`Param`
  is declared by :func:`declare_parameters`, each with its description, type, range or
  choices, read-only; a bad value becomes a :class:`~ur5_smfc.core.errors.ConfigurationError`
  naming the parameter and what is allowed. The same table prints ``--help``.
- **Experiment sections** (``robot.*``, ``plant.*``, ``controller.*``, ... as nested ROS
  parameters, :data:`~ur5_smfc.core.experiment.NODE_SECTIONS`): collected by
  :func:`node_sections` into mappings for the core's own parsers, which name a bad key.
- A parameter that is neither is refused at start-up, naming the nearest known one (an
  unknown key of a section too: :func:`explain`); every change at run time is refused with
  the reason (the nodes read their parameters once).
- **The values** are the command line's as :mod:`ur5_smfc.nodes.command_line` reads it
  (rcl drops a ``-p`` whose type differs from the file's): :func:`check_command_line` checks
  the table's before rclpy starts, :func:`node_options` hands every value to the Node.
"""

from __future__ import annotations

import difflib
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.sections import NODE_SECTIONS
from ur5_smfc.nodes.command_line import CommandLine
from ur5_smfc.nodes.section_params import ik_option_docs, section_key_doc
from ur5_smfc.nodes.settings import STACK_NAMES, Param, help_text

__all__ = [
    "NODE_OPTIONS", "Param", "UnknownParameterError", "check_command_line", "declare_parameters", "descriptor",
    "explain", "help_text", "node_options", "node_sections", "section", "unflatten", "use_command_line",
]

#: Keyword arguments for the Node constructor of every node of the stack: the section keys
#: of a parameter file are declared from the overrides (sections are open mappings).
NODE_OPTIONS: dict[str, Any] = {"automatically_declare_parameters_from_overrides": True}

#: The command line of this process's node (:func:`use_command_line`); None: rcl's values.
_COMMAND_LINE: list[CommandLine] = []


class UnknownParameterError(ConfigurationError):
    """A parameter or section key the node does not know, with the nearest known one: one
    line, ``<key>=<value> is not a parameter of <node>; did you mean <nearest>? (<listing>)``.

    Attributes:
        node: the node's name; ``nearest``: the nearest known name ("" when none is near);
        ``listing``: where the known names are listed.
    """

    def __init__(self, key: str, value: object, node: str, nearest: str, listing: str, section: str = "") -> None:
        super().__init__(key, value, f"a parameter of {node}")
        self.node, self.nearest, self.listing = node, nearest, listing
        hint = f"; did you mean {nearest}?" if nearest else ""
        what = f"a key of {node}'s {section} section" if section else f"a parameter of {node}"
        self.args = (f"{key}={value!r} is not {what}{hint} ({listing})",)


def use_command_line(line: CommandLine) -> None:
    """Make ``line`` the command line whose values the nodes of this process declare
    (:func:`node_options`); ``run_node`` calls it before the node is made."""
    _COMMAND_LINE[:] = [line]


def node_options() -> dict[str, Any]:
    """The Node keyword arguments of every node of the stack: its parameters declared from
    the overrides, with the command line's values (:func:`use_command_line`) replacing rcl's."""
    options = dict(NODE_OPTIONS)
    if _COMMAND_LINE:
        options["parameter_overrides"] = [Parameter(name, value=value)
                                          for name, value in _COMMAND_LINE[0].parameters.items()]
    return options


def check_command_line(line: CommandLine, table: Sequence[Param]) -> None:
    """Check the values of ``table``'s parameters that ``line`` gives, before rclpy starts
    (rclpy itself reads ``use_sim_time`` and would log its own complaint first).

    Raises:
        ConfigurationError: the first bad value, naming its parameter.
    """
    for p in table:
        if p.name in line.parameters:
            p.check(line.parameters[p.name])


_ACCEPTED = re.compile(r"(?:no such key[^;]*; accepted: |one of the keys )(.+)$")


def explain(err: ConfigurationError, node_name: str) -> ConfigurationError:
    """``err`` with the nearest key when a section's parser refused an unknown key (its
    message lists the accepted ones): ``controller.lamda`` -> "did you mean
    controller.lambda?"; other errors as they are."""
    match = _ACCEPTED.search(err.allowed) if isinstance(err.allowed, str) else None
    if match is None or isinstance(err, UnknownParameterError):
        return err
    accepted = [k.strip() for k in match.group(1).split(",") if k.strip()]
    prefix, _, key = err.key.rpartition(".")
    near = difflib.get_close_matches(key, accepted, n=1, cutoff=0.6)
    listing = f"accepted: {', '.join(accepted)}"
    if "for law" in err.allowed or "for kind" in err.allowed:
        listing = err.allowed.split(";")[0].replace("no such key ", "") + "; " + listing
    return UnknownParameterError(err.key, err.value, node_name, f"{prefix}.{near[0]}" if near else "", listing, prefix)


#: Parameters rclpy itself declares or reads.
_ROS_PARAMETERS = ("use_sim_time", "start_type_description_service")
_ROS_PREFIXES = ("qos_overrides.",)


def descriptor(p: Param) -> ParameterDescriptor:
    """The rclpy descriptor of a setting: description, read-only, range, constraints."""
    d = ParameterDescriptor(description=p.description, read_only=True)
    if p.choices:
        d.additional_constraints = p.allowed
    elif p.low is not None and p.high is not None and not isinstance(p.default, bool):
        if isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high), step=0)]
        elif isinstance(p.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(p.low), to_value=float(p.high), step=0.0)]
    return d


def declare_parameters(node: Node, table: Sequence[Param], args: Sequence[str] | None = None,
                       sections: Sequence[str] | None = None) -> dict[str, Any]:
    """Declare every parameter of ``table`` (read-only, with its descriptor), refuse unknown
    names, and refuse every change at run time; return the values by name.

    A name this node does not know is refused when it was given to this node (its own
    section of a ``--params-file`` in ``args``, default ``sys.argv``), or when no node of the
    stack knows it; a shared entry (``/**``, ``-p``) meant for another node is left alone.
    The experiment sections it reads (``sections``, default
    :data:`~ur5_smfc.core.sections.NODE_SECTIONS` of its name) are left to their parsers;
    every parameter is then described and read-only.

    Raises:
        ConfigurationError: a wrong type, a value out of range, or an unknown parameter
            (naming the nearest known one).
    """
    sections = tuple(NODE_SECTIONS.get(node.get_name(), ()) if sections is None else sections)
    values: dict[str, Any] = {}
    for p in table:
        given = node.has_parameter(p.name)  # in a file or with -p: declared from the overrides
        value = p.check(node.get_parameter(p.name).value if given else p.default)
        if p.name in _ROS_PARAMETERS:  # rclpy's own: read, not redeclared
            values[p.name] = value
            continue
        try:
            if given:
                node.undeclare_parameter(p.name)
            node.declare_parameter(p.name, value, descriptor(p), ignore_override=True)
        except (InvalidParameterValueException, ParameterException, TypeError) as exc:
            raise ConfigurationError(p.name, value, f"{p.allowed} ({exc})") from exc
        values[p.name] = value
    own = _COMMAND_LINE[0].named if _COMMAND_LINE and args is None else None
    if own is None:
        own = _own_file_keys(node.get_name(), sys.argv if args is None else args)
    _refuse_unknown(node, table, sections, own)
    _describe_the_others(node, table, sections, ik_option_docs() if "ik" in sections else {})
    node.add_on_set_parameters_callback(_refuse_changes)
    return values


def _describe_the_others(node: Node, table: Sequence[Param], sections: Sequence[str], ik_docs: dict[str, str]) -> None:
    """Redeclare the parameters declared from the overrides and not in ``table`` read-only
    with a description: a section key with its own (:mod:`ur5_smfc.nodes.section_params`:
    meaning, unit, accepted values), another section key with its section's (its parser
    refuses it at start-up if unknown), a shared entry of another node as such."""
    own = {p.name for p in table} | set(_ROS_PARAMETERS)
    for name in node.list_parameters([], 0).names:
        if name in own or name.startswith(_ROS_PREFIXES):
            continue
        head = name.split(".")[0]
        descriptor = ParameterDescriptor(read_only=True)
        if head in sections:
            try:
                descriptor.description, accepted = section_key_doc(name, ik_docs)
                descriptor.additional_constraints = f"accepted: {accepted}"
            except KeyError:
                descriptor.description = (f"experiment section {head}.*: read at start-up and checked by the "
                                          "core's parser (keys and ranges: docs/experiments.md)")
        else:
            descriptor.description = (f"a shared entry of the stack's parameter file for another node; "
                                      f"{node.get_name()} does not use it")
        value = node.get_parameter(name).value
        try:
            node.undeclare_parameter(name)
            node.declare_parameter(name, value, descriptor, ignore_override=True)
        except (InvalidParameterValueException, ParameterException, TypeError) as exc:
            raise ConfigurationError(name, value, f"a parameter value ROS can hold ({exc})") from exc


def _own_file_keys(node_name: str, args: Sequence[str]) -> set[str]:
    """The parameter names given to ``node_name`` by name in the ``--params-file`` files of ``args``."""
    keys: set[str] = set()
    argv = list(args)
    for i, arg in enumerate(argv[:-1]):
        if arg != "--params-file":
            continue
        try:
            doc = yaml.safe_load(Path(argv[i + 1]).read_text()) or {}
        except (OSError, yaml.YAMLError):
            continue  # rcl reports an unreadable file itself
        for key, entry in doc.items() if isinstance(doc, dict) else ():
            if str(key).lstrip("/") == node_name and isinstance(entry, dict):
                keys |= set(_flat_names(entry.get("ros__parameters") or {}))
    return keys


def _flat_names(mapping: Mapping[str, Any], prefix: str = "") -> list[str]:
    out = []
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        out += _flat_names(value, name + ".") if isinstance(value, Mapping) else [name]
    return out


def _refuse_unknown(node: Node, table: Sequence[Param], sections: Sequence[str], own: set[str]) -> None:
    known = {p.name for p in table} | set(_ROS_PARAMETERS)
    stack_sections = {s for names in NODE_SECTIONS.values() for s in names}
    for name in node.list_parameters([], 0).names:
        if name in known or name.startswith(_ROS_PREFIXES) or name.split(".")[0] in sections:
            continue
        shared = name in STACK_NAMES or name.split(".")[0] in stack_sections
        if shared and name not in own:
            continue  # a shared entry meant for another node of the stack
        head, dot, rest = name.partition(".")
        candidates = [n for n in sorted(known) if n not in _ROS_PARAMETERS or n == "use_sim_time"]
        near = difflib.get_close_matches(name, candidates, n=1, cutoff=0.6)
        if dot and not near:  # a misspelt section: the same key in the nearest section
            section_near = difflib.get_close_matches(head, list(sections), n=1, cutoff=0.6)
            near = [f"{section_near[0]}.{rest}"] if section_near else []
        raise UnknownParameterError(name, node.get_parameter(name).value, node.get_name(), near[0] if near else "",
                                    f"`{node.get_name()} --help` lists them")


def _refuse_changes(parameters: list[Any]) -> SetParametersResult:
    names = ", ".join(p.name for p in parameters)
    return SetParametersResult(
        successful=False,
        reason=f"{names}: read once at start-up, cannot change at run time; restart the node with the new value",
    )


def unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1, "a.c": 2, "d": 3}`` -> ``{"a": {"b": 1, "c": 2}, "d": 3}``."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        parts = key.split(".")
        target = out
        for part in parts[:-1]:
            target = target.setdefault(part, {})
            if not isinstance(target, dict):
                raise ConfigurationError(key, value, "a key that does not also hold a value")
        target[parts[-1]] = list(value) if isinstance(value, (list, tuple)) else value
    return out


def section(node: Node, prefix: str) -> dict[str, Any]:
    """Every parameter under ``prefix.`` as a nested mapping (empty when none was given)."""
    params = node.get_parameters_by_prefix(prefix)
    return unflatten({name: param.value for name, param in params.items()})


def node_sections(node: Node) -> dict[str, dict[str, Any]]:
    """The experiment sections this node reads (:data:`~ur5_smfc.core.experiment.NODE_SECTIONS`
    for its name), each as a nested mapping (empty when not given)."""
    return {name: section(node, name) for name in NODE_SECTIONS.get(node.get_name(), ())}
