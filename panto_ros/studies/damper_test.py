"""Bench-style characterisation of the damper models: ``panto damper-test`` (EN 13802 practice).

A damper test bench drives the damper with sinusoidal strokes ``x(t) = x_c + A sin(2 pi f t)``
at several amplitudes A [m] and frequencies f [Hz] and records the force; EN 13802 reports the
force-displacement loops and the force-velocity characteristic (peak force against peak
velocity v = 2 pi f A).  Here every model of :data:`panto_ros.model.damper.DAMPERS` (and any
model file) is driven the same way through its public ``step(t, x, xdot)`` -- the same call the
simulator and the damper node make -- for each damper case.

Three test series (:func:`characterise`):

``loops``
    Fig. 5: strokes that end at the folded position (full extension the pantograph reaches),
    so the larger ones cross the shielding zone b-c-d, at a nominal peak velocity; and one
    stroke at several peak velocities (Fig. 5b, "different excitation speed amplitudes").
``working``
    The force-velocity characteristic in the working range (around the operating position,
    amplitude small enough to stay in section a-b / d-e-a).
``end_zone``
    The same inside the shielding zone (around its middle).

Outputs: ``loops_<model>.png``, ``force_velocity.png``, ``force_velocity.csv`` (one row per
model, case, series and excitation: peak velocity, peak forces, dissipated energy per cycle),
``loops.csv`` (the loops, 200 points per cycle) and ``agreement.csv``: how far ``full`` departs
from ``simplified`` in each regime of the pantograph (:data:`REGIMES`, :func:`agreement`).
"""
from __future__ import annotations

import argparse
import csv
import math
import os
from typing import Any, Mapping, Sequence

import numpy as np

from panto_ros.errors import ScenarioError

POINTS_PER_CYCLE = 2000
"""Samples per excitation cycle (a bench records at >= 1 kHz; 2000 per cycle resolves the
orifice stages at the highest velocity used here)."""
CYCLES = 2
"""Cycles driven; the last one is evaluated (a stateful model has settled after the first)."""
WORKING_VELOCITIES = (0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3)
"""Peak velocities [m/s] of the force-velocity series (EN 13802 tests up to ~0.3 m/s for this
class of damper; the pantograph moves the damper at 0.01-0.3 m/s, see the runs)."""
LOOP_AMPLITUDES = (0.010, 0.025, 0.040, 0.050)
"""Stroke amplitudes [m] of the Fig. 5 loops."""
LOOP_VELOCITIES = (0.05, 0.1, 0.2)
"""Peak velocities [m/s] of Fig. 5b."""
NOMINAL_VELOCITY = 0.1
"""Peak velocity [m/s] of the Fig. 5a loops (the pantograph's lowering speed at the damper is
0.1-0.25 m/s in a-b)."""


REGIMES = {
    'operating': ('operating', -0.015, 0.015),
    'raising': ('operating', -0.35, 0.0),
    'lowering a-b': ('ab_mid', 0.0, 0.25),
    'lowering b-c-d': ('zone', 0.0, 0.25),
}
"""Regimes of the pantograph: (stroke position, xdot range [m/s]) that the scenarios reach --
measured in the runs of the three cases: operating at 200 km/h |xdot| <= 0.0165 m/s, raising
down to -0.34 m/s, lowering up to 0.234 m/s at the zone entry (README, "The model")."""


def agreement(params: Any, cases: Sequence[int] = (1, 2, 3), points: int = 401) -> list[dict[str, Any]]:
    """``full`` against ``simplified`` per regime and case: RMS of F_full - F_simplified over the
    regime's velocity range relative to the RMS of F_simplified, and the force ratio at the
    range's largest |xdot|.  In b-c-d the stroke sweeps the zone beyond the first orifice."""
    from panto_ros.model.damper import make_damper
    pos = stroke_positions(params)
    d = params.damper
    rows = []
    for case in cases:
        s, f = make_damper('simplified', params, case=case), make_damper('full', params, case=case)
        for name, (where, lo, hi) in REGIMES.items():
            v = np.linspace(lo, hi, points)
            if where == 'zone':
                x = np.linspace(pos['zone_start'] + d.d1, pos['folded'], points)
                vv, xx = np.meshgrid(v, x)
                v, x = vv.ravel(), xx.ravel()
            elif where == 'ab_mid':
                x = np.full_like(v, 0.5 * (pos['operating'] + pos['zone_start']))
            else:
                x = np.full_like(v, pos['operating'])
            Fs, Ff = s.forces(x, v), f.forces(x, v)
            rms = float(np.sqrt(np.mean(Fs ** 2)))
            top = np.argmax(np.abs(v))
            rows.append({'case': case, 'regime': name, 'v_min': lo, 'v_max': hi,
                         'rms_diff_rel': float(np.sqrt(np.mean((Ff - Fs) ** 2))) / rms if rms > 0 else 0.0,
                         'ratio_at_vmax': float(Ff[top] / Fs[top]) if Fs[top] != 0 else math.nan})
    return rows


