"""Pantograph level of ``panto diagnose``: baseline structure (uplift, damper, catenary) before
effects, noise-aware selection of several causes, and an ``unexplained`` verdict.

Steps (:func:`diagnose_pantograph`; replay, split, fitter, candidates and model file are those of
:mod:`panto_ros.analysis.diagnose_pantograph`):

1. **Replay and split** the runs (one interleaved block in three held out).
2. **Noise** (:func:`noise_floor`): per run and channel, the sensor-noise density is the median
   Welch PSD of the measured signal above :data:`NOISE_BAND_LO_HZ` (the lumped modes lie below
   15 Hz), assumed flat down to 0 Hz, times the equivalent noise bandwidth of the 20 Hz
   zero-phase evaluation filter; divided by the channel's variance it is the floor of that
   pair's NRMSE^2.  The white-noise sigma (:func:`panto_ros.diagnosis.noise.white_noise_sigma`)
   is reported beside it.
3. **Baseline structure**: refit uplift ``actuator.F_u`` (and the active case's C0 with a
   lowering run) as before; then, when a run is at speed, the **catenary** of Eq. 23 --
   ``catenary.k0`` the span and dropper amplitudes ``catenary.a1``, ``catenary.a2`` and the
   span's cos^2 term ``catenary.a3`` -- with F_u, on the runs at speed only (where the line acts).  The span and
   dropper spacing (``catenary.L_c``, ``L_d``) are measured from the data first
   (:func:`line_spacing`, no simulation); another spacing than the model's is a second
   structure, refitted beside the model's spacing, and the one with the lower training cost
   goes on.  The catenary refit is a structure candidate tested with the same
   noise-aware rule as the effects (:func:`panto_ros.diagnosis.selection.test`); accepted, the
   line "differs from the model" (``baseline_refit.catenary``, the verdict says so) and the
   effects are fitted on the refitted line.  A catenary difference is never an effect.
4. **Effects**: each candidate (``actuator_lag``, ``aero_uplift``, ``hinge_friction``) is
   fitted with the baseline parameters and tested against the baseline
   (:func:`selection.test`: BIC on the candidate residual's effective size >= 10, held-out drop
   >= 25 % of the *explainable* residual and >= 10 % of the floor, size >= 3 s.e.).  The
   actuator lag's dead time comes from the lowering release first (:func:`lag_split`: profile
   likelihood over a dead-time grid on the window in which the head is still on the wire);
   its 95 % interval bounds the dead time in every fit of the lag, so the joint fit cannot
   trade it against tau to absorb the raising's model-structure error.
   Forward selection: the accepted one with the largest drop is the first cause; every round
   then refits *every* other candidate jointly with the causes so far and tests it against
   the current model (:func:`_next_round`; a second effect is often masked in round 1 by the
   first one's misfit).  When nothing passes round 1 but a candidate fails the BIC bar only
   (the residual of a missing second effect leaves it few effective samples), it is taken
   provisionally (``selection.provisional``) and kept only if a second candidate is then
   accepted on top of it *and* it passes the same test against that second one alone (the
   **backward step**, run for every pair of picks: each against the other's round-1 fit; a
   pick that fails is dropped, ``selection.dropped_on_retest``).  Two round-1 winners within
   :data:`~panto_ros.diagnosis.selection.AMBIGUOUS_RATIO` of each other, of which the second
   fails once the first is in, are an ``ambiguous`` pair.
5. **Verdict** (:func:`judge`): per run and channel, the final model's held-out NRMSE^2 against
   its floor; the residual is ``unexplained`` when the total excess is > 30 % of the floor,
   > :data:`PRACTICAL_NRMSE2` in absolute terms, and some pair is > 100 % above its floor;
   ``unexplained.where`` lists those pairs (scenario, speed, channel).  ``unexplained`` is then
   appended to ``causes``.

``diagnosis.json`` keeps every key of the former engine and adds ``causes``, ``sizes`` (95 %
intervals; the dead time's is its profile interval, ``ci95_profile``, with the joint fit's
``ci95_joint`` beside it), ``ambiguous``, ``unexplained``, ``verdict``, ``noise``,
``selection`` (``rounds`` with the ``backward`` step, ``provisional``, ``dropped_on_retest``),
``timing.n_compiled`` and, in ``baseline_refit``, ``catenary`` and ``verdict``.
"""
from __future__ import annotations

import json
import math
import os
import time
from typing import Any, Mapping, Sequence

import numpy as np

from panto_ros.analysis import diagnose_pantograph as dp
from panto_ros.analysis.fitting import DEFAULT_RULE, SignificanceRule, gain, information_criteria
from panto_ros.analysis.jsonable import jsonable
from panto_ros.diagnosis import selection
from panto_ros.diagnosis.noise import white_noise_sigma
from panto_ros.errors import ParameterError

NOISE_BAND_LO_HZ = 40.0
"""Lower edge of the band whose PSD gives the sensor-noise density [Hz] (twice the evaluation
band; the model's response to the line and impacts is small there)."""
PRACTICAL_NRMSE2 = 0.01
"""Smallest excess NRMSE^2 over the floor called structure (an RMS error of 10 % of the
signal's spread); below it a residual is not reported ``unexplained``."""
VERDICT_EXCESS, VERDICT_PAIR = 0.30, 1.0
"""``unexplained``: total excess > 30 % of the floor and some pair > 100 % above its floor
(the damper level's thresholds, :mod:`panto_ros.diagnosis.verdict`)."""
CATENARY_PARAMS = (
    dp.FitParam('catenary.k0', 'N/m', 500.0, 30000.0, 5.0, 500.0, 3684.5,
                'D: 0.5-30 kN/m around the 3.7 kN/m of parameters.md §2 (L)'),
    dp.FitParam('catenary.a1', '1', -0.9, 2.0, 2e-3, 0.1, 0.4665,
                'D: span amplitude -0.9..2 around 0.47 (parameters.md §2, L)'),
    dp.FitParam('catenary.a2', '1', -0.9, 1.0, 2e-3, 0.05, 0.0832,
                'D: dropper amplitude -0.9..1 around 0.08 (parameters.md §2, L)'),
    dp.FitParam('catenary.a3', '1', -0.9, 1.5, 2e-3, 0.05, 0.2603,
                'D: span cos^2 amplitude -0.9..1.5 around 0.26 (parameters.md §2, L)'),
)
"""Eq. 23 parameters refitted as baseline structure: k0, span a1, dropper a2 and the span's
cos^2 term a3 -- with a4, a5 held, these four span Eq. 23's whole function space
(K0 + Kc cos u + Kcc cos^2 u + Kd cos w), so a uniform line is reachable."""
Z95 = 1.96
CATENARY_STAGES = (dp._Stage(0.5, 2.0, 12), dp._Stage(0.0, 1.0, 10, fresh_jac=True))
"""Stages of the catenary fit: the baseline's (:data:`dp.BASELINE_STAGES`) with more steps --
five parameters from a start that may be far (another line), on the runs at speed only, whose
simulations are the cheapest (0.05-0.1 s); a stage stops once a step gains < 0.5 %."""
SPACING_SPAN_M = (30.0, 80.0)
"""Span lengths searched by :func:`line_spacing` [m] (D: the 45-70 m spans of high-speed lines,
widened; the shortest operating run at 120 km/h and 5 s covers 2 spans of 80 m)."""
SPACING_BAYS = tuple(range(3, 10))
"""Dropper bays per span searched (D: 3-9; Eq. 23's printed values imply 6)."""
SPACING_REL = 0.02
"""A span found more than 2 % from the model's (or another bay count) is another spacing (the
grid resolves 1/(run length) in spatial frequency: 0.4 % of a 65 m span at 200 km/h, 5 s)."""
SPACING_RSS_RATIO = 0.8
"""... and only when its harmonic comb leaves < 0.8 of the residual of the model's spacing."""


