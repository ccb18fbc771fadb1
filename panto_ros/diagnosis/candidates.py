"""Step 4: candidate effects as composable terms of one damper predictor, and their fits.

A model is a baseline form (:mod:`.forms`) plus any set of effects of
:data:`panto_ros.model.damper_effects.EFFECTS`, composed in the order of the model file
(:data:`ORDER`): ``temperature_viscosity`` scales the viscous laws; ``coulomb_friction`` and
``gas_spring`` add to the base force; ``series_compliance`` puts that stateless part behind a
spring: on the simplified law by *output error* (:mod:`.series`: the damper's own stroke x_d
simulated through the law from x - x_d = c_s F, BDF2, the relief valve's force step at zero
rate as a set-valued law on which the damper stalls), else by equation error (the law at
``x - c_s F``, ``xdot - c_s Fdot`` with the smoothed measured force); ``fluid_inertia`` adds
``m_f xddot``; ``sensor_delay`` evaluates the whole
chain at ``t - tau_s`` (the measured force at t is the damper's force of t - tau_s, so the
compliance term keeps the measured force at t).

Fits (:func:`fit`) are bounded least squares over the baseline parameters and every effect
parameter jointly, on decimated training samples, from *global starts*: the sensor delay on a
grid over 0-20 ms, the compliance over decades (1e-8 to 1e-5 m/N), the transition velocity of
a compression form over 1-150 mm/s, and linear sizes by regression of the current residual on
the effect's signature.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Sequence

import numpy as np

from panto_ros.analysis.fitting import Fit, fit_least_squares
from panto_ros.diagnosis import forms

ORDER = ('temperature_viscosity', 'coulomb_friction', 'velocity_squared_probe',
         'velocity_squared_split_probe', 'gas_spring',
         'series_compliance', 'fluid_inertia', 'dead_band_probe', 'sensor_delay')
"""Effects in model-file order (inner first); ``velocity_squared_probe`` and
``dead_band_probe`` are no effects of the model file but *probes* (:data:`PROBES`), and
``velocity_squared_split_probe`` (one coefficient per direction, ``c_v2e`` for xdot >= 0,
``c_v2c`` below) only checks that a probe is one force in both directions
(:func:`panto_ros.diagnosis.damper.probe_verdict`)."""

PROBES = ('velocity_squared_probe', 'dead_band_probe')
"""Terms that are never a cause, with which the verdict re-tests the named effects when
structure remains (:func:`panto_ros.diagnosis.damper.probe_retest`): a generic
``c_v2 xdot |xdot|`` force (turbulent flow through a leak or orifice outside the valve laws; a
friction can stand in for its mean), and a dead band ``gap`` [m] in the rod joint (backlash:
the play operator :func:`panto_ros.diagnosis.series.play` in front of the whole chain; lost
motion at every reversal, which a series spring's stall, a sensor delay or a friction imitate
in part)."""

EFFECT_PARAMS = {
    'coulomb_friction': ('F_fric', 'v_eps'),
    'gas_spring': ('F_gas0', 'k_gas'),
    'fluid_inertia': ('m_f',),
    'sensor_delay': ('tau_s',),
    'series_compliance': ('c_s',),
    'temperature_viscosity': ('b',),
    'velocity_squared_probe': ('c_v2',),
    'velocity_squared_split_probe': ('c_v2e', 'c_v2c'),
    'dead_band_probe': ('gap',),
}
SIZE_PARAM = {'coulomb_friction': 'F_fric', 'gas_spring': 'F_gas0', 'fluid_inertia': 'm_f',
              'sensor_delay': 'tau_s', 'series_compliance': 'c_s', 'temperature_viscosity': 'b'}
V_EPS_GRID = (5e-4, 1e-3, 2e-3, 5e-3)
"""Global starts of the friction smoothing speed v_eps [m/s]."""
TAU_GRID = tuple(i * 1e-3 for i in range(0, 21))
"""Global starts of the sensor delay [s]: 0-20 ms in 1 ms steps."""
C_S_GRID = (1e-8, 3e-8, 1e-7, 3e-7, 1e-6, 3e-6, 1e-5)
"""Global starts of the series compliance [m/N] (k_s from 100 MN/m down to 100 kN/m)."""
N_E_GRID = (0.85, 0.93, 1.07, 1.15)
"""Global starts of the extension exponent off 1 (chosen to span 0.85-1.15, the exponents the
independent benchmark generator draws; the fit is bounded by forms.N_E_BOUNDS, not by this
grid; the fit of the exponent form also starts at 1 and keeps the better,
:func:`panto_ros.diagnosis.damper.diagnose_damper`): the objective has more than one minimum
(measured: from the grid alone, dev seed 2026 #52 and #116 ended in others, where friction
then lost to a gas preload; from 1 alone, seed 603 of the velocity-squared test's setting
stayed at 1 -- then while the form still handed over at z0 at once, since
:meth:`panto_ros.diagnosis.forms.Law.hand_over` is the project's, continuous at 1)."""
GAP_GRID = (0.0, 5e-5, 1e-4, 2e-4, 4e-4, 8e-4, 1.6e-3)
"""Global starts of the dead band probe's total gap [m], doubling from 0.05 to 1.6 mm (chosen
to bracket a worn rod-eye bush's play of tenths of a millimetre and the benchmark
generator's 0.2-0.8 mm; an engineering choice, not a measured value; the fit is bounded by
:func:`bounds`)."""


@dataclass
class Model:
    """A baseline form and a set of effects with all parameter values."""

    family: str = 'nominal'
    n_free: bool = False
    effects: tuple[str, ...] = ()
    values: dict[str, float] = field(default_factory=dict)
    cover: bool = False

    def with_(self, *, family: str | None = None, n_free: bool | None = None,
              cover: bool | None = None, effect: str | None = None) -> 'Model':
        eff = self.effects + ((effect,) if effect and effect not in self.effects else ())
        eff = tuple(e for e in ORDER if e in eff)
        return Model(self.family if family is None else family,
                     self.n_free if n_free is None else n_free, eff, dict(self.values),
                     self.cover if cover is None else cover)

    def copy(self, **values: float) -> 'Model':
        return Model(self.family, self.n_free, self.effects, {**self.values, **values}, self.cover)

    @property
    def label(self) -> str:
        parts = []
        if self.family != 'nominal':
            parts.append(f'form:{self.family}')
        if self.n_free:
            parts.append('form:exponent')
        if self.cover:
            parts.append('form:covering')
        return '+'.join(parts + list(self.effects)) or 'baseline'


class Data:
    """What a damper predictor needs: the signals, the law, and the sample subsets."""

    def __init__(self, sig: Any, law: forms.Law, T_ref: float = 20.0) -> None:
        self.sig, self.law, self.T_ref = sig, law, T_ref
        self.t = sig.t
        self._xs: np.ndarray | None = None
        self._tables: Any = None
        self._noise_xs: tuple[np.ndarray, np.ndarray] | None = None
        self._played: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.sim_cache: Any = None
        """The :class:`panto_ros.diagnosis.series.SimCache` of the output-error predictor
        (made on first use; set False for no cache)."""

    @cached_property
    def dt(self) -> float:
        """Sample interval [s] (the median step of t)."""
        return float(np.median(np.diff(self.t)))

    def smooth(self, y: np.ndarray) -> np.ndarray:
        """``y`` through the Savitzky-Golay smoothing of the force (:mod:`.signals`)."""
        from scipy.signal import savgol_filter

        from panto_ros.diagnosis.signals import SG_ORDER, SG_WINDOW_S, odd_window
        return savgol_filter(y, odd_window(1.0 / self.dt, SG_WINDOW_S), SG_ORDER)

    @property
    def xs(self) -> np.ndarray:
        """The smoothed stroke [m] that drives the output-error series spring (read-only: the
        simulation cache keys on its identity)."""
        if self._xs is None:
            xs = self.smooth(self.sig.x)
            xs.setflags(write=False)
            self._xs = xs
        return self._xs

    def noise_xs(self, nx: np.ndarray) -> np.ndarray:
        """The smoothed stroke plus a stroke-noise copy ``nx`` through the same smoothing: the
        stroke of the noise-floor simulation (cached per array ``nx``, which the cache holds,
        so one noise copy always gives the same array; read-only)."""
        if self._noise_xs is None or self._noise_xs[0] is not nx:
            xs = self.xs + self.smooth(nx)
            xs.setflags(write=False)
            self._noise_xs = (nx, xs)
        return self._noise_xs[1]

    def played(self, gap: float) -> tuple[np.ndarray, np.ndarray]:
        """(rod stroke [m], engaged) behind a dead band ``gap`` [m] of the smoothed stroke
        (:func:`panto_ros.diagnosis.series.play`; the last few gaps cached).  The smoothed
        stroke, not the measured one: stroke noise at the gap's edges would flip the
        engagement sample by sample."""
        from panto_ros.diagnosis import series
        key = float(gap)
        out = self._played.get(key)
        if out is None:
            if len(self._played) >= 8:
                self._played.clear()
            out = self._played[key] = series.play(self.xs, key)
        return out

    @property
    def tables(self) -> Any:
        if self._tables is None:
            from panto_ros.diagnosis import series
            self._tables = series.Tables(self.law, self.sig.x)
        return self._tables

    def inputs(self, idx: np.ndarray | None, tau: float,
               gap: float = 0.0) -> tuple[np.ndarray, ...]:
        """(x, xdot, xddot, smoothed F, Fdot, T) at the samples ``idx`` for a chain evaluated
        at ``t - tau`` [s], behind a dead band ``gap`` [m] (the rod stroke of :meth:`played`,
        its rate and acceleration the measured ones where engaged, 0 in the gap)."""
        s = self.sig
        if idx is None:
            idx = slice(None)
        X, V, A = s.x, s.v, s.a
        if gap > 0.0:
            X, eng = self.played(gap)
            V, A = np.where(eng, V, 0.0), np.where(eng, A, 0.0)
        if tau > 0.0:
            tt = s.t[idx] - tau
            x = np.interp(tt, s.t, X, left=X[0])
            v = np.interp(tt, s.t, V, left=V[0])
            a = np.interp(tt, s.t, A, left=A[0])
            T = None if s.T is None else np.interp(tt, s.t, s.T, left=s.T[0])
        else:
            x, v, a = X[idx], V[idx], A[idx]
            T = None if s.T is None else s.T[idx]
        return x, v, a, s.F_s[idx], s.Fdot[idx], T


def predict(m: Model, D: Data, idx: np.ndarray | None = None,
            noise: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """Predicted measured force [N] at the samples ``idx`` (all: None); ``noise`` (keys x, v,
    F_s, Fdot, full length) perturbs the inputs (the noise-floor estimate)."""
    p = m.values
    eff = m.effects
    if 'series_compliance' in eff and output_error(m, D):
        return _predict_output_error(m, D, idx, noise)
    tau = p['tau_s'] if 'sensor_delay' in eff else 0.0
    gap = p['gap'] if 'dead_band_probe' in eff else 0.0
    x, v, a, Fs, Fd, T = D.inputs(idx, tau, gap)
    if noise is not None:
        sl = slice(None) if idx is None else idx
        nx, nv = noise['x'][sl], noise['v'][sl]
        if tau > 0.0:
            # the input noise is read at t - tau_s like the inputs it is part of: linear
            # interpolation between samples averages it (to (1 - f)^2 + f^2 of its variance
            # at a fraction f of a sample), and the floor must see that, else a sub-sample
            # "delay" behind a sharp knee passes as an effect (blind seed 2031 #32: 0.28 ms)
            tt = D.t[sl] - tau
            nx = np.interp(tt, D.t, noise['x'], left=noise['x'][0])
            nv = np.interp(tt, D.t, noise['v'], left=noise['v'][0])
        x = x + nx
        v = v + nv
        Fs = Fs + noise['F_s'][sl]
        Fd = Fd + noise['Fdot'][sl]
    if 'series_compliance' in eff:
        c = p['c_s']
        x = x - c * Fs
        v = v - c * Fd
    visc: Any = 1.0
    if 'temperature_viscosity' in eff and T is not None:
        visc = np.exp(-p['b'] * (T - D.T_ref))
    vals = {**p, 'n_e': p.get('n_e', 1.0) if m.n_free else 1.0,
            'w_cov': p.get('w_cov', 0.0) if m.cover else 0.0}
    F = D.law.force(m.family, vals, x, v, visc)
    if 'coulomb_friction' in eff:
        F = F + p['F_fric'] * np.tanh(v / p['v_eps'])
    if 'velocity_squared_probe' in eff:
        F = F + p['c_v2'] * v * np.abs(v)
    if 'velocity_squared_split_probe' in eff:
        F = F + np.where(v >= 0.0, p['c_v2e'], p['c_v2c']) * v * np.abs(v)
    if 'gas_spring' in eff:
        F = F + p['F_gas0'] + p['k_gas'] * x
    if 'fluid_inertia' in eff:
        F = F + p['m_f'] * a
    return F


SERIES_OUTPUT_ERROR = os.environ.get('PANTO_DIAGNOSE_SERIES_OE', '1') != '0'
"""If True (the default; environment ``PANTO_DIAGNOSE_SERIES_OE=0`` or ``panto diagnose
--no-series-output-error`` turns it off), ``series_compliance`` is predicted by output error
(:mod:`.series`: the damper rod simulated behind its spring through the law) wherever the law
has the baseline forms (the simplified law) and no temperature scaling is fitted with it, and
fitted with the compression family free (:data:`panto_ros.diagnosis.damper.SPRING_FAMILY_FREE`);
else by the equation-error predictor (``x - c_s F_s``, ``xdot - c_s Fdot`` through the law).

The default since the fifth round (README): the two things that had kept it opt-in are fixed
-- a dead band took the spring's name (now the dead-band probe of the re-test drops it) and a
60 s record took up to 12.2 s (now the simulation cache and the analytic Jacobian,
:data:`ANALYTIC_JACOBIAN`) -- and, measured on both benchmark seeds with the same code, it
names more single effects (0.98 on both, against 0.97 / 0.93 by equation error) and pairs
(0.85 / 0.85 against 0.69 / 0.65) with no false alarm in 80 effect-free records."""


ANALYTIC_JACOBIAN = True
"""Fits of the output-error spring take the Jacobian of :func:`jacobian` (one simulation with
sensitivities) instead of finite differences (one simulation per parameter)."""


def output_error(m: Model, D: Data) -> bool:
    """True if :func:`predict` simulates the series spring of ``m`` (see
    :data:`SERIES_OUTPUT_ERROR`)."""
    return (SERIES_OUTPUT_ERROR and D.law.has_forms
            and not ('temperature_viscosity' in m.effects and D.sig.T is not None))


def _predict_output_error(m: Model, D: Data, idx: np.ndarray | None,
                          noise: dict[str, np.ndarray] | None) -> np.ndarray:
    """:func:`predict` of a model with ``series_compliance`` by output error: the chain
    spring + damper law (+ friction, gas spring, probes on the damper side) simulated over
    the whole record from the smoothed stroke (:func:`panto_ros.diagnosis.series.force`),
    then the sensor delay (the force at t - tau_s) and the fluid inertia (m_f xddot, with the
    measured xddot as in the equation-error predictor)."""
    from panto_ros.diagnosis import series
    p = m.values
    xs = D.xs if noise is None else D.noise_xs(noise['x'])
    eng = None
    if 'dead_band_probe' in m.effects and p['gap'] > 0.0:
        # the cached rod stroke of this gap (a stable array for the simulation cache), or
        # for the noise floor the play of the noisy stroke
        xs, eng = D.played(p['gap']) if noise is None else series.play(xs, p['gap'])
    if D.sim_cache is None:
        D.sim_cache = series.SimCache()
    Fsim = series.force(D.law, D.tables, m.family, p, m.n_free, m.cover, m.effects, xs, D.dt,
                        float(D.sig.F_s[0]), cache=D.sim_cache or None)
    t = D.t if idx is None else D.t[idx]
    tau = p['tau_s'] if 'sensor_delay' in m.effects else 0.0
    if tau > 0.0:
        F = np.interp(t - tau, D.t, Fsim, left=Fsim[0])
    else:
        F = Fsim.copy() if idx is None else Fsim[idx]     # the cached array stays as it is
    if 'fluid_inertia' in m.effects:
        A = D.sig.a if eng is None else np.where(eng, D.sig.a, 0.0)
        a = A if idx is None else A[idx]
        if tau > 0.0:
            a = np.interp(t - tau, D.t, A, left=A[0])
        F = F + p['m_f'] * a
    return F


POST_PARAMS = ('m_f', 'tau_s')
"""Parameters the output-error predictor applies after its simulation."""


def analytic_jacobian(m: Model, D: Data, names: Sequence[str]) -> bool:
    """True if :func:`jacobian` gives d predict / d ``names`` of ``m``: the output-error
    spring on the baseline forms (no exponent or covering form: they stay on finite
    differences, the sensitivities being checked against them on the compression families
    only; no v_t tied to F_const / C0) and every name a parameter of the
    simulation (:data:`panto_ros.diagnosis.series.SENS`) or applied after it."""
    from panto_ros.diagnosis import series
    if not ('series_compliance' in m.effects and output_error(m, D)) or m.n_free or m.cover:
        return False
    if m.family == 'nominal' and D.law.nominal_family not in ('constant', 'tanh', 'min'):
        return False
    if 'v_t' in names and m.family not in ('tanh', 'min'):
        return False
    return all((n in series.SENS and n != 'n_e') or n in POST_PARAMS for n in names)


def jacobian(m: Model, D: Data, idx: np.ndarray | None, names: Sequence[str]) -> np.ndarray:
    """d :func:`predict` / d ``names`` [N per unit] at the samples ``idx``, shape (samples,
    len(names)), of a model with :func:`analytic_jacobian`: the simulation's forward
    sensitivities (:func:`panto_ros.diagnosis.series.simulate_sens`) through the delay's
    interpolation, the delay's column as minus the slope of the delayed force (the segment
    left of t - tau_s, as a forward difference in tau_s sees it), the inertia's as xddot.
    Why: a finite-difference Jacobian simulates the whole record once per parameter; this
    simulates it once."""
    from panto_ros.diagnosis import series
    p = m.values
    args = series.arguments(D.law, D.tables, m.family, p, m.n_free, m.cover, m.effects, D.xs,
                            D.dt, float(D.sig.F_s[0]))
    sim = [n for n in names if n in series.SENS]
    sel = np.array([series.SENS.index(n) for n in sim], dtype=np.int64)
    Fsim, S = series.simulate_sens(*args, sel)
    if 'c_s' in sim and not float(p['c_s']) > 1e-12:
        S[:, sim.index('c_s')] = 0.0               # c_s clipped at 1e-12 (series.arguments)
    t = D.t if idx is None else D.t[idx]
    tau = p['tau_s'] if 'sensor_delay' in m.effects else 0.0
    a_full = D.sig.a
    J = np.empty((t.size, len(names)))
    tt = t - tau
    for c, n in enumerate(names):
        if n in series.SENS:
            col = S[:, sim.index(n)]
            J[:, c] = np.interp(tt, D.t, col, left=col[0]) if tau > 0.0 else \
                (col if idx is None else col[idx])
        elif n == 'm_f':
            J[:, c] = np.interp(tt, D.t, a_full, left=a_full[0]) if tau > 0.0 else \
                (a_full if idx is None else a_full[idx])
        else:                                       # tau_s: F(t - tau), left segment
            j = np.searchsorted(D.t, tt, side='left')
            ok = j >= 1
            j1 = np.clip(j, 1, D.t.size - 1)
            dtt = D.t[j1] - D.t[j1 - 1]
            y = Fsim + (p['m_f'] * a_full if 'fluid_inertia' in m.effects else 0.0)
            J[:, c] = np.where(ok, -(y[j1] - y[j1 - 1]) / dtt, 0.0)
    return J


def bounds(name: str, nominal: dict[str, float]) -> tuple[float, float, float]:
    """(lower, upper, scale) of a fitted parameter (SI units)."""
    if name in nominal:                   # baseline parameter: factors 0.2-5 on the nominal
        return 0.2 * nominal[name], 5.0 * nominal[name], nominal[name]
    return {
        'v_t': (forms.V_T_BOUNDS[0], forms.V_T_BOUNDS[1], 0.01),
        'n_e': (forms.N_E_BOUNDS[0], forms.N_E_BOUNDS[1], 1.0),
        'w_cov': (forms.W_COV_BOUNDS[0], forms.W_COV_BOUNDS[1], 1e-3),
        'F_fric': (0.0, 1000.0, 20.0),     # ParamSpec of coulomb_friction
        'v_eps': (2e-4, 0.02, 0.002),
        # a gas pushes the rod out, never pulls it in: F_gas0 <= 0 (the ParamSpec allows a
        # sign the physics does not; a pulling "gas" is a constant force in both directions,
        # in extension indistinguishable from seal friction behind a relief law that absorbs
        # the compression side -- blind seed 2029 #96, #146: friction named gas_spring)
        'F_gas0': (-3000.0, 0.0, 50.0),
        'k_gas': (0.0, 2.0e5, 1000.0),
        'm_f': (0.0, 500.0, 5.0),           # ParamSpec of fluid_inertia
        'tau_s': (0.0, 0.05, 0.002),        # 0-50 ms (ParamSpec allows 0.1 s)
        'c_s': (0.0, 2.0e-5, 1e-6),         # ParamSpec FIT of series_compliance
        'b': (0.0, 0.1, 0.01),              # ParamSpec of temperature_viscosity
        'c_v2': (-1.0e6, 1.0e6, 1.0e4),     # probe [N s^2/m^2]: 1e4 is ~100 N at 0.1 m/s
        'c_v2e': (-1.0e6, 1.0e6, 1.0e4),    # split probe, extension / compression [N s^2/m^2]
        'c_v2c': (-1.0e6, 1.0e6, 1.0e4),
        'gap': (0.0, 5.0e-3, 2.0e-4),       # dead band probe, total gap [m]: chosen, 3x GAP_GRID's top
    }[name]


def free_params(m: Model, base_free: Sequence[str]) -> list[str]:
    """The parameters a fit of ``m`` varies."""
    names = list(base_free)
    if m.family in ('tanh', 'min'):
        names.append('v_t')
    if m.n_free:
        names.append('n_e')
    if m.cover:
        names.append('w_cov')
    for e in m.effects:
        names += EFFECT_PARAMS[e]
    return names


def _rss(m: Model, D: Data, idx: np.ndarray) -> float:
    r = predict(m, D, idx) - D.sig.F[idx]
    return float(np.dot(r, r))


def starts(m: Model, new: str, D: Data, idx: np.ndarray) -> Model:
    """Global start of the part ``new`` of ``m`` (a form name or an effect) from the current
    values: grid searches and linear regressions."""
    m = m.copy()
    p = m.values
    if new in ('tanh', 'min'):
        if 'v_t' not in p or new != m.family:
            p['v_t'] = min(forms.V_T_GRID, key=lambda vt: _rss(m.copy(v_t=vt), D, idx))
    elif new == 'exponent':
        if p.get('n_e', 1.0) == 1.0:
            p['n_e'] = min(N_E_GRID, key=lambda n: _rss(m.copy(n_e=n), D, idx))
    elif new == 'covering':
        p['w_cov'] = min(forms.W_COV_GRID, key=lambda w: _rss(m.copy(w_cov=w), D, idx))
    elif new == 'sensor_delay':
        p['tau_s'] = min(TAU_GRID, key=lambda tau: _rss(m.copy(tau_s=tau), D, idx))
    elif new == 'series_compliance':
        cands = [0.0] + list(C_S_GRID)
        p['c_s'] = min(cands, key=lambda c: _rss(m.copy(c_s=c), D, idx))
    elif new == 'dead_band_probe':
        p['gap'] = min(GAP_GRID, key=lambda g: _rss(m.copy(gap=g), D, idx))
    elif new in ('coulomb_friction', 'gas_spring', 'fluid_inertia', 'temperature_viscosity',
                 'velocity_squared_probe', 'velocity_squared_split_probe'):
        zero = {'F_fric': 0.0, 'F_gas0': 0.0, 'k_gas': 0.0, 'm_f': 0.0, 'b': 0.0, 'c_v2': 0.0,
                'c_v2e': 0.0, 'c_v2c': 0.0}
        lin = [k for k in EFFECT_PARAMS[new] if k in zero]
        for k in lin:
            p[k] = zero[k]
        if new == 'coulomb_friction':   # smoothing speed: the grid point whose regression fits best
            r = D.sig.F[idx] - predict(m.copy(v_eps=1e-3), D, idx)
            sv = D.sig.v[idx]

            def rss_eps(e: float) -> float:
                s_ = np.tanh(sv / e)
                c = float(np.dot(s_, r) / max(np.dot(s_, s_), 1e-12))
                return float(np.sum((r - c * s_) ** 2))
            p['v_eps'] = min(V_EPS_GRID, key=rss_eps)
        r = D.sig.F[idx] - predict(m, D, idx)
        sigs = []
        for k in lin:
            h = bounds(k, {})[2] * 1e-2
            q = m.copy(**{k: p[k] + h})
            sigs.append((predict(q, D, idx) - (D.sig.F[idx] - r)) / h)
        A = np.column_stack(sigs)
        try:
            coef = np.linalg.lstsq(A, r, rcond=None)[0]
        except np.linalg.LinAlgError:  # pragma: no cover
            coef = np.zeros(len(sigs))
        for k, c in zip(lin, coef):
            lo, hi, _ = bounds(k, {})
            p[k] = float(np.clip(c, lo, hi))
    return m


def knee_starts(m: Model, D: Data, idx: np.ndarray, k: int) -> list[Model]:
    """The ``k`` best starts of a knee family's transition velocity on :data:`forms.V_T_GRID`."""
    rs = sorted(forms.V_T_GRID, key=lambda vt: _rss(m.copy(v_t=vt), D, idx))
    return [m.copy(v_t=vt) for vt in rs[:k]]


def fit(m: Model, D: Data, idx: np.ndarray, base_free: Sequence[str],
        nominal: dict[str, float], max_nfev: int = 60) -> tuple[Model, Fit]:
    """Least squares of every free parameter of ``m`` on the samples ``idx``."""
    names = free_params(m, base_free)
    lo, hi, sc = zip(*(bounds(n, nominal) for n in names))
    x0 = [float(np.clip(m.values[n], lo[i], hi[i])) for i, n in enumerate(names)]
    F = D.sig.F[idx]

    def res(u: np.ndarray) -> np.ndarray:
        q = m.copy(**dict(zip(names, u)))
        return predict(q, D, idx) - F

    jac = None
    if ANALYTIC_JACOBIAN and analytic_jacobian(m, D, names):
        def jac(u: np.ndarray) -> np.ndarray:
            return jacobian(m.copy(**dict(zip(names, u))), D, idx, names)
    f = fit_least_squares(res, x0, lo, hi, names, scale=sc, max_nfev=max_nfev, jac=jac)
    out = m.copy(**f.params)
    return out, f


def to_model_params(effect: str, vals: dict[str, float]) -> dict[str, float]:
    """Model-file parameters of an effect (``c_s`` -> ``k_s``; friction with its v_eps)."""
    if effect == 'series_compliance':
        c = vals['c_s']
        return {'k_s': 1.0 / c if c > 0.0 else math.inf}
    return {k: vals[k] for k in EFFECT_PARAMS[effect]}


def size_ci(effect: str, vals: dict[str, float], se: dict[str, float],
            z: float = 1.96) -> dict[str, Any]:
    """Size of an effect in its model-file unit with a 95 % confidence interval."""
    k = SIZE_PARAM[effect]
    v, s = vals[k], se.get(k, math.nan)
    lo, hi = v - z * s, v + z * s
    if effect == 'series_compliance':   # k_s = 1 / c_s: transform the interval
        return {'param': 'k_s', 'value': 1.0 / v if v > 0 else math.inf,
                'ci95': [1.0 / hi if hi > 0 else math.inf, 1.0 / lo if lo > 0 else math.inf]}
    return {'param': k, 'value': v, 'ci95': [lo, hi]}
