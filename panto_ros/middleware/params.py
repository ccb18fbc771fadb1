"""ROS 2 command-line arguments and parameter files, parsed without ROS.

Both backends use this module to validate parameters the same way before a node exists, so a
bad parameter file fails identically with rclpy and with Cyclone DDS: a
:class:`~panto_ros.errors.ParameterError` that names the parameter.

What is understood (the rcl syntax; see ``docs/middleware.md``):

* ``--ros-args ... [--]`` delimits ROS arguments; everything else is returned untouched.
* ``--params-file FILE``: YAML ``node_name: {ros__parameters: {...}}``; the node key may be
  ``name``, ``/name``, ``/ns/name``, ``/**`` or a pattern with ``*`` / ``**``.  Nested dicts
  flatten to dotted names (``damper: {c0: 1.0}`` is ``damper.c0``).
* ``-p NAME:=VALUE`` / ``--param NAME:=VALUE``: VALUE parsed as a YAML scalar or flow list, as
  rcl does (``1`` int, ``1.0`` / ``1e3`` float, ``true`` bool, ``[1.0, 2.0]`` list, else str).
* ``-r __node:=NAME``, ``-r __ns:=/NS``, ``-r FROM:=TO`` (topic remaps), ``--log-level LEVEL``
  (or ``--log-level NAME:=LEVEL``); ``--enable-rosout-logs`` style flags are accepted and
  ignored.

Precedence is ROS's: values for this node's fully qualified name beat wildcard (``/**``)
values whatever their order; within each group the last definition wins; ``-p`` values are
wildcard assignments (so a node-specific entry in a params file beats them, as in rclcpp and
rclpy).

Types are ROS's too: a parameter keeps the type of its declared default.  An integer is *not*
accepted for a float parameter (write ``1000.0``), exactly as rclpy's
``InvalidParameterTypeException``; lists must be homogeneous and non-empty defaults define the
element type.
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

import yaml

from panto_ros.errors import ParameterError

__all__ = [
    'ParamValue', 'RosArgs', 'parse_ros_args', 'parse_param_value', 'load_params_file',
    'resolve_parameters', 'check_parameter', 'type_name', 'IMPLICIT_PARAMETERS',
]

#: A parameter value: the ROS parameter types except byte arrays.
ParamValue = Union[bool, int, float, str, list]

#: Parameters every ROS node has, declared implicitly with these defaults.
IMPLICIT_PARAMETERS: dict[str, ParamValue] = {'use_sim_time': False}

_LOG_LEVELS = ('debug', 'info', 'warn', 'warning', 'error', 'fatal', 'unset')
_IGNORED_FLAGS = ('--enable-rosout-logs', '--disable-rosout-logs', '--enable-stdout-logs',
                  '--disable-stdout-logs', '--enable-external-lib-logs',
                  '--disable-external-lib-logs')


class _RosLoader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e3``/``-2E-4`` (no dot) as floats, like rcl's strtod."""


_RosLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789'))


@dataclass
class RosArgs:
    """The ROS part of a command line.

    Attributes
    ----------
    node_name : str
        Node name after ``__node`` remapping.
    namespace : str
        Node namespace (``'/'`` by default).
    sources : list of tuple
        Parameter sources in command-line order: ``('file', path)`` or
        ``('param', name, value)``.
    remaps : dict
        Topic remaps ``from -> to`` (fully qualified names).
    log_level : str or None
        Requested log level (lower case), if any.
    unparsed : list of str
        The non-ROS arguments, in order (what ``rclpy.utilities.remove_ros_args`` keeps, minus
        the program name).
    ros_args : list of str
        The ROS arguments as given (for handing to rclpy).
    enclave : str
        ``--enclave`` / ``-e`` (DDS Security), '' if not given.
    """

    node_name: str
    namespace: str = '/'
    sources: list[tuple] = field(default_factory=list)
    remaps: dict[str, str] = field(default_factory=dict)
    log_level: str | None = None
    unparsed: list[str] = field(default_factory=list)
    ros_args: list[str] = field(default_factory=list)
    enclave: str = ''

    @property
    def fully_qualified_name(self) -> str:
        """``/namespace/node_name``."""
        ns = self.namespace.rstrip('/')
        return f'{ns}/{self.node_name}'


