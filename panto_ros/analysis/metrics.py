"""Metrics of a run: the paper's indices for raising, operating, lowering and pulse responses.

Definitions (chosen where the paper is not explicit, and used everywhere):

* **Contact-force bins** (Sect. 3.3.2): shares of samples in < 50, 50-60, 60-80, 80-90 and > 90 N;
  "normal" is 60-80 N inclusive, "extreme" is > 90 N or < 50 N.  Computed over the scenario's
  window (spans 5-7 for the operating study).
* **Raising** (Fig. 8): ``first_contact_time`` the first sample with F_c > 0;
  ``raising_time`` the time from the start after which F_c stays inside 60-80 N to the end of the
  run (NaN when it never settles: reported, not hidden); ``max_contact_force``.
* **Lowering** (Fig. 19): ``t1`` the time the damper spends in section a-b (from the start until
  its stroke enters the shielding zone b-c-d), ``t2`` the time from then until joint E first
  touches the base stop, ``t_total = t1 + t2``; ``max_acceleration_g`` the largest |y_e_ddot|
  before the impact, ``max_impact_acceleration_g`` the largest |y_e_ddot| from the impact on,
  both in g.
* **Pulse responses** (Figs. 9-10): ``settling_time_force`` / ``settling_time_height``: the
  last time after the pulse at which the signal leaves a band of +-2 % of F_u (force) or
  +-0.5 mm (height) around its final value.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from panto_ros.model.params import G

BINS = ((-math.inf, 50.0, 'lt50'), (50.0, 60.0, '50_60'), (60.0, 80.0, '60_80'),
        (80.0, 90.0, '80_90'), (90.0, math.inf, 'gt90'))


def _f(v: Any) -> Any:
    """JSON-friendly float (NaN stays NaN; json writes it as NaN, our reader accepts it)."""
    return float(v)


def contact_force_stats(F: np.ndarray) -> dict[str, float]:
    """Mean, std, max, min and bin shares [%] of a contact-force series [N]."""
    F = np.asarray(F, dtype=float)
    n = max(len(F), 1)
    out = {'mean': _f(F.mean()), 'std': _f(F.std()), 'max': _f(F.max()), 'min': _f(F.min())}
    out['share_lt50'] = _f(100.0 * np.count_nonzero(F < 50.0) / n)
    out['share_50_60'] = _f(100.0 * np.count_nonzero((F >= 50.0) & (F < 60.0)) / n)
    out['share_60_80'] = _f(100.0 * np.count_nonzero((F >= 60.0) & (F <= 80.0)) / n)
    out['share_80_90'] = _f(100.0 * np.count_nonzero((F > 80.0) & (F <= 90.0)) / n)
    out['share_gt90'] = _f(100.0 * np.count_nonzero(F > 90.0) / n)
    out['share_normal'] = out['share_60_80']
    out['share_extreme'] = out['share_lt50'] + out['share_gt90']
    out['loss_of_contact_share'] = _f(100.0 * np.count_nonzero(F <= 0.0) / n)
    return out


def raising_metrics(t: np.ndarray, F: np.ndarray) -> dict[str, float]:
    """Raising indices of Fig. 8."""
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
    return {'first_contact_time': first, 'raising_time': raising, 'max_contact_force': _f(F.max())}


def lowering_metrics(t: np.ndarray, x: np.ndarray, y_e: np.ndarray, a_e: np.ndarray,
                     zone_start: float, y_stop: float) -> dict[str, float]:
    """Lowering indices of Fig. 19 (see the module docstring for the definitions).

    Parameters
    ----------
    x : damper stroke [m]; zone_start : stroke where b-c-d begins [m];
    y_e : height of E [m]; a_e : its acceleration [m/s^2]; y_stop : stop contact height [m].
    """
    i_b = np.flatnonzero(x >= zone_start)
    i_imp = np.flatnonzero(y_e <= y_stop)
    t1 = _f(t[i_b[0]] - t[0]) if len(i_b) else math.nan
    t_tot = _f(t[i_imp[0]] - t[0]) if len(i_imp) else math.nan
    cut = i_imp[0] if len(i_imp) else len(t)
    a_before = np.abs(a_e[:cut])
    a_after = np.abs(a_e[cut:])
    return {'t1': t1, 't2': _f(t_tot - t1), 't_total': t_tot,
            'max_acceleration_g': _f(a_before.max() / G) if len(a_before) else math.nan,
            'max_impact_acceleration_g': _f(a_after.max() / G) if len(a_after) else math.nan,
            'rest_height': _f(y_e[-1])}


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


def run_metrics(result: Any) -> dict[str, Any]:
    """The metric set of ``panto run`` for a :class:`~panto_ros.sim.runner.RunResult`."""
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
                                           p.base_stop.y_stop)
    elif sc.metrics == 'pulse':
        t_p = float(sc.pulse['t_start']) if sc.pulse else 0.0
        out['pulse'] = {
            'settling_time_force': settling_time(t, F, t_p, 0.02 * p.actuator.F_u),
            'settling_time_height': settling_time(t, s['y_h'], t_p, 5e-4),
            'max_contact_force': _f(F.max()), 'min_contact_force': _f(F.min()),
        }
    return out
