"""Measured-like data with a hidden effect: ``panto synth --level damper|pantograph``.

Damper level (:func:`synth_damper`): a bench record of the damper of Eqs. 41-42 (or 24-40)
driven by an EN 13802-style programme -- sinusoids at several amplitudes and frequencies (peak
speeds 0.03-0.15 m/s, up to 10 Hz) and a lowering-like stroke (a slow extension deep into the
b-c-d shielding zone, a hold and a return in compression) -- with one hidden effect of chosen
kind and size, an optional baseline parameter mismatch, sensor noise and quantisation, and an
optional oil-temperature column (a warm-up from -20 to +40 degC).

The truth is computed **independently of** :mod:`panto_ros.model.damper_effects` (which the
diagnosis uses): the motion is analytic (x, xdot, xddot in closed form), the base force is the
scalar :meth:`~panto_ros.model.damper.DamperModel.force` of :mod:`panto_ros.model.damper`, each
effect is written out from its physical definition at the exact sample instants (a delay is the
base force of the motion at ``t - tau_s``; fluid inertia uses the analytic xddot), and the
series spring is integrated as the continuous ODE ``delta' = xdot - g^-1(x - delta, k_s delta)``
with :func:`scipy.integrate.solve_ivp` (LSODA, stiff-switching, tight tolerances) through the inverse of the
damper law -- not the sample-rate BDF2 of the model.

Noise model (:data:`NOISE`, scaled by ``noise``): Gaussian, white at the sample rate, then
quantised to the converter step.  The generator's truth is returned (and written next to the
CSV as ``<name>.truth.json``); the diagnosis never reads it.

Pantograph level: :func:`panto_ros.analysis.synth_pantograph.synth_pantograph` (imported
lazily; the CLI reports it missing if that module is absent).
"""
from __future__ import annotations

import argparse
import bisect
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from panto_ros.errors import ParameterError, ScenarioError

__all__ = ['synth_damper', 'SynthDamper', 'Motion', 'programme', 'NOISE', 'DEFAULT_SIZE',
           'EFFECTS', 'add_arguments', 'main']

EFFECTS = ('coulomb_friction', 'series_compliance', 'fluid_inertia', 'sensor_delay',
           'gas_spring', 'temperature_viscosity')
"""The damper effects the generator can hide (plus 'none')."""

DEFAULT_SIZE = {
    'coulomb_friction': 40.0,       # F_fric [N]
    'series_compliance': 1.0e6,     # k_s [N/m]
    'fluid_inertia': 15.0,          # m_f [kg]
    'sensor_delay': 0.005,          # tau_s [s]
    'gas_spring': 100.0,            # |F_gas0| [N] (the preload pushes the rod out: F_gas0 < 0)
    'temperature_viscosity': 0.018,  # b [1/K]
}
"""Size used when none is given, in the unit of the effect's SIZE parameter (D, parameters.md §5)."""

NOISE = {
    # sigma, quantisation step, source
    'force': (3.0, 0.5, 'D: load cell of +-16 kN on a 16-bit converter (0.5 N), 3 N RMS noise '
                        '("a few N to 1 % of peak")'),
    'x': (3e-6, 1e-6, 'D: LVDT/encoder stroke sensor, 1 um resolution, 3 um RMS'),
    'xdot': (1e-4, 1e-5, 'D: velocity transducer, 0.1 mm/s RMS'),
    'temperature': (0.1, 0.1, 'D: PT100 oil thermometer, 0.1 degC resolution'),
}
"""Default sensor noise per column: (sigma [unit], LSB [unit], source)."""

GAS_STIFFNESS_PER_PRELOAD = (10.0, 25.0)
"""k_gas / |F_gas0| [1/m] drawn in this range (D: n A_rod / V_gas for 5-20 cm^3 of gas)."""
COULOMB_V_EPS = (0.001, 0.004)
"""Truth tanh smoothing speed of the friction [m/s], drawn in this range (D)."""
WARM_UP = (-20.0, 40.0)
"""Oil temperature warm-up [degC]: start and asymptote, time constant a third of the record
(calibrated to: a cold-soaked bench damper warming up, the -40..+20 degC range of
parameters.md §5 shifted to a bench)."""


