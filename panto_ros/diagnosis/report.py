"""Step 8a: report.md of a damper diagnosis (every number from diagnosis.json)."""
from __future__ import annotations

import os
from typing import Any, Mapping


def _fmt(v: Any, spec: str = '.4g') -> str:
    if v is None:
        return '-'
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def _ci(ci: Any) -> str:
    if not ci:
        return '-'
    return f'[{_fmt(ci[0])}, {_fmt(ci[1])}]'


def damper_report(d: Mapping[str, Any]) -> str:
    from panto_ros.model.damper_effects import EFFECTS
    L = ['# Damper diagnosis', '']
    data = d['data']
    L.append(f"Record `{data['source']}` ({data['format']}): {data['samples']} samples, "
             f"{data['duration_s']:.1f} s at {data['rate_hz']:.0f} Hz; xdot "
             f"{d['preprocessing']['xdot']}. Baseline `{d['base']}`, case {d['case']}.")
    L.append('')
    b = d['baseline_refit']
    cause = d['cause']
    if cause == 'none':
        L.append('**Cause: none** -- no candidate effect passes the test and nothing structured '
                 'is left above the noise floor.')
    elif cause == 'unexplained':
        w = d['unexplained']['where']
        L.append(f"**Cause: unexplained** -- structure is left that no candidate explains: "
                 f"{w.get('regime', '?')}, frequency band {w.get('band_hz', '?')} Hz"
                 + (f", residual correlated with {w['correlated_with']} ({w['correlation']:+.2f})"
                    if 'correlated_with' in w else '')
                 + (f"; {w['velocity_squared']['text']} (a probe, not a candidate)"
                    if 'velocity_squared' in w else '')
                 + (f"; {w['dead_band']['text']} (a probe, not a candidate)"
                    if 'dead_band' in w else '') + '.')
    else:
        eff = EFFECTS[cause]
        s = d['sizes'][cause]
        L.append(f"**Cause: `{cause}`** ({eff.kind}; `{eff.equation}`), {s['param']} = "
                 f"{_fmt(s['value'])} {eff.PARAMS[s['param']].unit} (95 % interval {_ci(s['ci95'])}).")
    if len(d['causes']) > 1:
        L.append('')
        L.append('All causes, largest contribution first: ' + ', '.join(f'`{c}`' for c in d['causes']) + '.')
    L += ['', f"**Baseline:** {b['verdict']}.", '']
    for g in d.get('dropped_on_retest', []):
        L += [f"**Dropped:** `{g['name']}` -- {g['reason']}.", '']
    for a in d['ambiguous']:
        L.append(f"**Ambiguous:** `{a['pair'][0]}` and `{a['pair'][1]}` explain nearly the same "
                 f"residual (held-out drops {_fmt(a['held_drop_N2'][0])} and "
                 f"{_fmt(a['held_drop_N2'][1])} N^2). To separate them: {a['separating_excitation']}.")
        L.append('')
    nz = d['noise']
    L += [f"Noise estimated from the data: force {nz['force_N']:.3g} N, stroke "
          f"{1e6 * nz['x_m']:.3g} um" + (f", rate {1e3 * nz['xdot_m_s']:.3g} mm/s" if nz['xdot_m_s'] else '')
          + f" ({nz['method']}); residual noise floor {nz['floor_rms_N_final']:.3g} N RMS "
            f"(force noise plus input noise through the model).", '',
          f"Held-out NRMSE: nominal baseline {d['nrmse_nominal']:.4f}, refitted baseline "
          f"(before) {d['nrmse_before']:.4f}, final model (after) {d['nrmse_after']:.4f}; "
          f"gain {100 * d['gain']:.1f} %. Held-out residual {d['verdict']['held_rms_N']:.3g} N RMS vs "
          f"floor {d['verdict']['floor_rms_N']:.3g} N (excess {100 * d['verdict']['excess_over_floor']:.0f} %).", '']
    L += ['## Baseline structure and refit', '',
          f"Form: {b['form']} (nominal: {b['form_nominal']}).", '',
          '| form candidate | selected (any round) | first-round dBIC improvement | '
          'first-round share of explainable | first-round reason |',
          '|---|---|---|---|---|']
    for r in b['form_candidates']:
        sh = r.get('share_of_explainable')
        L.append(f"| {r['name']} | {'yes' if r['selected'] else 'no'} | {r['delta_bic_improvement']:.1f} | "
                 f"{'-' if sh is None else f'{100 * sh:.0f} %'} | {r['reason']} |")
    L += ['', f"| parameter | nominal | fitted alone | 95 % interval | final ({b['final_from']}) | std. error | change |",
          '|---|---|---|---|---|---|---|']
    for k in b['nominal']:
        L.append(f"| {k} [{b['units'][k]}] | {_fmt(b['nominal'][k])} | {_fmt(b['fitted'][k])} | "
                 f"{_ci(b['ci95'][k])} | {_fmt(b['final'][k])} | {_fmt(b['final_se'][k])} | "
                 f"{b['final_change_pct'][k]:+.1f} % |")
    for k, ci in b.get('form_ci95', {}).items():
        L.append(f"| {k} | - | - | {_ci(ci)} | | | |")
    L.append('')
    if b['fixed']:
        L.append(f"Not exercised by the record (kept nominal): {', '.join(b['fixed'])}.")
    L.append(f"Parameter mismatch: {'yes (' + ', '.join(b['mismatch_params']) + ')' if b['mismatch'] else 'no'}.")
    L += ['', '## Candidate effects (first round, against the refitted baseline)', '',
          '| rank | effect | size | 95 % interval | z | held-out NRMSE | share of explainable | dBIC | selected | reason |',
          '|---|---|---|---|---|---|---|---|---|---|']
    for r in d['ranking']:
        if r['status'] != 'fitted':
            L.append(f"| {r['rank']} | {r['name']} | - | - | - | - | - | - | no | {r['reason']} |")
            continue
        sh = r['share_of_explainable']
        L.append(f"| {r['rank']} | {r['name']}{' (diverged)' if r['diverged'] else ''} | "
                 f"{r['size_param']} = {_fmt(r['size'])} | {_ci(r['size_ci95'])} | {r['z_size']:.1f} | "
                 f"{r['nrmse_val']:.4f} | {'-' if sh is None else f'{100 * sh:.0f} %'} | {r['delta_bic']:.1f} | "
                 f"{'yes' if r['selected'] else 'no'} | {r['reason']} |")
    if d['selection']:
        L += ['', 'Forward selection: ' + '; '.join(
            f"round {s['round']}: `{s['name']}` ({s['reason']})" for s in d['selection']) + '.']
    L += ['', f"Rule: {d['significance_rule']['text']}.", '',
          '## What is left (held-out residual of the final model)', '',
          f"{d['verdict']['rule']}: **{'unexplained structure' if d['verdict']['unexplained'] else 'nothing structured'}**.", '',
          '| direction | zone | |xdot| [m/s] | samples | RMS [N] | floor [N] | excess |', '|---|---|---|---|---|---|---|']
    for q in d['verdict']['regimes']:
        L.append(f"| {q['direction']} | {q['zone']} | {q['speed_m_s'][0]:g}-{_fmt(q['speed_m_s'][1], 'g')} | "
                 f"{q['samples']} | {q['rms_N']:.3g} | {q['floor_rms_N']:.3g} | {100 * q['excess']:.0f} % |")
    L += ['', '| band [Hz] | power [N^2] | floor [N^2] | excess |', '|---|---|---|---|']
    for q in d['verdict']['bands']:
        L.append(f"| {q['band_hz'][0]:g}-{q['band_hz'][1]:g} | {q['power_N2']:.3g} | {q['floor_N2']:.3g} | "
                 f"{100 * q['excess']:.0f} % |")
    aside = {k: q for k, q in d['verdict'].get('set_aside', {}).items() if q.get('samples')}
    if aside:
        why = {'zone_entry': "the a-b law's hand-over to the orifice law across the first rod "
                             'orifice (its shape is not fitted)',
               'sharp_knee': 'compression slower than 3 v_t of a relief knee sharper than the '
                             'rate noise resolves (not fitted)'}
        unfit = 'a baseline parameter the training samples did not exercise, left nominal'
        L += ['', 'Not judged, reported apart: ' + '; '.join(
            f"{k} ({why.get(k, unfit)}): "
            f"{q['samples']} samples, RMS {q['rms_N']:.3g} N vs floor {q['floor_rms_N']:.3g} N "
            f"(excess {100 * q['excess']:.0f} %)" for k, q in aside.items()) + '.']
    L += ['', 'Correlation of the residual with: ' + ', '.join(
        f'{k} {v:+.3f}' for k, v in d['verdict']['correlations'].items())
        + f" (significant beyond +-{d['verdict']['correlation_threshold']:.3f}).", '',
        '## Error per regime (held-out samples)', '',
        '| regime | samples | RMS nominal [N] | RMS refit [N] | RMS final [N] | bias refit [N] |',
        '|---|---|---|---|---|---|']
    for row in d['regimes']:
        L.append(f"| {row['regime']} | {row['samples']} | {_fmt(row['rms_nominal_N'], '.2f')} | "
                 f"{_fmt(row['rms_refit_N'], '.2f')} | {_fmt(row['rms_extended_N'], '.2f')} | "
                 f"{_fmt(row['bias_refit_N'], '.2f')} |")
    if 'model_file' in d:
        mf = d['model_file']
        L += ['', '## Model file', '', f"`{mf['path']}` (reloaded through make_damper: "
              f"{'agrees' if mf['ok'] else 'DIFFERS'}, max deviation {mf['max_deviation_N']:.2g} N, "
              f"RMS {mf['rms_deviation_N']:.2g} N{'; ' + mf['note'] if mf['note'] else ''}). "
              f"Use it with `panto run SCENARIO --damper {mf['path']}`, or as the damper_node "
              'parameter `damper_model`.', '']
    if d.get('figures'):
        L += ['## Figures', '']
        L += [f'- `{os.path.basename(f)}`' for f in d['figures']]
        L.append('')
        L += [f'![{os.path.basename(f)}]({os.path.basename(f)})' for f in d['figures']]
        L.append('')
    L += ['## Method', '', f"{d['scores']}. {d['preprocessing']['split']}.", '']
    return '\n'.join(L)