AGREEMENT_COLUMNS = ('case', 'regime', 'v_min', 'v_max', 'rms_diff_rel', 'ratio_at_vmax')


def stroke_positions(params: Any) -> dict[str, float]:
    """Damper strokes x [m] at the folded, operating and zone positions (Eqs. 10, 43)."""
    from panto_ros.model.kinematics import Kinematics
    kin = Kinematics(params)
    d = params.damper
    x_fold = kin.eval(kin.alpha_of_ye(0.170)).s - d.s0
    x_op = kin.eval(kin.alpha_of_ye(1.629)).s - d.s0
    z0 = d.s_a / 2.0 - d.s1
    return {'folded': x_fold, 'operating': x_op, 'zone_start': z0,
            'zone_mid': z0 + 0.5 * d.s1, 'end': d.s_a / 2.0}


def drive(model: Any, x_c: float, amplitude: float, frequency: float, *,
          cycles: int = CYCLES, points: int = POINTS_PER_CYCLE) -> dict[str, np.ndarray]:
    """Drive a damper with x = x_c + A sin(2 pi f t) and return t, x, xdot, F of the last cycle.

    Parameters
    ----------
    model : DamperModel
    x_c, amplitude : float
        Centre and amplitude of the stroke [m].
    frequency : float
        [Hz].

    Raises
    ------
    ScenarioError
        For a non-positive amplitude or frequency.
    """
    if not (amplitude > 0.0 and math.isfinite(amplitude)):
        raise ScenarioError(f'amplitude {amplitude!r} m must be finite and > 0')
    if not (frequency > 0.0 and math.isfinite(frequency)):
        raise ScenarioError(f'frequency {frequency!r} Hz must be finite and > 0')
    w = 2.0 * math.pi * frequency
    n = cycles * points
    t = np.arange(n + 1) / (frequency * points)
    x = x_c + amplitude * np.sin(w * t)
    v = amplitude * w * np.cos(w * t)
    model.reset()
    F = np.array([model.step(float(tt), float(xx), float(vv)) for tt, xx, vv in zip(t, x, v)])
    last = slice(n - points, n + 1)
    return {'t': t[last], 'x': x[last], 'xdot': v[last], 'F': F[last]}


