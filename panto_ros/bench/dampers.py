"""The "true" damper inside the bench emulator: the project model or a pure-Python stand-in.

The emulator needs any object with ``force(x, xdot, temperature_c=None) -> float`` [N] (stroke
``x`` from mid-stroke [m], extension positive; ``xdot`` [m/s]; tension positive), the contract
of the models built by :func:`panto_ros.model.damper.make_damper`.  :func:`resolve_damper` picks:

* ``backend='model'``: ``panto_ros.model.damper.make_damper(name, load_params(file), case)``
  (imported lazily: the model package may need numpy, and it needs PyYAML to read its file);
* ``backend='builtin'``: a pure-Python model from :data:`BUILTIN_DAMPERS` (no numpy), so the
  bench tests also run on a minimal target (e.g. a qemu guest with python-can and cantools only);
* ``backend='auto'``: the model if it can be imported, else the builtin one, with a warning.

Builtin models (tension positive; ``dT = T - reference_temperature_c``):

``linear``
    ``F = c (1 + k_T dT) xdot``.
``bilinear``
    Slope ``c_low`` up to ``|xdot| = v_knee``, then ``c_high`` (blow-off), each multiplied by
    ``(1 + k_T dT)``; ``compression_ratio`` scales the compression side (``xdot < 0``).
"""
from __future__ import annotations

import importlib
import logging
import math
from typing import Any, Callable, Mapping, Protocol

from panto_ros.errors import BenchInitializationError, ParameterError

_log = logging.getLogger(__name__)


class DamperLike(Protocol):
    """What the emulator needs from a damper model."""

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        """Damper force [N], tension positive."""


def _number(params: Mapping[str, Any], key: str, default: float | None, lo: float | None = None,
            model: str = '') -> float:
    value = params.get(key, default)
    if value is None:
        raise ParameterError(f'damper.params.{key}', value, f'required by {model!r}')
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f'damper.params.{key}', value, 'expected a finite number')
    if lo is not None and value < lo:
        raise ParameterError(f'damper.params.{key}', value, f'must be >= {lo}')
    return float(value)


class LinearDamper:
    """``F = c (1 + k_T (T - T_ref)) xdot`` [N].

    Parameters
    ----------
    damping_n_s_m : float
        ``c`` [N s/m].
    temperature_coeff_per_k : float
        ``k_T`` [1/K] (negative: thinner oil when hot).
    reference_temperature_c : float
        ``T_ref`` [degC].
    """

    def __init__(self, damping_n_s_m: float, temperature_coeff_per_k: float = 0.0,
                 reference_temperature_c: float = 20.0) -> None:
        self.c = damping_n_s_m
        self.k_t = temperature_coeff_per_k
        self.t_ref = reference_temperature_c

    def _temp_factor(self, temperature_c: float | None) -> float:
        if temperature_c is None or self.k_t == 0.0:
            return 1.0
        return max(0.1, 1.0 + self.k_t * (temperature_c - self.t_ref))

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        """Force [N], tension positive."""
        return self.c * self._temp_factor(temperature_c) * xdot


class BilinearDamper(LinearDamper):
    """Two-slope (blow-off) damper with optional compression/extension asymmetry.

    Parameters
    ----------
    c_low_n_s_m, c_high_n_s_m : float
        Slopes below / above the knee [N s/m].
    v_knee_m_s : float
        Knee velocity [m/s].
    compression_ratio : float
        Force ratio compression / extension (1 = symmetric).
    temperature_coeff_per_k, reference_temperature_c : float
        As in :class:`LinearDamper`.
    """

    def __init__(self, c_low_n_s_m: float, c_high_n_s_m: float, v_knee_m_s: float,
                 compression_ratio: float = 1.0, temperature_coeff_per_k: float = 0.0,
                 reference_temperature_c: float = 20.0) -> None:
        super().__init__(c_low_n_s_m, temperature_coeff_per_k, reference_temperature_c)
        self.c_high = c_high_n_s_m
        self.v_knee = v_knee_m_s
        self.compression_ratio = compression_ratio

    def force(self, x: float, xdot: float, temperature_c: float | None = None) -> float:
        """Force [N], tension positive."""
        speed = abs(xdot)
        if speed <= self.v_knee:
            mag = self.c * speed
        else:
            mag = self.c * self.v_knee + self.c_high * (speed - self.v_knee)
        mag *= self._temp_factor(temperature_c)
        return mag if xdot >= 0.0 else -self.compression_ratio * mag


def _make_linear(params: Mapping[str, Any]) -> LinearDamper:
    _check_keys(params, {'damping_n_s_m', 'temperature_coeff_per_k', 'reference_temperature_c'},
                'linear')
    return LinearDamper(_number(params, 'damping_n_s_m', None, 0.0, 'linear'),
                        _number(params, 'temperature_coeff_per_k', 0.0),
                        _number(params, 'reference_temperature_c', 20.0))


