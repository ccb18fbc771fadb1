"""Damper model extensions ("effects") and the model files that carry them.

An extended damper is a base model (:data:`panto_ros.model.damper.DAMPERS`) plus an ordered
list of effects, each with its own parameters.  ``panto diagnose`` writes the winning extension
as a model file (YAML or JSON)::

    kind: panto_ros/damper_model
    base: simplified
    case: 2
    overrides: {C0: 9310.0, F_const: 470.0, bcd_level: 1.0}   # refitted baseline (optional)
    effects:
      - {name: coulomb_friction, F_fric: 48.0, v_eps: 0.002}

and ``panto run --damper FILE``, ``damper_node`` (parameter ``damper_model``) and ``sim_node``
load it through :func:`panto_ros.model.damper.make_damper`, so the extended model is a
first-class model.

Effects (:data:`EFFECTS`; x [m] stroke from mid-stroke, v = xdot [m/s], F [N] tension positive,
F_b the wrapped model's force)::

    coulomb_friction       F = F_b + F_fric tanh(v / v_eps)                 (seal friction)
    series_compliance      x = x_d + F / k_s,  F = F_b(x_d, xdot_d)          (bushes, oil, air)
                               spring k_s      damper F_b
                           o--/\\/\\/\\--+--[ F_b ]--o      hysteresis, force lags the stroke
    fluid_inertia          F = F_b + m_f xddot                               (oil column mass)
    sensor_delay           F_meas(t) = F_b(t - tau_s)                        (measurement chain)
    gas_spring             F = F_b + F_gas0 + k_gas x                        (reservoir gas)
    temperature_viscosity  C0 -> C0 exp(-b (T - T_ref)) in the viscous laws  (oil viscosity)

``F_gas0`` is signed: a gas reservoir that pushes the rod out gives F_gas0 < 0 in the
tension-positive convention, and its force grows as the rod goes in, i.e. k_gas > 0.
``temperature_viscosity`` scales the viscous (laminar) parts of the base law -- the a-b law
C0 xdot (Eq. 41) and the low-speed slope C0 of the compression law -- and leaves the turbulent
orifice law of b-c-d (Eqs. 31, 42) and the relief level F_const unchanged; T is the oil
temperature [degC] (the ``temperature_c`` argument; ``None`` means T_ref).

Effect contract (:class:`EffectDamper`): ``PARAMS`` names the parameters (SI units) with their
fit bounds, initial guesses and defaults; ``SIZE`` is the parameter that measures the effect;
``wrap(base, params)`` returns a :class:`~panto_ros.model.damper.DamperModel`.  For model
identification each effect also gives ``FIT`` (the parameters a fitter varies, possibly
transformed, e.g. the compliance 1/k_s), ``NULL`` (their no-effect values), ``to_params`` and a
vectorised ``predict`` over measured :class:`Signals`.

Time integration of the stateful effects happens once per call of ``step`` (the sample rate):
``fluid_inertia`` differentiates xdot backwards, ``sensor_delay`` interpolates its force history
linearly, ``series_compliance`` integrates the spring deflection with variable-step BDF2 (second
order, L-stable, so a saturated compression valve cannot make it ring) and solves the implicit
equation by safeguarded Newton.  :func:`replay` runs a whole record, vectorised where the model
allows, and equals the ``step`` loop to rounding (``test_damper_effects``).
"""
from __future__ import annotations

import json
import math
import os
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from panto_ros.errors import ParameterError, ScenarioError
# damper.py imports this module only inside functions, so this import is not circular
from panto_ros.model.damper import DamperModel

MODEL_FILE_KIND = 'panto_ros/damper_model'

EFFECTS: dict[str, Any] = {}
"""Registry of damper effects by name (filled by :func:`register_effect`)."""


def register_effect(cls: Any) -> Any:
    """Class decorator: add an effect class to :data:`EFFECTS` under ``cls.name``."""
    EFFECTS[cls.name] = cls
    return cls


