"""Step 6: is anything left?  The residual of the chosen model against the noise floor.

On the held-out samples the residual's mean square is compared with the noise floor
(:mod:`.noise`) overall, per regime (direction x stroke zone x |xdot| band), per frequency band
(Welch PSD against the floor's own PSD: a synthetic perfect-model residual, coloured where the
rate is a filtered derivative) and by correlation with x, xdot,
xddot, sign(xdot) and xdot|xdot| (significant beyond ``Z_CORR`` / sqrt(n_eff)).  Structure
remains -- verdict ``unexplained`` -- when the overall excess over the floor exceeds
``MIN_EXCESS`` of the floor AND one regime or band carries an excess above ``MIN_LOCAL``
times the floor (so the unexplained part sits somewhere in particular).  Samples slower than
``v_low`` (3 x the rate noise, or 3 x a relief knee sharper than 3 mm/s) are left out, and so
are the caller's ``set_aside`` masks (the zone entry, a regime whose baseline parameter was not
fitted), each reported with its own excess.  Where it sits is
reported: the worst regime with its velocity range, the worst frequency band, the strongest
correlation.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from panto_ros.analysis.fitting import effective_n
from panto_ros.diagnosis.signals import SPEED_BANDS

MIN_EXCESS = 0.30
"""Overall held-out excess over the floor [-] that counts as structure (30 % of the floor)."""
MIN_LOCAL = 1.0
"""Excess of the worst regime or band [-, times the floor's mean square there]."""
MIN_REGIME_SAMPLES = 200
BANDS_HZ = ((0.0, 1.0), (1.0, 3.0), (3.0, 8.0), (8.0, 20.0), (20.0, 50.0), (50.0, 200.0))
Z_CORR = 4.0


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    a = a - a.mean()
    b = b - b.mean()
    den = math.sqrt(float(np.dot(a, a)) * float(np.dot(b, b)))
    return float(np.dot(a, b) / den) if den > 0.0 else 0.0


def regimes(sig: Any, z0: float, held: np.ndarray, r: np.ndarray,
            floor_local: np.ndarray) -> list[dict[str, Any]]:
    """Excess of the residual per direction x zone x speed band (held-out samples)."""
    out = []
    v, x = sig.v, sig.x
    for direction, dm in (('extension', v >= 0), ('compression', v < 0)):
        for zone, zm in (('a-b', x < z0), ('b-c-d', x >= z0)):
            for lo, hi in SPEED_BANDS:
                m = held & dm & zm & (np.abs(v) >= lo) & (np.abs(v) < hi)
                n = int(m.sum())
                if n < MIN_REGIME_SAMPLES:
                    continue
                ms = float(np.mean(r[m] ** 2))
                fl = float(np.mean(floor_local[m]))
                out.append({'direction': direction, 'zone': zone,
                            'speed_m_s': [lo, None if math.isinf(hi) else hi], 'samples': n,
                            'rms_N': math.sqrt(ms), 'floor_rms_N': math.sqrt(fl),
                            'bias_N': float(np.mean(r[m])), 'excess': ms / fl - 1.0})
    return out


def _trap(p: np.ndarray, f: np.ndarray) -> float:
    return float(np.trapezoid(p, f) if hasattr(np, 'trapezoid') else np.trapz(p, f))


def bands(r: np.ndarray, fs: float, floor_ms: float,
          floor_series: np.ndarray | None = None) -> list[dict[str, Any]]:
    """Residual power per frequency band against the floor: the Welch PSD of ``floor_series``
    (a synthetic residual of a perfect model: force noise plus the model's response to the
    input noise, gated like ``r``; coloured where xdot is a filtered derivative and a sharp
    knee turns it into force) scaled to ``floor_ms``, or a white floor of that mean square."""
    from scipy.signal import welch
    nper = int(min(4096, max(256, r.size // 8)))
    f, p = welch(r, fs=fs, nperseg=nper)
    pf = None
    if floor_series is not None:
        _, pf = welch(floor_series, fs=fs, nperseg=nper)
        tot = _trap(pf, f)
        pf = pf * (floor_ms / tot) if tot > 0 else None
    level = 2.0 * floor_ms / fs                    # one-sided white PSD of the floor [N^2/Hz]
    out = []
    for lo, hi in BANDS_HZ:
        m = (f >= lo) & (f < min(hi, fs / 2))
        if not m.any():
            continue
        pw = _trap(p[m], f[m])
        if pf is not None:
            fl = _trap(pf[m], f[m])
        else:
            fl = level * float(f[m][-1] - f[m][0] + (f[1] - f[0]))
        out.append({'band_hz': [lo, hi], 'power_N2': pw, 'floor_N2': fl,
                    'excess': pw / fl - 1.0 if fl > 0 else math.inf})
    return out


def _excess_of(m: np.ndarray, r: np.ndarray, floor_local: np.ndarray) -> dict[str, Any]:
    n = int(m.sum())
    if n == 0:
        return {'samples': 0}
    ms, fl = float(np.mean(r[m] ** 2)), float(np.mean(floor_local[m]))
    return {'samples': n, 'rms_N': math.sqrt(ms), 'floor_rms_N': math.sqrt(fl),
            'excess': ms / fl - 1.0 if fl > 0 else math.inf}


def judge(sig: Any, z0: float, held_all: np.ndarray, r: np.ndarray, floor_local: np.ndarray,
          v_low: float, floor_series: np.ndarray | None = None,
          set_aside: Mapping[str, np.ndarray] | None = None) -> dict[str, Any]:
    """The verdict on the residual ``r`` = measured - model (see the module docstring);
    samples slower than ``v_low`` [m/s] are left out (there the measured rate cannot resolve
    the direction, or a relief knee sharper than the noise: the residual says nothing).
    ``set_aside`` names masks of samples that are not judged but reported with their own
    excess under ``set_aside`` (the zone entry: :func:`panto_ros.diagnosis.damper`)."""
    held = held_all & (np.abs(sig.v) >= v_low)
    aside = {}
    for name, m in (set_aside or {}).items():
        aside[name] = _excess_of(held & m, r, floor_local)
        held = held & ~m
    floor_ms = float(np.mean(floor_local[held]))
    ms = float(np.mean(r[held] ** 2))
    excess = ms / floor_ms - 1.0
    reg = regimes(sig, z0, held, r, floor_local)
    fs = 1.0 / float(np.median(np.diff(sig.t)))
    # PSD of the held-out residual: zero the training samples (a gated copy keeps the time base)
    rb = np.where(held, r, 0.0) / math.sqrt(max(held.mean(), 1e-9))
    fb = None
    if floor_series is not None:
        fb = np.where(held, floor_series, 0.0) / math.sqrt(max(held.mean(), 1e-9))
    bnd = bands(rb, fs, floor_ms, fb)
    n_eff = effective_n(r[held])
    thr = Z_CORR / math.sqrt(max(n_eff, 2.0))
    cor = {}
    for name, s in (('x', sig.x), ('xdot', sig.v), ('xddot', sig.a), ('sign(xdot)', np.sign(sig.v)),
                    ('xdot|xdot|', sig.v * np.abs(sig.v))):
        cor[name] = _corr(r[held], s[held])
    worst_reg = max(reg, key=lambda q: q['excess'] * q['samples'] ** 0.5, default=None)
    worst_band = max(bnd, key=lambda q: q['power_N2'] - q['floor_N2'], default=None)
    strong = {k: c for k, c in cor.items() if abs(c) > thr}
    local = ((worst_reg is not None and worst_reg['excess'] > MIN_LOCAL)
             or (worst_band is not None and worst_band['excess'] > MIN_LOCAL))
    unexplained = bool(excess > MIN_EXCESS and local)
    where = {}
    if worst_reg is not None:
        lo, hi = worst_reg['speed_m_s']
        where['regime'] = (f"{worst_reg['direction']} {worst_reg['zone']}, |xdot| "
                           f"{1e3 * lo:.0f}-{'inf' if hi is None else f'{1e3 * hi:.0f}'} mm/s")
        where['regime_excess'] = worst_reg['excess']
    if worst_band is not None:
        where['band_hz'] = worst_band['band_hz']
        where['band_excess'] = worst_band['excess']
    if strong:
        k = max(strong, key=lambda q: abs(strong[q]))
        where['correlated_with'] = k
        where['correlation'] = strong[k]
    return {'unexplained': unexplained, 'held_rms_N': math.sqrt(ms), 'v_low_m_s': v_low,
            'floor_rms_N': math.sqrt(floor_ms), 'excess_over_floor': excess,
            'where': where, 'regimes': reg, 'bands': bnd, 'correlations': cor,
            'correlation_threshold': thr, 'set_aside': aside,
            'rule': (f'unexplained when the held-out mean square exceeds the noise floor by > '
                     f'{100 * MIN_EXCESS:.0f} % AND a regime or frequency band exceeds its floor '
                     f'by > {100 * MIN_LOCAL:.0f} %')}
