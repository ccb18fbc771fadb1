"""Measured-like pantograph runs with a hidden effect (``panto synth --level pantograph``).

The generator simulates the paper's scenarios -- raising and lowering at standstill, operating
at several speeds -- with the nominal parameters plus one hidden effect of
:data:`panto_ros.analysis.diagnose_pantograph.CANDIDATES` (or none) and optional baseline
parameter mismatches, then adds sensor noise and quantisation, and writes one CSV per run and a
``runs.yaml`` index that :func:`panto_ros.analysis.diagnose_pantograph.read_runs` reads.  The
generator's truth goes to a separate ``truth.yaml`` that the diagnosis never opens.

The truth is simulated with a finer step (``h = 0.5 ms``, ODE3) than the diagnosis uses (1 ms)
and sampled at 1 kHz, so that the diagnosis never sees its own discretisation replayed.

Noise model (per channel, :data:`NOISE`): Gaussian noise through a first-order low-pass of the
sensor bandwidth, scaled to the standard deviation sigma (times ``noise``), then quantised to
the converter step (LSB).
"""
from __future__ import annotations

import math
import os
from typing import Mapping, Sequence

import numpy as np

from panto_ros.analysis.diagnose_pantograph import CANDIDATES, RUNS_FILE_KIND
from panto_ros.errors import ParameterError, ScenarioError
from panto_ros.model.params import PantographParams, load_params

__all__ = ['synth_pantograph', 'RUN_SETS', 'NOISE', 'EFFECT_PRIMARY', 'DEFAULT_SIZE', 'effect_values']

RUN_SETS: dict[str, tuple[tuple[str, float, float], ...]] = {
    # (scenario, speed [km/h], duration [s]); durations shortened from the paper's 5/20/5 s
    # but long enough for a 2 s lag with 0.6 s dead time to finish raising (~6 s)
    'standard': (('raising', 0.0, 8.0), ('lowering', 0.0, 5.0), ('operating', 120.0, 5.0),
                 ('operating', 160.0, 5.0), ('operating', 200.0, 5.0)),
    'three': (('raising', 0.0, 8.0), ('operating', 200.0, 5.0), ('lowering', 0.0, 5.0)),
    'short': (('raising', 0.0, 5.0), ('operating', 200.0, 2.5), ('lowering', 0.0, 3.5)),
}
"""Run sets: ``standard`` (the full programme), ``three`` (one run per phase), ``short``."""

NOISE = {
    # sigma [unit], LSB [unit], bandwidth [Hz], source
    'contact_force': (1.0, 0.1, 100.0,
                      'D: load-cell contact-force measurement, about 1 N RMS after inertia '
                      'compensation; 16-bit over +-3 kN gives 0.1 N'),
    'collector_height': (0.5e-3, 0.1e-3, 100.0,
                         'D: draw-wire or laser height sensor, 0.5 mm RMS, 0.1 mm resolution'),
}
"""Default sensor noise per channel: (sigma, quantisation step, bandwidth [Hz], source)."""

EFFECT_PRIMARY = {'actuator_lag': 'tau', 'aero_uplift': 'aero_c2',
                  'hinge_friction': 'hinge_friction'}
"""The parameter a bare number ``size`` sets, per effect."""

DEFAULT_SIZE = {
    'actuator_lag': 1.0,        # tau [s] (dead time LAG_DEAD_RATIO tau = 0.3 s); L: parameters.md §5, lag 0.5-2 s
    'aero_uplift': 0.00095,     # aero_c2 [N/(km/h)^2]; S/L: parameters.md §3 (38 N at 200 km/h)
    'hinge_friction': 15.0,     # [N m]; D: parameters.md §5, +-10-20 N m at O
}
"""Size used when none is given (``panto synth --level pantograph`` without ``--size``), in the
unit of the effect's :data:`EFFECT_PRIMARY` parameter."""

LAG_DEAD_RATIO = 0.3
"""Dead time = 0.3 tau when only tau is given (D: mid-range of parameters.md §5, 0.2-0.6 s
of dead time with 0.5-2 s of lag)."""