def load_model_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a damper model file (YAML or JSON) and check its kind."""
    import yaml
    path = os.fspath(path)
    try:
        with open(path, encoding='utf-8') as fh:
            spec = json.load(fh) if path.endswith('.json') else yaml.safe_load(fh)
    except OSError as err:
        raise ScenarioError(f'damper model file {path!r}: {err.strerror}') from err
    except UnicodeDecodeError:
        raise ScenarioError(f'damper model file {path!r}: not a text file') from None
    except (yaml.YAMLError, json.JSONDecodeError) as err:
        raise ScenarioError(f'damper model file {path!r}: not valid '
                            f'{"JSON" if path.endswith(".json") else "YAML"}: '
                            f'{str(err).splitlines()[0]}') from None
    if not isinstance(spec, Mapping) or spec.get('kind') != MODEL_FILE_KIND:
        raise ScenarioError(f'damper model file {path!r}: expected kind: {MODEL_FILE_KIND}')
    return dict(spec)


def build_extended(spec: Mapping[str, Any], params: Any) -> Any:
    """Build the damper described by a model-file mapping (see the module docstring)."""
    from panto_ros.model.damper import DAMPERS, make_damper
    base_name = spec.get('base', 'simplified')
    if base_name not in DAMPERS:
        raise ScenarioError(f'unknown base damper {base_name!r}; valid: {", ".join(DAMPERS)}')
    case = spec.get('case', params.damper.case)
    overrides = dict(spec.get('overrides') or {})
    if overrides:
        allowed = {'C0', 'F_const', 'bcd_level', 'C_lin'}
        for key in overrides:
            if key not in allowed:
                raise ParameterError(f'overrides.{key}', overrides[key],
                                     f'only {sorted(allowed)} can be overridden')
        c_over = {k: v for k, v in overrides.items() if k != 'C_lin'}
        if c_over:
            params = params.replace(**{f'damper.cases.{case}.{k}': v for k, v in c_over.items()})
        if 'C_lin' in overrides:
            params = params.replace(**{'damper.C_lin': overrides['C_lin']})
    model = make_damper(base_name, params, case=case)
    for eff in spec.get('effects') or []:
        eff = dict(eff)
        name = eff.pop('name', None)
        if name not in EFFECTS:
            raise ScenarioError(f'unknown damper effect {name!r}; valid: {", ".join(sorted(EFFECTS))}')
        model = EFFECTS[name].wrap(model, eff)
    return model


def model_spec(base: str, case: int, overrides: Mapping[str, float] | None = None,
               effects: list[Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """A model-file mapping (what :func:`build_extended` reads) with plain-float values."""
    spec: dict[str, Any] = {'kind': MODEL_FILE_KIND, 'base': base, 'case': int(case)}
    if overrides:
        spec['overrides'] = {k: float(v) for k, v in overrides.items()}
    spec['effects'] = [{k: (v if k == 'name' else float(v)) for k, v in e.items()}
                       for e in (effects or [])]
    return spec


def write_model_file(path: str | os.PathLike[str], spec: Mapping[str, Any],
                     comment: str = '') -> str:
    """Write a model-file mapping as YAML (``.json``: JSON); returns the path."""
    import yaml
    path = os.fspath(path)
    with open(path, 'w', encoding='utf-8') as fh:
        if path.endswith('.json'):
            json.dump(dict(spec), fh, indent=2)
        else:
            for line in comment.splitlines():
                fh.write(f'# {line}\n')
            yaml.safe_dump(dict(spec), fh, sort_keys=False, default_flow_style=None)
    return path


# ---------------------------------------------------------------------------------------------
# Vectorised base laws (Eqs. 41-42, 24-40 and the linear law) with their fit parameters as
# arguments: the fast path of replay and of every fit.  They must equal the scalar force() of
# panto_ros.model.damper (test_damper_effects checks that on a grid).

class BaseLaw:
    """A base damper law F(x, v; theta) evaluated on arrays.

    Parameters
    ----------
    kind : str
        'linear', 'simplified' or 'full' (the names of :data:`~panto_ros.model.damper.DAMPERS`).
    p : DamperParams, optional
        Dimensions (required for 'simplified' and 'full').

    Notes
    -----
    ``theta`` is a tuple in the order of :attr:`names`: ``(C_lin,)`` [N s/m] for 'linear';
    ``(C0 [N s/m], F_const [N], bcd_level [-])`` for the orifice models.  ``visc`` [-] scales
    the viscous parts (C_lin; C0 of the a-b law and of the compression knee; K_ab of the full
    model) -- see ``temperature_viscosity``.
    """

    def __init__(self, kind: str, p: Any = None) -> None:
        from panto_ros.model.damper import orifice_table, stage_bounds
        if kind not in ('linear', 'simplified', 'full'):
            raise ScenarioError(f'no vectorised law for damper {kind!r}; valid: linear, simplified, full')
        self.kind = kind
        self.p = p
        if kind == 'linear':
            self.names: tuple[str, ...] = ('C_lin',)
            return
        if p is None:
            raise ScenarioError(f'damper law {kind!r} needs the damper parameters')
        self.names = ('C0', 'F_const', 'bcd_level')
        self.table = orifice_table(p)
        self.bounds = np.asarray(stage_bounds(p), dtype=float)
        self.z0 = float(self.bounds[0])
        self.law = p.compression_law
        self.v_ref = p.v_ref
        self.k13_ratio = p.k13_ratio

    @classmethod
    def of_model(cls, model: Any) -> tuple['BaseLaw', tuple[float, ...]]:
        """The law and parameters of a base model instance (Linear, Simplified, Full).

        Raises
        ------
        ScenarioError
            For any other model (no vectorised law known).
        """
        from panto_ros.model.damper import FullDamper, LinearDamper, SimplifiedDamper
        if isinstance(model, LinearDamper):
            return cls('linear'), (float(model.C_lin),)
        if isinstance(model, (SimplifiedDamper, FullDamper)):
            kind = 'simplified' if isinstance(model, SimplifiedDamper) else 'full'
            return cls(kind, model.p), (float(model.C0), float(model.F_const), float(model.bcd_level))
        raise ScenarioError(f'no vectorised law for damper model {type(model).__name__}')

    # -- arrays: the law functions of panto_ros.model.damper -----------------------------------
    def n_open(self, x: np.ndarray) -> np.ndarray:
        """Open rod orifices n(x) of Eq. 27 (6 before the shielding zone, 0 after the last stage)."""
        return 6 - np.searchsorted(self.bounds, x, side='right')

    def _args(self, theta: tuple[float, ...], visc: Any) -> tuple[Any, ...]:
        from panto_ros.model.damper import ab_coefficient
        C0, F_const, bcd = theta
        C = C0 * visc
        if self.kind == 'simplified':
            v_t = F_const / C if self.law == 'tanh_c0' else self.table.v_t / visc
            return C, F_const, bcd, v_t
        K_ab = ab_coefficient(self.table, C0, bcd) * visc
        k13 = self.k13_ratio * F_const / self.v_ref ** (2.0 / 3.0)
        return K_ab, k13, bcd

    def force(self, theta: tuple[float, ...], x: np.ndarray, v: np.ndarray,
              visc: float | np.ndarray = 1.0) -> np.ndarray:
        """F [N] at strokes x [m] and speeds v [m/s] (arrays of one shape).

        ``visc`` scales the viscous parts: C0 (a-b and, for ``tanh_c0``, the compression knee),
        the low-speed compression slope F_const / v_t (v_t / visc) and the full model's K_ab.
        """
        from panto_ros.model.damper import full_force, simplified_force
        x = np.asarray(x, dtype=float)
        v = np.asarray(v, dtype=float)
        if self.kind == 'linear':
            return theta[0] * visc * v
        if self.kind == 'simplified':
            return simplified_force(x, v, self.table, *self._args(theta, visc))
        return full_force(x, v, self.table, *self._args(theta, visc))

    def slope(self, theta: tuple[float, ...], x: np.ndarray, v: np.ndarray,
              visc: float | np.ndarray = 1.0) -> np.ndarray:
        """dF/dv [N s/m] (the local damping coefficient)."""
        from panto_ros.model.damper import full_slope, simplified_slope
        x = np.asarray(x, dtype=float)
        v = np.asarray(v, dtype=float)
        if self.kind == 'linear':
            return np.broadcast_to(theta[0] * visc, v.shape).astype(float)
        if self.kind == 'simplified':
            return simplified_slope(x, v, self.table, *self._args(theta, visc))
        return full_slope(x, v, self.table, *self._args(theta, visc))

    # -- scalars (the 1 kHz path of the stateful effects) ----------------------------------
    def scalar(self, theta: tuple[float, ...], x: float, v: float,
               visc: float = 1.0) -> tuple[float, float]:
        """(F [N], dF/dv [N s/m]) at one point, pure Python (the scalar laws of damper.py)."""
        from panto_ros.model.damper import full_scalar, simplified_scalar
        if self.kind == 'linear':
            c = theta[0] * visc
            return c * v, c
        args = self._args(theta, visc)
        if self.kind == 'simplified':
            return simplified_scalar(x, v, self.table, *args)
        return full_scalar(x, v, self.table, *(float(a) for a in args))


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParamSpec:
    """One effect parameter.

    Attributes
    ----------
    unit : str
        SI unit.
    lower, upper : float
        Fit bounds (the physically plausible range, wide).
    initial : float
        Initial guess of a fit when the data give none.
    description : str
    default : float, optional
        Value used when a model file omits the parameter; ``None``: required.
    check : str
        Validity of a model-file value: 'positive', 'non_negative' or 'finite'.
    source : str
        Provenance of the bounds, initial guess and default.
    """

    unit: str
    lower: float
    upper: float
    initial: float
    description: str
    default: float | None = None
    check: str = 'finite'
    source: str = ''


@dataclass
class Signals:
    """Measured signals of a damper record, as an effect's ``predict`` uses them.

    Attributes (arrays of shape (n,))
    ----------
    t : time [s]
    x : stroke from mid-stroke [m], extension positive
    v : stroke rate [m/s] (given, or a smoothing derivative of x)
    a : stroke acceleration [m/s^2], the backward difference of v (as ``fluid_inertia.step``)
    F : measured force [N], tension positive
    F_s : smoothed measured force [N]
    Fdot : derivative of the measured force [N/s] (smoothing differentiator)
    T : oil temperature [degC] or None
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    F: np.ndarray
    F_s: np.ndarray
    Fdot: np.ndarray
    T: np.ndarray | None = None