def _split_assignment(arg: str, flag: str) -> tuple[str, str]:
    if ':=' not in arg:
        raise ParameterError(flag, arg, "expected NAME:=VALUE")
    name, value = arg.split(':=', 1)
    if not name:
        raise ParameterError(flag, arg, 'empty name')
    return name, value


def parse_ros_args(args: Sequence[str] | None, node_name: str) -> RosArgs:
    """Split a command line into ROS arguments and the rest, and parse the ROS part.

    Parameters
    ----------
    args : sequence of str or None
        Command-line arguments *without* the program name (``sys.argv[1:]``).
    node_name : str
        The node's default name.

    Returns
    -------
    RosArgs
        The parsed arguments.  Parameter files are only recorded here; they are read by
        :func:`resolve_parameters`.

    Raises
    ------
    ParameterError
        An unknown ROS argument, a missing value or a malformed ``-p`` value.
    """
    result = RosArgs(node_name=node_name)
    tokens = list(args or [])
    i = 0
    in_ros = False
    while i < len(tokens):
        token = tokens[i]
        if not in_ros:
            if token == '--ros-args':
                in_ros = True
                result.ros_args.append(token)
            else:
                result.unparsed.append(token)
            i += 1
            continue
        if token == '--':
            in_ros = False
            result.ros_args.append(token)
            i += 1
            continue
        if token == '--ros-args':
            result.ros_args.append(token)
            i += 1
            continue
        needs_value = token in ('--params-file', '-p', '--param', '-r', '--remap', '--log-level',
                                '-e', '--enclave', '--log-config-file', '--log-file-name')
        if needs_value:
            if i + 1 >= len(tokens):
                raise ParameterError(token, None, 'missing value after the flag')
            value = tokens[i + 1]
            result.ros_args += [token, value]
            i += 2
            if token == '--params-file':
                result.sources.append(('file', value))
            elif token in ('-p', '--param'):
                name, text = _split_assignment(value, token)
                result.sources.append(('param', name, parse_param_value(text, name)))
            elif token in ('-r', '--remap'):
                source, target = _split_assignment(value, token)
                if ':' in source and not source.startswith('__'):
                    # 'node_name:from' targets one node only.
                    target_node, source = source.split(':', 1)
                    if target_node != result.node_name:
                        continue
                if source == '__node' or source == '__name':
                    result.node_name = target
                elif source == '__ns':
                    result.namespace = target if target.startswith('/') else f'/{target}'
                else:
                    result.remaps[source] = target
            elif token in ('-e', '--enclave'):
                result.enclave = value
            elif token == '--log-level':
                level = value.split(':=', 1)[-1].lower()
                if level not in _LOG_LEVELS:
                    raise ParameterError('--log-level', value,
                                         f'expected one of {", ".join(_LOG_LEVELS)}')
                if ':=' not in value:
                    result.log_level = level
            continue
        if token in _IGNORED_FLAGS:
            result.ros_args.append(token)
            i += 1
            continue
        raise ParameterError('--ros-args', token, 'unknown ROS argument')
    return result


def parse_param_value(text: str, name: str = '-p') -> ParamValue:
    """Parse a ``-p name:=value`` value the way rcl does (YAML scalar or flow sequence).

    Parameters
    ----------
    text : str
        The text after ``:=``.
    name : str, optional
        Parameter name, for the error message.

    Returns
    -------
    bool, int, float, str or list
        The value.

    Raises
    ------
    ParameterError
        The value is a mapping, a nested list, a mixed list or YAML that does not parse.
    """
    try:
        value = yaml.load(text, Loader=_RosLoader) if text.strip() else ''
    except yaml.YAMLError as err:
        raise ParameterError(name, text, f'not a valid YAML value ({err.__class__.__name__})') \
            from None
    if value is None:
        value = text
    return _check_shape(name, value)


