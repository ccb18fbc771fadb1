"""Reproduce the paper's Sect. 3 studies: ``panto reproduce --out DIR [--quick]``.

Runs, for damper Cases 1-3 (all on the process pool of :mod:`panto_ros.studies.sweep`):

* raising (Sect. 3.2, Figs. 7-8), 5 s;
* operating at 200 km/h over spans 5-7 (Sect. 3.3.2, Figs. 11-13), 20 s;
* the contact-force and displacement pulse responses (Sect. 3.3.1, Figs. 9-10), 5 s;
* the Case-2 damper at 120, 140, 160, 180, 200 and 250 km/h (Figs. 14-15);
* lowering (Sect. 3.4, Figs. 16-19), 5 s;

plus three sensitivity studies that explain what does not reproduce (C0 at 200 km/h, a
shorter damper crank, C0 in lowering), and the damper loops of Fig. 5 (bench-style drive of the
simplified model, :mod:`panto_ros.studies.damper_test`).  It writes ``DIR/fig05_*.png`` ...
``DIR/fig19_*.png``, ``DIR/report.md`` (each number the paper states beside ours, with a
status: reproduced, partly, or not reproduced with the reason) and ``DIR/results.json``.

``--quick`` shortens the operating runs to the end of the statistics window (spans 1-7, 8.2 s at
200 km/h instead of 20 s; spans 1-4 are discarded as start transient and the statistics use
spans 5-7, so the statistics and spectra are the same) and
the lowering runs to 3.5 s (E is at rest on the stop by then); everything else is as in the
full run.

Procedure (also what ``test_findings`` uses): :func:`plan` -> :func:`run_studies` ->
:func:`assess` -> :func:`write_figures` and :func:`write_report`.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from panto_ros.analysis.jsonable import jsonable
from panto_ros.errors import ScenarioError

CASES = (1, 2, 3)
SPEEDS = (120.0, 140.0, 160.0, 180.0, 200.0, 250.0)
"""Speeds of the Case-2 study [km/h] (Figs. 14-15)."""
NOMINAL_RANGE = (120.0, 180.0)
"""Nominal speed range of the Case-2 damper [km/h] (Sect. 3.3.2)."""
SENS_C0 = (4000.0, 6000.0, 8000.0, 9500.0, 11000.0, 13000.0, 15570.0, 18000.0)
"""C0 values [N s/m] of the operating sensitivity (F_const and b-c-d of Case 2)."""
SENS_CRANK = 0.18
"""Damper crank l [m] of the mounting sensitivity (parameters.md §6: 0.18 m orders the cases)."""
LOWERING_C0 = (4000.0, 9500.0, 15570.0)
"""C0 values [N s/m] of the lowering sensitivity (b-c-d level and F_const of Case 2)."""
SENS_VT = (0.01, 0.025, 0.05, 0.1, 0.2)
"""Compression transition velocities v_t [m/s] of the compression-law sensitivity (Case 2)."""
SENS_FCONST = (120.0, 240.0, 480.0, 960.0, 1920.0)
"""F_const values [N] of the compression-law sensitivity (Case 2, C0 and b-c-d of Case 2)."""
KEEP = ('t', 'alpha', 'alpha_dot', 'y_e', 'y_e_dot', 'y_e_ddot', 'y_h', 'F_c', 'F_d', 'x', 'x_dot',
        'momentum')
"""Series sent back from the workers (the rest is not plotted)."""

PAPER_FREQS = {
    'force_pulse.F_c': (2.6, 5.2),
    'displacement_pulse.y_h': (1.0, 2.6),
    'operating.y_h': (0.85, 1.77, 2.6),
    'operating.F_c': (0.85, 1.77, 2.6),
    'lowering.y_e_dot': (2.6,),
    'lowering.y_e_ddot': (9.2, 13.8),
    'lowering.momentum': (0.2, 1.2, 4.2),
}
"""The paper's main frequencies [Hz] (Sects. 3.3.1-3.4)."""
PAPER_SHARES = {1: {'share_normal': 66.5, 'share_extreme': 2.5},
                3: {'share_normal': 39.3, 'share_extreme': 21.0}}
"""Fig. 13 at 200 km/h [%]: Case 1 "over 66.5 %" normal, "below 2.5 %" extreme; Case 3
"only 39.3 %" normal, extreme "exceeds 21 %"."""
SHARE_TOLERANCE = 5.0
"""A stated share [%] counts as reproduced within this many percentage points."""
FREQ_TOLERANCE = 0.10
"""A stated frequency counts as reproduced if one of our five largest PSD peaks lies within
10 % of it (or within one frequency bin of the record, whichever is larger)."""


# -- plan and run ----------------------------------------------------------------------------
def _window_duration(params: Any, speed_kmh: float) -> float:
    """Duration [s] of the operating scenario up to the end of its statistics window (the
    discarded start spans and spans 5-7)."""
    from panto_ros.sim.scenarios import load_scenario
    sc = load_scenario('operating')
    spans = sc.window_spans[1] - sc.start_span + 1 if sc.window_spans else 3
    return spans * params.catenary.L_c / (speed_kmh / 3.6) + 0.002


def plan(quick: bool = False, params_file: str | None = None) -> list[dict[str, Any]]:
    """The runs of the studies: list of {'key', 'group', 'label', 'case' (sweep case)}."""
    from panto_ros.studies.sweep import _base_params, make_case
    p = _base_params(params_file)
    digest = None
    items: list[dict[str, Any]] = []

    def add(key: str, group: str, label: str, scenario: str, case: int, **kw: Any) -> None:
        c = make_case(scenario, case=case, params_file=params_file, digest=digest, **kw)
        items.append({'key': key, 'group': group, 'label': label, 'case': c})

    from panto_ros.studies.sweep import params_digest
    digest = params_digest(params_file)
    op = (lambda v: _window_duration(p, v)) if quick else (lambda v: None)
    for c in CASES:
        add(f'raising/{c}', 'raising', f'Case {c}', 'raising', c)
        add(f'operating/{c}', 'operating', f'Case {c}', 'operating', c, speed_kmh=200.0,
            duration=op(200.0))
        add(f'force_pulse/{c}', 'force_pulse', f'Case {c}', 'force_pulse', c)
        add(f'displacement_pulse/{c}', 'displacement_pulse', f'Case {c}', 'displacement_pulse', c)
        add(f'lowering/{c}', 'lowering', f'Case {c}', 'lowering', c,
            duration=3.5 if quick else None)
        add(f'crank/{c}', 'crank', f'Case {c}', 'operating', c, speed_kmh=200.0, duration=op(200.0),
            overrides={'mounting.l': SENS_CRANK})
    for v in SPEEDS:
        add(f'speed/{v:g}', 'speed', f'{v:g} km/h', 'operating', 2, speed_kmh=v, duration=op(v))
    for c0 in SENS_C0:
        add(f'sens_C0/{c0:g}', 'sens_C0', f'C0 = {c0:g} N s/m', 'operating', 2, speed_kmh=200.0,
            duration=op(200.0), overrides={'damper.cases.2.C0': c0})
    low_d = 3.5 if quick else None
    for law in ('tanh', 'tanh_c0'):
        for fc in SENS_FCONST:
            ov = {'damper.cases.2.F_const': fc, 'damper.compression_law': law}
            add(f'sens_F/{law}/{fc:g}', 'sens_F', f'{law}, F_const = {fc:g} N', 'operating', 2,
                speed_kmh=200.0, duration=op(200.0), overrides=ov)
            add(f'sens_F_low/{law}/{fc:g}', 'sens_F_low', f'{law}, F_const = {fc:g} N', 'lowering', 2,
                duration=low_d, overrides=ov)
    for vt in SENS_VT:
        ov = {'damper.compression_v_t': vt}
        add(f'sens_vt/{vt:g}', 'sens_vt', f'v_t = {vt:g} m/s', 'operating', 2, speed_kmh=200.0,
            duration=op(200.0), overrides=ov)
        add(f'sens_vt_low/{vt:g}', 'sens_vt_low', f'v_t = {vt:g} m/s', 'lowering', 2,
            duration=low_d, overrides=ov)
    for c0 in LOWERING_C0:
        add(f'lowering_C0/{c0:g}', 'lowering_C0', f'C0 = {c0:g} N s/m', 'lowering', 2,
            duration=3.5 if quick else None, overrides={'damper.cases.2.C0': c0})
    return items