def _enbw_hz(fs: float) -> float:
    """Equivalent noise bandwidth [Hz] of :func:`dp.band_limit` (zero phase: |H|^4)."""
    from scipy.signal import butter, sosfreqz
    fc = min(dp.EVAL_BAND_HZ, 0.45 * fs)
    sos = butter(4, fc, fs=fs, output='sos')
    f, h = sosfreqz(sos, worN=4096, fs=fs)
    from scipy.integrate import trapezoid
    return float(trapezoid(np.abs(h) ** 4, f))


def noise_floor(data: Any) -> dict[str, Any]:
    """Per (run, channel): white sigma [unit], in-band noise RMS [unit], NRMSE^2 floor."""
    from scipy.signal import welch
    rows, floors = [], {}
    for k, c in data.pairs:
        r = data.runs[k]
        y = np.asarray(r.channels[c], dtype=float)
        fs = 1.0 / float(np.median(np.diff(r.t)))
        f, P = welch(y - np.mean(y), fs=fs, nperseg=min(256, y.size))
        band = (f >= min(NOISE_BAND_LO_HZ, 0.3 * fs)) & (f <= 0.45 * fs)
        dens = float(np.median(P[band])) / 2.0 if band.any() else 0.0   # one-sided -> per Hz
        ms = 2.0 * dens * _enbw_hz(fs)
        floors[(k, c)] = ms / data.scale[(k, c)] ** 2
        rows.append({'run': r.index, 'label': r.label, 'channel': c,
                     'white_sigma': white_noise_sigma(y), 'in_band_rms': math.sqrt(ms),
                     'nrmse2_floor': floors[(k, c)]})
    total = float(np.mean(list(floors.values())))
    return {'pairs': rows, 'floors': floors, 'nrmse2_floor': total,
            'method': f'median Welch PSD above {NOISE_BAND_LO_HZ:g} Hz, flat to 0 Hz, times the '
                      'equivalent noise bandwidth of the 20 Hz zero-phase filter'}


def line_spacing(data: Any, L_c: float, L_d: float, step_m: float = 0.1) -> dict[str, Any]:
    """Span and dropper spacing of the line from the runs at speed, without simulating.

    Along the line (x = v t, v from each run's speed) the stiffness of Eq. 23 -- and of any line
    whose droppers divide its spans -- is periodic in the span L_c, so the steady contact force
    is too: its spectrum in x holds the harmonics n / L_c (span) and m n_d / L_c (dropper bays,
    L_d = L_c / n_d), the same at every speed, while the pantograph's own modes sit at speed-
    dependent wavelengths.  For every span on a grid over :data:`SPACING_SPAN_M` and bay count
    in :data:`SPACING_BAYS`, the measured force (evaluation band, each run separately: its
    own amplitude and phase per harmonic, a constant and a linear drift) is regressed on
    cos/sin of the harmonics {1, 2, 3, n_d, 2 n_d}; the spacing with the least residual
    (summed over runs, each relative to its variance) is the line's.  It ``differs`` from the
    model's (L_c, L_d) when the span is > :data:`SPACING_REL` away or the bay count differs, and
    its residual is < :data:`SPACING_RSS_RATIO` of the model spacing's.

    Returns ``{'L_c', 'L_d', 'n_bays', 'residual_share', 'residual_share_model', 'differs',
    'method'}`` (``L_c`` None when no run is at speed).
    """
    nd_model = max(1, int(round(L_c / L_d)))
    grid = np.arange(SPACING_SPAN_M[0], SPACING_SPAN_M[1] + 0.5 * step_m, step_m)
    grid = np.union1d(grid, [L_c])
    bays = sorted(set(SPACING_BAYS) | {nd_model})
    share, used = _comb_share(data, grid, bays)
    method = ('harmonic comb in x = v t of the measured contact force of the runs at speed: '
              f'spans {SPACING_SPAN_M[0]:g}-{SPACING_SPAN_M[1]:g} m in {step_m:g} m steps '
              f'(refined to {step_m / 10:g} m), {bays[0]}-{bays[-1]} dropper bays per span')
    if not used:
        return {'L_c': None, 'L_d': None, 'n_bays': None, 'differs': False, 'method': method}
    i, j = np.unravel_index(int(np.argmin(share)), share.shape)
    i0, j0 = int(np.argmin(np.abs(grid - L_c))), bays.index(nd_model)
    nd = int(bays[j])
    fine = grid[i] + np.linspace(-step_m, step_m, 21)
    fshare, _ = _comb_share(data, fine, [nd])
    Lc = float(fine[int(np.argmin(fshare[:, 0]))])
    best = float(np.min(fshare[:, 0]))
    other = abs(Lc - L_c) > SPACING_REL * L_c or nd != nd_model
    differs = bool(other and best < SPACING_RSS_RATIO * share[i0, j0])
    return {'L_c': Lc, 'L_d': Lc / nd, 'n_bays': nd, 'residual_share': best,
            'residual_share_model': float(share[i0, j0]), 'differs': differs,
            'model': {'L_c': L_c, 'L_d': L_d, 'n_bays': nd_model}, 'method': method}


