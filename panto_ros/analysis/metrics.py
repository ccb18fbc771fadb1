"""Metrics of a run: the paper's indices for raising, operating, lowering and pulse responses.

Definitions (chosen where the paper is not explicit, and used everywhere):

* **Contact-force bins** (Sect. 3.3.2): shares of samples in < 50, 50-60, 60-80, 80-90 and > 90 N;
  "normal" is 60-80 N inclusive, "extreme" is > 90 N or < 50 N.  Computed over the scenario's
  window (spans 5-7 for the operating study).
* **EN 50317 statistics** (as EN 50317/50318 report them): mean F_m, standard deviation sigma,
  statistical maximum/minimum F_m +- 3 sigma, actual maximum/minimum, and the loss-of-contact
  share (samples with F_c <= 0; the standard counts arcing time, a lumped model can only count
  the time without contact).
* **Raising** (Fig. 8): ``first_contact_time`` the first sample with F_c > 0;
  ``raising_time`` the time from the start after which F_c stays inside 60-80 N to the end of the
  run (NaN when it never settles: reported, not hidden); ``stabilisation_time`` the same time
  counted from the first contact; ``max_contact_force``.
* **Lowering** (Fig. 19): ``t1`` the time the damper spends in section a-b (from the start until
  its stroke enters the shielding zone b-c-d), ``t2`` the time from then until joint E first
  touches the base stop, ``t_total = t1 + t2``; ``max_acceleration_g`` the largest |y_e_ddot|
  before the impact, ``max_impact_acceleration_g`` the largest |y_e_ddot| from the impact on,
  both in g; ``impact_speed`` |y_e_dot| at the first touch [m/s]; ``max_damper_force`` [N].
* **Pulse responses** (Figs. 9-10): ``settling_time_force`` / ``settling_time_height``: the
  last time after the pulse at which the signal leaves a band of +-2 % of F_u (force) or
  +-0.5 mm (height) around its final value.
* **Vertical momentum** (Fig. 18): sum of m v_y over the links and the head,
  ``p = (G_f(alpha) / g) alpha_dot + m_h y_h_dot`` [kg m/s]; the link part follows from Eq. 7:
  U = g sum m_i y_i, so dU/dalpha = g sum m_i dy_i/dalpha = G_f and sum m_i y_i_dot =
  (G_f / g) alpha_dot.
* **Spectra**: dominant PSD peaks (:mod:`panto_ros.analysis.spectra`) of F_c, y_h, y_e_dot and
  y_e_ddot over the spectral window: the metrics window for operating, the time after the pulse
  for pulse responses, the whole run for raising and lowering.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from panto_ros.errors import DataError
from panto_ros.model.params import G

BINS = ((-math.inf, 50.0, 'lt50'), (50.0, 60.0, '50_60'), (60.0, 80.0, '60_80'),
        (80.0, 90.0, '80_90'), (90.0, math.inf, 'gt90'))
NORMAL_BAND = (60.0, 80.0)
"""Normal contact-force band [N] (Sect. 3.3.2, ref. [27])."""
EXTREME_LIMITS = (50.0, 90.0)
"""Below the first or above the second [N] is "extreme" (Sect. 3.3.2)."""
SPECTRAL_SIGNALS = ('F_c', 'y_h', 'y_e_dot', 'y_e_ddot')
"""Series whose dominant PSD peaks every run reports."""


def _f(v: Any) -> Any:
    """JSON-friendly float (NaN stays NaN; json writes it as NaN, our reader accepts it)."""
    return float(v)


def _check_series(name: str, a: Any) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 1 or len(a) == 0:
        raise DataError(f'{name}: expected a non-empty 1-D series, got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise DataError(f'{name}: {np.count_nonzero(~np.isfinite(a))} non-finite samples')
    return a


def en50317_stats(F: np.ndarray) -> dict[str, float]:
    """Contact-force statistics as EN 50317/50318 report them.

    Parameters
    ----------
    F : ndarray, shape (n,)
        Contact force [N], uniformly sampled over the assessment window.

    Returns
    -------
    dict
        ``mean`` F_m [N], ``std`` sigma [N] (population), ``stat_max`` F_m + 3 sigma [N],
        ``stat_min`` F_m - 3 sigma [N], ``actual_max``, ``actual_min`` [N],
        ``loss_of_contact_share`` [%] of samples with F <= 0.

    Raises
    ------
    DataError
        For an empty or non-finite series.
    """
    F = _check_series('contact force', F)
    mean, std = float(F.mean()), float(F.std())
    return {'mean': mean, 'std': std, 'stat_max': mean + 3.0 * std, 'stat_min': mean - 3.0 * std,
            'actual_max': float(F.max()), 'actual_min': float(F.min()),
            'loss_of_contact_share': _f(100.0 * np.count_nonzero(F <= 0.0) / len(F))}


def contact_force_stats(F: np.ndarray) -> dict[str, float]:
    """Mean, std, max, min, bin shares [%] and EN 50317 statistics of a contact force [N].

    Keys: ``mean``, ``std``, ``max``, ``min`` (actual extremes), ``share_lt50``,
    ``share_50_60``, ``share_60_80``, ``share_80_90``, ``share_gt90``, ``share_normal``
    (= 60-80 N), ``share_extreme`` (< 50 N or > 90 N), ``loss_of_contact_share``, and from
    :func:`en50317_stats` ``stat_max``, ``stat_min`` (F_m +- 3 sigma).
    """
    F = _check_series('contact force', F)
    return {k: float(v[0]) for k, v in contact_force_stats_rows(F[None, :]).items()}


def contact_force_stats_rows(F: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`contact_force_stats` of every row of F (shape (cases, samples)) at once, arrays
    of shape (cases,) -- the same numbers (each row is reduced as the 1-D series would be)."""
    F = np.ascontiguousarray(F, dtype=float)
    if F.ndim != 2 or F.shape[1] == 0:
        raise DataError(f'contact force: expected (cases, samples) with samples > 0, got {F.shape}')
    if not np.all(np.isfinite(F)):
        raise DataError(f'contact force: {np.count_nonzero(~np.isfinite(F))} non-finite samples')
    n = F.shape[1]
    mean, std = F.mean(axis=1), F.std(axis=1)

    def share(mask: np.ndarray) -> np.ndarray:
        return 100.0 * np.count_nonzero(mask, axis=1) / n
    out = {'mean': mean, 'std': std, 'max': F.max(axis=1), 'min': F.min(axis=1)}
    out['share_lt50'] = share(F < 50.0)
    out['share_50_60'] = share((F >= 50.0) & (F < 60.0))
    out['share_60_80'] = share((F >= 60.0) & (F <= 80.0))
    out['share_80_90'] = share((F > 80.0) & (F <= 90.0))
    out['share_gt90'] = share(F > 90.0)
    out['share_normal'] = out['share_60_80']
    out['share_extreme'] = out['share_lt50'] + out['share_gt90']
    out['loss_of_contact_share'] = share(F <= 0.0)
    out['stat_max'] = mean + 3.0 * std
    out['stat_min'] = mean - 3.0 * std
    return out