def _check_shape(name: str, value: Any) -> ParamValue:
    """Accept the ROS parameter value shapes; reject dicts, nesting, mixed lists and None."""
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, list):
        if any(isinstance(v, (list, dict)) or v is None for v in value):
            raise ParameterError(name, value, 'nested or null list items are not ROS parameters')
        kinds = {_element_kind(v) for v in value}
        if kinds == {'int', 'float'}:
            raise ParameterError(name, value, 'mixed int and float list; write all as floats')
        if len(kinds) > 1:
            raise ParameterError(name, value, 'list items of different types')
        return list(value)
    raise ParameterError(name, value, f'{type(value).__name__} is not a ROS parameter type')


def _element_kind(value: Any) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'int'
    if isinstance(value, float):
        return 'float'
    return 'str'


def type_name(value: Any) -> str:
    """ROS-style type name of a value: ``bool``, ``integer``, ``double``, ``string``,
    ``bool_array`` ... (for messages).

    Parameters
    ----------
    value : object
        A parameter value.

    Returns
    -------
    str
        The type name.
    """
    scalar = {'bool': 'bool', 'int': 'integer', 'float': 'double', 'str': 'string'}
    if isinstance(value, list):
        if not value:
            return 'empty_array'
        return f'{scalar[_element_kind(value[0])]}_array'
    if isinstance(value, (bool, int, float, str)):
        return scalar[_element_kind(value)]
    return type(value).__name__


def check_parameter(name: str, default: ParamValue, value: Any) -> ParamValue:
    """Validate a value against the type of the declared default.

    Parameters
    ----------
    name : str
        Parameter name (for the message).
    default : bool, int, float, str or list
        The declared default; its type (and, for lists, the type of its first element) is the
        parameter's type.
    value : object
        Candidate value.

    Returns
    -------
    bool, int, float, str or list
        The value (lists copied).

    Raises
    ------
    ParameterError
        Wrong type, a non-finite float, or a malformed list.
    """
    value = _check_shape(name, value)
    expected = type_name(default)
    found = type_name(value)
    if isinstance(default, list):
        if not isinstance(value, list):
            raise ParameterError(name, value, f'expected {expected}, got {found}')
        if value and found != expected:
            raise ParameterError(name, value, f'expected {expected}, got {found}')
        value = list(value)
    elif found != expected:
        hint = ' (write it with a decimal point, e.g. 1000.0)' \
            if expected == 'double' and found == 'integer' else ''
        raise ParameterError(name, value, f'expected {expected}, got {found}{hint}')
    items = value if isinstance(value, list) else [value]
    for item in items:
        if isinstance(item, float) and not math.isfinite(item):
            raise ParameterError(name, value, 'not finite')
    return value


def _flatten(prefix: str, tree: Mapping[str, Any], out: dict[str, Any], source: str) -> None:
    for key, value in tree.items():
        if not isinstance(key, str):
            raise ParameterError(f'{prefix}{key}', value, f'non-string key in {source}')
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            _flatten(f'{name}.', value, out, source)
        else:
            out[name] = value


def _node_key(key: str) -> str:
    """Normalise a params-file node key: 'name' -> '/name'."""
    return key if key.startswith('/') else f'/{key}'


def _key_matches(pattern: str, fqn: str) -> bool:
    """rcl wildcard match: '*' matches one name token, '**' any number of tokens."""
    if pattern == fqn:
        return True
    if '*' not in pattern:
        return False
    regex = ''
    i = 0
    while i < len(pattern):
        if pattern.startswith('/**', i):
            regex += r'(?:/[^/]+)*'
            i += 3
        elif pattern[i] == '*':
            regex += r'[^/]*'
            i += 1
        else:
            regex += re.escape(pattern[i])
            i += 1
    return re.fullmatch(regex, fqn) is not None


def load_params_file(path: str | Path) -> list[tuple[str, dict[str, Any]]]:
    """Read a ROS 2 parameter file.

    Parameters
    ----------
    path : str or Path
        YAML file with ``node_key: {ros__parameters: {...}}`` entries.

    Returns
    -------
    list of (str, dict)
        ``(normalised node key, flat {dotted name: value})`` in file order.

    Raises
    ------
    ParameterError
        The file is missing, unreadable, not YAML or not in the ROS layout.
    """
    path = Path(path)
    key = f'--params-file {path}'
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as err:
        raise ParameterError(key, str(path), f'cannot read ({err.strerror})') from None
    try:
        tree = yaml.load(text, Loader=_RosLoader)
    except yaml.YAMLError as err:
        raise ParameterError(key, str(path), f'not valid YAML: {err}') from None
    if tree is None:
        return []
    if not isinstance(tree, Mapping):
        raise ParameterError(key, str(path), 'top level must map node names to ros__parameters')
    entries: list[tuple[str, dict[str, Any]]] = []
    for node_key, body in tree.items():
        _collect_node(str(node_key), body, entries, path)
    return entries


