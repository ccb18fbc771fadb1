"""``panto diagnose``: what the simulation gets wrong in measured data, why, and a better model.

``panto diagnose DATA --level damper|pantograph --out DIR [--base simplified] [--case N]``

The pantograph level is :func:`panto_ros.analysis.diagnose_pantograph.diagnose_pantograph`
(imported lazily).  This module holds the CLI and the **damper level**
(:func:`diagnose_damper`), given a bench record of stroke x(t), force F(t) and optionally
xdot(t) and oil temperature T(t) (read by :mod:`panto_ros.analysis.recording`).

Procedure
---------
1. **Signals.** xdot is the measured one if given, else the Savitzky-Golay derivative of x
   (cubic, window :data:`SG_WINDOW_S` = 21 ms: flat to < 0.1 % up to 10 Hz, and the 3 um
   stroke noise becomes about 3e-4 m/s).  The same filter smooths the force and gives Fdot
   (used only by the equation-error fit of ``series_compliance``).  xddot is the backward
   difference of xdot, as in ``fluid_inertia``.
2. **Split.** Interleaved blocks (:func:`~panto_ros.analysis.fitting.block_split`, every third
   block held out): every fit uses the training samples, every score the held-out ones.
3. **Replay** x(t), xdot(t) through the nominal baseline (``--base``, ``--case``): residuals
   over time, an error table per regime (extension/compression x stroke zone a-b / b-c-d of
   Fig. 5a, Eq. 41-42), the residual PSD (:func:`scipy.signal.welch`) and overlay figures.
4. **Re-fit the baseline's own parameters** (C0, F_const, bcd_level of Eqs. 41-42, or C_lin)
   on the training data, each only where the data exercise it (a-b extension, compression,
   b-c-d extension).  A mere parameter mismatch is thereby reported in ``baseline_refit``, and
   every candidate is compared with the *refitted* baseline.
5. **Candidates** (:data:`panto_ros.model.damper_effects.EFFECTS`): each is fitted jointly with
   the baseline parameters on the training data (bounded least squares, initial size from a
   linear regression of the baseline residual on the effect's signature), then written as a
   model spec, rebuilt through :func:`~panto_ros.model.damper.make_damper` and replayed over
   the whole record (output error: exactly what the model file does), and scored on the
   held-out data: NRMSE, AIC/BIC (effective sample size), the size parameter's z value, and the
   evidence that points to it.
6. **Cause**: the significant candidate with the largest held-out gain
   (:data:`~panto_ros.analysis.fitting.DEFAULT_RULE`), otherwise ``none``.
7. **Model file** ``DIR/model.yaml`` (base, case, refitted overrides, the winning effect) that
   ``make_damper('DIR/model.yaml', params)`` -- hence ``panto run --damper DIR/model.yaml``,
   damper_node and sim_node -- loads; it is reloaded and replayed to check it.
8. **Gain**: held-out NRMSE before (refitted baseline) and after (extended model); figures of
   measured vs baseline vs extended and residuals before and after; ``DIR/diagnosis.json``,
   ``DIR/report.md``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from typing import Any, Mapping, Sequence

import numpy as np

from panto_ros.analysis.jsonable import jsonable
from panto_ros.analysis.fitting import (DEFAULT_RULE, Fit, SignificanceRule, block_split,
                                        effective_n, fit_least_squares, gain,
                                        information_criteria, nrmse)
from panto_ros.errors import DataError, ScenarioError

__all__ = ['diagnose_damper', 'prepare_signals', 'regime_masks', 'SG_WINDOW_S', 'add_arguments',
           'main', 'REGIMES']

SG_WINDOW_S = 0.021
"""Savitzky-Golay window [s] of the derivative of x and of the force smoothing (cubic)."""
SG_ORDER = 3
MIN_REGIME_SAMPLES = 200
"""A baseline parameter is fitted only where at least this many samples exercise it."""
MIN_SPEED = 0.005
"""|xdot| [m/s] above which a sample exercises the viscous laws."""
BASE_BOUNDS = (0.2, 5.0)
"""Refit bounds of the baseline parameters, as factors on the nominal values."""
REGIMES = ('extension a-b', 'extension b-c-d', 'compression a-b', 'compression b-c-d')
"""Rows of the error table: sign of xdot x stroke zone (x below / above z0 = s_a/2 - s1)."""


# ---------------------------------------------------------------------------------------------
# signals

def _odd_window(rate: float, window_s: float) -> int:
    n = int(round(window_s * rate))
    n = max(n, SG_ORDER + 2)
    return n if n % 2 else n + 1


def prepare_signals(rec: Any, sg_window_s: float = SG_WINDOW_S) -> tuple[Any, dict[str, Any]]:
    """:class:`~panto_ros.model.damper_effects.Signals` of a record, and how they were made."""
    from scipy.signal import savgol_filter

    from panto_ros.model.damper_effects import Signals, backward_acceleration
    dt = float(np.median(np.diff(rec.t)))
    win = _odd_window(1.0 / dt, sg_window_s)
    if win >= rec.n:
        raise DataError(f'{rec.source}: too short for the {sg_window_s:g} s smoothing window')
    if rec.xdot is not None:
        v = np.asarray(rec.xdot, dtype=float)
        how = 'measured'
    else:
        v = savgol_filter(rec.x, win, SG_ORDER, deriv=1, delta=dt)
        how = f'Savitzky-Golay derivative of x (order {SG_ORDER}, {win} samples = {win * dt * 1e3:.0f} ms)'
    F_s = savgol_filter(rec.force, win, SG_ORDER)
    Fdot = savgol_filter(rec.force, win, SG_ORDER, deriv=1, delta=dt)
    sig = Signals(t=np.asarray(rec.t, dtype=float), x=np.asarray(rec.x, dtype=float), v=v,
                  a=backward_acceleration(rec.t, v), F=np.asarray(rec.force, dtype=float),
                  F_s=F_s, Fdot=Fdot, T=None if rec.temperature is None else np.asarray(rec.temperature))
    info = {'xdot': how, 'sg_window_samples': win, 'sg_order': SG_ORDER, 'sample_interval_s': dt,
            'xddot': 'backward difference of xdot'}
    return sig, info


def regime_masks(x: np.ndarray, v: np.ndarray, z0: float) -> dict[str, np.ndarray]:
    """Boolean masks of :data:`REGIMES` (xdot >= 0 is extension, as in Eq. 41)."""
    ext = v >= 0.0
    ab = x < z0
    return {'extension a-b': ext & ab, 'extension b-c-d': ext & ~ab,
            'compression a-b': ~ext & ab, 'compression b-c-d': ~ext & ~ab}


# ---------------------------------------------------------------------------------------------
# fitting helpers

class _Problem:
    """The data and the baseline law of one diagnosis."""

    def __init__(self, sig: Any, law: Any, theta_nom: tuple[float, ...], train: np.ndarray,
                 held: np.ndarray, z0: float) -> None:
        self.sig, self.law, self.theta_nom = sig, law, theta_nom
        self.train, self.held, self.z0 = train, held, z0
        v, x = sig.v, sig.x
        moving = np.abs(v) > MIN_SPEED
        if law.kind == 'linear':
            counts = {'C_lin': int(np.sum(moving))}
        else:
            counts = {'C0': int(np.sum(moving & (v > 0) & (x < z0))),
                      'F_const': int(np.sum(moving & (v < 0))),
                      'bcd_level': int(np.sum(moving & (v > 0) & (x >= z0)))}
        self.counts = counts
        self.free = [n for n in law.names if counts[n] >= MIN_REGIME_SAMPLES]
        if not self.free:
            raise DataError('the record does not exercise the damper: fewer than '
                            f'{MIN_REGIME_SAMPLES} samples faster than {MIN_SPEED} m/s')

    def theta(self, values: Mapping[str, float]) -> tuple[float, ...]:
        nom = dict(zip(self.law.names, self.theta_nom))
        nom.update({k: v for k, v in values.items() if k in nom})
        return tuple(nom[n] for n in self.law.names)

    def base_specs(self, start: Mapping[str, float]) -> tuple[list[str], list[float], list[float],
                                                              list[float], list[float]]:
        nom = dict(zip(self.law.names, self.theta_nom))
        names = list(self.free)
        x0 = [start.get(n, nom[n]) for n in names]
        lo = [BASE_BOUNDS[0] * nom[n] for n in names]
        hi = [BASE_BOUNDS[1] * nom[n] for n in names]
        sc = [nom[n] for n in names]
        return names, x0, lo, hi, sc


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    a = a - a.mean()
    b = b - b.mean()
    den = math.sqrt(float(np.dot(a, a)) * float(np.dot(b, b)))
    return float(np.dot(a, b) / den) if den > 0.0 else 0.0


def _xcorr_lag(F: np.ndarray, P: np.ndarray, dt: float, max_lag_s: float = 0.05) -> float:
    """Lag [s] by which the measured F trails the prediction P (FFT cross-correlation,
    parabolic sub-sample peak, searched within +-max_lag_s)."""
    m = int(round(max_lag_s / dt))
    f = F - F.mean()
    p = P - P.mean()
    n = f.size
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    cc = np.fft.irfft(np.fft.rfft(f, nfft) * np.conj(np.fft.rfft(p, nfft)), nfft)
    lags = np.arange(-m, m + 1)
    c = cc[lags % nfft]
    i = int(np.argmax(c))
    frac = 0.0
    if 0 < i < c.size - 1:
        den = c[i - 1] - 2.0 * c[i] + c[i + 1]
        frac = 0.5 * (c[i - 1] - c[i + 1]) / den if den != 0.0 else 0.0
    return float((lags[i] + frac) * dt)


# ---------------------------------------------------------------------------------------------
# the damper-level diagnosis

def diagnose_damper(rec: Any, out_dir: str | os.PathLike[str] | None, *, base: str = 'simplified',
                    case: int | None = None, params: Any = None,
                    rule: SignificanceRule = DEFAULT_RULE, sg_window_s: float = SG_WINDOW_S,
                    figures: bool = True, effects: Sequence[str] | None = None) -> dict[str, Any]:
    """Diagnose a damper bench record (see the module docstring for the procedure).

    Parameters
    ----------
    rec : DamperRecording
        From :func:`panto_ros.analysis.recording.read_damper_recording` (or
        :func:`~panto_ros.analysis.recording.damper_recording`).
    out_dir : path-like or None
        Where diagnosis.json, report.md, model.yaml and the PNGs go (created); None: write
        nothing (the dict is still returned, without the model-file check).
    base : str
        Baseline model: 'simplified' (Eqs. 41-42), 'full' (Eqs. 24-40) or 'linear'.
    case : int, optional
        Damper case (default: the parameter file's).
    params : PantographParams, optional
        Nominal parameters (default ``config/pantograph.yaml``).
    rule : SignificanceRule
    sg_window_s : float
        Savitzky-Golay window [s].
    figures : bool
        Write the PNGs.
    effects : sequence of str, optional
        Candidates to try (default: every registered effect).

    Returns
    -------
    dict
        The content of diagnosis.json: level, cause, params, nrmse_before, nrmse_after, gain,
        baseline_refit, ranking, and more (regimes, residual_psd, model_file, ...).

    Raises
    ------
    DataError
        The record does not exercise the damper.
    ScenarioError
        Unknown base model, case or effect.
    """
    from panto_ros.model.damper import DAMPERS, make_damper, stage_bounds
    from panto_ros.model.damper_effects import EFFECTS, BaseLaw, build_extended, model_spec, replay
    from panto_ros.model.params import load_params
    t_start = time.perf_counter()
    params = params or load_params()
    case = params.damper.case if case is None else int(case)
    if case not in params.damper.cases:
        raise ScenarioError(f'unknown damper case {case!r}; valid: {sorted(params.damper.cases)}')
    if base not in DAMPERS:
        raise ScenarioError(f'unknown base damper {base!r}; valid: {", ".join(DAMPERS)}')
    names = list(EFFECTS) if effects is None else list(effects)
    for n in names:
        if n not in EFFECTS:
            raise ScenarioError(f'unknown damper effect {n!r}; valid: {", ".join(EFFECTS)}')
    nominal_model = make_damper(base, params, case=case)
    law, theta_nom = BaseLaw.of_model(nominal_model)
    z0 = float(stage_bounds(params.damper)[0])
    sig, prep = prepare_signals(rec, sg_window_s)
    try:
        train, held = block_split(sig.t)
    except ValueError as err:
        raise DataError(f'{rec.source}: {err}') from None
    prob = _Problem(sig, law, theta_nom, train, held, z0)
    F = sig.F

    # -- nominal replay and baseline refit ------------------------------------------------------
    F_nom = replay(nominal_model, sig.t, sig.x, sig.v, sig.T)
    bnames, bx0, blo, bhi, bsc = prob.base_specs({})

    def base_res(p: np.ndarray) -> np.ndarray:
        th = prob.theta(dict(zip(bnames, p)))
        return (law.force(th, sig.x, sig.v) - F)[train]

    base_fit = fit_least_squares(base_res, bx0, blo, bhi, bnames, scale=bsc)
    theta_ref = prob.theta(base_fit.params)
    refit_model = build_extended(model_spec(base, case, dict(zip(law.names, theta_ref))), params)
    F_ref = replay(refit_model, sig.t, sig.x, sig.v, sig.T)
    r_ref = F - F_ref
    n_eff_ref = effective_n(r_ref[train])
    n_train = int(train.sum())
    ic_ref = information_criteria(float(np.dot(r_ref[train], r_ref[train])), n_train,
                                  base_fit.k, n_eff=n_eff_ref)
    nrmse_nominal = nrmse(F, F_nom, held)
    nrmse_refit = nrmse(F, F_ref, held)
    baseline_refit = _baseline_refit(law, theta_nom, base_fit, prob, nrmse_nominal, nrmse_refit,
                                     rule)

    # -- candidates -----------------------------------------------------------------------------
    ranking = []
    models: dict[str, tuple[dict[str, Any], np.ndarray]] = {}
    for name in names:
        eff = EFFECTS[name]
        missing = [s for s in eff.needs if getattr(sig, 'T' if s == 'temperature' else s) is None]
        if missing:
            ranking.append({'name': name, 'kind': eff.kind, 'status': 'not applicable',
                            'reason': f'needs the {", ".join(missing)} column', 'significant': False})
            continue
        entry, spec, F_c = _fit_candidate(eff, prob, base_fit, theta_ref, r_ref, F_ref, ic_ref,
                                          n_eff_ref, nrmse_refit, base, case, params, rule)
        ranking.append(entry)
        models[name] = (spec, F_c)

    fitted = [r for r in ranking if r['status'] == 'fitted']
    fitted.sort(key=lambda r: r['nrmse_val'])
    significant = [r for r in fitted if r['significant']]
    cause = max(significant, key=lambda r: r['gain'])['name'] if significant else 'none'
    ranking = fitted + [r for r in ranking if r['status'] != 'fitted']
    for i, r in enumerate(ranking):
        r['rank'] = i + 1
    if cause == 'none':
        spec = model_spec(base, case, dict(zip(law.names, theta_ref)))
        F_ext = F_ref
        cause_params: dict[str, float] = {}
    else:
        spec, F_ext = models[cause]
        cause_params = dict(spec['effects'][0])
        cause_params.pop('name')
    nrmse_after = nrmse(F, F_ext, held)
    if cause != 'none':
        win = next(r for r in ranking if r['name'] == cause)
        _final_baseline(baseline_refit, win['baseline'], win['baseline_se'], f'jointly with {cause}',
                        rule)
    else:
        _final_baseline(baseline_refit, baseline_refit['fitted'], baseline_refit['se'],
                        'baseline alone', rule)
    result: dict[str, Any] = {
        'level': 'damper',
        'cause': cause,
        'params': cause_params,
        'nrmse_before': nrmse_refit,
        'nrmse_after': nrmse_after,
        'gain': gain(nrmse_refit, nrmse_after),
        'baseline_refit': baseline_refit,
        'ranking': ranking,
        'nrmse_nominal': nrmse_nominal,
        'gain_vs_nominal': gain(nrmse_nominal, nrmse_after),
        'base': base, 'case': case,
        'significance_rule': rule.as_dict(),
        'model': spec,
        'data': rec.summary(),
        'preprocessing': {**prep, 'split': f'blocks, every 3rd held out; {int(held.sum())} held-out '
                                           f'and {n_train} training samples'},
        'scores': 'NRMSE = RMS(measured - predicted) / std(measured) over the held-out samples; '
                  'gain = (before - after) / before, before = refitted baseline',
    }
    result['regimes'] = _regime_table(sig, z0, held, {'nominal': F_nom, 'refit': F_ref,
                                                     'extended': F_ext})
    result['residual_psd'] = _psd_summary(sig, F - F_ref, F - F_ext)
    if out_dir is not None:
        out = os.fspath(out_dir)
        os.makedirs(out, exist_ok=True)
        result['model_file'] = _write_and_check_model(out, spec, params, sig, F_ext, result)
        if figures:
            result['figures'] = _figures(out, sig, F_nom, F_ref, F_ext, held, result, z0)
        result['timing_s'] = time.perf_counter() - t_start
        with open(os.path.join(out, 'diagnosis.json'), 'w', encoding='utf-8') as fh:
            json.dump(jsonable(result, nonfinite_as_null=True), fh, indent=2)
        with open(os.path.join(out, 'report.md'), 'w', encoding='utf-8') as fh:
            fh.write(_report(result))
    result['timing_s'] = time.perf_counter() - t_start
    return result


def _baseline_refit(law: Any, theta_nom: tuple[float, ...], fit: Fit, prob: _Problem,
                    nrmse_nominal: float, nrmse_refit: float,
                    rule: SignificanceRule) -> dict[str, Any]:
    units = {'C0': 'N s/m', 'F_const': 'N', 'bcd_level': '-', 'C_lin': 'N s/m'}
    nominal = dict(zip(law.names, theta_nom))
    fitted = {n: fit.params.get(n, nominal[n]) for n in law.names}
    se = {n: (float(fit.se[fit.names.index(n)]) if n in fit.names else None) for n in law.names}
    change = {n: 100.0 * (fitted[n] - nominal[n]) / nominal[n] for n in law.names}
    g = gain(nrmse_nominal, nrmse_refit)
    return {
        'nominal': nominal, 'fitted': fitted, 'se': se, 'change_pct': change, 'units': units,
        'fixed': [n for n in law.names if n not in fit.names],
        'samples': prob.counts,
        'nrmse_nominal': nrmse_nominal, 'nrmse_refit': nrmse_refit, 'gain': g,
    }


def _final_baseline(b: dict[str, Any], values: Mapping[str, float], se: Mapping[str, Any],
                    how: str, rule: SignificanceRule) -> None:
    """Record the baseline parameters that go into the model file (the cause's joint fit).

    Fitted alone, the baseline absorbs part of an unmodelled effect; the values fitted together
    with the named cause are the corrected parameters, and the mismatch verdict uses them: a
    parameter is mismatched when it moved by >= 1 % and >= ``rule.min_z`` standard errors.
    """
    nominal = b['nominal']
    final = {k: float(values.get(k, nominal[k])) for k in nominal}
    change = {k: 100.0 * (final[k] - nominal[k]) / nominal[k] for k in nominal}
    moved = []
    for k in nominal:
        e = se.get(k)
        if e is not None and e > 0.0 and abs(change[k]) >= 1.0 \
                and abs(final[k] - nominal[k]) / e >= rule.min_z:
            moved.append(k)
    b.update({'final': final, 'final_se': {k: se.get(k) for k in nominal},
              'final_change_pct': change, 'final_from': how,
              'mismatch': bool(moved), 'mismatch_params': moved})


def _fit_candidate(eff: Any, prob: _Problem, base_fit: Fit, theta_ref: tuple[float, ...],
                   r_ref: np.ndarray, F_ref: np.ndarray, ic_ref: dict[str, float],
                   n_eff_ref: float, nrmse_ref: float, base: str, case: int, params: Any,
                   rule: SignificanceRule) -> tuple[dict[str, Any], dict[str, Any], np.ndarray]:
    from panto_ros.model.damper_effects import build_extended, model_spec, replay
    sig, law, train, held = prob.sig, prob.law, prob.train, prob.held
    specs = eff.fit_specs()
    enames = list(specs)
    null = {k: eff.NULL.get(k, specs[k].initial) for k in enames}
    start = {k: (null[k] if k in eff.NULL else specs[k].initial) for k in enames}
    # signature of each size parameter: d predict / d p at the null (finite difference)
    P0 = eff.predict(law, theta_ref, start, sig)
    sigs = {}
    for k in eff.NULL:
        s = specs[k]
        h = (s.upper - s.lower) * 1e-4
        p = dict(start)
        p[k] = null[k] + h
        sigs[k] = (eff.predict(law, theta_ref, p, sig) - P0) / h
    # initial sizes: least squares of the refit residual on the signatures (training samples)
    R = r_ref[train] - (P0 - F_ref)[train]
    A = np.column_stack([sigs[k][train] for k in eff.NULL])
    try:
        coef = np.linalg.lstsq(A, R, rcond=None)[0]
    except np.linalg.LinAlgError:  # pragma: no cover
        coef = np.zeros(len(eff.NULL))
    for k, c in zip(eff.NULL, coef):
        s = specs[k]
        start[k] = float(np.clip(null[k] + c, s.lower, s.upper))
    bnames, bx0, blo, bhi, bsc = prob.base_specs(base_fit.params)
    names = bnames + enames
    x0 = bx0 + [start[k] for k in enames]
    lo = blo + [specs[k].lower for k in enames]
    hi = bhi + [specs[k].upper for k in enames]
    sc = bsc + [max(abs(start[k]), (specs[k].upper - specs[k].lower) / 100.0) for k in enames]
    nb = len(bnames)

    def res(p: np.ndarray) -> np.ndarray:
        th = prob.theta(dict(zip(bnames, p[:nb])))
        return (eff.predict(law, th, dict(zip(enames, p[nb:])), sig) - sig.F)[train]

    fit = fit_least_squares(res, x0, lo, hi, names, scale=sc)
    fp = fit.params
    theta = prob.theta({k: fp[k] for k in bnames})
    eparams = eff.to_params({k: fp[k] for k in enames})
    finite = all(math.isfinite(v) for v in eparams.values())
    size_name = eff.SIZE
    z = max((fit.z(k, null[k]) for k in eff.NULL), default=0.0)
    entry: dict[str, Any] = {'name': eff.name, 'kind': eff.kind, 'status': 'fitted',
                             'equation': eff.equation}
    if finite:
        spec = model_spec(base, case, dict(zip(law.names, theta)),
                          [{'name': eff.name, **eparams}])
        model = build_extended(spec, params)
        F_c = replay(model, sig.t, sig.x, sig.v, sig.T)
    else:   # e.g. no compliance at all: the effect is absent
        spec = model_spec(base, case, dict(zip(law.names, theta)))
        F_c = eff.predict(law, theta, {k: fp[k] for k in enames}, sig)
    r = sig.F - F_c
    ic = information_criteria(float(np.dot(r[train], r[train])), int(train.sum()), fit.k,
                              n_eff=n_eff_ref)
    nv = nrmse(sig.F, F_c, held)
    g = gain(nrmse_ref, nv)
    ok, reason = rule.check(nrmse_ref, nv, ic_ref['bic'], ic['bic'], z)
    if not finite:
        ok, reason = False, f'{size_name} is infinite: no effect'
    se = {k: float(fit.se[fit.names.index(k)]) for k in names}
    entry.update({
        'params': eparams, 'fit_params': {k: fp[k] for k in enames},
        'se': {k: se[k] for k in enames}, 'size_param': size_name,
        'size': eparams.get(size_name), 'z_size': z,
        'nrmse_train': nrmse(sig.F, F_c, train), 'nrmse_val': nv, 'gain': g,
        'aic': ic['aic'], 'bic': ic['bic'], 'delta_aic': ic['aic'] - ic_ref['aic'],
        'delta_bic': ic['bic'] - ic_ref['bic'], 'k': fit.k, 'n_eff': n_eff_ref,
        'significant': ok, 'reason': reason,
        'baseline': dict(zip(law.names, theta)),
        'baseline_se': {k: (se[k] if k in se else None) for k in law.names}, 'nfev': fit.nfev,
        'evidence': _evidence(eff.name, prob, r_ref, F_ref, sigs),
    })
    return entry, spec, F_c


def _evidence(name: str, prob: _Problem, r: np.ndarray, F_ref: np.ndarray,
              sigs: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """What in the refitted baseline's residual points to an effect (no fitting)."""
    sig = prob.sig
    ev: dict[str, Any] = {}
    for k, s in sigs.items():
        ev[f'corr_signature_{k}'] = _corr(r, s)
    if name == 'coulomb_friction':
        ev['corr_sign_xdot'] = _corr(r, np.sign(sig.v))
        ev['text'] = 'residual follows sign(xdot): a constant force opposing the motion'
    elif name == 'series_compliance':
        dt = np.diff(sig.t, prepend=sig.t[0])
        ev['residual_work_J'] = float(np.sum(r * sig.v * dt))
        ev['text'] = ('residual follows -(dF/dxdot) Fdot: the force lags the stroke where the '
                      'damping is steep (hysteresis; negative residual work = less dissipated)')
    elif name == 'fluid_inertia':
        ev['corr_xddot'] = _corr(r, sig.a)
        ev['text'] = 'residual follows the stroke acceleration'
    elif name == 'sensor_delay':
        ev['xcorr_lag_s'] = _xcorr_lag(sig.F, F_ref, float(np.median(np.diff(sig.t))))
        ev['text'] = 'the measured force trails the predicted one by a constant time'
    elif name == 'gas_spring':
        ev['mean_residual_N'] = float(np.mean(r))
        ev['corr_x'] = _corr(r, sig.x)
        ev['text'] = ('a force offset and a force growing with the stroke (a load-cell offset '
                      'looks the same as the preload)')
    elif name == 'temperature_viscosity' and sig.T is not None:
        ev['corr_temperature'] = _corr(r * np.sign(sig.v), sig.T)
        # viscous-force factor per temperature third: r ~ (f - 1) F_visc
        k = 'b'
        s = -sigs[k] if k in sigs else None
        bands = []
        if s is not None:
            edges = np.quantile(sig.T, [0.0, 1 / 3, 2 / 3, 1.0])
            for i in range(3):
                m = (sig.T >= edges[i]) & (sig.T <= edges[i + 1])
                Tm = float(np.mean(sig.T[m]))
                dT = Tm - 20.0
                fv = s[m] / dT if abs(dT) > 1e-6 else None
                if fv is not None and float(np.dot(fv, fv)) > 0.0:
                    bands.append({'T_mean_degC': Tm,
                                  'viscous_factor': 1.0 + float(np.dot(r[m], fv) / np.dot(fv, fv))})
        ev['viscous_factor_by_temperature'] = bands
        ev['text'] = 'the viscous force is larger in cold oil and smaller in warm oil'
    return ev


def _regime_table(sig: Any, z0: float, held: np.ndarray,
                  preds: Mapping[str, np.ndarray]) -> list[dict[str, Any]]:
    masks = regime_masks(sig.x, sig.v, z0)
    scale = float(np.std(sig.F[held]))
    rows = []
    for name in REGIMES:
        m = masks[name] & held
        row: dict[str, Any] = {'regime': name, 'samples': int(m.sum())}
        for label, P in preds.items():
            if m.any():
                e = sig.F[m] - P[m]
                row[f'rms_{label}_N'] = float(np.sqrt(np.mean(e ** 2)))
                row[f'bias_{label}_N'] = float(np.mean(e))
                row[f'nrmse_{label}'] = float(np.sqrt(np.mean(e ** 2)) / scale) if scale > 0 else math.nan
            else:
                row[f'rms_{label}_N'] = row[f'bias_{label}_N'] = row[f'nrmse_{label}'] = None
        rows.append(row)
    return rows


def _welch(sig: Any, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import welch
    fs = 1.0 / float(np.median(np.diff(sig.t)))
    nper = int(min(4096, max(256, r.size // 8)))
    return welch(r, fs=fs, nperseg=nper)


def _psd_summary(sig: Any, r_before: np.ndarray, r_after: np.ndarray) -> dict[str, Any]:
    f, p0 = _welch(sig, r_before)
    _, p1 = _welch(sig, r_after)
    band = f > 0.2
    i = int(np.argmax(np.where(band, p0, -np.inf)))
    return {'peak_hz_before': float(f[i]), 'peak_psd_before_N2_per_Hz': float(p0[i]),
            'psd_at_that_frequency_after_N2_per_Hz': float(p1[i]),
            'rms_before_N': float(np.sqrt(np.mean(r_before ** 2))),
            'rms_after_N': float(np.sqrt(np.mean(r_after ** 2))),
            'method': f'scipy.signal.welch, {min(4096, max(256, r_before.size // 8))}-sample segments'}


def _write_and_check_model(out: str, spec: Mapping[str, Any], params: Any, sig: Any,
                           F_ext: np.ndarray, result: Mapping[str, Any]) -> dict[str, Any]:
    """Write model.yaml, load it back through make_damper, replay and compare."""
    from panto_ros.model.damper import make_damper
    from panto_ros.model.damper_effects import replay, write_model_file
    path = os.path.join(out, 'model.yaml')
    comment = (f'written by panto diagnose --level damper: cause {result["cause"]}\n'
               f'overrides: calibrated to the record {result["data"]["source"]} (baseline refit)\n'
               f'load with: panto run SCENARIO --damper {path}')
    write_model_file(path, spec, comment=comment)
    model = make_damper(path, params)
    F_back = replay(model, sig.t, sig.x, sig.v, sig.T)
    dev = float(np.max(np.abs(F_back - F_ext)))
    ok = dev <= 1e-6 * max(1.0, float(np.max(np.abs(F_ext))))
    return {'path': path, 'reloaded_by': 'panto_ros.model.damper.make_damper',
            'max_deviation_N': dev, 'ok': bool(ok),
            'describe': model.describe()}


def _figures(out: str, sig: Any, F_nom: np.ndarray, F_ref: np.ndarray, F_ext: np.ndarray,
             held: np.ndarray, result: Mapping[str, Any], z0: float) -> list[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    t = sig.t
    n = t.size
    step = max(1, n // 20000)
    sl = slice(None, None, step)
    cause = result['cause']
    lab_ext = f'extended ({cause})' if cause != 'none' else 'refitted baseline'
    paths = []
    # 1. overlay: whole record and a zoom on the worst held-out second of the baseline
    r_ref = sig.F - F_ref
    dt = float(np.median(np.diff(t)))
    w = int(round(2.0 / dt))
    score = np.convolve(np.where(held, r_ref ** 2, 0.0), np.ones(min(w, n)), mode='same')
    c = int(np.argmax(score))
    z = slice(max(0, c - w // 2), min(n, c + w // 2))
    fig, ax = plt.subplots(3, 1, figsize=(11, 10))
    ax[0].plot(t[sl], sig.F[sl], color='0.6', lw=0.6, label='measured')
    ax[0].plot(t[sl], F_nom[sl], lw=0.7, label='baseline (nominal)')
    ax[0].plot(t[sl], F_ext[sl], lw=0.7, label=lab_ext)
    ax[0].set(xlabel='t [s]', ylabel='F [N]', title='damper force: measured vs simulated')
    ax[0].legend(loc='upper right', fontsize=8)
    ax[1].plot(t[z], sig.F[z], color='0.5', lw=0.8, label='measured')
    ax[1].plot(t[z], F_nom[z], lw=1.0, label='baseline (nominal)')
    ax[1].plot(t[z], F_ref[z], lw=1.0, ls='--', label='baseline (refitted)')
    ax[1].plot(t[z], F_ext[z], lw=1.0, label=lab_ext)
    ax[1].set(xlabel='t [s]', ylabel='F [N]', title='zoom: largest held-out baseline residual')
    ax[1].legend(loc='upper right', fontsize=8)
    ax[2].plot(sig.x[z] * 1e3, sig.F[z], color='0.5', lw=0.8, label='measured')
    ax[2].plot(sig.x[z] * 1e3, F_ref[z], lw=1.0, ls='--', label='baseline (refitted)')
    ax[2].plot(sig.x[z] * 1e3, F_ext[z], lw=1.0, label=lab_ext)
    if sig.x[z].min() - 0.002 < z0 < sig.x[z].max() + 0.002:
        ax[2].axvline(z0 * 1e3, color='k', lw=0.5, ls=':', label='start of b-c-d')
    ax[2].set(xlabel='x [mm]', ylabel='F [N]', title='F-x loops (zoom)')
    ax[2].legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, 'overlay.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    # 2. residuals before and after
    fig, ax = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for a, rr, lab in ((ax[0], r_ref, 'before: refitted baseline'),
                       (ax[1], sig.F - F_ext, f'after: {lab_ext}')):
        a.plot(t[sl], rr[sl], lw=0.5)
        a.plot(t[held][::step], rr[held][::step], '.', ms=0.8, color='C3', label='held-out')
        a.set(ylabel='measured - model [N]', title=f'residual {lab}')
        a.legend(loc='upper right', fontsize=8)
    ax[1].set_xlabel('t [s]')
    fig.tight_layout()
    paths.append(os.path.join(out, 'residuals.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    # 3. residual PSD
    f, p0 = _welch(sig, r_ref)
    _, p1 = _welch(sig, sig.F - F_ext)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogy(f, p0, label='before (refitted baseline)')
    ax.semilogy(f, p1, label=f'after ({lab_ext})')
    ax.set(xlabel='f [Hz]', ylabel='PSD [N^2/Hz]', xlim=(0, min(60.0, f[-1])),
           title='residual power spectral density (Welch)')
    ax.legend()
    fig.tight_layout()
    paths.append(os.path.join(out, 'psd.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    # 4. force-velocity
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot(sig.v[sl], sig.F[sl], '.', ms=1, color='0.6', label='measured')
    ax.plot(sig.v[sl], F_nom[sl], '.', ms=1, label='baseline (nominal)')
    ax.plot(sig.v[sl], F_ext[sl], '.', ms=1, label=lab_ext)
    ax.set(xlabel='xdot [m/s]', ylabel='F [N]', title='force-velocity characteristic')
    ax.legend(markerscale=8, fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, 'force_velocity.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    # 5. ranking
    rows = [r for r in result['ranking'] if r['status'] == 'fitted']
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.barh([r['name'] for r in rows], [r['nrmse_val'] for r in rows],
            color=['C2' if r['significant'] else 'C7' for r in rows])
    ax.axvline(result['nrmse_before'], color='k', ls='--', lw=1, label='refitted baseline')
    ax.axvline(result['nrmse_before'] * (1 - result['significance_rule']['min_gain']), color='C3',
               ls=':', lw=1, label='significance threshold')
    ax.set(xlabel='held-out NRMSE [-]', title='candidate effects (green: significant)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out, 'ranking.png'))
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)
    return paths


def _fmt(v: Any, spec: str = '.4g') -> str:
    if v is None:
        return '-'
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def _report(d: Mapping[str, Any]) -> str:
    from panto_ros.model.damper_effects import EFFECTS
    L = ['# Damper diagnosis', '']
    data = d['data']
    L.append(f"Record `{data['source']}` ({data['format']}): {data['samples']} samples, "
             f"{data['duration_s']:.1f} s at {data['rate_hz']:.0f} Hz; xdot "
             f"{d['preprocessing']['xdot']}. Baseline `{d['base']}`, case {d['case']}.")
    L.append('')
    if d['cause'] == 'none':
        L.append('**Cause: none** -- no candidate effect passes the significance rule; the '
                 'refitted baseline is the model.')
    else:
        eff = EFFECTS[d['cause']]
        ps = ', '.join(f'{k} = {_fmt(v)} {eff.PARAMS[k].unit}' for k, v in d['params'].items())
        L.append(f"**Cause: `{d['cause']}`** ({eff.kind}; `{eff.equation}`), {ps}.")
        if eff.kind == 'measurement':
            L.append('')
            L.append('This is a property of the measurement chain, not of the damper: the model '
                     'file reproduces the measured force; to simulate the damper alone, drop the '
                     'effect.')
    L += ['', f"Held-out NRMSE: nominal baseline {d['nrmse_nominal']:.4f}, refitted baseline "
              f"(before) {d['nrmse_before']:.4f}, extended (after) {d['nrmse_after']:.4f}; "
              f"gain {100 * d['gain']:.1f} % (vs nominal {100 * d['gain_vs_nominal']:.1f} %).", '']
    L += ['## Baseline re-fit', '']
    b = d['baseline_refit']
    L.append(f"| parameter | nominal | fitted alone | corrected ({b['final_from']}) | std. error | change |")
    L.append('|---|---|---|---|---|---|')
    for k in b['nominal']:
        L.append(f"| {k} [{b['units'][k]}] | {_fmt(b['nominal'][k])} | {_fmt(b['fitted'][k])} | "
                 f"{_fmt(b['final'][k])} | {_fmt(b['final_se'][k])} | {b['final_change_pct'][k]:+.1f} % |")
    L.append('')
    if b['fixed']:
        L.append(f"Not exercised by the record (kept nominal): {', '.join(b['fixed'])}.")
    verdict = f"yes ({', '.join(b['mismatch_params'])})" if b['mismatch'] else 'no'
    L.append(f"Parameter mismatch: {verdict}"
             f" -- held-out NRMSE of the baseline {b['nrmse_nominal']:.4f} (nominal) -> "
             f"{b['nrmse_refit']:.4f} (fitted alone). The corrected values go into model.yaml.")
    L += ['', '## Candidate effects', '',
          '| rank | effect | size | z | held-out NRMSE | gain | dBIC | significant | reason |',
          '|---|---|---|---|---|---|---|---|---|']
    for r in d['ranking']:
        if r['status'] != 'fitted':
            L.append(f"| {r['rank']} | {r['name']} | - | - | - | - | - | no | {r['reason']} |")
            continue
        L.append(f"| {r['rank']} | {r['name']} | {r['size_param']} = {_fmt(r['size'])} | "
                 f"{r['z_size']:.1f} | {r['nrmse_val']:.4f} | {100 * r['gain']:.1f} % | "
                 f"{r['delta_bic']:.1f} | {'yes' if r['significant'] else 'no'} | {r['reason']} |")
    L += ['', 'Evidence (from the refitted baseline residual, before any fit):', '']
    for r in d['ranking']:
        if r['status'] == 'fitted':
            ev = {k: v for k, v in r['evidence'].items() if k != 'text'}
            items = ', '.join(f'{k} = {_fmt(v, ".3g") if not isinstance(v, list) else v}'
                              for k, v in ev.items())
            L.append(f"- `{r['name']}`: {r['evidence'].get('text', '')} ({items})")
    L += ['', f"Significance rule: {d['significance_rule']['text']}.", '',
          '## Error per regime (held-out samples)', '',
          '| regime | samples | RMS nominal [N] | RMS refit [N] | RMS extended [N] | bias refit [N] |',
          '|---|---|---|---|---|---|']
    for row in d['regimes']:
        L.append(f"| {row['regime']} | {row['samples']} | {_fmt(row['rms_nominal_N'], '.2f')} | "
                 f"{_fmt(row['rms_refit_N'], '.2f')} | {_fmt(row['rms_extended_N'], '.2f')} | "
                 f"{_fmt(row['bias_refit_N'], '.2f')} |")
    p = d['residual_psd']
    L += ['', f"Residual PSD: largest peak before at {p['peak_hz_before']:.2f} Hz "
              f"({p['peak_psd_before_N2_per_Hz']:.3g} N^2/Hz, after "
              f"{p['psd_at_that_frequency_after_N2_per_Hz']:.3g}); RMS {p['rms_before_N']:.2f} N -> "
              f"{p['rms_after_N']:.2f} N.", '']
    if 'model_file' in d:
        mf = d['model_file']
        L += ['## Model file', '', f"`{mf['path']}` (reloaded through make_damper: "
              f"{'identical' if mf['ok'] else 'DIFFERENT'}, max deviation {mf['max_deviation_N']:.2g} N). "
              f"Use it with `panto run SCENARIO --damper {mf['path']}`, or as the damper_node "
              'parameter `damper_model`.', '']
    if d.get('figures'):
        L += ['## Figures', '']
        L += [f'![{os.path.basename(f)}]({os.path.basename(f)})' for f in d['figures']]
        L.append('')
    L += ['## Method', '', f"{d['scores']}. {d['preprocessing']['split']}.", '']
    return '\n'.join(L)



# ---------------------------------------------------------------------------------------------
# CLI

def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto diagnose``."""
    p.add_argument('data', help='damper: CSV (t, x, force[, xdot, temperature]) or rosbag2 folder; '
                                'pantograph: runs.yaml index, its folder, a CSV or a bag')
    p.add_argument('--level', choices=('damper', 'pantograph'), default='damper')
    p.add_argument('--out', required=True, help='output folder (diagnosis.json, report.md, '
                                                'model.yaml, PNGs)')
    p.add_argument('--base', default='simplified', help='damper baseline: simplified | full | linear')
    p.add_argument('--case', type=int, default=None, help='damper case 1|2|3 (default: parameter file)')
    p.add_argument('--params', default=None, help='parameter file (default: config/pantograph.yaml)')
    p.add_argument('--sg-window', type=float, default=SG_WINDOW_S,
                   help=f'Savitzky-Golay window for xdot and Fdot [s] (default {SG_WINDOW_S})')
    p.add_argument('--no-figures', action='store_true', help='skip the PNGs')
    p.add_argument('--allow-partial', action='store_true',
                   help='diagnose what can be read from a truncated bag instead of refusing it')
    p.add_argument('--scenario', default=None,
                   help='pantograph: scenario of a single CSV or bag (raising | operating | lowering)')
    p.add_argument('--speed', type=float, default=None, help='pantograph: speed of a single run [km/h]')
    p.add_argument('--seed', type=int, default=0, help='pantograph: seed of the held-out choice')
    from panto_ros.outdir import add_overwrite_argument
    add_overwrite_argument(p)


def main(args: argparse.Namespace) -> int:
    """``panto diagnose``: write the diagnosis and print its headline."""
    from panto_ros.analysis import recording
    from panto_ros.model.params import load_params
    from panto_ros.outdir import check_out_dir, prepare_out_dir
    inputs = (args.data, args.params)
    check_out_dir(args.out, overwrite=args.overwrite, inputs=inputs)
    if args.level == 'pantograph':
        try:
            from panto_ros.analysis.diagnose_pantograph import diagnose_pantograph
        except ImportError as err:
            raise ScenarioError(f'pantograph level not available ({err})') from None
        runs = recording.read_pantograph_runs(args.data, scenario=args.scenario,
                                              speed_kmh=args.speed, allow_partial=args.allow_partial)
        prepare_out_dir(args.out, overwrite=args.overwrite, inputs=inputs)
        d = diagnose_pantograph(runs, args.out, seed=args.seed,
                                params=load_params(args.params, case=args.case),
                                figures=not args.no_figures)
    else:
        data = args.data
        if os.path.isdir(data) and os.path.exists(os.path.join(data, 'damper.csv')):
            data = os.path.join(data, 'damper.csv')   # the folder `panto synth --out DIR` wrote
        rec = recording.read_damper_recording(data, allow_partial=args.allow_partial)
        params = load_params(args.params)
        prepare_out_dir(args.out, overwrite=args.overwrite, inputs=inputs)
        d = diagnose_damper(rec, args.out, base=args.base, case=args.case, params=params,
                            sg_window_s=args.sg_window, figures=not args.no_figures)
    ps = ', '.join(f'{k} = {v:.4g}' for k, v in (d.get('params') or {}).items())
    print(f"cause: {d['cause']}" + (f' ({ps})' if ps else ''))
    print(f"held-out NRMSE {d['nrmse_before']:.4f} -> {d['nrmse_after']:.4f} "
          f"(gain {100 * d['gain']:.1f} %)")
    print(f"wrote {os.path.join(args.out, 'diagnosis.json')}, report.md, model.yaml")
    return 0