def effect_values(effect: str, size: float | Mapping[str, float] | None) -> dict[str, float]:
    """Dotted parameter values of a hidden effect.

    Parameters
    ----------
    effect : str
        'none' or a name of :data:`~panto_ros.analysis.diagnose_pantograph.CANDIDATES`.
    size : float or mapping or None
        A number sets the effect's primary parameter (:data:`EFFECT_PRIMARY`; for
        ``actuator_lag`` tau [s] with dead time ``LAG_DEAD_RATIO`` tau); a mapping gives
        parameters by short or dotted name, e.g. ``{'tau': 1.0, 'dead_time': 0.3}``; None:
        :data:`DEFAULT_SIZE`.

    Raises
    ------
    ScenarioError
        Unknown effect.
    ParameterError
        Unknown, negative or non-finite size.
    """
    if effect == 'none':
        if size not in (None, 0, 0.0) and not (isinstance(size, Mapping) and not size):
            raise ParameterError('size', size, "effect 'none' takes no size")
        return {}
    if effect not in CANDIDATES:
        raise ScenarioError(f'unknown effect {effect!r}; valid: none, {", ".join(CANDIDATES)}')
    keys = {p.key.split('.')[-1]: p.key for p in CANDIDATES[effect].params}
    if size is None:
        size = DEFAULT_SIZE[effect]
    if isinstance(size, Mapping):
        vals = {}
        for k, v in size.items():
            short = str(k).split('.')[-1]
            if short not in keys:
                raise ParameterError(f'size.{k}', v, f'not a parameter of {effect}; valid: '
                                     f'{", ".join(keys)}')
            vals[keys[short]] = v
    else:
        prim = EFFECT_PRIMARY[effect]
        vals = {keys[prim]: size}
        if effect == 'actuator_lag':
            vals[keys['dead_time']] = LAG_DEAD_RATIO * float(size)
    out = {}
    for k, v in vals.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ParameterError(f'size.{k}', v, 'must be a finite number >= 0')
        out[k] = float(v)
    return out


def _mismatch_values(mismatch: Mapping[str, float] | None,
                     params: PantographParams) -> dict[str, float]:
    if not mismatch:
        return {}
    case = params.damper.case
    alias = {'F_u': 'actuator.F_u', 'actuator.F_u': 'actuator.F_u',
             'C0': f'damper.cases.{case}.C0', f'damper.cases.{case}.C0': f'damper.cases.{case}.C0'}
    out = {}
    for k, v in mismatch.items():
        if k not in alias:
            raise ParameterError(f'mismatch.{k}', v, 'only baseline parameters can be '
                                 'mismatched: F_u, C0 (true values; an unmodelled effect is '
                                 'the effect argument)')
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ParameterError(f'mismatch.{k}', v, 'must be a finite number > 0 (the true value)')
        out[alias[k]] = float(v)
    return out


def _sensor(y: np.ndarray, fs: float, sigma: float, lsb: float, bw: float,
            rng: np.random.Generator) -> np.ndarray:
    """Add Gaussian noise of std sigma low-passed at bw [Hz], then quantise to lsb."""
    from scipy.signal import lfilter
    if sigma > 0.0:
        a = math.exp(-2.0 * math.pi * bw / fs)
        std1 = math.sqrt((1.0 - a) / (1.0 + a))   # stationary std of the filtered unit noise
        w = rng.standard_normal(y.size)
        zi = [a * std1 * rng.standard_normal()]    # start in the stationary state
        n = lfilter([1.0 - a], [1.0, -a], w, zi=zi)[0]
        y = y + n * (sigma / std1)
    if lsb > 0.0:
        y = np.round(y / lsb) * lsb
    return y


