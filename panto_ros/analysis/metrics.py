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
  touches the base stop, ``t_total = t1 + t2`` (both instants located between samples);
  ``max_acceleration_g`` the largest |y_e_ddot| before the impact, ``max_impact_acceleration_g``
  the largest |y_e_ddot| from the impact on, both in g (peaks refined between samples, the
  impact including the jump at the touch: :func:`lowering_metrics`); ``impact_speed`` |y_e_dot|
  at the first touch [m/s]; ``max_damper_force`` [N].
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


def crossing_time(t: np.ndarray, sig: np.ndarray, level: float, rising: bool = True) -> tuple[float, int]:
    """First time [s] at which ``sig`` reaches ``level`` (linear interpolation between samples)
    and the index of the first sample at or beyond it; (NaN, -1) if it never does."""
    hit = sig >= level if rising else sig <= level
    idx = np.flatnonzero(hit)
    if len(idx) == 0:
        return math.nan, -1
    i = int(idx[0])
    if i == 0 or sig[i] == sig[i - 1]:
        return _f(t[i]), i
    frac = (level - sig[i - 1]) / (sig[i] - sig[i - 1])
    return _f(t[i - 1] + frac * (t[i] - t[i - 1])), i


def lowering_metrics(t: np.ndarray, x: np.ndarray, y_e: np.ndarray, a_e: np.ndarray,
                     zone_start: float, y_stop: float, v_e: np.ndarray | None = None,
                     F_d: np.ndarray | None = None) -> dict[str, float]:
    """Lowering indices of Fig. 19 (see the module docstring for the definitions).

    Event times are located between samples (linear interpolation of x through ``zone_start``
    and of y_e through ``y_stop``).  The impact acceleration is the larger of the largest sample
    after the first touch and the value of
    |a_e| extrapolated back to the touch instant from the first two samples after it (the stop's
    damping makes |a_e| jump at the touch, so the first sample after it is up to one step late).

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
    t_b, _ = crossing_time(t, x, zone_start, rising=True)
    t_imp, i_imp = crossing_time(t, y_e, y_stop, rising=False)
    t1 = _f(t_b - t[0])
    t_tot = _f(t_imp - t[0])
    cut = i_imp if i_imp >= 0 else len(t)
    a_before = a_e[:cut]
    a_after = np.abs(a_e[cut:])
    imp = float(a_after.max()) if len(a_after) else math.nan
    if len(a_after) >= 2 and t[cut + 1] > t[cut]:
        jump = a_after[0] + (a_after[0] - a_after[1]) * (t[cut] - t_imp) / (t[cut + 1] - t[cut])
        imp = max(imp, float(jump))
    out = {'t1': t1, 't2': _f(t_tot - t1), 't_total': t_tot,
           'max_acceleration_g': _f(np.abs(a_before).max() / G) if len(a_before) else math.nan,
           'max_impact_acceleration_g': _f(imp / G),
           'rest_height': _f(y_e[-1])}
    if v_e is not None and i_imp >= 0:
        # from the last sample before the touch, with its acceleration (smooth up to the touch)
        j = max(i_imp - 1, 0)
        out['impact_speed'] = _f(abs(v_e[j] + a_e[j] * (t_imp - t[j])))
    else:
        out['impact_speed'] = math.nan
    out['max_damper_force'] = _f(np.max(F_d)) if F_d is not None else math.nan
    return out


DENSE_POINTS = 16
"""Sub-points per step at which :func:`dense_extremes` re-evaluates the model."""


def _quintic(y0: float, d0: float, dd0: float, y1: float, d1: float, dd1: float, h: float,
             s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quintic Hermite interpolant (value, d/dt) on a step of length h at s in [0, 1] from the
    value, first and second derivative at both ends (exact for quintics, O(h^6) in general)."""
    s2, s3 = s * s, s * s * s
    s4, s5 = s3 * s, s3 * s2
    H = (1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5,
         0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5, 10 * s3 - 15 * s4 + 6 * s5,
         -4 * s3 + 7 * s4 - 3 * s5, 0.5 * s3 - s4 + 0.5 * s5)
    dH = (-30 * s2 + 60 * s3 - 30 * s4, 1 - 18 * s2 + 32 * s3 - 15 * s4,
          s - 4.5 * s2 + 6 * s3 - 2.5 * s4, 30 * s2 - 60 * s3 + 30 * s4,
          -12 * s2 + 28 * s3 - 15 * s4, 1.5 * s2 - 4 * s3 + 2.5 * s4)
    c = (y0, h * d0, h * h * dd0, y1, h * d1, h * h * dd1)
    return sum(ci * Hi for ci, Hi in zip(c, H)), sum(ci * Hi for ci, Hi in zip(c, dH)) / h