def _make_bilinear(params: Mapping[str, Any]) -> BilinearDamper:
    _check_keys(params, {'c_low_n_s_m', 'c_high_n_s_m', 'v_knee_m_s', 'compression_ratio',
                         'temperature_coeff_per_k', 'reference_temperature_c'}, 'bilinear')
    return BilinearDamper(_number(params, 'c_low_n_s_m', None, 0.0, 'bilinear'),
                          _number(params, 'c_high_n_s_m', None, 0.0, 'bilinear'),
                          _number(params, 'v_knee_m_s', None, 1e-6, 'bilinear'),
                          _number(params, 'compression_ratio', 1.0, 0.0),
                          _number(params, 'temperature_coeff_per_k', 0.0),
                          _number(params, 'reference_temperature_c', 20.0))


def _check_keys(params: Mapping[str, Any], known: set[str], model: str) -> None:
    unknown = set(params) - known
    if unknown:
        key = sorted(unknown)[0]
        raise ParameterError(f'damper.params.{key}', params[key],
                             f'unknown for builtin {model!r}; known: {sorted(known)}')


#: Pure-Python damper models by name.
BUILTIN_DAMPERS: dict[str, Callable[[Mapping[str, Any]], DamperLike]] = {
    'linear': _make_linear,
    'bilinear': _make_bilinear,
}

#: Module of the project's damper models.
MODEL_MODULE = 'panto_ros.model.damper'


def make_builtin_damper(name: str, params: Mapping[str, Any]) -> DamperLike:
    """A pure-Python damper from :data:`BUILTIN_DAMPERS`.

    Raises
    ------
    ParameterError
        Unknown name or bad coefficient.
    """
    try:
        factory = BUILTIN_DAMPERS[name]
    except KeyError:
        raise ParameterError('damper.model', name,
                             f'no builtin damper; known: {sorted(BUILTIN_DAMPERS)}') from None
    return factory(params)


def make_model_damper(name: str, params_file: str = '', case: int = 0,
                      overrides: Mapping[str, Any] | None = None) -> DamperLike:
    """A damper of the project model: ``make_damper(name, load_params(...), case)``.

    Parameters
    ----------
    name : str
        Model name of ``panto_ros.model.damper.DAMPERS`` (or a model file path).
    params_file : str
        Pantograph parameter file; ``''``: the packaged ``config/pantograph.yaml``.
    case : int
        Damper case; 0: the file's ``damper.case``.
    overrides : mapping, optional
        Dotted parameter overrides, e.g. ``{'damper.cases.2.C0': 9000.0}``.

    Raises
    ------
    ImportError
        The model package (or PyYAML, which it needs to read the file) is not importable.
    ParameterError, ValueError
        From the model: bad parameters, unknown model or case.
    """
    model = importlib.import_module(MODEL_MODULE)
    mparams = importlib.import_module('panto_ros.model.params')
    importlib.import_module('yaml')
    pant = mparams.load_params(params_file or None, case=case or None,
                               overrides=dict(overrides or {}))
    return model.make_damper(name, pant, case or None)


def resolve_damper(backend: str, name: str, params: Mapping[str, Any], *,
                   params_file: str = '', case: int = 0,
                   overrides: Mapping[str, Any] | None = None) -> DamperLike:
    """Create the emulator's damper (see module docstring).

    Parameters
    ----------
    backend : {'auto', 'model', 'builtin'}
        Where to take the model from.
    name : str
        Model name.
    params : mapping
        Builtin model coefficients.
    params_file, case, overrides
        For the project model, see :func:`make_model_damper`.

    Returns
    -------
    DamperLike
        Checked to return a finite force at rest.

    Raises
    ------
    BenchInitializationError
        The project model is required (``backend='model'``) or needed (``'auto'`` with a name
        that has no builtin) but cannot be imported.
    ParameterError
        Unknown model or bad coefficients.
    """
    damper: DamperLike
    if backend == 'builtin':
        damper = make_builtin_damper(name, params)
    else:
        try:
            damper = make_model_damper(name, params_file, case, overrides)
        except ImportError as err:
            if backend == 'model' or name not in BUILTIN_DAMPERS:
                raise BenchInitializationError(
                    f'damper model {name!r} needs {MODEL_MODULE}, which cannot be imported '
                    f'({err}); builtin pure-Python models: {sorted(BUILTIN_DAMPERS)}') from err
            _log.warning('%s not importable (%s); using the builtin pure-Python %r damper',
                         MODEL_MODULE, err, name)
            damper = make_builtin_damper(name, params)
    check_damper(damper)
    return damper


def damper_force(damper: Any, t: float, x: float, xdot: float, temperature_c: float) -> float:
    """Evaluate a damper once per step: ``step()`` for stateful models, else ``force()``."""
    if getattr(damper, 'stateful', False):
        return float(damper.step(t, x, xdot, temperature_c=temperature_c))
    return float(damper.force(x, xdot, temperature_c=temperature_c))


def check_damper(damper: Any) -> None:
    """Raise ``TypeError`` unless ``damper.force(0, 0, temperature_c=20)`` is a finite number."""
    force = getattr(damper, 'force', None)
    if not callable(force):
        raise TypeError(f'{damper!r} has no force(x, xdot, temperature_c=None) method')
    value = float(force(0.0, 0.0, temperature_c=20.0))
    if not math.isfinite(value):
        raise TypeError(f'{damper!r}.force(0, 0) = {value!r} is not finite')