def backward_acceleration(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """a_k = (v_k - v_(k-1)) / (t_k - t_(k-1)), a_0 = 0 [m/s^2] (what ``fluid_inertia`` uses)."""
    a = np.zeros_like(np.asarray(v, dtype=float))
    dt = np.diff(t)
    a[1:] = np.diff(v) / np.where(dt > 0.0, dt, np.inf)
    return a


def _check_value(effect: str, key: str, spec: ParamSpec, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'effects.{effect}.{key}', value, 'expected a number')
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f'effects.{effect}.{key}', value, 'must be finite')
    if spec.check == 'positive' and value <= 0.0:
        raise ParameterError(f'effects.{effect}.{key}', value, f'must be > 0 [{spec.unit}]')
    if spec.check == 'non_negative' and value < 0.0:
        raise ParameterError(f'effects.{effect}.{key}', value, f'must be >= 0 [{spec.unit}]')
    return value


def scalar_law(model: Any) -> Callable[[float, float, float | None], tuple[float, float]]:
    """A stateless model as ``f(x, v, T) -> (F [N], dF/dv [N s/m])``.

    Raises
    ------
    ScenarioError
        If the model is stateful or has no known law.
    """
    if getattr(model, 'stateful', False):
        raise ScenarioError(f'{model.describe().get("model")} is stateful; series_compliance '
                            'needs a stateless inner model (put it first in effects)')
    if isinstance(model, EffectDamper):
        return model.force_and_slope
    law, theta = BaseLaw.of_model(model)
    return lambda x, v, T=None: law.scalar(theta, x, v)