def stabilisation_time(t: np.ndarray, F: np.ndarray, band: tuple[float, float] = NORMAL_BAND
                       ) -> float:
    """Time [s] from the first contact until F_c stays inside ``band`` to the end of the run.

    Returns NaN when there is no contact, or when F_c is outside the band at the last sample
    (not settled within the run); 0 when it is inside the band from the first contact on.
    """
    t = _check_series('time', t)
    F = _check_series('contact force', F)
    idx = np.flatnonzero(F > 0.0)
    if len(idx) == 0:
        return math.nan
    first = idx[0]
    outside = np.flatnonzero((F[first:] < band[0]) | (F[first:] > band[1])) + first
    if len(outside) == 0:
        return 0.0
    if outside[-1] >= len(F) - 1:
        return math.nan
    return _f(t[outside[-1] + 1] - t[first])


def raising_metrics(t: np.ndarray, F: np.ndarray) -> dict[str, float]:
    """Raising indices of Fig. 8 (see the module docstring)."""
    t = _check_series('time', t)
    F = _check_series('contact force', F)
    idx = np.flatnonzero(F > 0.0)
    first = _f(t[idx[0]]) if len(idx) else math.nan
    outside = np.flatnonzero((F < 60.0) | (F > 80.0))
    if len(idx) == 0:
        raising = math.nan
    elif len(outside) == 0:
        raising = _f(t[0])
    elif outside[-1] >= len(F) - 1:
        raising = math.nan
    else:
        raising = _f(t[outside[-1] + 1])
    return {'first_contact_time': first, 'raising_time': raising,
            'stabilisation_time': stabilisation_time(t, F), 'max_contact_force': _f(F.max())}