def _comb_share(data: Any, grid: np.ndarray, bays: Sequence[int]) -> tuple[np.ndarray, int]:
    """Residual share (grid, bays) of the harmonic-comb regression of :func:`line_spacing`,
    averaged over the runs at speed, and the number of runs used."""
    share = np.zeros((grid.size, len(bays)))
    used = 0
    for k, c in data.pairs:
        r = data.runs[k]
        if c != 'contact_force' or r.speed_kmh <= 0.0:
            continue
        dec = max(1, int(round(1.0 / (50.0 * float(np.median(np.diff(r.t)))))))  # ~50 Hz
        y = np.asarray(data.meas[(k, c)], dtype=float)[::dec]
        x = (r.t[::dec] - r.t[0]) * r.speed_kmh / 3.6
        y = y - y.mean()
        ss = float(y @ y)
        if not ss > 0.0:
            continue
        used += 1
        base = np.stack([np.ones_like(x), (x - x.mean()) / max(float(np.ptp(x)), 1e-12)])
        for j, nd in enumerate(bays):
            hs = np.array(sorted({1, 2, 3, nd, 2 * nd}), dtype=float)
            w = 2.0 * math.pi * hs[None, :, None] * x[None, None, :] / grid[:, None, None]
            A = np.concatenate([np.broadcast_to(base, (grid.size,) + base.shape),
                                np.cos(w), np.sin(w)], axis=1)          # (grid, p, n)
            G = A @ A.transpose(0, 2, 1)
            b = A @ y
            G += 1e-9 * np.trace(G, axis1=1, axis2=2)[:, None, None] * np.eye(G.shape[1])
            coef = np.linalg.solve(G, b[..., None])[..., 0]
            share[:, j] += (ss - np.einsum('ij,ij->i', coef, b)) / ss
    return share / max(used, 1), used


def _score(name: str, mf: Any, size_keys: Sequence[str] = ()) -> selection.Score:
    z = max((mf.fit.z(k) for k in size_keys), default=math.inf)
    return selection.Score(name, mf, mf.fit, mf.fit.rss, mf.nrmse_held ** 2,
                           len(mf.keys), z)


def _decisive_test(ref: selection.Score, name: str, mf: Any, keys: list[str], floor: float,
                   replay: Any) -> dict[str, Any]:
    """:func:`_test` of candidate ``name``'s fit ``mf`` against ``ref``; when it clears the BIC
    and practical-size bars, the z criterion decides on a fresh difference Jacobian (its
    simulations counted on ``mf``)."""
    t = _test(ref, _score(name, mf, keys), floor)
    if t['delta_bic_improvement'] >= selection.MIN_DELTA_BIC and \
            t['held_drop_N2'] >= selection.MIN_SHARE * t['explainable_N2']:
        n0 = replay.n_sim
        mf.exact_se()
        mf.n_sim += replay.n_sim - n0
        t = _test(ref, _score(name, mf, keys), floor)
    return t


def _test(ref: selection.Score, cand: selection.Score, floor: float) -> dict[str, Any]:
    return selection.test(ref, cand, cand.fit.n_eff, floor)


def judge(data: Any, mf: Any, floors: Mapping[tuple[int, str], float]) -> dict[str, Any]:
    """Residual verdict of a final model (see the module docstring, step 5)."""
    where, excess, floor = [], 0.0, 0.0
    for row, (k, c) in zip(mf.rows, data.pairs):
        ms, fl = row['nrmse_held_out'] ** 2, floors[(k, c)]
        excess += (ms - fl) / len(data.pairs)
        floor += fl / len(data.pairs)
        if ms > (1.0 + VERDICT_PAIR) * fl and ms - fl > PRACTICAL_NRMSE2:
            where.append({'run': row['run'], 'scenario': row['scenario'],
                          'speed_kmh': row['speed_kmh'], 'channel': c,
                          'nrmse2_held_out': ms, 'nrmse2_floor': fl})
    structured = excess > VERDICT_EXCESS * floor and excess > PRACTICAL_NRMSE2 and bool(where)
    return {'unexplained': structured, 'excess_nrmse2': excess, 'floor_nrmse2': floor,
            'where': where}