def cycle_summary(rec: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Peak velocity [m/s], peak extension/compression forces [N], energy per cycle [J].

    The dissipated energy is the loop area, the integral of F dx over the cycle (trapezoidal).
    """
    x, F, v = rec['x'], rec['F'], rec['xdot']
    energy = float(np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(x)))
    return {'peak_velocity': float(np.max(np.abs(v))), 'F_ext_peak': float(np.max(F)),
            'F_comp_peak': float(np.min(F)), 'energy_per_cycle': energy}


def _models(names: Sequence[str], params: Any, cases: Sequence[int]) -> list[tuple[str, int, Any]]:
    from panto_ros.model.damper import make_damper
    out = []
    for name in names:
        if name == 'linear':
            out.append((name, 0, make_damper('linear', params)))
            continue
        for c in cases:
            out.append((name, c, make_damper(name, params, case=c)))
    return out


def characterise(params: Any, models: Sequence[str] = ('linear', 'simplified', 'full'),
                 cases: Sequence[int] = (1, 2, 3), *,
                 velocities: Sequence[float] = WORKING_VELOCITIES,
                 amplitudes: Sequence[float] = LOOP_AMPLITUDES,
                 loop_velocities: Sequence[float] = LOOP_VELOCITIES) -> dict[str, Any]:
    """Run the three test series (module docstring) for every model and case.

    Returns
    -------
    dict
        ``positions`` (:func:`stroke_positions`), ``rows`` (force-velocity table rows) and
        ``loops`` (list of dicts with model, case, series, amplitude, velocity, x, F).
    """
    pos = stroke_positions(params)
    x_end = pos['folded']
    rows: list[dict[str, Any]] = []
    loops: list[dict[str, Any]] = []
    a_work = min(0.010, 0.9 * (pos['zone_start'] - pos['operating']))
    a_zone = 0.45 * params.damper.s1 * 0.5
    for name, case, model in _models(models, params, cases):
        for A in amplitudes:
            f = NOMINAL_VELOCITY / (2.0 * math.pi * A)
            rec = drive(model, x_end - A, A, f)
            loops.append({'model': name, 'case': case, 'series': 'amplitude', 'amplitude': A,
                          'velocity': NOMINAL_VELOCITY, 'x': rec['x'], 'F': rec['F']})
            rows.append({'model': name, 'case': case, 'series': 'loops', 'centre': x_end - A,
                         'amplitude': A, 'frequency': f, **cycle_summary(rec)})
        A = max(amplitudes)
        for v in loop_velocities:
            f = v / (2.0 * math.pi * A)
            rec = drive(model, x_end - A, A, f)
            loops.append({'model': name, 'case': case, 'series': 'velocity', 'amplitude': A,
                          'velocity': v, 'x': rec['x'], 'F': rec['F']})
        for series, x_c, A in (('working', pos['operating'], a_work),
                               ('end_zone', pos['zone_mid'], a_zone)):
            for v in velocities:
                f = v / (2.0 * math.pi * A)
                rec = drive(model, x_c, A, f)
                rows.append({'model': name, 'case': case, 'series': series, 'centre': x_c,
                             'amplitude': A, 'frequency': f, **cycle_summary(rec)})
    return {'positions': pos, 'rows': rows, 'loops': loops}


ROW_COLUMNS = ('model', 'case', 'series', 'centre', 'amplitude', 'frequency', 'peak_velocity',
               'F_ext_peak', 'F_comp_peak', 'energy_per_cycle')


def loops_figure(res: Mapping[str, Any], name: str, path: str) -> str:
    """Fig. 5-like loops of one model: per case, several amplitudes and several velocities."""
    from panto_ros.analysis import figures
    pos = res['positions']
    zones = {'zone_start': pos['zone_start'], 'end': pos['end']}
    styles = ('-', '--', '-.', ':')
    sel = [lo for lo in res['loops'] if lo['model'] == name]
    if not sel:
        raise ScenarioError(f'no loops of model {name!r} in the results')
    panels: dict[str, list[dict[str, Any]]] = {}
    for case in sorted({lo['case'] for lo in sel}):
        cs = [lo for lo in sel if lo['case'] == case]
        amps = sorted({lo['amplitude'] for lo in cs if lo['series'] == 'amplitude'})
        vels = sorted({lo['velocity'] for lo in cs if lo['series'] == 'velocity'})
        head = f'Case {case}' if case else 'linear (case-free)'
        col = figures.colour(case, 0) if case else 'k'
        panels[f'{head}: amplitudes at {NOMINAL_VELOCITY:g} m/s'] = [
            {'label': f'A = {lo["amplitude"] * 1e3:.0f} mm', 'x': lo['x'], 'F': lo['F'], 'colour': col,
             'ls': styles[amps.index(lo['amplitude']) % 4]}
            for lo in cs if lo['series'] == 'amplitude']
        panels[f'{head}: peak velocities'] = [
            {'label': f'v = {lo["velocity"]:g} m/s', 'x': lo['x'], 'F': lo['F'], 'colour': col,
             'ls': styles[vels.index(lo['velocity']) % 4]}
            for lo in cs if lo['series'] == 'velocity']
    return figures.damper_loops(
        panels, path, zones=zones,
        title=f'{name} damper model: force-displacement loops ending at the folded position '
              f'(x = {pos["folded"] * 1e3:.0f} mm)')


def write_outputs(res: Mapping[str, Any], out: str) -> list[str]:
    """Write the CSVs and PNGs of :func:`characterise` into folder ``out``; return the paths."""
    from panto_ros.analysis import figures
    os.makedirs(out, exist_ok=True)
    paths = []
    fv = os.path.join(out, 'force_velocity.csv')
    with open(fv, 'w', encoding='utf-8', newline='') as fh:
        w = csv.writer(fh)
        w.writerow([f'{c}' for c in ROW_COLUMNS])
        for r in res['rows']:
            w.writerow([r[c] if isinstance(r[c], str) else f'{r[c]:.6g}' for c in ROW_COLUMNS])
    paths.append(fv)
    lp = os.path.join(out, 'loops.csv')
    with open(lp, 'w', encoding='utf-8', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['model', 'case', 'series', 'amplitude_m', 'peak_velocity_m_s', 'x_m', 'F_N'])
        for lo in res['loops']:
            step = max(1, len(lo['x']) // 200)
            for x, F in zip(lo['x'][::step], lo['F'][::step]):
                w.writerow([lo['model'], lo['case'], lo['series'], f'{lo["amplitude"]:.4g}',
                            f'{lo["velocity"]:.4g}', f'{x:.6g}', f'{F:.6g}'])
    paths.append(lp)
    models = sorted({lo['model'] for lo in res['loops']}, key=lambda m: ('linear', 'simplified', 'full').index(m)
                    if m in ('linear', 'simplified', 'full') else 9)
    for name in models:
        paths.append(loops_figure(res, name, os.path.join(out, f'loops_{name}.png')))
    series = []
    model_ls = {'linear': '-', 'simplified': '-', 'full': '--'}
    for name in models:
        for case in sorted({r['case'] for r in res['rows'] if r['model'] == name}):
            for region in ('working', 'end_zone'):
                rr = [r for r in res['rows'] if r['model'] == name and r['case'] == case
                      and r['series'] == region]
                if not rr:
                    continue
                series.append({'label': f'{name}' + (f' case {case}' if case else ''),
                               'region': region,
                               'v': [r['peak_velocity'] for r in rr],
                               'F_ext': [r['F_ext_peak'] for r in rr],
                               'F_comp': [r['F_comp_peak'] for r in rr],
                               'colour': figures.colour(case, 0) if case else 'k',
                               'ls': model_ls.get(name, ':')})
    if res.get('agreement'):
        ap = os.path.join(out, 'agreement.csv')
        with open(ap, 'w', encoding='utf-8', newline='') as fh:
            w = csv.writer(fh)
            w.writerow(AGREEMENT_COLUMNS)
            for r in res['agreement']:
                w.writerow([r[c] if isinstance(r[c], str) else f'{r[c]:.6g}' for c in AGREEMENT_COLUMNS])
        paths.append(ap)
    paths.append(figures.force_velocity(series, os.path.join(out, 'force_velocity.png'),
                                        title='Force-velocity characteristic, peak force against '
                                              'peak velocity (solid: simplified, dashed: full)'))
    return paths


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto damper-test``."""
    p.add_argument('--out', required=True, help='output folder for PNG and CSV files')
    p.add_argument('--models', default='linear,simplified,full',
                   help='comma-separated damper models or model files (default all three)')
    p.add_argument('--cases', default='1,2,3', help='comma-separated damper cases (default 1,2,3)')
    p.add_argument('--params', default=None, help='parameter file (default config/pantograph.yaml)')
    from panto_ros.outdir import add_overwrite_argument
    add_overwrite_argument(p)


def main(args: argparse.Namespace) -> int:
    """``panto damper-test``: characterise the damper models like a bench, write PNGs and CSVs."""
    from panto_ros.model.params import load_params
    params = load_params(args.params)
    models = [m.strip() for m in args.models.split(',') if m.strip()]
    from panto_ros.runargs import check_damper
    for m in models:                # the check of panto run: "no such file", not YAML, ...
        check_damper(m, params, option='--models')
    try:
        cases = [int(c) for c in args.cases.split(',') if c.strip()]
    except ValueError:
        raise ScenarioError(f'--cases {args.cases!r}: expected integers such as 1,2,3') from None
    for c in cases:
        if c not in params.damper.cases:
            raise ScenarioError(f'unknown damper case {c}; valid: {", ".join(map(str, sorted(params.damper.cases)))}')
    from panto_ros.outdir import check_out_dir, prepare_out_dir
    check_out_dir(args.out, overwrite=args.overwrite)
    res = characterise(params, models, cases)
    if 'simplified' in models and 'full' in models:
        res['agreement'] = agreement(params, cases)
    prepare_out_dir(args.out, overwrite=args.overwrite)
    paths = write_outputs(res, args.out)
    for path in paths:
        print(f'wrote {path}')
    for line in agreement_table(res.get('agreement') or []):
        print(line)
    return 0


def agreement_table(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Text table of :func:`agreement` (one line per regime, the cases side by side)."""
    if not rows:
        return []
    cases = sorted({r['case'] for r in rows})
    out = ['full vs simplified, RMS difference / RMS force (force ratio at the largest |xdot|):',
           f'  {"regime":<16} {"xdot [m/s]":<15} ' + ' '.join(f'{"Case " + str(c):<18}' for c in cases)]
    for name in REGIMES:
        rr = {r['case']: r for r in rows if r['regime'] == name}
        r0 = next(iter(rr.values()))
        out.append(f'  {name:<16} {r0["v_min"]:+.3f}..{r0["v_max"]:+.3f}  ' + ' '.join(
            f'{100 * rr[c]["rms_diff_rel"]:6.1f} % (x{rr[c]["ratio_at_vmax"]:.2f})   ' for c in cases))
    return out
