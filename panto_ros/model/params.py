"""Validated, typed parameters of the pantograph-catenary-damper model.

The parameter file (``config/pantograph.yaml``) stores every leaf as ``{value, unit, source}``
so that the provenance of each number travels with it.  :func:`load_params` turns it into
frozen dataclasses, refusing a missing key, an unknown key, a non-finite or non-positive
value where a positive one is required, and a four-bar that cannot close over the working
range -- each with a :class:`~panto_ros.errors.ParameterError` that names the dotted key and
the value.

Angles are given in degrees in the file (``unit: deg``) and held in radians in the objects.
Each leaf's ``unit`` is checked against the unit the model expects (:data:`UNITS`): a mismatch
(``unit: g`` on a mass) is refused naming the key, the given and the expected unit.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import os
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

from panto_ros.errors import ParameterError

G = 9.81
"""Gravitational acceleration [m/s^2] (standard value used throughout)."""



@dataclass(frozen=True)
class Geometry:
    """Four-bar framework geometry (Fig. 1b, Eqs. 1-4); lengths [m], angles [rad]."""

    y_O: float
    l0: float
    h0: float
    l1: float
    l2: float
    l3: float
    l4: float
    beta: float
    alpha_min: float
    alpha_max: float


@dataclass(frozen=True)
class Masses:
    """Link masses [kg], centre distances [m] and inertias [kg m^2] (Eqs. 6-7).

    J1 is the pull rod about its ground hinge A, J3 the lower arm about O, J4 the upper arm
    about its own centre of mass (see :mod:`panto_ros.model.framework` for why).
    """

    m1: float
    l_m1: float
    J1: float
    m3: float
    l_m3: float
    J3: float
    m4: float
    l_m4: float
    J4: float


@dataclass(frozen=True)
class Head:
    """Pan-head mass [kg], suspension stiffness [N/m], damping [N s/m], free length [m] (Eq. 21)."""

    m_h: float
    k_h: float
    c_h: float
    l_h: float


@dataclass(frozen=True)
class CatenaryParams:
    """Eq. 23 coefficients: k0 [N/m], a1..a5 [-], span L_c and dropper spacing L_d [m]."""

    k0: float
    a1: float
    a2: float
    a3: float
    a4: float
    a5: float
    L_c: float
    L_d: float


@dataclass(frozen=True)
class Actuator:
    """Uplift (Eq. 16) and the pantograph-level extensions.

    F_u [N] static uplift; tau [s] and dead_time [s] of a first-order pneumatic lag (0: ideal,
    the paper); aero_c2 [N/(km/h)^2] aerodynamic uplift coefficient; hinge_friction [N m]
    Coulomb moment at O, smoothed by tanh(alpha_dot / friction_omega).
    """

    F_u: float
    tau: float
    dead_time: float
    aero_c2: float
    hinge_friction: float
    friction_omega: float


@dataclass(frozen=True)
class BaseStop:
    """Unilateral buffer on the base frame acting at joint E: contact height [m], k [N/m], c [N s/m]."""

    y_stop: float
    k_stop: float
    c_stop: float


@dataclass(frozen=True)
class Mounting:
    """Damper mounting of Eq. 10: crank l [m], angle gamma [rad], base point x_d, y_d [m]."""

    l: float
    gamma: float
    x_d: float
    y_d: float


@dataclass(frozen=True)
class DamperCase:
    """One of the paper's three damper cases: C0 [N s/m], F_const [N], b-c-d level [-]."""

    C0: float
    F_const: float
    bcd_level: float


@dataclass(frozen=True)
class DamperParams:
    """Damper dimensions and laws (Eqs. 24-43).  Lengths [m], rho [kg/m^3]."""

    model: str
    case: int
    s0: float
    s_a: float
    s1: float
    ds1: float
    ds2: float
    D: float
    d: float
    d0: float
    d1: float
    d2: float
    d3: float
    d4: float
    rho: float
    Cd1: float
    k13_ratio: float
    v_ref: float
    compression_law: str
    compression_v_t: float
    covering: str
    full_ab: str
    C_lin: float
    cases: Mapping[int, DamperCase]

    @property
    def active(self) -> DamperCase:
        """The selected case."""
        return self.cases[self.case]