def diagnose_pantograph(runs: Sequence[Mapping[str, Any]], out_dir: str | os.PathLike[str],
                        seed: int = 0, *, params: Any = None, h: float = 1e-3,
                        figures: bool = True, rule: SignificanceRule = DEFAULT_RULE,
                        candidates: Sequence[str] | None = None,
                        catenary: bool = True) -> dict[str, Any]:
    """Diagnose measured pantograph runs (module docstring); returns diagnosis.json's content.

    ``rule`` is kept for the former signature: its ``min_gain`` only screens which candidate
    fits may supply a better baseline; decisions use :func:`selection.test`.
    ``catenary=False`` skips the catenary structure step.  Raises DataError on unusable runs.
    """
    from panto_ros.model.params import load_params
    t_start = time.perf_counter()
    mruns = dp.validate_runs(runs)
    names = list(dp.CANDIDATES) if candidates is None else list(candidates)
    for n in names:
        if n not in dp.CANDIDATES:
            raise ParameterError('candidates', n, f'unknown; valid: {", ".join(dp.CANDIDATES)}')
    params = params or load_params()
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    data = dp._make_data(mruns, seed)
    replay = dp.Replay(mruns, params, h=h)
    noise = noise_floor(data)
    floor = noise['nrmse2_floor']

    nominal = dp._fit_model(replay, data, 'nominal', [], {}, {})
    base_specs = [dp.BASELINE_PARAMS['F_u']]
    if any(r.scenario == 'lowering' for r in mruns):
        base_specs.append(dp.BASELINE_PARAMS['C0'])
    F_u0 = dp._initial_F_u(data, replay.value_of('actuator.F_u'))
    x0 = {'actuator.F_u': F_u0, 'damper.C0': replay.c0_nominal}

    # 3. catenary structure, on the runs at speed (where the line acts along x = v t)
    cat_specs = [dataclass_replace(s, initial=replay.value_of(s.key)) for s in CATENARY_PARAMS]
    cat_nominal = {s.key: replay.value_of(s.key) for s in cat_specs}
    cat: dict[str, Any] = {'checked': False, 'differs': False, 'nominal': cat_nominal,
                           'units': {s.key: s.unit for s in cat_specs}}
    fixed: dict[str, float] = {}
    line_runs = [r for r in mruns if r.speed_kmh > 0]
    if catenary and line_runs:
        ldata = dp._make_data(line_runs, seed)
        lrep = dp.Replay(line_runs, params, h=h, table=replay._table)
        lfloor = noise_floor(ldata)['nrmse2_floor']
        fu = [dp.BASELINE_PARAMS['F_u']]
        lbase = dp._fit_model(lrep, ldata, 'line baseline', fu, x0, {}, stages=dp.BASELINE_STAGES)
        # the spacing from the data (no simulation); another spacing is a second structure
        # to fit, and the one with the lower training cost is tested (same parameter count)
        spacing = line_spacing(ldata, replay.value_of('catenary.L_c'),
                               replay.value_of('catenary.L_d'))
        variants: list[dict[str, float]] = [{}]
        if spacing['differs']:
            variants.append({'catenary.L_c': spacing['L_c'], 'catenary.L_d': spacing['L_d']})
        cfit, tried = None, []
        for sp in variants:
            f = dp._fit_model(lrep, ldata, 'catenary', fu + cat_specs,
                              dict(lbase.values, **cat_nominal), sp, stages=CATENARY_STAGES)
            tried.append({'spacing': dict(sp) or 'model', 'rss_train': f.fit.rss,
                          'nrmse_held_out': f.nrmse_held})
            if cfit is None or f.fit.rss < cfit.fit.rss:
                cfit = f
        spacing_used = {k: cfit.values[k] for k in ('catenary.L_c', 'catenary.L_d')
                        if k in cfit.values}
        cfit.exact_se()
        # the size of a catenary change: the largest z of its parameters from nominal
        zs = [cfit.fit.z(s.key, cat_nominal[s.key]) for s in cat_specs]
        t = _test(_score('line baseline', lbase),
                  selection.Score('catenary', cfit, cfit.fit, cfit.fit.rss,
                                  cfit.nrmse_held ** 2, len(cfit.keys), max(zs)), lfloor)
        cat.update({'checked': True, 'differs': bool(t['accepted']), 'test': t,
                    'runs': [r.label for r in line_runs],
                    'params': {**{s.key: cfit.values[s.key] for s in cat_specs},
                               **spacing_used},
                    'spacing': spacing, 'spacing_fits': tried,
                    'param_se': {s.key: float(cfit.fit.se[cfit.fit.names.index(s.key)])
                                 for s in cat_specs},
                    'nrmse_held_out_model_line': lbase.nrmse_held,
                    'nrmse_held_out_refit_line': cfit.nrmse_held,
                    'n_sim': lrep.n_sim})
        replay.n_sim += lrep.n_sim
        replay.n_compiled += lrep.n_compiled
        replay.sim_time += lrep.sim_time
        if t['accepted']:
            fixed = dict(cat['params'])
    else:
        cat['note'] = ('not checked: no run at speed (the span and dropper terms act only '
                       'along the line)' if catenary else 'not checked (catenary=False)')
    base = dp._fit_model(replay, data, 'baseline', base_specs, {**x0, **fixed}, fixed,
                         stages=dp.BASELINE_STAGES)

    # 4. effects, round 1
    coarse_ref = base.state['stage_costs'][0] if base.state.get('stage_costs') else None
    fits: dict[str, Any] = {}
    blind: dict[str, str] = {}
    cands = dict(dp.CANDIDATES)     # per diagnosis: actuator_lag's dead-time bounds may narrow
    for name in names:
        cand = cands[name]
        if not any(cand.affects(r, su) for r, su in zip(mruns, replay.setups)):
            blind[name] = (f'{name} cannot change any of these runs ({dp.BLIND_REASON[name]}): '
                           'not identifiable')
            continue
        ev = dp.EVIDENCE[name](replay, data, base)
        b0 = {'actuator.F_u': F_u0, 'damper.C0': replay.c0_nominal}
        if name in dp.STARTERS:
            start = dp.STARTERS[name](replay, data, base, ev, F_u0)
        else:
            start = {**b0, **ev['initial']}
        if name == 'actuator_lag':
            split = lag_split(replay, data, F_u0, start)
            if split is not None:
                replay.n_sim += split['n_sim']
                replay.n_compiled += split['n_compiled']
                # the dead time from the lowering release, bounded to its profile interval;
                # tau starts where the pre-fit's total delay stays
                tau_p, dead_p = cand.params
                lo, hi = split['dead_time_ci95']
                hi = max(hi, lo + 1e-3)     # a bound pair the fit can step in
                cand = cands[name] = dataclass_replace(cand, params=(tau_p, dataclass_replace(
                    dead_p, lower=lo, upper=hi, initial=split['dead_time'],
                    bounds_source='95 % profile-likelihood interval of the lowering release '
                                  '(diagnosis.pantograph.lag_split)')))
                total = start['actuator.tau'] + start['actuator.dead_time']
                start['actuator.dead_time'] = split['dead_time']
                start['actuator.tau'] = float(np.clip(total - split['dead_time'],
                                                      tau_p.lower, tau_p.upper))
                ev['lag_split'] = split
                ev['text'].append(
                    f'lowering release: dead time {split["dead_time"]:.3f} s (95 % profile '
                    f'interval {lo:.3f}-{hi:.3f} s), tau {split["tau"]:.3f} s on that window')
        start = {**start, **fixed}
        mf = dp._fit_model(replay, data, name, base_specs + list(cand.params), start, fixed,
                           coarse_ref=coarse_ref)
        mf.evidence = ev
        fits[name] = mf
    base_note = 'fitted from the static uplift in the data and the nominal C0'
    for name in sorted(fits, key=lambda n: fits[n].nrmse_held):
        mf = fits[name]
        if fixed or gain(base.nrmse_held, mf.nrmse_held) < rule.min_gain:
            continue
        alt = dp._nested_null(replay, data, mf, base_specs, base)
        if alt.fit.rss < base.fit.rss:
            base, base_note = alt, (f'improved from the {name} fit with its effect switched '
                                    'off (lower training cost)')
    ref_s = _score('baseline', base)
    tests: dict[str, dict[str, Any]] = {}
    for name, mf in fits.items():
        tests[name] = _decisive_test(ref_s, name, mf, [p.key for p in cands[name].params],
                                     floor, replay)

    # forward selection: every round re-tests every candidate not yet chosen on top of the
    # chosen ones (refitted jointly), not only the round-1 winners -- a second effect is often
    # masked in round 1 by the first one's misfit.  When no candidate is accepted in round 1
    # but one fails the BIC bar only (its held-out drop and size pass: the residual of the
    # other, missing effect leaves it few effective samples), it is taken *provisionally*:
    # kept only if a second candidate is then accepted on top of it and it passes the same
    # test against that second one alone (backward step, below).
    acc = sorted([n for n in fits if tests[n]['accepted']],
                 key=lambda n: -tests[n]['held_drop_N2'])
    chosen: list[str] = []
    rounds: list[dict[str, Any]] = [{'round': 1, 'tests': {n: tests[n] for n in fits}}]
    ambiguous: list[dict[str, Any]] = []
    dropped: list[dict[str, Any]] = []
    provisional = None
    final = base
    if not acc:
        near = sorted([n for n in fits if _bic_only(tests[n], floor)],
                      key=lambda n: -tests[n]['held_drop_N2'])
        if near and len(fits) > 1:
            provisional = near[0]
            n0 = replay.n_sim
            fits[provisional].exact_se()
            fits[provisional].n_sim += replay.n_sim - n0
            t = _test(ref_s, _score(provisional, fits[provisional],
                                    [p.key for p in cands[provisional].params]), floor)
            tests[provisional] = rounds[0]['tests'][provisional] = t
            if _bic_only(t, floor):
                t['provisional'] = True
                acc = [provisional]
            else:
                provisional = None
    if acc:
        chosen, final = [acc[0]], fits[acc[0]]
        while len(chosen) < len(fits):
            final, picked, tried = _next_round(replay, data, base_specs, fixed, fits, chosen,
                                               final, floor, cands)
            rounds.append({'round': len(chosen) + 1, 'tests': tried})
            if picked is None:
                break
            chosen.append(picked)
        # backward step: with two picks, each against the other one alone (its round-1 fit)
        if len(chosen) == 2:
            back = {}
            for i, name in enumerate(chosen):
                other = chosen[1 - i]
                t = _test(_score(other, fits[other]),
                          _score('+'.join(chosen), final,
                                 [p.key for p in cands[name].params]), floor)
                back[name] = t
            rounds.append({'round': 'backward', 'tests': back})
            gone = [n for n in chosen if not back[n]['accepted']]
            if len(gone) == 2 or (gone and gone[0] == provisional):
                # the provisional pick is not confirmed: back to what the rule accepts alone
                keep = [n for n in chosen if n not in gone and tests[n]['accepted']
                        and not tests[n].get('provisional')]
                dropped = [{'name': n, 'test': back[n]} for n in chosen if n not in keep]
                chosen = keep
                final = fits[keep[0]] if keep else base
            elif gone:
                dropped = [{'name': gone[0], 'test': back[gone[0]]}]
                chosen = [n for n in chosen if n != gone[0]]
                final = fits[chosen[0]]
        elif provisional is not None and len(chosen) < 2:
            dropped = [{'name': provisional, 'test': tests[provisional]}]
            chosen, final = [], base
        for other in acc[1:]:
            if other in chosen:
                continue
            if chosen and tests[other]['held_drop_N2'] >= selection.AMBIGUOUS_RATIO * \
                    tests[chosen[0]]['held_drop_N2']:
                pair = (chosen[0], other)
                ambiguous.append({
                    'pair': list(pair), 'evidence': {n: tests[n] for n in pair},
                    'separating_excitation': selection.SEPARATING.get(
                        frozenset(pair), selection.DEFAULT_SEPARATING)})

    verdict = judge(data, final, noise['floors'])
    causes = list(chosen) + (['unexplained'] if verdict['unexplained'] else [])
    cause = causes[0] if causes else 'none'
    winner_name = chosen[0] if chosen else None

    # ranking (former keys)
    ic_base = information_criteria(base.fit.rss, base.fit.n, base.fit.k, n_eff=base.fit.n_eff)
    ranking = []
    for name, mf in fits.items():
        cand = cands[name]
        ic = information_criteria(mf.fit.rss, mf.fit.n, mf.fit.k, n_eff=base.fit.n_eff)
        t = tests[name]
        ranking.append({
            'name': name, 'description': cand.description,
            'params': {p.key: mf.values[p.key] for p in cand.params},
            'param_se': {p.key: float(mf.fit.se[mf.fit.names.index(p.key)]) for p in cand.params},
            'units': {p.key: p.unit for p in cand.params},
            'baseline_params': {replay.dotted(s.key): mf.values[s.key] for s in base_specs},
            'baseline_param_se': {replay.dotted(s.key): float(mf.fit.se[i])
                                  for i, s in enumerate(base_specs)},
            'nrmse_train': mf.nrmse_train, 'nrmse_held_out': mf.nrmse_held,
            'nrmse_val': mf.nrmse_held, 'gain': gain(base.nrmse_held, mf.nrmse_held),
            'aic': ic['aic'], 'bic': ic['bic'], 'delta_bic': ic_base['bic'] - ic['bic'],
            'delta_bic_improvement': t['delta_bic_improvement'],
            'share_of_explainable': t['share_of_explainable'], 'z_size': t['z_size'],
            'significant': bool(t['accepted']), 'identifiable': True, 'reason': t['reason'],
            'fit': mf.fit.message, 'evidence': jsonable(mf.evidence), 'n_sim': mf.n_sim,
            'nfev': mf.fit.nfev})
    for name, why in blind.items():
        ranking.append({
            'name': name, 'description': cands[name].description, 'params': {},
            'param_se': {}, 'units': {p.key: p.unit for p in cands[name].params},
            'baseline_params': {}, 'baseline_param_se': {}, 'nrmse_train': base.nrmse_train,
            'nrmse_held_out': base.nrmse_held, 'nrmse_val': base.nrmse_held, 'gain': 0.0,
            'aic': math.nan, 'bic': math.nan, 'delta_bic': 0.0, 'z_size': 0.0,
            'significant': False, 'identifiable': False, 'reason': why, 'fit': 'not fitted',
            'evidence': {'text': [why]}, 'n_sim': 0, 'nfev': 0})
    ranking.sort(key=lambda d: d['nrmse_held_out'])

    # baseline refit report
    def idx(mf: Any, key: str) -> float:
        return float(mf.fit.se[mf.fit.names.index(key)])
    units_b = {replay.dotted(s.key): s.unit for s in base_specs}
    only = {replay.dotted(s.key): base.values[s.key] for s in base_specs}
    only_se = {replay.dotted(s.key): idx(base, s.key) for s in base_specs}
    refit = {replay.dotted(s.key): final.values[s.key] for s in base_specs}
    se_b = {replay.dotted(s.key): idx(final, s.key) for s in base_specs}
    nominal_vals = {replay.dotted(s.key): replay.value_of(s.key) for s in base_specs}
    changed = [k for k in refit if abs(refit[k] - nominal_vals[k])
               > max(3.0 * se_b[k], dp.CHANGE_REL * abs(nominal_vals[k]))]
    with_cause = f' (fitted together with {", ".join(chosen)})' if chosen else ''
    parts = []
    if cat['differs']:
        sp = ''
        if 'catenary.L_c' in cat['params']:
            m = cat['spacing']['model']
            sp = (f'span {m["L_c"]:.4g} -> {cat["params"]["catenary.L_c"]:.4g} m with '
                  f'{m["n_bays"]} -> {cat["spacing"]["n_bays"]} dropper bays, ')
        parts.append('catenary differs from the model: ' + sp + ', '.join(
            f'{k.split(".")[1]} {cat_nominal[k]:.4g} -> {cat["params"][k]:.4g} '
            f'+- {cat["param_se"][k]:.2g}' for k in cat_nominal))
    if changed:
        parts.append(f'baseline parameter mismatch{with_cause}: ' + ', '.join(
            f'{k} {nominal_vals[k]:.5g} -> {refit[k]:.5g} +- {se_b[k]:.2g} {units_b[k]}'
            for k in changed))
    if not parts and verdict['unexplained']:
        runs_left = sorted({f"{w['scenario']} {w['speed_kmh']:g} km/h" for w in verdict['where']})
        parts.append('no baseline parameter change beyond 3 standard errors, but structure is '
                     f'left unexplained ({", ".join(runs_left)}): not confirmed'
                     + ('; the catenary refit (k0, a1-a3 at the model\'s or the measured '
                        'span and dropper spacing) did not absorb it, so a line of another '
                        'form is possible'
                        if cat['checked'] and any(w['speed_kmh'] > 0 for w in verdict['where'])
                        else ''))
    if not parts:
        parts.append(f'baseline parameters confirmed{with_cause} (no change beyond 3 standard '
                     f'errors and {100 * dp.CHANGE_REL:g} %'
                     + ('; catenary as modelled' if cat['checked'] else '; catenary not checked')
                     + ')')
    text = '; '.join(parts)
    baseline_refit = {
        'params': refit, 'param_se': se_b, 'nominal': nominal_vals, 'units': units_b,
        'fitted_with': cause if chosen else 'none', 'changed': changed,
        'mismatch': bool(changed) or cat['differs'], 'catenary': cat,
        'catenary_differs': cat['differs'],
        'baseline_only': {'params': only, 'param_se': only_se, 'nrmse_held_out': base.nrmse_held,
                          'nrmse_train': base.nrmse_train, 'note': base_note,
                          'n_sim': base.n_sim},
        'nrmse_nominal': nominal.nrmse_held, 'nrmse_refit': base.nrmse_held,
        'gain': gain(nominal.nrmse_held, base.nrmse_held), 'aic': ic_base['aic'],
        'bic': ic_base['bic'], 'text': text, 'verdict': text}

    error_table = []
    for rn, rb, rf in zip(nominal.rows, base.rows, final.rows):
        error_table.append({
            'run': rn['run'], 'label': rn['label'], 'scenario': rn['scenario'],
            'speed_kmh': rn['speed_kmh'], 'channel': rn['channel'], 'unit': rn['unit'],
            'rmse_nominal': rn['rmse_held_out'], 'rmse_baseline': rb['rmse_held_out'],
            'rmse_extended': rf['rmse_held_out'], 'nrmse_nominal': rn['nrmse_held_out'],
            'nrmse_baseline': rb['nrmse_held_out'], 'nrmse_extended': rf['nrmse_held_out'],
            'bias_baseline': rb['bias_held_out'], 'bias_extended': rf['bias_held_out']})

    eff_params: dict[str, float] = {}
    eff_units: dict[str, str] = {}
    sizes = []
    for n in chosen:
        for p in cands[n].params:
            v, s = final.values[p.key], idx(final, p.key)
            eff_params[p.key], eff_units[p.key] = v, p.unit
            sizes.append({'effect': n, 'param': p.key, 'value': v, 'se': s, 'unit': p.unit,
                          'ci95': [v - Z95 * s, v + Z95 * s]})
            split = fits[n].evidence.get('lag_split') if n in fits else None
            if p.key == 'actuator.dead_time' and split:
                # the interval that bounds the fit -- the lowering release's profile
                # likelihood -- is the size's interval; the joint fit's s.e. (inflated when
                # it sits on a bound) is kept as ci95_joint
                sizes[-1]['ci95_joint'] = sizes[-1]['ci95']
                sizes[-1]['ci95_profile'] = list(split['dead_time_ci95'])
                sizes[-1]['ci95'] = list(split['dead_time_ci95'])
    model_path = os.path.join(out_dir, 'model.yaml')
    overrides = dict(refit)
    overrides.update(fixed)
    overrides.update(eff_params)
    dp.write_pantograph_model(model_path, overrides, cause=cause, damper_case=replay.case,
                              label=f'{len(mruns)} measured run(s) by panto diagnose (seed {seed})')
    noise_out = {'method': noise['method'], 'nrmse2_floor': floor, 'pairs': noise['pairs']}
    result: dict[str, Any] = {
        'level': 'pantograph', 'cause': cause, 'causes': causes,
        'params': eff_params, 'param_units': eff_units, 'sizes': sizes,
        'nrmse_before': base.nrmse_held, 'nrmse_after': final.nrmse_held,
        'gain': gain(base.nrmse_held, final.nrmse_held),
        'nrmse_nominal': nominal.nrmse_held,
        'gain_vs_nominal': gain(nominal.nrmse_held, final.nrmse_held),
        'baseline_refit': baseline_refit, 'ranking': ranking, 'ambiguous': ambiguous,
        'unexplained': verdict if verdict['unexplained'] else None, 'verdict': verdict,
        'noise': noise_out,
        'selection': {'rule': {'min_delta_bic': selection.MIN_DELTA_BIC,
                               'min_share': selection.MIN_SHARE,
                               'min_floor': selection.MIN_FLOOR, 'min_z': selection.MIN_Z},
                      'rounds': rounds, 'chosen': chosen, 'provisional': provisional,
                      'dropped_on_retest': dropped},
        'significance_rule': rule.as_dict(),
        'split': {'method': 'fitting.block_split', 'every': dp.HELD_OUT_EVERY, 'seed': seed,
                  'n_train': int(sum(m.sum() for m in data.train)),
                  'n_held_out': int(sum(m.sum() for m in data.held)),
                  'n_held_out_blocks': data.n_blocks_held},
        'error_table': error_table,
        'runs': [{'run': r.index, 'label': r.label, 'scenario': r.scenario,
                  'speed_kmh': r.speed_kmh, 'duration_s': r.duration, 'samples': int(r.t.size),
                  'channels': sorted(r.channels), 'notes': list(r.notes)} for r in mruns],
        'model_file': model_path, 'h': h,
        'timing': {'n_sim': replay.n_sim, 'n_compiled': replay.n_compiled,
                   'n_steps': replay.n_steps,
                   'sim_time_s': replay.sim_time},
    }
    files = ['diagnosis.json', 'report.md', 'model.yaml']
    if figures:
        files += dp._figures(out_dir, data, nominal, base, final, winner_name or 'none')
    result['files'] = files
    result['timing']['wall_time_s'] = time.perf_counter() - t_start
    with open(os.path.join(out_dir, 'report.md'), 'w', encoding='utf-8') as fh:
        fh.write(_report(result, rule))
    with open(os.path.join(out_dir, 'diagnosis.json'), 'w', encoding='utf-8') as fh:
        json.dump(jsonable(result), fh, indent=2, allow_nan=True)
    return result