def lowering_metrics(t: np.ndarray, x: np.ndarray, y_e: np.ndarray, a_e: np.ndarray,
                     zone_start: float, y_stop: float, v_e: np.ndarray | None = None,
                     F_d: np.ndarray | None = None) -> dict[str, float]:
    """Lowering indices of Fig. 19 (see the module docstring for the definitions).

    Parameters
    ----------
    t : ndarray
        Time [s].
    x : ndarray
        Damper stroke [m] (Eq. 43).
    y_e, a_e : ndarray
        Height of E [m] and its acceleration [m/s^2].
    zone_start : float
        Stroke where b-c-d begins [m] (``s_a / 2 - s1``).
    y_stop : float
        Height of E at which it touches the base stop [m].
    v_e, F_d : ndarray, optional
        Velocity of E [m/s] and damper force [N], for ``impact_speed`` and
        ``max_damper_force`` (NaN without them).
    """
    i_b = np.flatnonzero(x >= zone_start)
    i_imp = np.flatnonzero(y_e <= y_stop)
    t1 = _f(t[i_b[0]] - t[0]) if len(i_b) else math.nan
    t_tot = _f(t[i_imp[0]] - t[0]) if len(i_imp) else math.nan
    cut = i_imp[0] if len(i_imp) else len(t)
    a_before = np.abs(a_e[:cut])
    a_after = np.abs(a_e[cut:])
    out = {'t1': t1, 't2': _f(t_tot - t1), 't_total': t_tot,
           'max_acceleration_g': _f(a_before.max() / G) if len(a_before) else math.nan,
           'max_impact_acceleration_g': _f(a_after.max() / G) if len(a_after) else math.nan,
           'rest_height': _f(y_e[-1])}
    out['impact_speed'] = (_f(abs(v_e[i_imp[0]])) if v_e is not None and len(i_imp)
                           else math.nan)
    out['max_damper_force'] = _f(np.max(F_d)) if F_d is not None else math.nan
    return out