@dataclass(frozen=True)
class PantographParams:
    """All parameters of the model, with the provenance of each value in ``sources``."""

    geometry: Geometry
    masses: Masses
    head: Head
    catenary: CatenaryParams
    actuator: Actuator
    base_stop: BaseStop
    mounting: Mounting
    damper: DamperParams
    sources: Mapping[str, str] = field(default_factory=dict, compare=False, repr=False)

    def replace(self, **changes: Any) -> 'PantographParams':
        """Return a copy with dotted-key changes, e.g. ``replace(**{'damper.case': 3})``.

        The result is validated like a loaded file and equals :func:`from_raw` of the changed
        raw form: the groups a change touches, and those with angles, are validated again from
        their raw form, the others -- validated when this set was built, and unchanged by the
        raw round trip -- are kept (a sweep builds one set per case; the full check took ~3 ms).
        A change of geometry, masses or mounting validates everything, with the four-bar
        closure check.
        """
        raw = to_raw(self)
        touched = set()
        for key, value in changes.items():
            key = key.replace('__', '.')
            _set_dotted(raw, key, value)
            touched.add(key.split('.', 1)[0])
        if touched & _CLOSURE_GROUPS or touched - set(_TOP):
            return from_raw(raw, sources=self.sources)
        again = touched | _ANGLE_GROUPS      # angles: the degree round trip of to_raw, as before
        srcs = {k: v for k, v in self.sources.items() if k.split('.', 1)[0] not in again}
        groups = {name: _group(name, cls, raw[name], srcs) if name in again else getattr(self, name)
                  for name, cls in _GROUPS.items()}
        damper = _damper(raw['damper'], srcs) if 'damper' in touched else self.damper
        params = PantographParams(damper=damper, sources=srcs, **groups)
        if params.geometry != self.geometry:    # the round trip moved an angle: check again
            _check_closure(params)
        return params


# ---------------------------------------------------------------------------------------------
# Schema: which keys exist, which must be positive, which are angles.

_POSITIVE = {
    'geometry': {'l1', 'l2', 'l3', 'l4'},
    'masses': {'m1', 'J1', 'm3', 'J3', 'm4', 'J4', 'l_m1', 'l_m3'},
    'head': {'m_h', 'k_h', 'l_h'},
    'catenary': {'k0', 'L_c', 'L_d'},
    'actuator': {'friction_omega'},
    'base_stop': {'k_stop'},
    'mounting': {'l'},
    'damper': {'s0', 's_a', 's1', 'ds1', 'ds2', 'D', 'd', 'd0', 'd1', 'd2', 'd3', 'd4', 'rho',
               'Cd1', 'k13_ratio', 'v_ref', 'C_lin', 'compression_v_t'},
    'case': {'C0', 'F_const', 'bcd_level'},
}
_NON_NEGATIVE = {
    'masses': {'l_m4'},
    'head': {'c_h'},
    'actuator': {'F_u', 'tau', 'dead_time', 'aero_c2', 'hinge_friction'},
    'base_stop': {'c_stop'},
}
_ANGLES = {('geometry', 'beta'), ('geometry', 'alpha_min'), ('geometry', 'alpha_max'),
           ('mounting', 'gamma')}
_STRINGS = {('damper', 'model'), ('damper', 'compression_law'), ('damper', 'covering'),
            ('damper', 'full_ab')}