LAG_SPLIT_DEAD_STEP_S = 0.02
"""Dead-time step of the profile likelihood of :func:`lag_split` [s] (D: a tenth of the
0.2-0.6 s of parameters.md §5)."""
LAG_SPLIT_TAIL_S = 0.3
"""The lowering run is simulated to this long after the window's end [s] (the evaluation
filter's edge lies beyond the window; three periods of its 20 Hz corner at 0.15 s would do)."""
CHI2_95 = 3.84
"""95 % quantile of chi^2 with one degree of freedom (the profile-likelihood interval)."""


def lag_split(replay: Any, data: Any, F_u0: float,
              start: Mapping[str, float] | None = None) -> dict[str, Any] | None:
    """Dead time and tau of the actuator lag from the lowering release, with a profile CI.

    While the head is still on the wire in a lowering run, the contact force is the uplift
    level seen through the frame-head modes (quasi-static ``F_c = lam (A + F_u) - A``, Eq. 16
    scaled by the actuator level), so the window from the command to the first sample below
    15 % of the initial force holds the lag's two numbers apart: the dead time is where the
    force leaves F_u, tau how fast it then falls.  Elsewhere (the raising's impacts, the fall
    after the head leaves the wire) the model's structure is least certain, and the joint fit
    trades the two against each other (their sum stays right).

    Here, on that window only (every sample of it, training or held out: it is often one
    held-out block; the leak is one number on < 2 % of the held-out samples), simulated on a
    copy of the run cut :data:`LAG_SPLIT_TAIL_S` after the window (a tenth of the cost), F_u
    held at the static estimate, C0 nominal (the head hardly moves): the **profile
    likelihood** over a global grid of dead times from 0 to the window's end (step
    :data:`LAG_SPLIT_DEAD_STEP_S`, tau refitted at each by a bounded scalar search over
    0.01-5 s), refined around its minimum; the 95 % interval is where
    ``n_eff ln(RSS(d) / RSS_min) <= 3.84`` (n_eff of the optimum's residual).  ``start`` is
    not used (the grid is global); kept for the starter's signature.

    Returns ``{'tau', 'dead_time', 'dead_time_ci95', 'profile': [[d, tau, rss], ...], 'n_eff',
    'window_s', 'n_sim', 'method'}`` or None without a usable lowering run with contact force.
    """
    from dataclasses import replace as dc_replace
    from scipy.optimize import minimize_scalar
    from panto_ros.analysis.fitting import effective_n
    low = [k for k, c in data.pairs
           if c == 'contact_force' and data.runs[k].scenario == 'lowering']
    if not low:
        return None
    k = low[0]
    r = data.runs[k]
    F = np.asarray(r.channels['contact_force'], dtype=float)
    F0 = float(np.median(F[:max(3, int(np.searchsorted(r.t, 0.02)))]))
    below = np.flatnonzero((F < 0.15 * F0) & (r.t > 0.0))
    if not F0 > 0.0 or not below.size:
        return None
    t_end = float(r.t[below[0]])
    cut = r.t <= t_end + LAG_SPLIT_TAIL_S
    short = dc_replace(r, t=r.t[cut], channels={'contact_force': F[cut]})
    win = (short.t >= 0.0) & (short.t <= t_end)
    if np.count_nonzero(win) < 20 or short.duration < 4.0 * replay.h:
        return None
    meas = dp.band_limit(short.t, short.channels['contact_force'])
    key = (0, 'contact_force')
    sd = dp._Data([short], [win], [~win], [key], {key: float(np.std(meas)) or 1.0},
                  {key: meas})
    srep = dp.Replay([short], replay.params, h=replay.h, table=replay._table)
    prob = dp._Problem(srep, sd, [key])
    tau_p, dead_p = dp.CANDIDATES['actuator_lag'].params
    fixed = {'actuator.F_u': F_u0}

    def rss(tau: float, dead: float) -> tuple[float, np.ndarray]:
        e = prob.weigh(prob.raw({**fixed, 'actuator.tau': tau, 'actuator.dead_time': dead}))
        return float(e @ e), e

    def profile(d: float) -> tuple[float, float]:
        res = minimize_scalar(lambda lt: rss(math.exp(lt), d)[0],
                              bounds=(math.log(0.01), math.log(tau_p.upper)), method='bounded',
                              options={'xatol': 0.01})
        return float(math.exp(res.x)), float(res.fun)

    step = LAG_SPLIT_DEAD_STEP_S
    d_top = min(t_end, dead_p.upper)
    pts = {float(d): profile(float(d)) for d in np.arange(0.0, d_top + 0.5 * step, step)}
    d0 = min(pts, key=lambda d: pts[d][1])
    for d in d0 + step * np.array([-0.75, -0.5, -0.25, 0.25, 0.5, 0.75]):
        if 0.0 <= d <= d_top:
            pts[float(d)] = profile(float(d))
    d_hat = min(pts, key=lambda d: pts[d][1])
    tau_hat, c_min = pts[d_hat]
    n_eff = effective_n(rss(tau_hat, d_hat)[1])
    ds = np.array(sorted(pts))
    chi = np.array([n_eff * math.log(pts[d][1] / c_min) if c_min > 0 else 0.0 for d in ds])
    i = int(np.searchsorted(ds, d_hat))

    def crossing(j_in: int, j_out: int) -> float:
        a, b = chi[j_in], chi[j_out]
        w = (CHI2_95 - a) / (b - a) if b > a else 1.0
        return float(ds[j_in] + min(max(w, 0.0), 1.0) * (ds[j_out] - ds[j_in]))

    j = i
    while j > 0 and chi[j - 1] <= CHI2_95:
        j -= 1
    lo = crossing(j, j - 1) if j > 0 else float(ds[0])
    j = i
    while j < ds.size - 1 and chi[j + 1] <= CHI2_95:
        j += 1
    hi = crossing(j, j + 1) if j < ds.size - 1 else float(ds[-1])
    return {'tau': tau_hat, 'dead_time': d_hat, 'dead_time_ci95': [lo, hi],
            'profile': [[float(d), pts[d][0], pts[d][1]] for d in ds], 'n_eff': n_eff,
            'window_s': [max(float(short.t[0]), 0.0), t_end], 'n_sim': srep.n_sim,
            'n_compiled': srep.n_compiled,
            'method': 'least squares on the lowering contact force from the command until it '
                      'falls below 15 % of F_u (the head on the wire), F_u held at the static '
                      'estimate; profile likelihood over a grid of dead times (step '
                      f'{step:g} s, refined to {step / 4:g} s; tau refitted at each), 95 % where '
                      f'n_eff ln(RSS/RSS_min) <= {CHI2_95:g}'}