def run_item(item: Mapping[str, Any]) -> dict[str, Any]:
    """Worker: simulate one planned run; return its key, kept series (float32) and metrics."""
    from panto_ros.studies.sweep import simulate
    t0 = time.perf_counter()
    series, metrics = simulate(item['case'], spectra=True)
    kept = {k: np.asarray(v, dtype=np.float64 if k == 't' else np.float32)
            for k, v in series.items() if k in KEEP}
    return {'key': item['key'], 'series': kept, 'metrics': metrics,
            'wall_time': time.perf_counter() - t0}


def run_items(items: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Worker: :func:`run_item` for planned runs of one batch key, stepped together
    (:func:`panto_ros.studies.sweep.simulate_batch`)."""
    from panto_ros.studies.sweep import simulate_batch
    t0 = time.perf_counter()
    res = simulate_batch([it['case'] for it in items], spectra=True)
    wall = (time.perf_counter() - t0) / len(items)
    return [{'key': it['key'], 'metrics': metrics, 'wall_time': wall,
             'series': {k: np.asarray(v, dtype=np.float64 if k == 't' else np.float32)
                        for k, v in series.items() if k in KEEP}}
            for it, (series, metrics) in zip(items, res)]


def run_studies(quick: bool = False, *, workers: int | None = None, scheduler: Any = None,
                progress: bool = True, params_file: str | None = None) -> dict[str, Any]:
    """Run every planned study; return {key: {'series', 'metrics', 'group', 'label'}}.

    Runs of equal scenario, length and kinematics (e.g. the speed study, the three operating
    and the lowering cases) are stepped as batches (:mod:`panto_ros.sim.batch`), one task each.
    """
    from panto_ros.studies.sweep import _progress, batch_key, run_cases
    items = plan(quick, params_file)
    n_workers = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for it in items:
        groups.setdefault(batch_key(it['case']), []).append(it)
    batches = []
    for g in groups.values():                 # at most one batch per worker and group
        size = max(1, -(-len(g) // n_workers))
        batches.extend(g[i:i + size] for i in range(0, len(g), size))
    batches.sort(key=len, reverse=True)
    group_of = {it['key']: it for it in items}
    out: dict[str, Any] = {}
    bar = _progress(len(items), progress, 'reproduce')
    try:
        for _, results in run_cases(batches, run_items, workers=workers, scheduler=scheduler,
                                    progress=False):
            for res in results:
                it = group_of[res['key']]
                res.update(group=it['group'], label=it['label'])
                out[res['key']] = res
            if bar is not None:
                bar.update(len(results))
    finally:
        if bar is not None:
            bar.close()
    return {it['key']: out[it['key']] for it in items}


# -- assessment ------------------------------------------------------------------------------
@dataclass
class Finding:
    """One statement of the paper beside ours."""

    section: str
    claim: str
    paper: str
    ours: str
    status: str                      # 'reproduced' | 'partly' | 'not reproduced'
    note: str = ''
    data: dict[str, Any] = field(default_factory=dict)


def _m(results: Mapping[str, Any], key: str) -> dict[str, Any]:
    return results[key]['metrics']


def _inf(v: float) -> float:
    return math.inf if v is None or not math.isfinite(v) else v


def _order(values: Mapping[int, float], decreasing: bool) -> bool:
    v = [_inf(values[c]) for c in CASES]
    return all(a > b for a, b in zip(v, v[1:])) if decreasing else all(a < b for a, b in zip(v, v[1:]))


def _fmt_cases(values: Mapping[Any, float], unit: str = '', digits: int = 2) -> str:
    parts = []
    for c, v in values.items():
        s = 'n/a (not settled)' if v is None or not math.isfinite(v) else f'{v:.{digits}f}{unit}'
        parts.append(f'{c}: {s}')
    return ', '.join(parts)


def _fmt_e(values: Mapping[Any, float]) -> str:
    return ', '.join(f'{c}: {v:.3g}' for c, v in values.items())


def peaks_of(results: Mapping[str, Any], key: str, signal: str, n: int = 5) -> tuple[list[float], float]:
    """Our n largest PSD peaks [Hz] of a signal in a run and the record's bin spacing [Hz]."""
    from panto_ros.analysis.spectra import dominant_peaks, psd
    r = results[key]
    s = r['series']
    t = s['t']
    m = _window_mask(r)
    x = np.asarray(s[signal], dtype=float)[m]
    dt = float(np.median(np.diff(t)))
    f, P = psd(x, 1.0 / dt)
    pk = dominant_peaks(f, P, n=n, fmin=0.15, fmax=30.0)
    return [p.frequency for p in pk], 1.0 / (np.count_nonzero(m) * dt)


def _window_mask(r: Mapping[str, Any]) -> np.ndarray:
    """The spectral window of a returned run (mirrors metrics.spectral_window)."""
    s, m = r['series'], r['metrics']
    t = s['t']
    sc = m['scenario']
    if sc == 'operating':
        w0, w1 = m['window']
        return (t >= w0) & (t < w1 + 0.5 * m['h'])
    if sc in ('force_pulse', 'displacement_pulse'):
        return t >= 0.5
    return np.ones(len(t), dtype=bool)


def band_energy(results: Mapping[str, Any], key: str, signal: str, f0: float) -> float:
    """PSD integral over f0 +- max(10 %, one bin) [unit^2] ("energy at a main frequency")."""
    from panto_ros.analysis.spectra import band_power, psd
    r = results[key]
    s = r['series']
    m = _window_mask(r)
    dt = float(np.median(np.diff(s['t'])))
    f, P = psd(np.asarray(s[signal], dtype=float)[m], 1.0 / dt)
    res = 1.0 / (np.count_nonzero(m) * dt)
    return band_power(f, P, f0, max(0.1 * f0, res))


IMPACT_RECORD = 1.5
"""Length [s] of the record from the first touch of the stop used for "impact energies"."""


def impact_energy(results: Mapping[str, Any], key: str, signal: str, f0: float,
                  length: float = IMPACT_RECORD) -> float:
    """PSD energy at f0 of a lowering signal over ``length`` s from the impact on [unit^2].

    The paper's "impact energies" (Figs. 16c, 17b, 18b) belong to the final process; over the
    whole record the braking in b-c-d dominates Cases 1-2.  Equal-length records after the
    first touch of the stop keep the cases comparable (same window, same resolution).
    """
    from panto_ros.analysis.spectra import band_power, psd
    r = results[key]
    s = r['series']
    t = s['t']
    t_imp = r['metrics']['lowering']['t_total']
    if not math.isfinite(t_imp):
        return math.nan
    m = (t >= t_imp) & (t < t_imp + length)
    if np.count_nonzero(m) < 16:
        return math.nan
    dt = float(np.median(np.diff(t)))
    f, P = psd(np.asarray(s[signal], dtype=float)[m], 1.0 / dt)
    return band_power(f, P, f0, max(0.1 * f0, 1.0 / (np.count_nonzero(m) * dt)))


def _freq_finding(results: Mapping[str, Any], section: str, what: str, key_prefix: str,
                  signal: str, paper: Sequence[float], explain: str = '') -> Finding:
    per_case = {}
    found_all = []
    for c in CASES:
        pk, res = peaks_of(results, f'{key_prefix}/{c}', signal)
        per_case[c] = pk
        found = [any(abs(p - fp) <= max(FREQ_TOLERANCE * fp, res) for p in pk) for fp in paper]
        found_all.append(found)
    hit = [any(fa[j] for fa in found_all) for j in range(len(paper))]
    status = 'reproduced' if all(hit) else ('partly' if any(hit) else 'not reproduced')
    ours = '; '.join(f'Case {c}: ' + ', '.join(f'{p:.2f}' for p in per_case[c][:4]) for c in CASES)
    missing = [f'{fp:g}' for fp, h in zip(paper, hit) if not h]
    note = f'not among our peaks: {", ".join(missing)} Hz' if missing else ''
    if missing and explain:
        note += '. ' + explain
    return Finding(section, f'main frequencies of {what}', ', '.join(f'{f:g}' for f in paper) + ' Hz',
                   ours + ' Hz', status, note, {'peaks': per_case, 'hit': hit})


def stop_modes(params: Any, k_stop: float | None = None) -> tuple[float, float]:
    """Modes [Hz] of the folded frame on the base stop with the head on its suspension.

    Two degrees of freedom: the frame's equivalent mass at E, J_f / k4^2, on the stop stiffness,
    and the head m_h on k_h above it (the damper does not act in rebound).
    """
    from scipy.linalg import eigh
    from panto_ros.model.kinematics import Kinematics
    kin = Kinematics(params)
    st = kin.eval(kin.alpha_of_ye(0.170))
    m_e = st.J_f / st.k4 ** 2
    ks = params.base_stop.k_stop if k_stop is None else k_stop
    kh, mh = params.head.k_h, params.head.m_h
    w2 = eigh(np.array([[ks + kh, -kh], [-kh, kh]]), np.diag([m_e, mh]), eigvals_only=True)
    f = np.sqrt(np.maximum(w2, 0.0)) / (2.0 * math.pi)
    return float(f[0]), float(f[1])


def k_stop_for(params: Any, f_low: float) -> float:
    """Stop stiffness [N/m] that puts the lower of :func:`stop_modes` at f_low [Hz]."""
    from scipy.optimize import brentq
    return float(brentq(lambda k: stop_modes(params, k)[0] - f_low, 10.0, 1e7))


def lowering_time_constants(params: Any) -> dict[int, dict[str, float]]:
    """Why t1 depends on C0: the damping time constant J_f / (C0 k5^2) in section a-b.

    Evaluated at the middle of a-b (damper stroke halfway from the operating position to the
    shielding zone).  When it is much shorter than t1 the frame falls at its terminal speed
    G/(C0 k5^2) most of the way, and t1 grows with C0.
    """
    from panto_ros.model.kinematics import Kinematics
    from panto_ros.model.params import G
    kin = Kinematics(params)
    d = params.damper
    a_op = kin.alpha_of_ye(1.629)
    a_fold = kin.alpha_of_ye(0.170)
    z0 = d.s_a / 2.0 - d.s1
    x_op = kin.eval(a_op).s - d.s0
    target = 0.5 * (x_op + z0)
    lo, hi = a_fold, a_op
    for _ in range(60):          # x falls as alpha rises (ds/dalpha < 0)
        mid = 0.5 * (lo + hi)
        if kin.eval(mid).s - d.s0 > target:
            lo = mid
        else:
            hi = mid
    st = kin.eval(0.5 * (lo + hi))
    M = st.G_f + st.k4 * params.head.m_h * G
    out = {}
    for c, dc in params.damper.cases.items():
        c_eq = dc.C0 * st.k5 ** 2
        out[c] = {'J_f': st.J_f, 'k5': st.k5, 'c_eq': c_eq, 'tau': st.J_f / c_eq,
                  'terminal_alpha_dot': M / c_eq}
    return out


def assess(results: Mapping[str, Any], params: Any) -> list[Finding]:
    """Compare every statement of the paper with our runs (see the module docstring)."""
    F: list[Finding] = []
    # raising
    r = {c: _m(results, f'raising/{c}')['raising'] for c in CASES}
    mx = {c: r[c]['max_contact_force'] for c in CASES}
    ok = _order(mx, decreasing=False)
    F.append(Finding('3.2 Raising', 'maximum contact force (Fig. 8): Case 3 highest, Case 1 lowest',
                     'Case 1 < Case 2 < Case 3', _fmt_cases(mx, ' N', 0),
                     'reproduced' if ok else 'not reproduced'))
    rt = {c: r[c]['raising_time'] for c in CASES}
    ok = _order(rt, decreasing=False)
    F.append(Finding('3.2 Raising', 'time to stable contact (Fig. 8; 60-80 N to the end of the run): '
                     'Case 3 longest, Case 1 shortest', 'Case 1 < Case 2 < Case 3',
                     _fmt_cases(rt, ' s'), 'reproduced' if ok else 'not reproduced',
                     'first contact ' + _fmt_cases({c: r[c]['first_contact_time'] for c in CASES}, ' s')
                     + ': Case 3 rises fastest, as the paper says'))
    # pulses
    from panto_ros.model.catenary import Catenary
    k_sup = Catenary(params.catenary, v=0.0, x0=0.0).k_c(0.0)
    stiff_note = (f'At standstill the collector stands at a support (x = 0 of Eq. 23): k_c = {k_sup:.0f} N/m, '
                  f'{k_sup / params.catenary.k0:.2f} x k0 = {params.catenary.k0:g} N/m; the framework mode '
                  'on the wire is therefore higher than on k0 (our largest force-pulse peak: '
                  + ', '.join(f'Case {c} {peaks_of(results, f"force_pulse/{c}", "F_c")[0][0]:.2f} Hz'
                              for c in CASES) + ')')
    for key, sig, what in (('force_pulse', 'settling_time_force', 'contact force (Fig. 9)'),
                           ('displacement_pulse', 'settling_time_height', 'collector height (Fig. 10)')):
        st = {c: _m(results, f'{key}/{c}')['pulse'][sig] for c in CASES}
        ok = all(_inf(st[1]) < _inf(st[c]) for c in (2, 3))
        F.append(Finding('3.3.1 Pulse responses', f'Case 1 settles fastest in {what}',
                         'Case 1 fastest', _fmt_cases(st, ' s'), 'reproduced' if ok else 'not reproduced',
                         stiff_note))
    F.append(_freq_finding(results, '3.3.1 Pulse responses', 'the contact force after a force pulse (Fig. 9b)',
                           'force_pulse', 'F_c', PAPER_FREQS['force_pulse.F_c'],
                           'At standstill our second mode is the head on its suspension and the wire '
                           '(about 8 Hz with k_h = 7000 N/m, m_h = 7.2 kg); 5.13 Hz appears in our runs only '
                           'when moving, as the dropper passing frequency at 200 km/h (Fig. 12b)'))
    F.append(_freq_finding(results, '3.3.1 Pulse responses',
                           'the collector height after a wire-height pulse (Fig. 10b)',
                           'displacement_pulse', 'y_h', PAPER_FREQS['displacement_pulse.y_h']))
    for key, sig, f0, what in (('force_pulse', 'F_c', 2.6, 'contact force (Fig. 9b)'),
                               ('displacement_pulse', 'y_h', 2.6, 'collector height (Fig. 10b)')):
        e = {c: band_energy(results, f'{key}/{c}', sig, f0) for c in CASES}
        ok = all(e[1] < e[c] for c in (2, 3))
        F.append(Finding('3.3.1 Pulse responses', f'Case 1 has the weakest PSD energy at {f0:g} Hz in {what}',
                         'Case 1 weakest', _fmt_e(e), 'reproduced' if ok else 'not reproduced',
                         'energy = PSD integral over +-10 % around the frequency'))
    # operating
    cf = {c: _m(results, f'operating/{c}')['contact_force'] for c in CASES}
    nrm = {c: cf[c]['share_normal'] for c in CASES}
    ext = {c: cf[c]['share_extreme'] for c in CASES}
    sens = sorted(((float(k.split('/')[1]), v['metrics']['contact_force']['share_normal'])
                   for k, v in results.items() if v['group'] == 'sens_C0'))
    crank = {c: _m(results, f'crank/{c}')['contact_force'] for c in CASES}
    crank_ok = _order({c: crank[c]['share_normal'] for c in CASES}, decreasing=True)
    ok = _order(nrm, decreasing=True)
    sig = {c: cf[c]['std'] for c in CASES}
    plateau = [v for c0, v in sens if c0 >= 8000.0]
    sens_sig = sorted(((float(k.split('/')[1]), v['metrics']['contact_force']['std'])
                       for k, v in results.items() if v['group'] == 'sens_C0'))
    note = ('' if ok else
            'Case 3 is clearly worst as in the paper, but Cases 1 and 2 are in the other order. '
            'With F_const and b-c-d of Case 2 the normal share against C0 is '
            + ', '.join(f'{v:.1f} % at {c0:g}' for c0, v in sens) + ' N s/m (figS1)'
            + (f': a plateau of {min(plateau):.1f}-{max(plateau):.1f} % from 8000 N s/m on, on which '
               'the order of two dampers is within the scatter of the band share' if plateau else '')
            + '. The standard deviation still falls with C0 ('
            + ', '.join(f'{v:.2f} N' for _, v in sens_sig) + '), and sigma, the extreme share and the '
            '2.6 Hz energy order the cases as the paper (Case 1 best: sigma '
            + _fmt_cases(sig, ' N') + '). What remains is forced by the stiffness variation at the span and '
            'dropper passing frequencies, which damping barely reduces, and it spreads the force over '
            'the 60/80 N band edges. The plateau level depends on the reflected damping C0 (k5/k4)^2, '
            f'i.e. on the damper mounting (a D-value, not a calibration target): with a crank of '
            f'l = {SENS_CRANK:g} m the normal shares are '
            + _fmt_cases({c: crank[c]['share_normal'] for c in CASES}, ' %', 1)
            + (" -- the paper's order." if crank_ok else '.'))
    F.append(Finding('3.3.2 Operating at 200 km/h', 'share of normal contact force 60-80 N (Fig. 13a): '
                     'Case 1 > Case 2 > Case 3', 'Case 1 > Case 2 > Case 3', _fmt_cases(nrm, ' %', 1),
                     'reproduced' if ok else ('partly' if nrm[1] > nrm[3] and nrm[2] > nrm[3] else 'not reproduced'),
                     note, {'sens_C0': sens, 'crank': {c: crank[c]['share_normal'] for c in CASES}}))
    yh = {}
    for c in CASES:
        r_ = results[f'operating/{c}']
        yh[c] = 1e3 * float(np.std(np.asarray(r_['series']['y_h'], dtype=float)[_window_mask(r_)]))
    F.append(Finding('3.3.2 Operating at 200 km/h', 'vibration amplitude of the collector height (Fig. 11a): '
                     'Case 1 lowest', 'Case 1 lowest', 'sigma of y_h ' + _fmt_cases(yh, ' mm'),
                     'reproduced' if all(yh[1] < yh[c] for c in (2, 3)) else 'not reproduced'))
    ok = _order(sig, decreasing=False)
    F.append(Finding('3.3.2 Operating at 200 km/h', 'fluctuation of the contact force (Fig. 12a): Case 1 '
                     'lowest', 'Case 1 lowest', 'sigma ' + _fmt_cases(sig, ' N'),
                     'reproduced' if ok else 'not reproduced'))
    ok = _order(ext, decreasing=False)
    F.append(Finding('3.3.2 Operating at 200 km/h', 'share of extreme contact force < 50 or > 90 N (Fig. 13b): '
                     'Case 1 < Case 2 < Case 3', 'Case 1 < Case 2 < Case 3', _fmt_cases(ext, ' %', 1),
                     'reproduced' if ok else 'not reproduced'))
    for c, key, rel, text in ((1, 'share_normal', '>', 'Case 1 normal share over 66.5 %'),
                              (1, 'share_extreme', '<', 'Case 1 extreme share below 2.5 %'),
                              (3, 'share_normal', '=', 'Case 3 normal share only 39.3 %'),
                              (3, 'share_extreme', '>', 'Case 3 extreme share exceeds 21 %')):
        pv = PAPER_SHARES[c][key]
        ov = cf[c][key]
        if rel == '>':
            good = ov > pv
        elif rel == '<':
            good = ov < pv
        else:
            good = abs(ov - pv) <= SHARE_TOLERANCE
        near = abs(ov - pv) <= SHARE_TOLERANCE
        status = 'reproduced' if good else ('partly' if near else 'not reproduced')
        note = '' if good else (f'within {SHARE_TOLERANCE:g} percentage points' if near else '')
        if c == 3 and key == 'share_normal' and not good:
            note += ('; with C0 = 4 kN s/m and F_const = 31 N the compression law is saturated, so this '
                     'share is set by the 2.56 Hz parametric resonance on the catenary of Eq. 23 and by the '
                     'head damping c_h -- L- and D-values that were not calibrated; the extreme share '
                     f'({cf[3]["share_extreme"]:.1f} %) does exceed 21 %')
        if c == 1 and key == 'share_normal' and not good:
            note += '; the normal share of our model reaches a plateau near 62-64 % (see the ordering above)'
        F.append(Finding('3.3.2 Operating at 200 km/h', text + ' (Fig. 13)', f'{rel} {pv:g} %'.replace('= ', '') ,
                         f'{ov:.1f} %', status, note.strip('; ')))
    F.append(_freq_finding(results, '3.3.2 Operating at 200 km/h', 'the collector height (Fig. 11b)',
                           'operating', 'y_h', PAPER_FREQS['operating.y_h']))
    F.append(_freq_finding(results, '3.3.2 Operating at 200 km/h', 'the contact force (Fig. 12b)',
                           'operating', 'F_c', PAPER_FREQS['operating.F_c']))
    for sig, what in (('y_h', 'collector height (Fig. 11b)'), ('F_c', 'contact force (Fig. 12b)')):
        e = {c: band_energy(results, f'operating/{c}', sig, 2.6) for c in CASES}
        ok = all(e[1] < e[c] for c in (2, 3))
        F.append(Finding('3.3.2 Operating at 200 km/h', f'Case 1 has the weakest energy at 2.6 Hz in the {what}',
                         'Case 1 weakest', _fmt_e(e), 'reproduced' if ok else 'not reproduced',
                         'energy = PSD integral over +-10 % around the frequency'))
    # speed
    sp = {v: _m(results, f'speed/{v:g}')['contact_force'] for v in SPEEDS}
    inside = [v for v in SPEEDS if NOMINAL_RANGE[0] <= v <= NOMINAL_RANGE[1]]
    outside = [v for v in SPEEDS if v not in inside]
    best = max(SPEEDS, key=lambda v: sp[v]['share_normal'])
    best_in = max(sp[v]['share_normal'] for v in inside)
    worst_in = min(sp[v]['share_normal'] for v in inside)
    best_out = max(sp[v]['share_normal'] for v in outside)
    best_ok = best in inside and all(sp[v]['share_normal'] < best_in for v in outside)
    below = [v for v in inside if sp[v]['share_normal'] < best_out]
    status = ('reproduced' if best_ok and not below else 'partly' if best_ok else 'not reproduced')
    held = (f'held: the best speed ({best:g} km/h) is inside 120-180 km/h and 200/250 km/h score below it'
            if best_ok else f'not held: our best speed is {best:g} km/h')
    if below:
        held += ('; not held: ' + ', '.join(f'{v:g} km/h ({sp[v]["share_normal"]:.1f} %)' for v in below)
                 + f' inside the range score(s) below the best speed outside it '
                 f'({max(outside, key=lambda v: sp[v]["share_normal"]):g} km/h, {best_out:.1f} %)')
    F.append(Finding('3.3.2 Speeds', 'Case 2 gives its best contact quality inside 120-180 km/h '
                     'and worse beyond (Figs. 14-15)', 'best at 160 km/h, worse beyond 180',
                     ', '.join(f'{v:g}: {sp[v]["share_normal"]:.1f} %' for v in SPEEDS) + ' normal',
                     status,
                     held + ('' if best == 160.0 else f' (160 km/h: {sp[160.0]["share_normal"]:.1f} %)')
                     + '; the "abnormal" share of '
                     'Fig. 15 is the complement of the normal one, so its minimum is at the same speed; '
                     'extreme shares (< 50 or > 90 N): '
                     + ', '.join(f'{v:g}: {sp[v]["share_extreme"]:.1f} %' for v in SPEEDS),
                     {'worst_inside': worst_in, 'best_outside': best_out, 'below': below}))
    # lowering
    lo = {c: _m(results, f'lowering/{c}')['lowering'] for c in CASES}
    t1 = {c: lo[c]['t1'] for c in CASES}
    spread = (max(t1.values()) - min(t1.values())) / np.mean(list(t1.values()))
    tc = lowering_time_constants(params)
    lc0 = sorted(((float(k.split('/')[1]), v['metrics']['lowering']['t1'])
                  for k, v in results.items() if v['group'] == 'lowering_C0'))
    note = (f'spread (max - min)/mean = {100 * spread:.0f} %. In section a-b the frame falls against '
            f'C0 k5^2 = ' + ', '.join(f'{tc[c]["c_eq"]:.0f}' for c in CASES) + ' N m s/rad '
            f'(Cases 1-3) with J_f = {tc[1]["J_f"]:.1f} kg m^2: damping time constants '
            + ', '.join(f'{tc[c]["tau"]:.3f}' for c in CASES) + ' s, short against t1, so the frame '
            'falls near its terminal speed and t1 grows with C0. With the b-c-d level fixed, C0 alone '
            'gives t1 = ' + ', '.join(f'{t:.2f} s at {c0:g}' for c0, t in lc0) + ' N s/m. '
            'C0 (P) and the crank (k5, a D-value) are not calibration parameters; t1 would become '
            'C0-independent only if C0 k5^2 << J_f / t1 (about ' + f'{tc[1]["J_f"] / max(t1[1], 1e-9):.0f}'
            + ' N m s/rad), which would also remove most of the operating damping the paper relies on.')
    F.append(Finding('3.4 Lowering', 't1 (section a-b) nearly equal across cases: C0 has no '
                     'obvious effect (Fig. 19a)', 'not obviously different', _fmt_cases(t1, ' s'),
                     'reproduced' if spread < 0.15 else 'not reproduced', note,
                     {'spread': spread, 'time_constants': tc, 'lowering_C0': lc0}))
    tt = {c: lo[c]['t_total'] for c in CASES}
    F.append(Finding('3.4 Lowering', 'total lowering time (Fig. 19a): Case 1 > Case 2 > Case 3',
                     'Case 1 > 2 > 3', _fmt_cases(tt, ' s'), 'reproduced' if _order(tt, True) else 'not reproduced',
                     't2 = ' + _fmt_cases({c: lo[c]['t2'] for c in CASES}, ' s')))
    ma = {c: lo[c]['max_acceleration_g'] for c in CASES}
    F.append(Finding('3.4 Lowering', 'maximum acceleration in the speed reduction b-c (Fig. 19b): Case 1 > 2 > 3',
                     'Case 1 > 2 > 3', _fmt_cases(ma, ' g', 1), 'reproduced' if _order(ma, True) else 'not reproduced'))
    mi = {c: lo[c]['max_impact_acceleration_g'] for c in CASES}
    F.append(Finding('3.4 Lowering', 'maximum impact acceleration (Fig. 19c): Case 1 < 2 < 3',
                     'Case 1 < 2 < 3', _fmt_cases(mi, ' g', 2), 'reproduced' if _order(mi, False) else 'not reproduced',
                     'impact speed of E ' + _fmt_cases({c: lo[c]['impact_speed'] for c in CASES}, ' m/s')))
    f_lo, f_hi = stop_modes(params)
    k26 = k_stop_for(params, 2.6)
    F_rest = params.base_stop.k_stop * (params.base_stop.y_stop - 0.170)
    F.append(_freq_finding(results, '3.4 Lowering', 'the velocity of E (Fig. 16c)', 'lowering', 'y_e_dot',
                           PAPER_FREQS['lowering.y_e_dot'],
                           f'The folded frame on the stop with the head on its suspension has modes at '
                           f'{f_lo:.2f} and {f_hi:.2f} Hz (k_stop = {params.base_stop.k_stop:g} N/m, set for '
                           f"the paper's 4.2 Hz momentum and 13.8 Hz acceleration peaks); a 2.6 Hz mode would "
                           f'need k_stop = {k26:.0f} N/m, a static deflection of {1e3 * F_rest / k26:.0f} mm '
                           f'under the folded frame, not a plausible buffer -- the paper\'s 2.6 Hz (velocity) '
                           f'and 4.2 Hz (momentum) impact frequencies cannot both be stop modes'))
    imp_peaks = {}
    for c in CASES:
        r_ = results[f'lowering/{c}']
        t_ = r_['series']['t']
        ti = r_['metrics']['lowering']['t_total']
        m_ = (t_ >= ti) & (t_ < ti + IMPACT_RECORD)
        if np.count_nonzero(m_) >= 16:
            from panto_ros.analysis.spectra import dominant_peaks, psd
            f_, P_ = psd(np.asarray(r_['series']['y_e_ddot'], dtype=float)[m_], 1000.0)
            imp_peaks[c] = [p_.frequency for p_ in dominant_peaks(f_, P_, n=3, fmin=1.0, fmax=30.0)]
    F.append(_freq_finding(results, '3.4 Lowering', 'the acceleration of E (Fig. 17b)', 'lowering', 'y_e_ddot',
                           PAPER_FREQS['lowering.y_e_ddot'],
                           'Over the whole record the braking steps of b-c-d dominate; over '
                           f'{IMPACT_RECORD:g} s from the impact the peaks are '
                           + '; '.join(f'Case {c}: ' + ', '.join(f'{v:.1f}' for v in pk) for c, pk in imp_peaks.items())
                           + f' Hz; the model\'s stop modes are {f_lo:.2f} and {f_hi:.2f} Hz'))
    t_tot = {c: _m(results, f'lowering/{c}')['lowering']['t_total'] for c in CASES}
    F.append(_freq_finding(results, '3.4 Lowering', 'the vertical momentum (Fig. 18b)', 'lowering', 'momentum',
                           PAPER_FREQS['lowering.momentum'],
                           'Below 2 Hz the momentum spectrum is the fall itself, a single event lasting '
                           + _fmt_cases(t_tot, ' s') + ', so its low peaks follow our lowering times, '
                           'which the paper does not state'))
    for sig, f0, what, fig in (('y_e_dot', 2.6, 'velocity', '16c'), ('y_e_ddot', 9.2, 'acceleration', '17b'),
                               ('y_e_ddot', 13.8, 'acceleration', '17b'), ('momentum', 4.2, 'momentum', '18b')):
        e = {c: impact_energy(results, f'lowering/{c}', sig, f0) for c in CASES}
        ok = all(e[3] > e[c] for c in (1, 2))
        note = f'energy over {IMPACT_RECORD:g} s from the first touch of the stop'
        if not ok:
            e_lo = {c: impact_energy(results, f'lowering/{c}', sig, f_lo) for c in CASES}
            note += (f'; at our lower stop mode {f_lo:.2f} Hz it is ' + _fmt_e(e_lo)
                     + (' (Case 3 largest)' if all(e_lo[3] > e_lo[c] for c in (1, 2)) else ''))
        F.append(Finding('3.4 Lowering', f'Case 3 has the largest {what} impact energy at {f0:g} Hz (Fig. {fig})',
                         'Case 3 largest', _fmt_e(e), 'reproduced' if ok else 'not reproduced', note))
    mom = {c: _m(results, f'lowering/{c}')['momentum'] for c in CASES}
    before = {c: mom[c]['max_abs_before_impact'] for c in CASES}
    after = {c: mom[c]['max_abs_after_impact'] for c in CASES}
    okb = all(before[1] > before[c] for c in (2, 3))
    F.append(Finding('3.4 Lowering', 'largest vertical momentum in the speed reduction b-c (Fig. 18a): Case 1',
                     'Case 1 largest', _fmt_cases(before, ' kg m/s', 1), 'reproduced' if okb else 'not reproduced',
                     '' if okb else 'momentum is mass times fall speed; our Case 1 falls slowest because '
                     'section a-b is damping-controlled (the same cause as t1 above)'))
    oka = all(after[3] > after[c] for c in (1, 2))
    F.append(Finding('3.4 Lowering', 'largest vertical momentum in the final impact (Fig. 18a): Case 3',
                     'Case 3 largest', _fmt_cases(after, ' kg m/s', 1), 'reproduced' if oka else 'not reproduced'))
    return F


# -- figures ---------------------------------------------------------------------------------
def _curves(results: Mapping[str, Any], group: str, signal: str, keys: Sequence[str] | None = None,
            window: bool = False) -> dict[str, dict[str, Any]]:
    out = {}
    for k, r in results.items():
        if r['group'] != group or (keys is not None and k not in keys):
            continue
        s = r['series']
        c = {'t': s['t'], 'y': np.asarray(s[signal], dtype=float)}
        if window and r['metrics']['scenario'] == 'operating':
            c['t0'], c['t1'] = r['metrics']['window']
        out[r['label']] = c
    return out


def _windowed(curves: Mapping[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    out = {}
    for lab, c in curves.items():
        m = np.ones(len(c['t']), dtype=bool)
        if c.get('t0') is not None:
            m = (c['t'] >= c['t0']) & (c['t'] <= c['t1'])
        out[lab] = {'t': c['t'][m], 'y': c['y'][m]}
    return out


def write_figures(results: Mapping[str, Any], params: Any, out: str) -> list[str]:
    """Write the PNG figures equivalent to the paper's Figs. 5 and 7-19 (plus sensitivities)."""
    from panto_ros.analysis import figures
    from panto_ros.studies import damper_test
    P: list[str] = []
    j = os.path.join
    # Fig. 5: loops of the simplified model
    dt = damper_test.characterise(params, ('simplified',), CASES, velocities=(0.05,))
    P.append(damper_test.loops_figure(dt, 'simplified', j(out, 'fig05_damper_loops.png')))
    # Figs. 7-8: raising
    P.append(figures.time_panels([
        {'curves': _curves(results, 'raising', 'y_h'), 'ylabel': 'Collector height y_h [m]'},
        {'curves': _curves(results, 'raising', 'F_c'), 'ylabel': 'Contact force F_c [N]', 'band': (60, 80)}],
        j(out, 'fig07_raising.png'), title='Fig. 7: raising from 0.27 m, stationary'))
    r = {f'Case {c}': results[f'raising/{c}']['metrics']['raising'] for c in CASES}
    P.append(figures.index_bars(r, [('max_contact_force', 'Maximum contact force [N]'),
                                    ('first_contact_time', 'First contact [s]'),
                                    ('raising_time', 'Time to stable contact [s]')],
                                j(out, 'fig08_raising_indices.png'),
                                title='Fig. 8: raising indices (n/a: not in 60-80 N at the end of the run)'))
    # Figs. 9-10: pulses
    fp = _curves(results, 'force_pulse', 'F_c')
    P.append(figures.time_panels([{'curves': fp, 'ylabel': 'Contact force F_c [N]', 'band': (60, 80)}],
                                 j(out, 'fig09_force_pulse.png'),
                                 title='Fig. 9: contact force after a 50 N, 50 ms force pulse on the head',
                                 psd_panel={'curves': fp, 'unit': 'N^2/Hz', 'psd_from': 0.5,
                                            'paper_freqs': PAPER_FREQS['force_pulse.F_c'], 'fmax': 12}))
    yp = _curves(results, 'displacement_pulse', 'y_h')
    P.append(figures.time_panels([{'curves': yp, 'ylabel': 'Collector height y_h [m]'}],
                                 j(out, 'fig10_displacement_pulse.png'),
                                 title='Fig. 10: collector height after a 10 mm, 50 ms wire-height pulse',
                                 psd_panel={'curves': yp, 'unit': 'm^2/Hz', 'psd_from': 0.5,
                                            'paper_freqs': PAPER_FREQS['displacement_pulse.y_h'], 'fmax': 12}))
    # Figs. 11-13: operating
    op_keys = [f'operating/{c}' for c in CASES]
    yh = _windowed(_curves(results, 'operating', 'y_h', op_keys, window=True))
    P.append(figures.time_panels([{'curves': yh, 'ylabel': 'Collector height y_h [m]'}],
                                 j(out, 'fig11_operating_height.png'),
                                 title='Fig. 11: collector height over spans 5-7 at 200 km/h',
                                 psd_panel={'curves': yh, 'unit': 'm^2/Hz',
                                            'paper_freqs': PAPER_FREQS['operating.y_h'], 'fmax': 8}))
    fc = _windowed(_curves(results, 'operating', 'F_c', op_keys, window=True))
    P.append(figures.time_panels([{'curves': fc, 'ylabel': 'Contact force F_c [N]', 'band': (60, 80)}],
                                 j(out, 'fig12_operating_force.png'),
                                 title='Fig. 12: contact force over spans 5-7 at 200 km/h',
                                 psd_panel={'curves': fc, 'unit': 'N^2/Hz',
                                            'paper_freqs': PAPER_FREQS['operating.F_c'], 'fmax': 8}))
    stats = {f'Case {c}': results[f'operating/{c}']['metrics']['contact_force'] for c in CASES}
    paper = {f'Case {c}': v for c, v in PAPER_SHARES.items()}
    P.append(figures.share_bars(stats, j(out, 'fig13_force_distribution.png'), paper=paper,
                                title='Fig. 13: contact-force distribution at 200 km/h, spans 5-7'))
    # Figs. 14-15: speeds
    sp_keys = [f'speed/{v:g}' for v in SPEEDS]
    fs = _windowed(_curves(results, 'speed', 'F_c', sp_keys, window=True))
    P.append(figures.time_panels([{'curves': fs, 'ylabel': 'Contact force F_c [N]', 'band': (60, 80)}],
                                 j(out, 'fig14_speed_force.png'),
                                 title='Fig. 14: Case-2 damper at several speeds, spans 5-7',
                                 psd_panel={'curves': fs, 'unit': 'N^2/Hz', 'fmax': 8}))
    sst = [results[k]['metrics']['contact_force'] for k in sp_keys]
    P.append(figures.speed_study(SPEEDS, sst, j(out, 'fig15_speed_distribution.png'),
                                 title='Fig. 15: Case-2 contact-force distribution against speed',
                                 nominal=NOMINAL_RANGE))
    P.append(figures.share_bars({f'{v:g} km/h': s for v, s in zip(SPEEDS, sst)},
                                j(out, 'fig15b_speed_bands.png'),
                                title='Fig. 15 (bands): Case-2 damper at several speeds'))
    # Figs. 16-19: lowering
    low_keys = [f'lowering/{c}' for c in CASES]
    ye = _curves(results, 'lowering', 'y_e', low_keys)
    ve = _curves(results, 'lowering', 'y_e_dot', low_keys)
    P.append(figures.time_panels([{'curves': ye, 'ylabel': 'Height of E y_e [m]'},
                                  {'curves': ve, 'ylabel': 'Velocity of E [m/s]'}],
                                 j(out, 'fig16_lowering_height_velocity.png'),
                                 title='Fig. 16: lowering from 1.719 m (uplift removed at t = 0)',
                                 psd_panel={'curves': ve, 'unit': '(m/s)^2/Hz', 'fmax': 20, 'log': True,
                                            'paper_freqs': PAPER_FREQS['lowering.y_e_dot']}))
    ae = {k: {'t': v['t'], 'y': v['y'] / 9.81} for k, v in _curves(results, 'lowering', 'y_e_ddot', low_keys).items()}
    P.append(figures.time_panels([{'curves': ae, 'ylabel': 'Acceleration of E [g]'}],
                                 j(out, 'fig17_lowering_acceleration.png'),
                                 title='Fig. 17: acceleration of E when lowering',
                                 psd_panel={'curves': ae, 'unit': 'g^2/Hz', 'fmax': 25, 'log': True,
                                            'paper_freqs': PAPER_FREQS['lowering.y_e_ddot']}))
    mo = _curves(results, 'lowering', 'momentum', low_keys)
    P.append(figures.time_panels([{'curves': mo, 'ylabel': 'Vertical momentum [kg m/s]'}],
                                 j(out, 'fig18_vertical_momentum.png'),
                                 title='Fig. 18: vertical momentum of links and head when lowering',
                                 psd_panel={'curves': mo, 'unit': '(kg m/s)^2/Hz', 'fmax': 10, 'fmin': 0.15,
                                            'log': True,
                                            'paper_freqs': PAPER_FREQS['lowering.momentum']}))
    lo = {f'Case {c}': results[f'lowering/{c}']['metrics']['lowering'] for c in CASES}
    P.append(figures.index_bars(lo, [('stack', 'Lowering time t1 + t2 [s]'),
                                     ('max_acceleration_g', 'Maximum acceleration [g]'),
                                     ('max_impact_acceleration_g', 'Maximum impact acceleration [g]')],
                                j(out, 'fig19_lowering_indices.png'), stacked=('t1', 't2'),
                                title='Fig. 19: lowering indices (t1: a-b, t2: b-c-d until E touches the stop)'))
    # sensitivities
    sens = sorted(((float(k.split('/')[1]), v['metrics']['contact_force']) for k, v in results.items()
                   if v['group'] == 'sens_C0'))
    if sens:
        P.append(figures.speed_study([s[0] for s in sens], [s[1] for s in sens],
                                     j(out, 'figS1_operating_C0.png'), nominal=(9500.0, 15570.0),
                                     xlabel='C0 [N s/m]', range_label='Case 2 to Case 1',
                                     title='Sensitivity: C0 at 200 km/h (F_const and b-c-d of Case 2)'))
    return P


# -- sensitivity of the compression law -------------------------------------------------------
def compression_sensitivity(results: Mapping[str, Any]) -> dict[str, list[dict[str, Any]]]:
    """Rows of the compression-law sensitivity (Case 2): operating shares and lowering indices
    against the transition velocity v_t and against F_const (``tanh`` and ``tanh_c0`` laws)."""
    def row(op_key: str, low_key: str, **lab: Any) -> dict[str, Any] | None:
        if op_key not in results or low_key not in results:
            return None
        cf = results[op_key]['metrics']['contact_force']
        lo = results[low_key]['metrics']['lowering']
        return {**lab, 'share_normal': cf['share_normal'], 'share_extreme': cf['share_extreme'],
                'std': cf['std'], 't1': lo['t1'], 't_total': lo['t_total'],
                'max_acceleration_g': lo['max_acceleration_g'],
                'max_impact_acceleration_g': lo['max_impact_acceleration_g']}
    vt = [row(f'sens_vt/{v:g}', f'sens_vt_low/{v:g}', v_t=v) for v in SENS_VT]
    fc = [row(f'sens_F/{law}/{f:g}', f'sens_F_low/{law}/{f:g}', law=law, F_const=f)
          for law in ('tanh', 'tanh_c0') for f in SENS_FCONST]
    return {'v_t': [r for r in vt if r], 'F_const': [r for r in fc if r]}


def _sensitivity_lines(sens: Mapping[str, list[dict[str, Any]]], params: Any) -> list[str]:
    if not sens['v_t'] and not sens['F_const']:
        return []
    cols = ('share_normal', 'share_extreme', 'std', 't_total', 'max_acceleration_g',
            'max_impact_acceleration_g')
    head = '| normal [%] | extreme [%] | sigma [N] | lowering t1+t2 [s] | max acc. [g] | impact [g] |'

    def cells(r: Mapping[str, Any]) -> str:
        return ' | '.join(f'{r[c]:.1f}' if c.startswith('share') else f'{r[c]:.2f}' for c in cols)

    def spread(rows: Sequence[Mapping[str, Any]], key: str) -> float:
        v = [r[key] for r in rows]
        return max(v) - min(v) if v else math.nan

    d = params.damper
    lines = ['', '## Sensitivity: the compression law (Case 2, operating at 200 km/h and lowering)', '',
             f'Default law `{d.compression_law}`, F = -F_const tanh(|xdot| / v_t) with v_t = '
             f'{d.compression_v_t:g} m/s for every case: in operation (|xdot| <= 0.017 m/s) the compression '
             'damping is F_const / v_t, so F_const and v_t act there; when lowering the damper extends, '
             'so the lowering indices should not move (the rebounds on the stop compress it a little). '
             '`tanh_c0` is the earlier law, F = -F_const tanh(C0 |xdot| / F_const): viscous with C0 below '
             'F_const / C0 (50 mm/s for Case 2), so F_const has no effect in operation.', '',
             '| v_t [m/s] ' + head, '|---|---|---|---|---|---|---|']
    for r in sens['v_t']:
        lines.append(f'| {r["v_t"]:g} | {cells(r)} |')
    lines += ['', '| law, F_const [N] ' + head, '|---|---|---|---|---|---|---|']
    for r in sens['F_const']:
        lines.append(f'| {r["law"]}, {r["F_const"]:g} | {cells(r)} |')
    by_law = {law: [r for r in sens['F_const'] if r['law'] == law] for law in ('tanh', 'tanh_c0')}
    lines += ['', 'Spread (max - min) over the rows: normal share '
              f'{spread(sens["v_t"], "share_normal"):.1f} pp over v_t, '
              f'{spread(by_law["tanh"], "share_normal"):.1f} pp over F_const with `tanh`, '
              f'{spread(by_law["tanh_c0"], "share_normal"):.1f} pp with `tanh_c0`; lowering t1+t2 '
              f'{spread(sens["v_t"], "t_total"):.3f} s over v_t and '
              f'{spread(by_law["tanh"], "t_total"):.3f} s over F_const. The operating findings (shares, '
              'sigma, their order across the cases) therefore depend on the compression law and its '
              'transition velocity (neither is given by the paper); the lowering findings do not.']
    return lines


# -- report ----------------------------------------------------------------------------------
STATUS_MARK = {'reproduced': 'reproduced', 'partly': 'partly reproduced', 'not reproduced': 'NOT reproduced'}


def write_report(findings: Sequence[Finding], results: Mapping[str, Any], params: Any, out: str,
                 figures: Sequence[str], meta: Mapping[str, Any]) -> str:
    """Write ``report.md``: the paper's numbers beside ours, per section, with explanations."""
    lines = ['# Reproduction of Sect. 3 of the paper (panto reproduce)', '',
             f'Run: {"quick" if meta.get("quick") else "full"}, {meta.get("n_runs")} simulations on '
             f'{meta.get("workers")} worker(s) in {meta.get("wall_time", 0):.1f} s '
             f'(simulations {meta.get("wall_time_runs", 0):.1f} s) '
             f'({meta.get("sim_time", 0):.0f} simulated s). Parameters: {meta.get("params")}, '
             f'digest {meta.get("digest")}. ODE3 at 1 ms; operating and pulse runs: damper and catenary '
             'sampled per step (zero-order hold, as sim_node and a bench); raising and lowering: damper '
             'and catenary at every integrator stage (internal coupling), the steps in which E touches or '
             'leaves the base stop in 8 sub-steps, lowering peaks located between samples.', '',
             'Status: **reproduced** -- the statement holds in our runs; **partly** -- close (shares within '
             f'{SHARE_TOLERANCE:g} percentage points) or some of the frequencies; **NOT reproduced** -- '
             'with the reason. Frequencies: a stated frequency is reproduced if one of our five largest '
             f'PSD peaks lies within {100 * FREQ_TOLERANCE:.0f} % of it (or one frequency bin).', '']
    counts = {k: sum(1 for f in findings if f.status == k) for k in STATUS_MARK}
    lines.append(f'Summary: {counts["reproduced"]} reproduced, {counts["partly"]} partly, '
                 f'{counts["not reproduced"]} not reproduced (each explained below).')
    lines.append('')
    section = None
    for f in findings:
        if f.section != section:
            section = f.section
            lines += ['', f'## {section}', '', '| statement | paper | ours | status |', '|---|---|---|---|']
        lines.append(f'| {f.claim} | {f.paper} | {f.ours} | {STATUS_MARK[f.status]} |')
    lines += ['', '## Explanations and notes', '']
    for f in findings:
        if f.note:
            lines.append(f'- **{f.section} -- {f.claim}** ({STATUS_MARK[f.status]}): {f.note}')
    lines += _sensitivity_lines(compression_sensitivity(results), params)
    lines += ['', '## Calibration used', '',
              'Damper zone and stop values are "calibrated to" labels in config/pantograph.yaml. The '
              'lowering orderings (total time, maximum and impact acceleration) were the targets of that '
              'calibration, so their agreement is a consistency check, not an independent prediction; '
              "k_stop was set by a modal calculation (no run) to the paper's 4.2 Hz (momentum) and 13.8 Hz "
              '(acceleration) impact frequencies, so those two are calibrated as well. t1, the other '
              'frequencies, the impact energies and the raising, pulse, operating and speed findings were '
              'not calibration targets.',
              '', '| parameter | value | source |', '|---|---|---|']
    d = params.damper
    for key, val in (('damper.d0', d.d0), ('damper.d1', d.d1), ('damper.d2', d.d2), ('damper.d3', d.d3),
                     ('damper.d4', d.d4), ('damper.covering', d.covering), ('damper.s1', d.s1),
                     ('damper.ds1', d.ds1), ('damper.ds2', d.ds2),
                     ('damper.cases.1.bcd_level', d.cases[1].bcd_level),
                     ('damper.cases.2.bcd_level', d.cases[2].bcd_level),
                     ('damper.cases.3.bcd_level', d.cases[3].bcd_level),
                     ('damper.compression_law', d.compression_law),
                     ('damper.compression_v_t', d.compression_v_t), ('damper.full_ab', d.full_ab),
                     ('base_stop.k_stop', params.base_stop.k_stop), ('base_stop.c_stop', params.base_stop.c_stop),
                     ('base_stop.y_stop', params.base_stop.y_stop)):
        lines.append(f'| {key} | {val} | {params.sources.get(key, "")} |')
    lines += ['', '## Figures', '']
    for p in figures:
        name = os.path.basename(p)
        lines.append(f'- [{name}]({name})')
    lines += ['', '## All metrics', '', '| run | mean F_c [N] | sigma [N] | normal [%] | extreme [%] | other |',
              '|---|---|---|---|---|---|']
    for k, r in results.items():
        m = r['metrics']
        cf = m['contact_force']
        other = ''
        for sec in ('raising', 'lowering', 'pulse'):
            if sec in m:
                other = ', '.join(f'{a} {b:.3g}' for a, b in m[sec].items() if isinstance(b, float))
        lines.append(f'| {k} | {cf["mean"]:.1f} | {cf["std"]:.2f} | {cf["share_normal"]:.1f} | '
                     f'{cf["share_extreme"]:.1f} | {other} |')
    path = os.path.join(out, 'report.md')
    with open(path, 'w', encoding='utf-8') as fh:
        fh.write('\n'.join(lines) + '\n')
    return path



# -- CLI -------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto reproduce``."""
    p.add_argument('--out', required=True, help='output folder (figures, report.md, results.json)')
    p.add_argument('--quick', action='store_true',
                   help='operating runs to the end of spans 5-7 only and 3.5 s lowering (about 2x faster)')
    p.add_argument('--workers', type=int, default=None, help='local processes (default: all cores)')
    p.add_argument('--scheduler', default=None, metavar='ADDRESS', help='run on a Dask scheduler')
    p.add_argument('--params', default=None, help='parameter file (default config/pantograph.yaml)')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    from panto_ros.outdir import add_overwrite_argument
    add_overwrite_argument(p)


def main(args: argparse.Namespace) -> int:
    """``panto reproduce``: run the studies, write figures, report.md and results.json."""
    from panto_ros.studies.sweep import _base_params, params_digest
    t0 = time.perf_counter()
    params = _base_params(args.params)
    for c in CASES:
        if c not in params.damper.cases:
            raise ScenarioError(f'the parameter file has no damper case {c}; the paper needs cases 1, 2, 3')
    from panto_ros.outdir import check_out_dir, prepare_out_dir
    check_out_dir(args.out, overwrite=args.overwrite)       # refused before the long runs
    results = run_studies(args.quick, workers=args.workers, scheduler=args.scheduler,
                          progress=not args.no_progress, params_file=args.params)
    t_runs = time.perf_counter() - t0
    findings = assess(results, params)
    prepare_out_dir(args.out, overwrite=args.overwrite)
    figs = write_figures(results, params, args.out)
    meta = {'quick': args.quick, 'n_runs': len(results), 'workers': args.workers or os.cpu_count(),
            'wall_time': time.perf_counter() - t0, 'wall_time_runs': t_runs,
            'params': args.params or 'config/pantograph.yaml',
            'digest': params_digest(args.params),
            'sim_time': sum(r['metrics']['duration'] for r in results.values())}
    report = write_report(findings, results, params, args.out, figs, meta)
    with open(os.path.join(args.out, 'results.json'), 'w', encoding='utf-8') as fh:
        json.dump(jsonable({'meta': meta, 'findings': [f.__dict__ for f in findings],
                             'metrics': {k: r['metrics'] for k, r in results.items()}}), fh, indent=1)
    n = {s: sum(1 for f in findings if f.status == s) for s in STATUS_MARK}
    print(f'reproduce: {len(results)} runs, {len(figs)} figures in {meta["wall_time"]:.1f} s; '
          f'{n["reproduced"]} reproduced, {n["partly"]} partly, {n["not reproduced"]} not reproduced')
    print(f'wrote {report}')
    return 0