# ---------------------------------------------------------------------------------------------
# the excitation programme (analytic)

@dataclass(frozen=True)
class _Sine:
    t0: float
    duration: float
    amplitude: float   # [m]
    freq: float        # [Hz]

    def eval(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, xdot, xddot at block time tau in [0, duration]: A w(tau) sin(w tau), ramps of one period."""
        A, w = self.amplitude, 2.0 * math.pi * self.freq
        R = 1.0 / self.freq
        D = self.duration
        env = np.ones_like(tau)
        d_env = np.zeros_like(tau)
        dd_env = np.zeros_like(tau)
        for sel, u, sgn in ((tau < R, tau, 1.0), (tau > D - R, D - tau, -1.0)):
            k = math.pi / R
            env = np.where(sel, 0.5 * (1.0 - np.cos(k * u)), env)
            d_env = np.where(sel, sgn * 0.5 * k * np.sin(k * u), d_env)
            dd_env = np.where(sel, 0.5 * k * k * np.cos(k * u), dd_env)
        s, c = np.sin(w * tau), np.cos(w * tau)
        x = A * env * s
        v = A * (d_env * s + env * w * c)
        a = A * (dd_env * s + 2.0 * d_env * w * c - env * w * w * s)
        return x, v, a

    def scalar(self, tau: float) -> tuple[float, float]:
        """x, xdot at one block time (pure Python, for the ODE right-hand side)."""
        A, w = self.amplitude, 2.0 * math.pi * self.freq
        R = 1.0 / self.freq
        k = math.pi / R
        if tau < R:
            env, d_env = 0.5 * (1.0 - math.cos(k * tau)), 0.5 * k * math.sin(k * tau)
        elif tau > self.duration - R:
            u = self.duration - tau
            env, d_env = 0.5 * (1.0 - math.cos(k * u)), -0.5 * k * math.sin(k * u)
        else:
            env, d_env = 1.0, 0.0
        s, c = math.sin(w * tau), math.cos(w * tau)
        return A * env * s, A * (d_env * s + env * w * c)


@dataclass(frozen=True)
class _Stroke:
    """Lowering-like stroke: 0 -> x_end (cosine profile, T_ext), hold, x_end -> 0 (T_ret)."""

    t0: float
    x_end: float
    T_ext: float
    hold: float
    T_ret: float

    @property
    def duration(self) -> float:
        return self.T_ext + self.hold + self.T_ret

    def eval(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        X = self.x_end
        x = np.zeros_like(tau)
        v = np.zeros_like(tau)
        a = np.zeros_like(tau)
        for sel, u0, T, sgn in ((tau < self.T_ext, 0.0, self.T_ext, 1.0),
                                (tau >= self.T_ext + self.hold, self.T_ext + self.hold, self.T_ret, -1.0)):
            u = np.clip((tau - u0) / T, 0.0, 1.0)
            k = math.pi / T
            base = 0.5 * (1.0 - np.cos(math.pi * u))
            x = np.where(sel, X * (base if sgn > 0 else 1.0 - base), x)
            v = np.where(sel, sgn * X * 0.5 * k * np.sin(math.pi * u), v)
            a = np.where(sel, sgn * X * 0.5 * k * k * np.cos(math.pi * u), a)
        hold = (tau >= self.T_ext) & (tau < self.T_ext + self.hold)
        x = np.where(hold, X, x)
        return x, v, a

    def scalar(self, tau: float) -> tuple[float, float]:
        """x, xdot at one block time (pure Python, for the ODE right-hand side)."""
        X = self.x_end
        if tau < self.T_ext:
            u, T, sgn = tau / self.T_ext, self.T_ext, 1.0
        elif tau < self.T_ext + self.hold:
            return X, 0.0
        else:
            u, T, sgn = min((tau - self.T_ext - self.hold) / self.T_ret, 1.0), self.T_ret, -1.0
        base = 0.5 * (1.0 - math.cos(math.pi * u))
        x = X * base if sgn > 0 else X * (1.0 - base)
        return x, sgn * X * 0.5 * (math.pi / T) * math.sin(math.pi * u)


# (amplitude [m], frequency [Hz], share of the programme).  D: EN 13802-style steps of peak
# velocity (0.03-0.15 m/s) and frequency (0.5-10 Hz) chosen for this damper, not the standard's
# own table; the stroke is calibrated to: reaching the b-c-d zone slowly, like a lowering (Fig. 5a)
_SINES = ((0.010, 0.5, 0.20), (0.005, 2.0, 0.13), (0.015, 1.5, 0.15), (0.0025, 6.0, 0.12),
          (0.0015, 10.0, 0.12))
_STROKE_SHARE = 0.28


@dataclass
class Motion:
    """An excitation programme: analytic x(t) [m], xdot(t) [m/s], xddot(t) [m/s^2]."""

    blocks: list[Any]
    duration: float

    def __call__(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x = np.zeros_like(t)
        v = np.zeros_like(t)
        a = np.zeros_like(t)
        for b in self.blocks:
            sel = (t >= b.t0) & (t < b.t0 + b.duration)
            if sel.any():
                xb, vb, ab = b.eval(t[sel] - b.t0)
                x[sel], v[sel], a[sel] = xb, vb, ab
        return x, v, a

    def scalar(self, t: float) -> tuple[float, float]:
        """x [m], xdot [m/s] at one time (pure Python; rest at x = 0 between blocks)."""
        starts = self._starts
        i = bisect.bisect_right(starts, t) - 1
        if i >= 0:
            b = self.blocks[i]
            if t < b.t0 + b.duration:
                return b.scalar(t - b.t0)
        return 0.0, 0.0

    @property
    def _starts(self) -> list[float]:
        cached = self.__dict__.get('_starts_cache')
        if cached is None:
            cached = [b.t0 for b in self.blocks]
            self.__dict__['_starts_cache'] = cached
        return cached

    def describe(self) -> list[dict[str, Any]]:
        """The blocks, JSON-friendly."""
        out = []
        for b in self.blocks:
            if isinstance(b, _Sine):
                out.append({'type': 'sine', 't0': b.t0, 'duration': b.duration,
                            'amplitude_m': b.amplitude, 'freq_hz': b.freq,
                            'peak_speed_m_s': 2 * math.pi * b.freq * b.amplitude})
            else:
                out.append({'type': 'stroke', 't0': b.t0, 'duration': b.duration,
                            'x_end_m': b.x_end, 'extension_s': b.T_ext, 'hold_s': b.hold,
                            'return_s': b.T_ret})
        return out


def programme(duration: float, rng: np.random.Generator, z0: float = 0.04) -> Motion:
    """The excitation programme over ``duration`` [s] (repeated with new amplitudes every ~16 s).

    Each repetition holds the five sinusoids of ``_SINES`` (whole cycles, at least two, with
    one-period raised-cosine ramps; amplitudes randomised by +-20 %) and one lowering-like
    stroke that extends to ``z0 + 15..19 mm`` (inside b-c-d) in 1.2-1.6 s, holds 0.3 s and
    returns in 1.0-1.3 s; what is left of the repetition is rest at mid-stroke.  Records
    shorter than about 10 s are cut short of the full programme.
    """
    if not duration > 0.0:
        raise ParameterError('duration', duration, 'must be > 0 s')
    reps = max(1, int(round(duration / 16.0)))
    span = duration / reps
    share_sum = sum(sh for _, _, sh in _SINES)
    blocks: list[Any] = []
    t = 0.0
    for _ in range(reps):
        t_rep = t
        stroke = _Stroke(0.0, z0 + rng.uniform(0.015, 0.019), rng.uniform(1.2, 1.6), 0.3,
                         rng.uniform(1.0, 1.3))
        avail = max(span - stroke.duration, 0.0)
        for i, (A, f, share) in enumerate(_SINES):
            if i == 2:
                blocks.append(_Stroke(t, stroke.x_end, stroke.T_ext, stroke.hold, stroke.T_ret))
                t += stroke.duration
            n = max(2, int(share / share_sum * avail * f))
            blocks.append(_Sine(t, n / f, A * rng.uniform(0.8, 1.2), f))
            t += n / f
        t = max(t, t_rep + span)   # rest at x = 0 until the next repetition
    return Motion(blocks, duration)


# ---------------------------------------------------------------------------------------------
# the truth

def _inverse_law(model: Any) -> Callable[[float, float], float]:
    """xdot_d = g^-1(x_d, F) of a base damper law (linear, simplified with the tanh law, full)."""
    from panto_ros.model.damper import FullDamper, LinearDamper, SimplifiedDamper
    if isinstance(model, LinearDamper):
        C = model.C_lin
        return lambda x, F: F / C
    if isinstance(model, SimplifiedDamper) and model.law not in ('tanh', 'tanh_c0'):
        raise ScenarioError(f'series_compliance synthesis needs an invertible compression law '
                            f'(tanh, tanh_c0), not {model.law!r}')
    if not isinstance(model, (SimplifiedDamper, FullDamper)):
        raise ScenarioError(f'no inverse law for {type(model).__name__}')
    full = isinstance(model, FullDamper)

    def inv(x: float, F: float) -> float:
        if F >= 0.0:
            return model.extension_speed(x, F)
        if full:
            return -(-F / model.k13) ** 1.5
        r = -F / model.F_const
        if r < _R_C:
            return -model.v_sat * math.atanh(r)
        # beyond 1 - 1e-6 of the relief level tanh is flat to rounding: continue atanh linearly
        # (C1), so that the ODE stays solvable; the force error is below 1e-6 F_const
        return -model.v_sat * (_ATANH_RC + (r - _R_C) / (1.0 - _R_C * _R_C))
    return inv


_R_C = 1.0 - 1e-6
_ATANH_RC = math.atanh(_R_C)


def _series_truth(model: Any, motion: Motion, t: np.ndarray, k_s: float) -> np.ndarray:
    """Force [N] of the base law behind a series spring k_s [N/m], integrated as a continuous ODE."""
    from scipy.integrate import solve_ivp
    inv = _inverse_law(model)

    scalar = motion.scalar

    def rhs(tt: float, y: np.ndarray) -> list[float]:
        x, v = scalar(tt)
        d = float(y[0])
        return [v - inv(x - d, k_s * d)]

    x0, v0, _ = motion(t[0])
    d0 = model.force(float(x0[0]), float(v0[0])) / k_s
    sol = solve_ivp(rhs, (float(t[0]), float(t[-1])), [d0], method='LSODA', t_eval=t,
                    rtol=1e-7, atol=1e-11)
    if not sol.success:  # pragma: no cover - LSODA does not normally fail here
        raise ScenarioError(f'series_compliance truth: {sol.message}')
    return k_s * sol.y[0]


def _base_forces(model: Any, x: np.ndarray, v: np.ndarray, C0_scale: np.ndarray | None = None) -> np.ndarray:
    """The scalar law of panto_ros.model.damper, sample by sample (C0 optionally scaled)."""
    if C0_scale is None:
        return np.array([model.force(a, b) for a, b in zip(x.tolist(), v.tolist())])
    from panto_ros.model.damper import FullDamper, LinearDamper
    out = np.empty_like(x)
    if isinstance(model, LinearDamper):
        C = model.C_lin
        for i, (a, b, s) in enumerate(zip(x.tolist(), v.tolist(), C0_scale.tolist())):
            model.C_lin = C * s
            out[i] = model.force(a, b)
        model.C_lin = C
        return out
    C0, K_ab, v_sat = model.C0, getattr(model, 'K_ab', None), getattr(model, 'v_sat', None)
    for i, (a, b, s) in enumerate(zip(x.tolist(), v.tolist(), C0_scale.tolist())):
        model.C0 = C0 * s
        if isinstance(model, FullDamper):
            model.K_ab = K_ab * s
        else:                        # the viscous compression slope scales as C0 (BaseLaw)
            model.v_sat = v_sat / s
        out[i] = model.force(a, b)
    model.C0 = C0
    if isinstance(model, FullDamper):
        model.K_ab = K_ab
    else:
        model.v_sat = v_sat
    return out


@dataclass
class SynthDamper:
    """A generated damper record and its truth.

    Attributes
    ----------
    t, x, force : ndarray
        Time [s], measured stroke [m], measured force [N].
    xdot, temperature : ndarray or None
        Measured stroke rate [m/s], oil temperature [degC] (when requested).
    truth : dict
        Effect, its parameters, the true baseline parameters, noise, programme.
    force_true : ndarray
        The noise-free force [N].
    """

    t: np.ndarray
    x: np.ndarray
    force: np.ndarray
    xdot: np.ndarray | None
    temperature: np.ndarray | None
    truth: dict[str, Any]
    force_true: np.ndarray = field(repr=False)

    def write(self, path: str | os.PathLike[str]) -> str:
        """Write the CSV (and ``<path>.truth.json``); returns the CSV path."""
        from panto_ros.analysis.recording import write_damper_csv
        path = os.fspath(path)
        if not path.endswith('.csv'):
            os.makedirs(path, exist_ok=True)
            path = os.path.join(path, 'damper.csv')
        else:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        write_damper_csv(path, self.t, self.x, self.force, self.xdot, self.temperature,
                         comment='panto synth --level damper (t [s], x [m], force [N] tension '
                                 'positive, xdot [m/s], temperature [degC])')
        with open(path[:-4] + '.truth.json', 'w', encoding='utf-8') as fh:
            json.dump(self.truth, fh, indent=2)
        return path


def _quantise(y: np.ndarray, sigma: float, lsb: float, rng: np.random.Generator) -> np.ndarray:
    if sigma > 0.0:
        y = y + sigma * rng.standard_normal(y.size)
    if lsb > 0.0:
        y = np.round(y / lsb) * lsb
    return y


def _mismatched(params: Any, case: int, mismatch: float | Mapping[str, float] | None,
                rng: np.random.Generator, base: str = 'simplified') -> tuple[Any, dict[str, float]]:
    """Parameters with the true (mismatched) C0, F_const, bcd_level of the case (C_lin: linear)."""
    c = params.damper.cases[case]
    if base == 'linear':
        nominal = {'C_lin': params.damper.C_lin}
    else:
        nominal = {'C0': c.C0, 'F_const': c.F_const, 'bcd_level': c.bcd_level}
    if mismatch is None or mismatch == 0:
        return params, dict(nominal)
    if isinstance(mismatch, Mapping):
        true = dict(nominal)
        for k, v in mismatch.items():
            if k not in nominal:
                raise ParameterError(f'mismatch.{k}', v, f'valid keys: {", ".join(nominal)}')
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0 and math.isfinite(v)):
                raise ParameterError(f'mismatch.{k}', v, 'must be a true value > 0')
            true[k] = float(v)
    else:
        frac = float(mismatch)
        if not (0.0 <= frac < 0.5):
            raise ParameterError('mismatch', mismatch, 'relative mismatch must be in [0, 0.5)')
        true = {k: v * (1.0 + frac * rng.uniform(-1.0, 1.0)) for k, v in nominal.items()}
    if base == 'linear':
        return params.replace(**{'damper.C_lin': true['C_lin']}), true
    return params.replace(**{f'damper.cases.{case}.{k}': v for k, v in true.items()}), true


def synth_damper(effect: str = 'none', size: float | Mapping[str, float] | None = None,
                 seed: int = 0, *, duration: float = 20.0, rate: float = 1000.0,
                 noise: float = 1.0, mismatch: float | Mapping[str, float] | None = None,
                 temperature: bool | None = None, with_xdot: bool = False,
                 base: str = 'simplified', case: int | None = None,
                 params: Any = None) -> SynthDamper:
    """Generate a damper bench record with a hidden effect.

    Parameters
    ----------
    effect : str
        'none' or one of :data:`EFFECTS`.
    size : float or mapping, optional
        The effect's size in its SIZE unit (default :data:`DEFAULT_SIZE`): F_fric [N],
        k_s [N/m], m_f [kg], tau_s [s], |F_gas0| [N] (preload pushing out; k_gas is drawn as
        10-25 /m times it), b [1/K].  A mapping gives the effect parameters explicitly.
    seed : int
        Seed of the programme, the drawn auxiliary parameters, the mismatch and the noise.
    duration, rate : float
        Record length [s] and sample rate [Hz].
    noise : float
        Multiplier of :data:`NOISE` (0: quantisation only).
    mismatch : float or mapping, optional
        Baseline mismatch: a fraction f (C0, F_const and bcd_level -- C_lin for the linear
        base -- each off by up to +-f, uniformly drawn) or the true values
        ``{'C0': ..., 'F_const': ..., 'bcd_level': ...}``.
    temperature : bool, optional
        Write the temperature column (default: only for temperature_viscosity).
    with_xdot : bool
        Write a measured xdot column (else the diagnosis differentiates x).
    base, case : str, int
        Base damper model and case (default: the parameter file's).
    params : PantographParams, optional

    Returns
    -------
    SynthDamper

    Raises
    ------
    ScenarioError, ParameterError
        Unknown effect, base or case; invalid size, duration, rate, noise or mismatch.
    """
    from panto_ros.model.damper import make_damper, stage_bounds
    from panto_ros.model.params import load_params
    if effect != 'none' and effect not in EFFECTS:
        raise ScenarioError(f'unknown damper effect {effect!r}; valid: none, {", ".join(EFFECTS)}')
    for key, val in (('duration', duration), ('rate', rate)):
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not (val > 0 and math.isfinite(val)):
            raise ParameterError(key, val, 'must be a finite number > 0')
    if isinstance(noise, bool) or not isinstance(noise, (int, float)) \
            or not (noise >= 0 and math.isfinite(noise)):
        raise ParameterError('noise', noise, 'must be a finite multiplier >= 0')
    params = params or load_params()
    case = params.damper.case if case is None else int(case)
    if case not in params.damper.cases:
        raise ScenarioError(f'unknown damper case {case}; valid: {sorted(params.damper.cases)}')
    rng = np.random.default_rng(seed)
    true_params, true_base = _mismatched(params, case, mismatch, rng, base)
    model = make_damper(base, true_params, case=case)
    z0 = stage_bounds(params.damper)[0]
    motion = programme(float(duration), rng, z0=z0)
    n = int(round(duration * rate))
    t = np.arange(n) / rate
    x, v, a = motion(t)

    eff: dict[str, float] = {}
    if effect != 'none':
        if isinstance(size, Mapping):
            eff = {k: float(val) for k, val in size.items()}
        else:
            s = DEFAULT_SIZE[effect] if size is None else float(size)
            if not (math.isfinite(s) and s > 0.0):
                raise ParameterError('size', size, f'{effect} size must be a finite number > 0')
            eff = {
                'coulomb_friction': lambda: {'F_fric': s, 'v_eps': rng.uniform(*COULOMB_V_EPS)},
                'series_compliance': lambda: {'k_s': s},
                'fluid_inertia': lambda: {'m_f': s},
                'sensor_delay': lambda: {'tau_s': s},
                'gas_spring': lambda: {'F_gas0': -s, 'k_gas': s * rng.uniform(*GAS_STIFFNESS_PER_PRELOAD)},
                'temperature_viscosity': lambda: {'b': s, 'T_ref': 20.0},
            }[effect]()
    want_T = (effect == 'temperature_viscosity') if temperature is None else bool(temperature)
    if effect == 'temperature_viscosity' and not want_T:
        raise ScenarioError('temperature_viscosity needs the temperature column')
    T_true = None
    if want_T:
        T_true = WARM_UP[1] + (WARM_UP[0] - WARM_UP[1]) * np.exp(-t / (duration / 3.0))

    if effect == 'none':
        F = _base_forces(model, x, v)
    elif effect == 'coulomb_friction':
        F = _base_forces(model, x, v) + eff['F_fric'] * np.tanh(v / eff['v_eps'])
    elif effect == 'fluid_inertia':
        F = _base_forces(model, x, v) + eff['m_f'] * a
    elif effect == 'gas_spring':
        F = _base_forces(model, x, v) + eff['F_gas0'] + eff['k_gas'] * x
    elif effect == 'sensor_delay':
        xd, vd, _ = motion(np.maximum(t - eff['tau_s'], 0.0))
        F = _base_forces(model, xd, vd)
    elif effect == 'temperature_viscosity':
        assert T_true is not None
        F = _base_forces(model, x, v, np.exp(-eff['b'] * (T_true - eff.get('T_ref', 20.0))))
    else:  # series_compliance
        F = _series_truth(model, motion, t, eff['k_s'])

    sig = {k: (NOISE[k][0] * noise, NOISE[k][1]) for k in NOISE}
    force_m = _quantise(F, *sig['force'], rng)
    x_m = _quantise(x, *sig['x'], rng)
    xdot_m = _quantise(v, *sig['xdot'], rng) if with_xdot else None
    T_m = _quantise(T_true, *sig['temperature'], rng) if T_true is not None else None
    truth = {
        'level': 'damper', 'effect': effect, 'params': eff, 'seed': int(seed),
        'base': base, 'case': case, 'baseline_true': true_base,
        'baseline_nominal': _mismatched(params, case, None, rng, base)[1],
        'noise': {k: {'sigma': sig[k][0], 'lsb': sig[k][1], 'source': NOISE[k][2]} for k in NOISE},
        'duration_s': float(duration), 'rate_hz': float(rate),
        'programme': motion.describe(),
        'peak_force_N': float(np.max(np.abs(F))),
        'note': 'generator truth: for checking a diagnosis, never read by it',
    }
    return SynthDamper(t, x_m, force_m, xdot_m, T_m, truth, F)


# ---------------------------------------------------------------------------------------------
# CLI

def _parse_mismatch(text: str | None) -> float | dict[str, float] | None:
    if text is None:
        return None
    if '=' not in text:
        try:
            return float(text)
        except ValueError:
            raise ParameterError('--mismatch', text, 'expected a fraction (0.1) or key=value,...') from None
    out: dict[str, float] = {}
    for item in text.split(','):
        k, _, val = item.partition('=')
        try:
            out[k.strip()] = float(val)
        except ValueError:
            raise ParameterError(f'--mismatch {k.strip()}', val, 'expected a number') from None
    return out


def _default_sizes() -> str:
    """The default sizes of both levels, for --help (from :data:`DEFAULT_SIZE` of each)."""
    sizes = dict(DEFAULT_SIZE)
    try:
        from panto_ros.analysis.synth_pantograph import DEFAULT_SIZE as PANTOGRAPH_SIZE
        sizes.update(PANTOGRAPH_SIZE)
    except ImportError:
        pass
    return ', '.join(f'{k} {v:g}' for k, v in sizes.items())


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto synth``."""
    p.add_argument('--level', choices=('damper', 'pantograph'), default='damper',
                   help='damper bench record (CSV) or pantograph runs (CSV per run + runs.yaml)')
    p.add_argument('--effect', default='none',
                   help='hidden effect: none | ' + ' | '.join(EFFECTS) +
                        ' (pantograph: none | actuator_lag | aero_uplift | hinge_friction)')
    p.add_argument('--size', type=float, default=None,
                   help='effect size in its SI unit (damper: F_fric N, k_s N/m, m_f kg, tau_s s, '
                        '|F_gas0| N, b 1/K; pantograph: tau s, aero_c2 N/(km/h)^2, hinge_friction '
                        'N m); default a typical value: ' + _default_sizes())
    p.add_argument('--seed', type=int, default=0, help='random seed (programme, noise, mismatch)')
    p.add_argument('--out', required=True,
                   help='damper: CSV path (or folder for damper.csv); pantograph: folder')
    p.add_argument('--noise', type=float, default=1.0,
                   help='multiplier of the default sensor noise (0: quantisation only)')
    p.add_argument('--mismatch', default=None,
                   help='baseline mismatch: a fraction (damper: C0, F_const, bcd_level off by up '
                        'to it) or true values key=value,... (e.g. C0=9800 or F_u=73)')
    p.add_argument('--duration', type=float, default=20.0, help='damper record length [s]')
    p.add_argument('--rate', type=float, default=1000.0, help='sample rate [Hz]')
    p.add_argument('--temperature', action='store_true',
                   help='damper: write the oil-temperature column (always for temperature_viscosity)')
    p.add_argument('--xdot', action='store_true', help='damper: write a measured xdot column')
    p.add_argument('--base', default='simplified', help='damper: base model (simplified | full | linear)')
    p.add_argument('--case', type=int, default=None, help='damper case 1|2|3 (default: parameter file)')
    p.add_argument('--runs', default='standard', help='pantograph: run set (standard | three | short)')
    from panto_ros.outdir import add_overwrite_argument
    add_overwrite_argument(p)


def main(args: argparse.Namespace) -> int:
    """``panto synth``: write the data, print where and what is hidden (not its size)."""
    from panto_ros.outdir import check_out_dir, check_out_file, prepare_out_dir
    mismatch = _parse_mismatch(args.mismatch)
    as_file = args.level == 'damper' and str(args.out).endswith('.csv')
    if as_file:
        check_out_file(args.out, overwrite=args.overwrite)
    else:
        check_out_dir(args.out, overwrite=args.overwrite)
    if args.level == 'pantograph':
        try:
            from panto_ros.analysis.synth_pantograph import effect_values, synth_pantograph
        except ImportError as err:
            raise ScenarioError(f'pantograph level not available ({err})') from None
        if mismatch is not None and not isinstance(mismatch, Mapping):
            raise ParameterError('--mismatch', args.mismatch,
                                 'pantograph level takes true values, e.g. F_u=73')
        effect_values(args.effect, args.size)       # a bad effect or size: refused before the folder
        prepare_out_dir(args.out, overwrite=args.overwrite)
        paths = synth_pantograph(args.effect, args.size, args.seed, args.out, noise=args.noise,
                                 mismatch=mismatch, runs=args.runs)
        print(f'wrote {len(paths)} run(s) and runs.yaml to {args.out}')
        return 0
    res = synth_damper(args.effect, args.size, args.seed, duration=args.duration, rate=args.rate,
                       noise=args.noise, mismatch=mismatch,
                       temperature=True if args.temperature else None, with_xdot=args.xdot,
                       base=args.base, case=args.case)
    if not as_file:
        prepare_out_dir(args.out, overwrite=args.overwrite)
    path = res.write(args.out)
    print(f'wrote {path} ({res.t.size} samples, {args.duration:g} s at {args.rate:g} Hz); '
          f'truth in {path[:-4]}.truth.json')
    return 0