def settling_time(t: np.ndarray, sig: np.ndarray, t_from: float, band: float) -> float:
    """Last time after t_from at which sig is outside +-band of its final value [s after t_from]."""
    m = t >= t_from
    tt, ss = t[m], sig[m]
    final = ss[-max(1, len(ss) // 20):].mean()
    out = np.flatnonzero(np.abs(ss - final) > band)
    if len(out) == 0:
        return 0.0
    if out[-1] >= len(ss) - 1:
        return math.nan
    return _f(tt[out[-1] + 1] - t_from)


def link_momentum_factor(params: Any, alpha: np.ndarray) -> np.ndarray:
    """Vertical momentum of the links per unit alpha_dot, G_f(alpha) / g [kg m/rad].

    Evaluated exactly (:class:`~panto_ros.model.kinematics.Kinematics`) on a grid spanning the
    angles visited and interpolated linearly (G_f is smooth; 2001 points keep the error far
    below 1e-6 relative).
    """
    from panto_ros.model.kinematics import Kinematics
    alpha = np.asarray(alpha, dtype=float)
    kin = Kinematics(params)
    lo, hi = float(alpha.min()), float(alpha.max())
    if hi - lo < 1e-9:
        return np.full_like(alpha, kin.eval(lo).G_f / G)
    grid = np.linspace(lo, hi, 2001)
    gf = np.array([kin.eval(a).G_f for a in grid]) / G
    return np.interp(alpha, grid, gf)


def vertical_momentum(result: Any) -> np.ndarray:
    """Vertical momentum of links and head [kg m/s] of a run (Fig. 18, module docstring)."""
    s = result.series
    p = result.setup.params
    return link_momentum_factor(p, s['alpha']) * s['alpha_dot'] + p.head.m_h * s['y_h_dot']


def spectral_window(result: Any) -> np.ndarray:
    """Boolean mask of the samples whose spectra are reported (see the module docstring)."""
    s = result.series
    setup = result.setup
    sc = setup.scenario
    t = s['t']
    if sc.metrics == 'operating':
        w0, w1 = setup.window
        return (t >= w0) & (t < w1 + 0.5 * result.h)
    if sc.metrics == 'pulse' and sc.pulse:
        return t >= float(sc.pulse['t_start'])
    return np.ones(len(t), dtype=bool)


def spectra_metrics(result: Any, signals: tuple[str, ...] = SPECTRAL_SIGNALS, n: int = 3,
                    fmax: float = 30.0) -> dict[str, Any]:
    """Dominant PSD peaks of the given series over :func:`spectral_window`."""
    from panto_ros.analysis.spectra import spectrum_summary
    m = spectral_window(result)
    t = result.series['t'][m]
    out = {}
    for name in signals:
        x = vertical_momentum(result)[m] if name == 'momentum' else result.series[name][m]
        out[name] = spectrum_summary(t, x, n=n, fmax=fmax) if len(t) >= 8 else None
    return out


def run_metrics(result: Any, spectra: bool = True) -> dict[str, Any]:
    """The metric set of ``panto run`` for a :class:`~panto_ros.sim.runner.RunResult`.

    Parameters
    ----------
    result : RunResult
    spectra : bool
        Also report the dominant PSD peaks (``spectra``) and, for lowering, the vertical
        momentum (``momentum``); sweeps switch it off to save time.
    """
    s = result.series
    setup = result.setup
    sc = setup.scenario
    p = setup.params
    t, F = s['t'], s['F_c']
    w0, w1 = setup.window
    m = (t >= w0) & (t < w1 + 0.5 * result.h)
    out: dict[str, Any] = {
        'scenario': sc.name, 'speed_kmh': setup.speed * 3.6, 'duration': setup.duration,
        'damper': result.damper.describe(), 'case': p.damper.case, 'h': result.h,
        'method': result.method, 'coupling': result.coupling,
        'window': [w0, w1], 'wall_time': result.wall_time,
        'real_time_factor': setup.duration / result.wall_time if result.wall_time > 0 else math.inf,
        'contact_force': contact_force_stats(F[m]),
    }
    if sc.metrics == 'raising':
        out['raising'] = raising_metrics(t, F)
    elif sc.metrics == 'lowering':
        zone_start = p.damper.s_a / 2.0 - p.damper.s1
        out['lowering'] = lowering_metrics(t, s['x'], s['y_e'], s['y_e_ddot'], zone_start,
                                           p.base_stop.y_stop, v_e=s['y_e_dot'], F_d=s['F_d'])
    elif sc.metrics == 'pulse':
        t_p = float(sc.pulse['t_start']) if sc.pulse else 0.0
        out['pulse'] = {
            'settling_time_force': settling_time(t, F, t_p, 0.02 * p.actuator.F_u),
            'settling_time_height': settling_time(t, s['y_h'], t_p, 5e-4),
            'max_contact_force': _f(F.max()), 'min_contact_force': _f(F.min()),
        }
    if spectra:
        names = SPECTRAL_SIGNALS + (('momentum',) if sc.metrics == 'lowering' else ())
        out['spectra'] = spectra_metrics(result, names)
        if sc.metrics == 'lowering':
            mom = vertical_momentum(result)
            i_imp = np.flatnonzero(s['y_e'] <= p.base_stop.y_stop)
            cut = i_imp[0] if len(i_imp) else len(t)
            out['momentum'] = {
                'max_abs_before_impact': _f(np.abs(mom[:cut]).max()) if cut else math.nan,
                'max_abs_after_impact': _f(np.abs(mom[cut:]).max()) if cut < len(t) else math.nan,
            }
    return out