_INTS = {('damper', 'case')}
_GROUPS = {
    'geometry': Geometry, 'masses': Masses, 'head': Head, 'catenary': CatenaryParams,
    'actuator': Actuator, 'base_stop': BaseStop, 'mounting': Mounting,
}
_M, _DEG, _KG, _J, _NM, _NSM, _ONE = 'm', 'deg', 'kg', 'kg m^2', 'N/m', 'N s/m', '1'
UNITS: dict[str, dict[str, str]] = {
    'geometry': dict(y_O=_M, l0=_M, h0=_M, l1=_M, l2=_M, l3=_M, l4=_M, beta=_DEG, alpha_min=_DEG,
                     alpha_max=_DEG),
    'masses': dict(m1=_KG, l_m1=_M, J1=_J, m3=_KG, l_m3=_M, J3=_J, m4=_KG, l_m4=_M, J4=_J),
    'head': dict(m_h=_KG, k_h=_NM, c_h=_NSM, l_h=_M),
    'catenary': dict(k0=_NM, a1=_ONE, a2=_ONE, a3=_ONE, a4=_ONE, a5=_ONE, L_c=_M, L_d=_M),
    'actuator': dict(F_u='N', tau='s', dead_time='s', aero_c2='N/(km/h)^2', hinge_friction='N m',
                     friction_omega='rad/s'),
    'base_stop': dict(y_stop=_M, k_stop=_NM, c_stop=_NSM),
    'mounting': dict(l=_M, gamma=_DEG, x_d=_M, y_d=_M),
    'damper': dict(model=_ONE, case=_ONE, s0=_M, s_a=_M, s1=_M, ds1=_M, ds2=_M, D=_M, d=_M, d0=_M,
                   d1=_M, d2=_M, d3=_M, d4=_M, rho='kg/m^3', Cd1=_ONE, k13_ratio=_ONE, v_ref='m/s',
                   compression_law=_ONE, C_lin=_NSM, compression_v_t='m/s',
                   covering=_ONE, full_ab=_ONE),
    'case': dict(C0=_NSM, F_const='N', bcd_level=_ONE),
}
"""The unit the model expects for each key's ``unit`` field, per group ('case': each
``damper.cases.N``). Angles are given in degrees in the file and held in radians in the objects;
'1' is dimensionless (also written '-' or left empty). A leaf without ``unit`` is taken in this
unit."""


def normalise_unit(unit: Any) -> str:
    """A unit string in one spelling: 'N*s/m', 'N.s/m' and 'N·s/m' -> 'N s/m'; '-', '' -> '1'."""
    u = str(unit).strip()
    for sep in ('*', '\u00b7', '\u22c5'):
        u = u.replace(sep, ' ')
    u = ' '.join(u.split())
    u = u.replace('^ ', '^').replace(' ^', '^').replace(' /', '/').replace('/ ', '/')
    return '1' if u in ('', '-', '1', 'none', 'dimensionless') else u


def _check_unit(key: str, group: str, name: str, node: Mapping[str, Any]) -> None:
    """Refuse a ``unit`` field that differs from :data:`UNITS` (naming key, given, expected)."""
    if 'unit' not in node or node['unit'] is None:
        return
    expected = UNITS[group][name]
    if normalise_unit(node['unit']) != normalise_unit(expected):
        raise ParameterError(key, node.get('value'), f'unit {node["unit"]!r} given, the model '
                             f'expects {expected!r} (convert the value, or correct the unit)')


COMPRESSION_LAWS = ('tanh', 'min', 'tanh_c0', 'constant')
"""Compression laws of the simplified model: smooth / hard saturation at the transition velocity
damper.compression_v_t, smooth saturation at F_const/C0 (the earlier law), as printed."""
COVERINGS = ('circular', 'step')
"""Rod-orifice covering of Eq. 42: circular-segment area over d1 of stroke, or steps as printed."""
FULL_AB = ('eq31', 'fit')
"""a-b law of the full model: Eq. 31 with A_6, or the least-squares fit of C0 over 0..v_ref."""


def _leaf(key: str, node: Any) -> tuple[Any, str]:
    """Split a ``{value, unit, source}`` leaf; a bare value is refused (no provenance)."""
    if not isinstance(node, Mapping) or 'value' not in node:
        raise ParameterError(key, node, 'expected {value, unit, source}')
    extra = set(node) - {'value', 'unit', 'source'}
    if extra:
        raise ParameterError(key, node, f'unknown field(s) {sorted(extra)}')
    source = node.get('source')
    if not isinstance(source, str) or not source.strip():
        raise ParameterError(key, node.get('value'), 'every value needs a source label')
    return node['value'], source