def _bic_only(t: Mapping[str, Any], floor: float) -> bool:
    """A test that failed on the BIC bar alone (0 < dBIC < the bar; held-out drop and size
    pass): a candidate for a provisional pick (see the forward selection)."""
    need = max(selection.MIN_SHARE * t['explainable_N2'], selection.MIN_FLOOR * floor)
    return (not t['accepted'] and 0.0 < t['delta_bic_improvement'] < selection.MIN_DELTA_BIC
            and t['held_drop_N2'] >= need and t['z_size'] >= selection.MIN_Z)


def _next_round(replay: Any, data: Any, base_specs: Sequence[Any], fixed: Mapping[str, float],
                fits: Mapping[str, Any], chosen: Sequence[str], final: Any,
                floor: float, cands: Mapping[str, Any]
                ) -> tuple[Any, str | None, dict[str, dict[str, Any]]]:
    """One forward-selection round after the first: every fitted candidate not in ``chosen``
    is refitted jointly with the chosen ones (start: the current model's values and the
    candidate's own round-1 values) and tested against the current model
    (:func:`selection.test`); the accepted one with the largest held-out drop is added.

    Returns (the new current model, the name added or None, the tests of the round)."""
    tried: dict[str, dict[str, Any]] = {}
    joints: dict[str, Any] = {}
    coarse_ref = final.state['stage_costs'][0] if final.state.get('stage_costs') else None
    for other in fits:
        if other in chosen:
            continue
        specs = list(base_specs) + [p for n in list(chosen) + [other]
                                    for p in cands[n].params]
        start = {**fits[other].values, **final.values}
        start.update({p.key: fits[other].values[p.key] for p in cands[other].params})
        joint = dp._fit_model(replay, data, '+'.join(list(chosen) + [other]), specs, start,
                              fixed, coarse_ref=coarse_ref)
        tried[other] = _decisive_test(_score('current', final), other, joint,
                                      [p.key for p in cands[other].params], floor, replay)
        joints[other] = joint
    ok = [n for n in tried if tried[n]['accepted']]
    if not ok:
        return final, None, tried
    best = max(ok, key=lambda n: tried[n]['held_drop_N2'])
    return joints[best], best, tried


