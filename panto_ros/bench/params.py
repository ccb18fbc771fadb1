"""Parameter schemas and validation for the bench bridge and the bench emulator.

Parameters arrive either as the nested mapping of a ROS 2 parameter file section
(``{'can': {'interface': 'virtual', ...}, ...}``) or flat with dotted names as a ROS node lists
them (``{'can.interface': 'virtual', ...}``); both are accepted.  A missing key takes its default,
an unknown key, a wrong type, a non-finite number or a value out of its range raises
:class:`~panto_ros.errors.ParameterError` naming the dotted key.

:func:`load_params_file` reads ``config/bench.yaml`` (``<node>: ros__parameters: {...}``); it
needs PyYAML, imported only there.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping

from panto_ros.errors import ParameterError

#: Sentinel: the key accepts any nested keys below it (passed through unvalidated by type).
_FREE = object()


@dataclass(frozen=True)
class Spec:
    """One parameter: default, type and range.

    Parameters
    ----------
    default : object
        Default value (its type is the parameter type unless ``kind`` is given).
    lo, hi : float, optional
        Inclusive bounds for numbers.
    choices : tuple, optional
        Allowed values for strings.
    kind : type, optional
        ``float``, ``int``, ``bool`` or ``str``.
    doc : str
        One line with the unit.
    lo_open : bool
        ``lo`` is exclusive.
    """

    default: Any
    lo: float | None = None
    hi: float | None = None
    choices: tuple[Any, ...] | None = None
    kind: type | None = None
    doc: str = ''
    lo_open: bool = False

    @property
    def type(self) -> type:
        return self.kind if self.kind is not None else type(self.default)


#: The CAN bus and protocol keys that the bridge and the emulator share (dotted names).
CAN_SCHEMA: dict[str, Spec] = {
    'can.interface': Spec('virtual', doc='python-can interface name'),
    'can.channel': Spec('panto_bench', doc='python-can channel'),
    'can.bitrate': Spec(1_000_000, lo=10_000, hi=1_000_000, doc='bit/s'),
    'can.receive_own_messages': Spec(False),
    'can.tx_timeout_s': Spec(0.0, lo=0.0, hi=0.01, doc='s'),
    'dbc_path': Spec('', doc='empty: the installed config/bench.dbc'),
}


def flatten(params: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Flatten nested mappings into dotted keys (``{'a': {'b': 1}}`` -> ``{'a.b': 1}``).

    Integer keys (YAML ``2:``) become strings.
    """
    flat: dict[str, Any] = {}
    for key, value in params.items():
        if isinstance(key, bool) or not isinstance(key, (str, int)):
            raise ParameterError(f'{prefix}{key!r}', value, 'parameter names must be strings')
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, f'{name}.'))
        else:
            flat[name] = value
    return flat


def unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    """Inverse of :func:`flatten`."""
    nested: dict[str, Any] = {}
    for key, value in flat.items():
        node = nested
        parts = key.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return nested


def _coerce(key: str, value: Any, spec: Spec) -> Any:
    kind = spec.type
    if kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(key, value, 'expected a bool')
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(key, value, 'expected an integer')
        number: float = value
    elif kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(key, value, 'expected a number')
        number = float(value)
        if not math.isfinite(number):
            raise ParameterError(key, value, 'must be finite')
        value = number
    elif kind is str:
        if not isinstance(value, str):
            raise ParameterError(key, value, 'expected a string')
        if spec.choices is not None and value not in spec.choices:
            raise ParameterError(key, value, f'expected one of {list(spec.choices)}')
        return value
    else:  # pragma: no cover - schema error
        raise TypeError(f'{key}: unsupported parameter type {kind}')
    if spec.lo is not None and (number < spec.lo or (spec.lo_open and number == spec.lo)):
        rel = '>' if spec.lo_open else '>='
        raise ParameterError(key, value, f'must be {rel} {spec.lo}')
    if spec.hi is not None and number > spec.hi:
        raise ParameterError(key, value, f'must be <= {spec.hi}')
    return value


def resolve(schema: Mapping[str, Spec | object], params: Mapping[str, Any] | None,
            section: str) -> dict[str, Any]:
    """Validate ``params`` against ``schema``; return every key (defaults filled in).

    Parameters
    ----------
    schema : mapping
        Dotted key -> :class:`Spec`; a key mapped to the free sentinel accepts any sub-keys.
    params : mapping or None
        Nested or dotted parameters; a ``{section: {'ros__parameters': {...}}}`` wrapper or a
        bare ``{'ros__parameters': {...}}`` is unwrapped.
    section : str
        Node name, for messages and for unwrapping.

    Returns
    -------
    dict
        Flat, validated values.

    Raises
    ------
    ParameterError
        On an unknown key, a wrong type or a value out of range.
    """
    params = dict(params or {})
    if set(params) == {section} and isinstance(params[section], Mapping):
        params = dict(params[section])
    if set(params) == {'ros__parameters'} and isinstance(params['ros__parameters'], Mapping):
        params = dict(params['ros__parameters'])
    flat = flatten(params)
    out: dict[str, Any] = {}
    free_prefixes = tuple(f'{k}.' for k, v in schema.items() if v is _FREE)
    for key, value in flat.items():
        spec = schema.get(key)
        if spec is None:
            if key.startswith(free_prefixes):
                out[key] = value
                continue
            known = ', '.join(sorted(k for k in schema if schema[k] is not _FREE))
            raise ParameterError(f'{section}.{key}', value, f'unknown parameter; known: {known}')
        if spec is _FREE:
            raise ParameterError(f'{section}.{key}', value, 'expected a mapping of values')
        assert isinstance(spec, Spec)
        out[key] = _coerce(f'{section}.{key}', value, spec)
    for key, spec in schema.items():
        if isinstance(spec, Spec) and key not in out:
            out[key] = spec.default
    return out


def require(condition: bool, key: str, value: Any, reason: str) -> None:
    """Raise :class:`ParameterError` (key, value, reason) unless ``condition``."""
    if not condition:
        raise ParameterError(key, value, reason)


def free() -> object:
    """The schema marker for a free-form sub-mapping (e.g. damper model coefficients)."""
    return _FREE


def load_params_file(path: str, node: str) -> dict[str, Any]:
    """Read the ``ros__parameters`` of ``node`` from a ROS 2 parameter YAML file.

    Raises
    ------
    ParameterError
        If the file has no section for ``node`` (``/**`` sections are merged first).
    OSError
        If the file cannot be read.
    """
    import yaml  # lazy: only the console programs need PyYAML

    with open(path, encoding='utf-8') as handle:
        doc = yaml.safe_load(handle) or {}
    merged: dict[str, Any] = {}
    for name in ('/**', node, f'/{node}'):
        section = doc.get(name)
        if isinstance(section, Mapping) and isinstance(section.get('ros__parameters'), Mapping):
            merged.update(section['ros__parameters'])
    if not merged and node not in doc:
        raise ParameterError(path, sorted(doc), f'no "{node}: ros__parameters:" section')
    return merged