def replay(model: Any, t: np.ndarray, x: np.ndarray, xdot: np.ndarray,
           temperature_c: np.ndarray | float | None = None) -> np.ndarray:
    """Force [N] of a damper model driven by a measured record (the model is reset first).

    Vectorised for the base models and every effect except ``series_compliance`` (a loop over
    :meth:`step` at the sample rate); in every case the result equals calling ``reset()`` then
    ``step(t_k, x_k, xdot_k, T_k)`` sample by sample.

    Parameters
    ----------
    model : DamperModel
    t, x, xdot : ndarray, shape (n,)
        Time [s], stroke [m], stroke rate [m/s].
    temperature_c : ndarray or float, optional
        Oil temperature [degC].
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    xdot = np.asarray(xdot, dtype=float)
    if isinstance(model, EffectDamper):
        return model.replay(t, x, xdot, temperature_c)
    try:
        law, theta = BaseLaw.of_model(model)
    except ScenarioError:
        law = None
    if law is not None:
        return law.force(theta, x, xdot)
    model.reset()
    T = _temperature_array(temperature_c, t.size)
    return np.array([model.step(t[i], x[i], xdot[i], None if T is None else T[i])
                     for i in range(t.size)])


def _temperature_array(temperature_c: Any, n: int) -> np.ndarray | None:
    if temperature_c is None:
        return None
    T = np.asarray(temperature_c, dtype=float)
    return np.full(n, float(T)) if T.ndim == 0 else T


# ---------------------------------------------------------------------------------------------
class EffectDamper(DamperModel):
    """A damper model wrapped by one effect (the base class of every effect).

    Obligations of a subclass (besides :class:`~panto_ros.model.damper.DamperModel`'s):

    1. set ``name`` (registry key), ``kind`` ('physical' or 'measurement'), ``PARAMS``
       (model-file parameters), ``SIZE`` (the parameter that measures the effect);
    2. set ``FIT`` (the fitted parameters, default the ``PARAMS`` without a default), ``NULL``
       (their no-effect values) and, when FIT differs from PARAMS, :meth:`to_params`;
    3. implement :meth:`predict` (vectorised over :class:`Signals`, with the inner law given as
       a :class:`BaseLaw` and its parameters) and :meth:`replay`, and ``step``/``force``;
    4. set ``needs`` to the optional signals it cannot work without (e.g. 'temperature').

    A stateful effect advances its state only in ``step``; its ``force`` returns the force of
    the last step (the runner's 'internal' coupling, which calls ``force`` at every stage,
    therefore holds the stateful part over a step, as a sampled bench would).
    """

    name = 'effect'
    kind = 'physical'
    PARAMS: dict[str, ParamSpec] = {}
    FIT: dict[str, ParamSpec] = {}
    NULL: dict[str, float] = {}
    SIZE = ''
    needs: tuple[str, ...] = ()
    equation = ''

    def __init__(self, inner: Any, params: Mapping[str, Any]) -> None:
        unknown = sorted(set(params) - set(self.PARAMS))
        if unknown:
            raise ParameterError(f'effects.{self.name}.{unknown[0]}', params[unknown[0]],
                                 f'unknown parameter; valid: {", ".join(self.PARAMS)}')
        values = {}
        for key, spec in self.PARAMS.items():
            if key in params:
                values[key] = _check_value(self.name, key, spec, params[key])
            elif spec.default is not None:
                values[key] = float(spec.default)
            else:
                raise ParameterError(f'effects.{self.name}.{key}', None,
                                     f'missing ({spec.description} [{spec.unit}])')
        self.inner = inner
        self.values = values
        self.stateful = bool(getattr(inner, 'stateful', False)) or type(self).stateful

    @classmethod
    def wrap(cls, base: Any, params: Mapping[str, Any]) -> 'EffectDamper':
        """Wrap a damper model with this effect (``params``: the effect's parameters)."""
        return cls(base, params)

    @classmethod
    def to_params(cls, fit: Mapping[str, float]) -> dict[str, float]:
        """Model-file parameters from fitted ones (default: identity)."""
        return {k: float(v) for k, v in fit.items()}

    @classmethod
    def fit_specs(cls) -> dict[str, ParamSpec]:
        """The parameters a fitter varies (``FIT``, or the ``PARAMS`` without a default)."""
        if cls.FIT:
            return dict(cls.FIT)
        return {k: s for k, s in cls.PARAMS.items() if s.default is None}

    @classmethod
    def predict(cls, law: BaseLaw, theta: tuple[float, ...], fit: Mapping[str, float],
                sig: Signals) -> np.ndarray:
        """Force [N] predicted for a measured record (vectorised; used by fits)."""
        raise NotImplementedError

    def zone(self, x: float, xdot: float) -> str:
        return self.inner.zone(x, xdot)

    def reset(self) -> None:
        self.inner.reset()

    def describe(self) -> dict[str, Any]:
        inner = self.inner.describe()
        return {'model': f'{inner.get("model")}+{self.name}', 'base': inner,
                'effect': {'name': self.name, **self.values}}

    def force_and_slope(self, x: float, xdot: float,
                        temperature_c: float | None = None) -> tuple[float, float]:
        """(F [N], dF/dv [N s/m]) of a stateless effect (used by ``series_compliance``)."""
        raise ScenarioError(f'{self.name} is stateful; it cannot be wrapped by series_compliance')


@register_effect
class CoulombFriction(EffectDamper):
    """Seal (Coulomb) friction, smoothed: ``F = F_b + F_fric tanh(xdot / v_eps)``."""

    name = 'coulomb_friction'
    equation = 'F = F_b + F_fric tanh(xdot / v_eps)'
    PARAMS = {
        'F_fric': ParamSpec('N', 0.0, 1000.0, 20.0, 'Coulomb friction level', check='non_negative',
                            source='calibrated to: rod-seal friction of tens of N (D)'),
        'v_eps': ParamSpec('m/s', 2e-4, 0.02, 0.002, 'tanh smoothing speed', default=0.002,
                           check='positive',
                           source='calibrated to: well below the 0.01-0.2 m/s bench speeds'),
    }
    FIT = dict(PARAMS)
    NULL = {'F_fric': 0.0}
    SIZE = 'F_fric'

    def __init__(self, inner: Any, params: Mapping[str, Any]) -> None:
        super().__init__(inner, params)
        self.F_fric = self.values['F_fric']
        self.v_eps = self.values['v_eps']

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return self.inner.force(x, xdot, temperature_c) + self.F_fric * math.tanh(xdot / self.v_eps)

    def step(self, t: float, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return (self.inner.step(t, x, xdot, temperature_c)
                + self.F_fric * math.tanh(xdot / self.v_eps))

    def force_and_slope(self, x: float, xdot: float,
                        temperature_c: float | None = None) -> tuple[float, float]:
        F, s = scalar_law(self.inner)(x, xdot, temperature_c)
        th = math.tanh(xdot / self.v_eps)
        return F + self.F_fric * th, s + self.F_fric * (1.0 - th * th) / self.v_eps

    def replay(self, t: np.ndarray, x: np.ndarray, xdot: np.ndarray,
               temperature_c: Any = None) -> np.ndarray:
        return replay(self.inner, t, x, xdot, temperature_c) + self.F_fric * np.tanh(xdot / self.v_eps)

    @classmethod
    def predict(cls, law: BaseLaw, theta: tuple[float, ...], fit: Mapping[str, float],
                sig: Signals) -> np.ndarray:
        return law.force(theta, sig.x, sig.v) + fit['F_fric'] * np.tanh(sig.v / fit['v_eps'])


@register_effect
class GasSpring(EffectDamper):
    """Gas reservoir: preload plus a force growing with stroke, ``F = F_b + F_gas0 + k_gas x``."""

    name = 'gas_spring'
    equation = 'F = F_b + F_gas0 + k_gas x'
    PARAMS = {
        'F_gas0': ParamSpec('N', -3000.0, 3000.0, 0.0,
                            'preload at mid-stroke (negative: pushes the rod out)',
                            source='calibrated to: gas pressure 0.5-2 MPa on a 12 mm rod, 50-250 N (D)'),
        'k_gas': ParamSpec('N/m', 0.0, 2.0e5, 0.0, 'gas stiffness (force growing as the rod goes in)',
                           check='non_negative',
                           source='calibrated to: polytropic gas volume of a few cm^3, 0.2-5 kN/m (D)'),
    }
    NULL = {'F_gas0': 0.0, 'k_gas': 0.0}
    SIZE = 'F_gas0'

    def __init__(self, inner: Any, params: Mapping[str, Any]) -> None:
        super().__init__(inner, params)
        self.F_gas0 = self.values['F_gas0']
        self.k_gas = self.values['k_gas']

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return self.inner.force(x, xdot, temperature_c) + self.F_gas0 + self.k_gas * x

    def step(self, t: float, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return self.inner.step(t, x, xdot, temperature_c) + self.F_gas0 + self.k_gas * x

    def force_and_slope(self, x: float, xdot: float,
                        temperature_c: float | None = None) -> tuple[float, float]:
        F, s = scalar_law(self.inner)(x, xdot, temperature_c)
        return F + self.F_gas0 + self.k_gas * x, s

    def replay(self, t: np.ndarray, x: np.ndarray, xdot: np.ndarray,
               temperature_c: Any = None) -> np.ndarray:
        return replay(self.inner, t, x, xdot, temperature_c) + self.F_gas0 + self.k_gas * x

    @classmethod
    def predict(cls, law: BaseLaw, theta: tuple[float, ...], fit: Mapping[str, float],
                sig: Signals) -> np.ndarray:
        return law.force(theta, sig.x, sig.v) + fit['F_gas0'] + fit['k_gas'] * sig.x


@register_effect
class TemperatureViscosity(EffectDamper):
    """Oil viscosity falling with temperature: ``C0 -> C0 exp(-b (T - T_ref))``.

    Scales the viscous parts of the base law (see :class:`BaseLaw`, ``visc``); wraps a base
    model directly (it must come first in ``effects``).
    """

    name = 'temperature_viscosity'
    equation = 'C0(T) = C0 exp(-b (T - T_ref)) in the viscous laws'
    PARAMS = {
        'b': ParamSpec('1/K', 0.0, 0.1, 0.01, 'viscosity-temperature coefficient of C0',
                       check='finite',
                       source='calibrated to: factor 2-4 on C0 from +20 to -40 degC, b 0.012-0.023 '
                              '1/K (parameters.md §5, D)'),
        'T_ref': ParamSpec('degC', -60.0, 80.0, 20.0, 'reference oil temperature of C0',
                           default=20.0, source='P: room-temperature bench test (Sect. 2.3.4)'),
    }
    NULL = {'b': 0.0}
    SIZE = 'b'
    needs = ('temperature',)

    def __init__(self, inner: Any, params: Mapping[str, Any]) -> None:
        super().__init__(inner, params)
        if isinstance(inner, EffectDamper):
            raise ScenarioError('temperature_viscosity scales the base law; put it first in effects')
        self.law, self.theta = BaseLaw.of_model(inner)
        self.b = self.values['b']
        self.T_ref = self.values['T_ref']

    def factor(self, temperature_c: float | None) -> float:
        """Viscosity factor exp(-b (T - T_ref)) [-] (1 when T is unknown)."""
        if temperature_c is None:
            return 1.0
        return math.exp(-self.b * (temperature_c - self.T_ref))

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return self.law.scalar(self.theta, x, xdot, self.factor(temperature_c))[0]

    def step(self, t: float, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return self.force(x, xdot, temperature_c)

    def force_and_slope(self, x: float, xdot: float,
                        temperature_c: float | None = None) -> tuple[float, float]:
        return self.law.scalar(self.theta, x, xdot, self.factor(temperature_c))

    def replay(self, t: np.ndarray, x: np.ndarray, xdot: np.ndarray,
               temperature_c: Any = None) -> np.ndarray:
        T = _temperature_array(temperature_c, np.asarray(t).size)
        visc = 1.0 if T is None else np.exp(-self.b * (T - self.T_ref))
        return self.law.force(self.theta, x, xdot, visc)

    @classmethod
    def predict(cls, law: BaseLaw, theta: tuple[float, ...], fit: Mapping[str, float],
                sig: Signals) -> np.ndarray:
        if sig.T is None:
            raise ScenarioError('temperature_viscosity needs a temperature column')
        T_ref = fit.get('T_ref', cls.PARAMS['T_ref'].default)
        return law.force(theta, sig.x, sig.v, np.exp(-fit['b'] * (sig.T - T_ref)))


@register_effect
class FluidInertia(EffectDamper):
    """Inertia of the oil columns (and moving parts): ``F = F_b + m_f xddot``.

    xddot is the backward difference of the xdot samples, ``(xdot_k - xdot_(k-1)) / dt``.
    """

    name = 'fluid_inertia'
    stateful = True
    equation = 'F = F_b + m_f xddot'
    PARAMS = {
        'm_f': ParamSpec('kg', 0.0, 500.0, 5.0, 'equivalent fluid mass', check='non_negative',
                         source='calibrated to: rho A_x^2 L / A_o of the orifice passages, '
                                'a few to tens of kg (D)'),
    }
    NULL = {'m_f': 0.0}
    SIZE = 'm_f'

    def __init__(self, inner: Any, params: Mapping[str, Any]) -> None:
        super().__init__(inner, params)
        self.m_f = self.values['m_f']
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        self._t: float | None = None
        self._v = 0.0
        self._a = 0.0

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return self.inner.force(x, xdot, temperature_c) + self.m_f * self._a

    def step(self, t: float, x: float, xdot: float, temperature_c: float | None = None) -> float:
        if self._t is not None and t > self._t:
            self._a = (xdot - self._v) / (t - self._t)
        elif self._t is None:
            self._a = 0.0
        self._t, self._v = t, xdot
        return self.inner.step(t, x, xdot, temperature_c) + self.m_f * self._a

    def replay(self, t: np.ndarray, x: np.ndarray, xdot: np.ndarray,
               temperature_c: Any = None) -> np.ndarray:
        return replay(self.inner, t, x, xdot, temperature_c) + self.m_f * backward_acceleration(t, xdot)

    @classmethod
    def predict(cls, law: BaseLaw, theta: tuple[float, ...], fit: Mapping[str, float],
                sig: Signals) -> np.ndarray:
        return law.force(theta, sig.x, sig.v) + fit['m_f'] * sig.a


@register_effect
class SensorDelay(EffectDamper):
    """A delayed force measurement: ``F_meas(t) = F_b(t - tau_s)`` (linear interpolation).

    A property of the measurement chain (load-cell filter, CAN, bridge), not of the damper: in
    ``panto run`` it delays the force fed back to the pantograph, which is what the HIL loop
    sees when the bench's force arrives late.  Before ``t0 + tau_s`` the first force is held.
    """

    name = 'sensor_delay'
    kind = 'measurement'
    stateful = True
    equation = 'F_meas(t) = F_b(t - tau_s)'
    PARAMS = {
        'tau_s': ParamSpec('s', 0.0, 0.1, 0.002, 'force measurement delay', check='non_negative',
                           source='calibrated to: load-cell filter plus CAN and bridge latency, 1-20 ms (D)'),
    }
    NULL = {'tau_s': 0.0}
    SIZE = 'tau_s'

    def __init__(self, inner: Any, params: Mapping[str, Any]) -> None:
        super().__init__(inner, params)
        self.tau_s = self.values['tau_s']
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        self._hist: deque[tuple[float, float]] = deque()
        self._out = 0.0

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return self._out

    def step(self, t: float, x: float, xdot: float, temperature_c: float | None = None) -> float:
        F = self.inner.step(t, x, xdot, temperature_c)
        h = self._hist
        h.append((t, F))
        td = t - self.tau_s
        while len(h) >= 2 and h[1][0] <= td:
            h.popleft()
        t0, F0 = h[0]
        if td <= t0 or len(h) == 1:
            self._out = F0
        else:
            t1, F1 = h[1]
            self._out = F0 + (F1 - F0) * (td - t0) / (t1 - t0)
        return self._out

    def replay(self, t: np.ndarray, x: np.ndarray, xdot: np.ndarray,
               temperature_c: Any = None) -> np.ndarray:
        F = replay(self.inner, t, x, xdot, temperature_c)
        return np.interp(t - self.tau_s, t, F, left=F[0])

    @classmethod
    def predict(cls, law: BaseLaw, theta: tuple[float, ...], fit: Mapping[str, float],
                sig: Signals) -> np.ndarray:
        F = law.force(theta, sig.x, sig.v)
        return np.interp(sig.t - fit['tau_s'], sig.t, F, left=F[0])


@register_effect
class SeriesCompliance(EffectDamper):
    """A spring k_s in series with the damper (rubber bushes, oil compressibility, air).

    ::

        x = x_d + delta,   F = k_s delta = F_b(x_d, xdot_d),   delta' = xdot - xdot_d

    The spring deflection delta [m] is integrated once per ``step`` with variable-step BDF2
    (backward Euler on the first step); the implicit equation for xdot_d is solved by
    safeguarded Newton.  The inner model must be stateless.  Fitting uses the compliance
    ``c_s = 1 / k_s`` [m/N] (0: no effect) and, being fast, an equation-error predictor that
    takes the spring deflection from the measured force: ``F_b(x - c_s F, xdot - c_s Fdot)``.
    """

    name = 'series_compliance'
    stateful = True
    equation = 'F = F_b(x - F/k_s, xdot - Fdot/k_s)'
    PARAMS = {
        'k_s': ParamSpec('N/m', 5.0e4, 1.0e9, 1.0e6, 'series stiffness', check='positive',
                         source='D: 0.5-2 MN/m, parameters.md §5 (bushes, oil, entrained air)'),
    }
    FIT = {
        'c_s': ParamSpec('m/N', 0.0, 2.0e-5, 0.0, 'series compliance 1/k_s',
                         source='calibrated to: k_s >= 50 kN/m'),
    }
    NULL = {'c_s': 0.0}
    SIZE = 'k_s'
    TOL_N = 1e-7
    """Newton tolerance on the force balance [N]."""

    def __init__(self, inner: Any, params: Mapping[str, Any]) -> None:
        super().__init__(inner, params)
        self.k_s = self.values['k_s']
        self._law = scalar_law(inner)
        self.reset()

    @classmethod
    def to_params(cls, fit: Mapping[str, float]) -> dict[str, float]:
        c = float(fit['c_s'])
        return {'k_s': 1.0 / c if c > 0.0 else math.inf}

    def reset(self) -> None:
        self.inner.reset()
        self._t: float | None = None
        self._dt_prev = 0.0
        self._d = 0.0          # spring deflection delta_n [m]
        self._d_prev = 0.0     # delta_(n-1) [m]
        self._v = 0.0          # damper rate xdot_d,n [m/s]
        self._F = 0.0

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        return self._F

    def _solve(self, x: float, B: float, c: float, v0: float, T: float | None) -> tuple[float, float]:
        """Solve F_b(x - delta, v) = k_s delta with delta = B - c v for v (Newton + bisection)."""
        k = self.k_s
        law = self._law
        lo, hi = -math.inf, math.inf
        v = v0
        d = B - c * v
        for _ in range(80):
            d = B - c * v
            F, s = law(x - d, v, T)
            h = F - k * d
            if abs(h) <= self.TOL_N:
                break
            if h > 0.0:
                hi = v
            else:
                lo = v
            v_new = v - h / (s + k * c)
            if not lo < v_new < hi:
                if math.isfinite(lo) and math.isfinite(hi):
                    v_new = 0.5 * (lo + hi)
                else:  # expand towards the unbounded side
                    v_new = v + (1.0 if h < 0.0 else -1.0) * max(abs(v_new - v), 1e-6)
            if abs(v_new - v) <= 1e-15 * max(1.0, abs(v)):
                v = v_new
                d = B - c * v
                break
            v = v_new
        return v, B - c * v

    def step(self, t: float, x: float, xdot: float, temperature_c: float | None = None) -> float:
        if self._t is None:
            # quasi-static start: the damper takes the whole rate, the spring carries F_b
            F, _ = self._law(x, xdot, temperature_c)
            self._d = self._d_prev = F / self.k_s
            self._v, self._F, self._t, self._dt_prev = xdot, F, t, 0.0
            return F
        dt = t - self._t
        if dt <= 0.0:
            return self._F
        if self._dt_prev > 0.0:       # BDF2, variable step (w = dt_n / dt_(n-1))
            w = dt / self._dt_prev
            a0 = (1.0 + w) ** 2 / (1.0 + 2.0 * w)
            a1 = w * w / (1.0 + 2.0 * w)
            c = dt * (1.0 + w) / (1.0 + 2.0 * w)
            B = a0 * self._d - a1 * self._d_prev + c * xdot
        else:                         # backward Euler on the first step
            c = dt
            B = self._d + dt * xdot
        v, d = self._solve(x, B, c, self._v, temperature_c)
        self._d_prev, self._d = self._d, d
        self._v, self._t, self._dt_prev = v, t, dt
        self._F = self.k_s * d
        return self._F

    def replay(self, t: np.ndarray, x: np.ndarray, xdot: np.ndarray,
               temperature_c: Any = None) -> np.ndarray:
        self.reset()
        T = _temperature_array(temperature_c, np.asarray(t).size)
        step = self.step
        tl, xl, vl = np.asarray(t).tolist(), np.asarray(x).tolist(), np.asarray(xdot).tolist()
        if T is None:
            out = [step(tl[i], xl[i], vl[i]) for i in range(len(tl))]
        else:
            Tl = T.tolist()
            out = [step(tl[i], xl[i], vl[i], Tl[i]) for i in range(len(tl))]
        return np.asarray(out)

    @classmethod
    def predict(cls, law: BaseLaw, theta: tuple[float, ...], fit: Mapping[str, float],
                sig: Signals) -> np.ndarray:
        c = fit['c_s']
        return law.force(theta, sig.x - c * sig.F_s, sig.v - c * sig.Fdot)


def effect_names() -> list[str]:
    """Registered effect names, in registration order."""
    return list(EFFECTS)