def _collect_node(node_key: str, body: Any, entries: list, path: Path) -> None:
    """Collect one node entry (also the nested form ``ns: {node: {ros__parameters: ...}}``)."""
    if not isinstance(body, Mapping):
        raise ParameterError(node_key, body, f'in {path}: expected a mapping with ros__parameters')
    if 'ros__parameters' in body:
        params = body['ros__parameters']
        if params is None:
            params = {}
        if not isinstance(params, Mapping):
            raise ParameterError(f'{node_key}.ros__parameters', params,
                                 f'in {path}: expected a mapping')
        extra = [k for k in body if k != 'ros__parameters']
        if extra:
            raise ParameterError(f'{node_key}.{extra[0]}', body[extra[0]],
                                 f'in {path}: only ros__parameters may appear under a node')
        flat: dict[str, Any] = {}
        _flatten('', params, flat, str(path))
        entries.append((_node_key(node_key), flat))
        return
    for child, child_body in body.items():
        _collect_node(f'{_node_key(node_key).rstrip("/")}/{child}', child_body, entries, path)


def resolve_parameters(declared: Mapping[str, ParamValue], ros_args: RosArgs,
                       strict: bool = True) -> dict[str, ParamValue]:
    """Compute the final parameter values of a node.

    Parameters
    ----------
    declared : mapping
        ``{name: default}``.  :data:`IMPLICIT_PARAMETERS` are added if absent.
    ros_args : RosArgs
        The parsed command line (parameter files are read here, in order).
    strict : bool, optional
        Refuse unknown names addressed to this node (its fully qualified name or a ``-p``);
        wildcard entries of files may carry parameters for other nodes and are not checked.

    Returns
    -------
    dict
        ``{name: value}`` for every declared parameter.

    Raises
    ------
    ParameterError
        An unknown parameter for this node, a wrong type, or an unreadable file.
    ValueError
        A declared default is not a ROS parameter value (e.g. an empty list, None).
    """
    defaults: dict[str, ParamValue] = dict(IMPLICIT_PARAMETERS)
    defaults.update(declared)
    for name, default in defaults.items():
        if isinstance(default, list) and not default:
            raise ValueError(f'parameter {name!r}: an empty list default has no element type '
                             '(ROS would make it a byte array); give one element')
        try:
            _check_shape(name, default)
        except ParameterError as err:
            raise ValueError(f'parameter {name!r}: bad default ({err.reason})') from None

    fqn = ros_args.fully_qualified_name
    wildcard: dict[str, tuple[Any, str]] = {}
    specific: dict[str, tuple[Any, str]] = {}
    for source in ros_args.sources:
        if source[0] == 'param':
            _, name, value = source
            if strict and name not in defaults:
                raise ParameterError(name, value, f'unknown parameter of node {fqn} (from -p)')
            wildcard[name] = (value, '-p')
            continue
        path = source[1]
        for node_key, flat in load_params_file(path):
            if node_key == fqn:
                for name, value in flat.items():
                    if strict and name not in defaults:
                        known = ', '.join(sorted(defaults))
                        raise ParameterError(name, value, f'unknown parameter of node {fqn} in '
                                             f'{path} (known: {known})')
                    specific[name] = (value, str(path))
            elif _key_matches(node_key, fqn):
                for name, value in flat.items():
                    wildcard[name] = (value, str(path))
    values = dict(defaults)
    for layer in (wildcard, specific):
        for name, (value, origin) in layer.items():
            if name not in defaults:
                continue
            try:
                values[name] = check_parameter(name, defaults[name], value)
            except ParameterError as err:
                raise ParameterError(name, value, f'{err.reason} (from {origin})') from None
    return values