def dataclass_replace(obj: Any, **kw: Any) -> Any:
    from dataclasses import replace
    return replace(obj, **kw)


def _report(res: dict[str, Any], rule: SignificanceRule) -> str:
    """The former report with the structure, noise and verdict sections added."""
    text = dp._report(res, rule)
    head = ['', '## Structure, noise and verdict', '',
            f'Causes: {", ".join(res["causes"]) or "none"}.',
            f'Baseline: {res["baseline_refit"]["verdict"]}.']
    cat = res['baseline_refit']['catenary']
    if cat.get('checked'):
        head.append(f'Catenary test: {cat["test"]["reason"]}.')
    for r in res['runs']:           # what the recording lacks (late start, gaps, topics)
        head.extend(f'Data, {r["label"]}: {note}' for note in r.get('notes', ()))
    head.append(f'Noise floor (held-out NRMSE^2, mean over runs and channels): '
                f'{res["noise"]["nrmse2_floor"]:.3g}; final excess '
                f'{res["verdict"]["excess_nrmse2"]:.3g}.')
    for w in res['verdict']['where']:
        head.append(f'- structure left: run {w["run"]} ({w["scenario"]}, {w["speed_kmh"]:g} km/h) '
                    f'{w["channel"]}: NRMSE^2 {w["nrmse2_held_out"]:.3g} vs floor '
                    f'{w["nrmse2_floor"]:.3g}')
    for a in res['ambiguous']:
        head.append(f'- ambiguous: {a["pair"][0]} / {a["pair"][1]}; separate with '
                    f'{a["separating_excitation"]}')
    for s in res['sizes']:
        prof = s.get('ci95_profile')
        head.append(f'- {s["param"]} = {s["value"]:.4g} {s["unit"]} (95 %: {s["ci95"][0]:.4g} '
                    f'.. {s["ci95"][1]:.4g}'
                    + ('; the profile-likelihood interval of the lowering release, which bounds '
                       'the fit' if prof else '') + ')')
    for n in res['selection'].get('dropped_on_retest', ()):
        head.append(f'- dropped on the backward step: {n["name"]} ({n["test"]["reason"]})')
    if res['selection'].get('provisional'):
        head.append(f'- {res["selection"]["provisional"]} failed round 1 on the BIC bar only '
                    'and was taken provisionally (kept only if confirmed by the backward step)')
    lines = text.split('\n')
    return '\n'.join(lines[:2] + head + lines[2:])