def dense_rows(result: Any, i: int, points: int = DENSE_POINTS) -> list[tuple]:
    """Output rows (:data:`~panto_ros.sim.stepper.SAMPLE_FIELDS`) of a run at ``points`` instants
    inside the step [t_i, t_(i+1)]: the state is interpolated (quintic Hermite in alpha and y_h
    from the recorded values and first two derivatives) and the model, damper and catenary are
    re-evaluated there -- so a peak or a jump of the acceleration between two samples is seen.
    Valid for the ``internal`` coupling with a stateless damper (what the run integrated)."""
    from panto_ros.sim.stepper import CoupledStepper
    s = result.series
    h = float(s['t'][i + 1] - s['t'][i])
    u = (np.arange(points) + 0.5) / points
    al, ald = _quintic(s['alpha'][i], s['alpha_dot'][i], s['alpha_ddot'][i], s['alpha'][i + 1],
                       s['alpha_dot'][i + 1], s['alpha_ddot'][i + 1], h, u)
    yh, yhd = _quintic(s['y_h'][i], s['y_h_dot'][i], s['y_h_ddot'][i], s['y_h'][i + 1],
                       s['y_h_dot'][i + 1], s['y_h_ddot'][i + 1], h, u)
    setup = result.setup
    k_c = setup.catenary.k_c_function()
    rows = []
    for j in range(points):
        st = CoupledStepper(setup.model, (al[j], ald[j], yh[j], yhd[j]), h=result.h,
                            method=result.method, t0=float(s['t'][i] + u[j] * h))
        rows.append(st.step_internal(result.damper, k_c, setup.temperature_c))
    return rows


def dense_extremes(result: Any, signal: str, steps: Any, keep: Any = None) -> float:
    """Largest |signal| over the :func:`dense_rows` of the given steps (NaN if none); ``keep``
    (row -> bool) selects the rows that count."""
    from panto_ros.sim.stepper import SAMPLE_FIELDS
    k = SAMPLE_FIELDS.index(signal)
    n = len(result.series['t'])
    best = math.nan
    for i in steps:
        if 0 <= i < n - 1:
            for row in dense_rows(result, i):
                if keep is None or keep(row):
                    best = abs(row[k]) if not best >= abs(row[k]) else best
    return best


def _dense_lowering(result: Any, low: dict[str, float], y_stop: float) -> None:
    """Refine the lowering peaks between samples (:func:`dense_rows`), in place."""
    from panto_ros.sim.stepper import SAMPLE_FIELDS
    s = result.series
    a = np.abs(s['y_e_ddot'])
    k_ye = SAMPLE_FIELDS.index('y_e')
    i_imp = np.flatnonzero(s['y_e'] <= y_stop)
    cut = int(i_imp[0]) if len(i_imp) else len(a)
    if cut > 1:
        i = int(np.argmax(a[:cut]))
        pk = dense_extremes(result, 'y_e_ddot', (i - 1, i), keep=lambda r: r[k_ye] > y_stop)
        if pk == pk:
            low['max_acceleration_g'] = max(low['max_acceleration_g'], _f(pk / G))
    if cut < len(a) - 1:
        i = cut + int(np.argmax(a[cut:]))
        pk = dense_extremes(result, 'y_e_ddot', sorted({cut - 1, i - 1, i}),
                            keep=lambda r: r[k_ye] <= y_stop)
        if pk == pk:
            low['max_impact_acceleration_g'] = max(low['max_impact_acceleration_g'], _f(pk / G))
    i = int(np.argmax(s['F_d']))
    pk = dense_extremes(result, 'F_d', (i - 1, i), keep=lambda r: r[SAMPLE_FIELDS.index('F_d')] > 0.0)
    if pk == pk:
        low['max_damper_force'] = max(low['max_damper_force'], _f(pk))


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
        if result.coupling == 'internal' and not result.damper.stateful:
            _dense_lowering(result, out['lowering'], p.base_stop.y_stop)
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