def _number(key: str, value: Any, positive: bool = False, non_negative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(key, value, 'expected a number')
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(key, value, 'must be finite')
    if positive and value <= 0.0:
        raise ParameterError(key, value, 'must be > 0')
    if non_negative and value < 0.0:
        raise ParameterError(key, value, 'must be >= 0')
    return value


def _group(name: str, cls: type, raw: Mapping[str, Any], sources: dict[str, str]) -> Any:
    if not isinstance(raw, Mapping):
        raise ParameterError(name, raw, 'expected a mapping')
    names = [f.name for f in fields(cls)]
    missing = [n for n in names if n not in raw]
    if missing:
        raise ParameterError(f'{name}.{missing[0]}', None, 'missing')
    unknown = sorted(set(raw) - set(names))
    if unknown:
        raise ParameterError(f'{name}.{unknown[0]}', raw[unknown[0]], 'unknown key')
    values = {}
    for n in names:
        key = f'{name}.{n}'
        value, sources[key] = _leaf(key, raw[n])
        _check_unit(key, name, n, raw[n])
        if (name, n) in _STRINGS:
            if not isinstance(value, str):
                raise ParameterError(key, value, 'expected a string')
        elif (name, n) in _INTS:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(key, value, 'expected an integer')
        else:
            value = _number(key, value, positive=n in _POSITIVE.get(name, ()),
                            non_negative=n in _NON_NEGATIVE.get(name, ()))
            if (name, n) in _ANGLES:
                value = math.radians(value)
        values[n] = value
    return cls(**values)


def _damper(raw: Mapping[str, Any], sources: dict[str, str]) -> DamperParams:
    if not isinstance(raw, Mapping):
        raise ParameterError('damper', raw, 'expected a mapping')
    raw = dict(raw)
    cases_raw = raw.pop('cases', None)
    if not isinstance(cases_raw, Mapping) or not cases_raw:
        raise ParameterError('damper.cases', cases_raw, 'expected a mapping of cases')
    cases = {}
    for ident, case_raw in cases_raw.items():
        key = f'damper.cases.{ident}'
        try:
            number = int(ident)
        except (TypeError, ValueError):
            raise ParameterError(key, ident, 'case identifiers are integers') from None
        if not isinstance(case_raw, Mapping):
            raise ParameterError(key, case_raw, 'expected a mapping')
        names = [f.name for f in fields(DamperCase)]
        for n in names:
            if n not in case_raw:
                raise ParameterError(f'{key}.{n}', None, 'missing')
        for n in case_raw:
            if n not in names:
                raise ParameterError(f'{key}.{n}', case_raw[n], 'unknown key')
        vals = {}
        for n in names:
            value, sources[f'{key}.{n}'] = _leaf(f'{key}.{n}', case_raw[n])
            _check_unit(f'{key}.{n}', 'case', n, case_raw[n])
            vals[n] = _number(f'{key}.{n}', value, positive=True)
        cases[number] = DamperCase(**vals)
    names = [f.name for f in fields(DamperParams) if f.name != 'cases']
    for n in names:
        if n not in raw:
            raise ParameterError(f'damper.{n}', None, 'missing')
    for n in raw:
        if n not in names:
            raise ParameterError(f'damper.{n}', raw[n], 'unknown key')
    vals: dict[str, Any] = {}
    for n in names:
        key = f'damper.{n}'
        value, sources[key] = _leaf(key, raw[n])
        _check_unit(key, 'damper', n, raw[n])
        if ('damper', n) in _STRINGS:
            if not isinstance(value, str):
                raise ParameterError(key, value, 'expected a string')
        elif ('damper', n) in _INTS:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(key, value, 'expected an integer')
        else:
            value = _number(key, value, positive=n in _POSITIVE['damper'])
        vals[n] = value
    if vals['case'] not in cases:
        raise ParameterError('damper.case', vals['case'], f'valid cases: {sorted(cases)}')
    if vals['compression_law'] not in COMPRESSION_LAWS:
        raise ParameterError('damper.compression_law', vals['compression_law'],
                             f'valid laws: {", ".join(COMPRESSION_LAWS)}')
    if vals['covering'] not in COVERINGS:
        raise ParameterError('damper.covering', vals['covering'], f'valid: {", ".join(COVERINGS)}')
    if vals['full_ab'] not in FULL_AB:
        raise ParameterError('damper.full_ab', vals['full_ab'], f'valid: {", ".join(FULL_AB)}')
    if vals['d'] >= vals['D']:
        raise ParameterError('damper.d', vals['d'], f'rod must be thinner than the bore D = {vals["D"]}')
    if vals['s1'] >= vals['s_a']:
        raise ParameterError('damper.s1', vals['s1'], f'shielding zone longer than the stroke s_a = {vals["s_a"]}')
    if vals['ds1'] + 2.0 * vals['ds2'] > vals['s1']:
        raise ParameterError('damper.ds2', vals['ds2'],
                             f'orifice stages ds1 + 2 ds2 exceed the shielding zone s1 = {vals["s1"]}')
    if vals['ds1'] >= vals['ds2']:
        raise ParameterError('damper.ds1', vals['ds1'], f'Eq. 42 needs ds1 < ds2 = {vals["ds2"]}')
    return DamperParams(cases=cases, **vals)


_TOP = ('geometry', 'masses', 'head', 'catenary', 'actuator', 'base_stop', 'mounting', 'damper')
_CLOSURE_GROUPS = {'geometry', 'masses', 'mounting'}
"""Groups whose change makes :meth:`PantographParams.replace` validate the whole set."""
_ANGLE_GROUPS = {group for group, _ in _ANGLES}
"""Groups with angles (degrees in the raw form): :meth:`PantographParams.replace` always
rebuilds them from the raw form, so its result equals the full validation's to the bit."""


def from_raw(raw: Mapping[str, Any], sources: Mapping[str, str] | None = None) -> PantographParams:
    """Validate a raw parameter tree (as loaded from YAML) into :class:`PantographParams`.

    Raises
    ------
    ParameterError
        Naming the dotted key and value of the first problem found.
    """
    if not isinstance(raw, Mapping):
        raise ParameterError('<root>', raw, 'expected a mapping')
    for name in _TOP:
        if name not in raw:
            raise ParameterError(name, None, 'missing')
    for name in raw:
        if name not in _TOP:
            raise ParameterError(name, raw[name], 'unknown key')
    srcs: dict[str, str] = {}
    groups = {name: _group(name, cls, raw[name], srcs) for name, cls in _GROUPS.items()}
    damper = _damper(raw['damper'], srcs)
    params = PantographParams(damper=damper, sources=srcs, **groups)
    _check_closure(params)
    return params


def _check_closure(params: PantographParams) -> None:
    """Refuse a geometry whose four-bar cannot close over [alpha_min, alpha_max]."""
    from panto_ros.model.kinematics import Kinematics  # local: kinematics imports this module
    g = params.geometry
    if not g.alpha_min < g.alpha_max:
        raise ParameterError('geometry.alpha_max', math.degrees(g.alpha_max),
                             f'must exceed alpha_min = {math.degrees(g.alpha_min)} deg')
    kin = Kinematics(params)
    n = 200
    for i in range(n + 1):
        alpha = g.alpha_min + (g.alpha_max - g.alpha_min) * i / n
        reason = kin.closure_problem(alpha)
        if reason:
            raise ParameterError('geometry', {f.name: getattr(g, f.name) for f in fields(g)},
                                 f'four-bar does not close at alpha = {math.degrees(alpha):.2f} deg: {reason}')


def to_raw(params: PantographParams) -> dict[str, Any]:
    """Inverse of :func:`from_raw` (angles back to degrees), keeping the source labels."""
    raw: dict[str, Any] = {}
    for name in _TOP:
        group = getattr(params, name)
        out: dict[str, Any] = {}
        for f in fields(group):
            if f.name == 'cases':
                out['cases'] = {
                    k: {cf.name: {'value': getattr(c, cf.name), 'unit': UNITS['case'][cf.name],
                                  'source': params.sources.get(f'damper.cases.{k}.{cf.name}', 'unknown')}
                        for cf in fields(c)}
                    for k, c in group.cases.items()}
                continue
            value = getattr(group, f.name)
            if (name, f.name) in _ANGLES:
                value = math.degrees(value)
            out[f.name] = {'value': value, 'unit': UNITS[name][f.name],
                           'source': params.sources.get(f'{name}.{f.name}', 'override')}
        raw[name] = out
    return raw


def _set_dotted(raw: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split('.')
    node: Any = raw
    for i, part in enumerate(parts[:-1]):
        if isinstance(node, Mapping) and part not in node:
            # case numbers are ints in the tree
            try:
                part_int = int(part)
            except ValueError:
                raise ParameterError(key, value, 'unknown key') from None
            if part_int not in node:
                raise ParameterError(key, value, 'unknown key')
            part = part_int  # type: ignore[assignment]
        node = node[part]
    last = parts[-1]
    if not isinstance(node, Mapping) or last not in node:
        raise ParameterError(key, value, 'unknown key')
    leaf = node[last]
    if isinstance(leaf, Mapping) and 'value' in leaf:
        leaf['value'] = value
        leaf['source'] = 'override'
    else:
        raise ParameterError(key, value, 'not a parameter leaf')


def load_params(path: str | os.PathLike[str] | None = None, *, case: int | None = None,
                overrides: Mapping[str, Any] | None = None) -> PantographParams:
    """Load and validate a parameter file.

    Parameters
    ----------
    path : path-like, optional
        YAML file; default the packaged ``config/pantograph.yaml``.
    case : int, optional
        Damper case (1, 2 or 3) to select; default the file's ``damper.case``.
    overrides : mapping, optional
        Dotted keys to replace before validation, e.g. ``{'damper.cases.2.C0': 9000.0}``.

    Raises
    ------
    ParameterError
        On any invalid or missing value, naming the key; also for an unreadable file.
    """
    import yaml  # local: the core does not need YAML except here
    path = os.fspath(path) if path is not None else find_config('pantograph.yaml')
    try:
        with open(path, encoding='utf-8') as fh:
            raw = safe_load_yaml(fh)
    except OSError as err:
        raise ParameterError('<file>', path, f'cannot read: {err.strerror}') from err
    except UnicodeDecodeError:
        raise ParameterError('<file>', path, 'not a text file') from None
    except yaml.YAMLError as err:
        raise ParameterError('<file>', path, f'not valid YAML: {err}') from err
    raw = copy.deepcopy(raw)
    if case is not None:
        _set_dotted(raw, 'damper.case', case)
        raw['damper']['case']['source'] = 'selected'
    for key, value in (overrides or {}).items():
        _set_dotted(raw, key, value)
    return from_raw(raw)


def safe_load_yaml(stream: Any) -> Any:
    """``yaml.safe_load`` with libyaml's parser where PyYAML has it (the same resolver and
    constructors, so the same documents; several times faster to parse pantograph.yaml)."""
    import yaml
    return yaml.load(stream, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))


def find_config(name: str) -> str:
    """Path of a packaged configuration file (source tree, or share/panto_ros when installed)."""
    here = os.path.dirname(os.path.abspath(__file__))
    candidates = [os.path.join(here, '..', '..', 'config', name)]
    try:  # installed through colcon / pip data_files
        import sys
        candidates.append(os.path.join(sys.prefix, 'share', 'panto_ros', 'config', name))
    except Exception:  # pragma: no cover
        pass
    try:
        from ament_index_python.packages import get_package_share_directory  # type: ignore
        candidates.append(os.path.join(get_package_share_directory('panto_ros'), 'config', name))
    except Exception:
        pass
    for c in candidates:
        if os.path.exists(c):
            return os.path.normpath(c)
    raise ParameterError('<file>', name, f'configuration file not found in {candidates}')


def as_dict(obj: Any) -> Any:
    """Plain-dict view of a parameter dataclass (for JSON reports)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: as_dict(getattr(obj, f.name)) for f in fields(obj) if f.name != 'sources'}
    if isinstance(obj, Mapping):
        return {k: as_dict(v) for k, v in obj.items()}
    return obj