def synth_pantograph(effect: str, size: float | Mapping[str, float] | None, seed: int,
                     out_dir: str | os.PathLike[str], noise: float = 1.0,
                     mismatch: Mapping[str, float] | None = None, *,
                     runs: str | Sequence[tuple[str, float, float]] = 'standard',
                     params: PantographParams | None = None, h: float = 5e-4,
                     rate: float = 1000.0) -> list[str]:
    """Generate measured-like pantograph runs with a hidden effect.

    Parameters
    ----------
    effect : str
        'none', 'actuator_lag', 'aero_uplift' or 'hinge_friction'.
    size : float or mapping or None
        Effect size (:func:`effect_values`): tau [s] (dead time 0.3 tau) or {'tau', 'dead_time'}
        for actuator_lag; aero_c2 [N/(km/h)^2]; hinge_friction [N m].
    seed : int
        Seed of the noise.
    out_dir : path-like
        Folder (created) for ``run_<k>_<scenario>_<speed>kmh.csv``, ``runs.yaml``, ``truth.yaml``.
    noise : float
        Multiplier of the default sensor noise :data:`NOISE` (0: quantisation only).
    mismatch : mapping, optional
        True values of baseline parameters that differ from the nominal ones, e.g.
        ``{'F_u': 73.0}`` [N] or ``{'C0': 9800.0}`` [N s/m] (the active damper case).
    runs : str or sequence of (scenario, speed_kmh, duration_s)
        A name of :data:`RUN_SETS` or an explicit list.
    params : PantographParams, optional
        Nominal parameters (default ``config/pantograph.yaml``).
    h : float
        Step of the truth simulation [s].
    rate : float
        Sampling rate of the written data [Hz].

    Returns
    -------
    list of str
        The CSV paths, in run order.

    Raises
    ------
    ScenarioError, ParameterError
        Unknown effect, run set or scenario; invalid size, noise or mismatch.
    """
    import yaml

    from panto_ros.analysis.diagnose_pantograph import (build_sharing_table,
                                                        table_sharing_supported)
    from panto_ros.model.kinematics import Kinematics, KinematicsTable
    from panto_ros.sim.runner import run as run_sim
    from panto_ros.sim.scenarios import build
    params = params or load_params()
    eff = effect_values(effect, size)
    mis = _mismatch_values(mismatch, params)
    if isinstance(noise, bool) or not isinstance(noise, (int, float)) or not math.isfinite(noise) \
            or noise < 0:
        raise ParameterError('noise', noise, 'must be a finite multiplier >= 0')
    if isinstance(runs, str):
        if runs not in RUN_SETS:
            raise ScenarioError(f'unknown run set {runs!r}; valid: {", ".join(RUN_SETS)}')
        specs = RUN_SETS[runs]
    else:
        specs = tuple((str(s), float(v), float(d)) for s, v, d in runs)
    if not specs:
        raise ScenarioError('no runs requested')
    if not (rate > 0 and math.isfinite(rate)):
        raise ParameterError('rate', rate, 'must be > 0 Hz')
    truth = params.replace(**mis, **eff) if (mis or eff) else params
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    rng = np.random.default_rng(seed)
    table = KinematicsTable(Kinematics(truth)) if table_sharing_supported() else None
    paths, index = [], []
    for k, (sc, v, dur) in enumerate(specs):
        if sc not in ('raising', 'operating', 'lowering'):
            raise ScenarioError(f'run {k}: scenario {sc!r}; valid: raising, operating, lowering')
        if table is not None:
            setup = build_sharing_table(sc, truth, table, speed_kmh=v, duration=dur + 2.0 * h)
        else:
            setup = build(sc, truth, speed_kmh=v, duration=dur + 2.0 * h)
        res = run_sim(setup, None, h=h)
        t = np.arange(int(round(dur * rate))) / rate
        cols = {'t': t, 'speed_kmh': np.full(t.size, v)}
        for name, var in (('contact_force', 'F_c'), ('collector_height', 'y_h')):
            sigma, lsb, bw, _ = NOISE[name]
            y = np.interp(t, res.series['t'], res.series[var])
            cols[name] = _sensor(y, rate, noise * sigma, lsb, bw, rng)
        fname = f'run_{k}_{sc}_{v:g}kmh.csv'
        path = os.path.join(out_dir, fname)
        data = np.column_stack([cols[c] for c in ('t', 'speed_kmh', 'contact_force',
                                                  'collector_height')])
        np.savetxt(path, data, delimiter=',', header='t,speed_kmh,contact_force,collector_height',
                   comments='', fmt=['%.6f', '%.3f', '%.2f', '%.5f'])
        paths.append(path)
        index.append({'file': fname, 'scenario': sc, 'speed_kmh': v, 'duration_s': dur})
    doc = {'kind': RUNS_FILE_KIND, 'version': 1,
           'units': {'t': 's', 'speed_kmh': 'km/h', 'contact_force': 'N', 'collector_height': 'm'},
           'note': 't = 0 s is the scenario command (raise/lower); operating runs start in contact',
           'runs': index}
    with open(os.path.join(out_dir, 'runs.yaml'), 'w', encoding='utf-8') as fh:
        yaml.safe_dump(doc, fh, sort_keys=False)
    truth_doc = {'effect': effect, 'params': eff, 'mismatch': mis, 'noise': float(noise),
                 'noise_model': {k: {'sigma': n[0] * noise, 'lsb': n[1], 'bandwidth_hz': n[2],
                                     'source': n[3]} for k, n in NOISE.items()},
                 'seed': int(seed), 'h': h, 'rate_hz': rate}
    with open(os.path.join(out_dir, 'truth.yaml'), 'w', encoding='utf-8') as fh:
        fh.write('# generator truth: for checking a diagnosis, never read by it\n')
        yaml.safe_dump(truth_doc, fh, sort_keys=False)
    return paths
